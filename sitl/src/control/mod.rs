//! The PX4-like control cascade, one pure controller per file, each `update(setpoint, state,
//! dt) -> next setpoint`:
//!
//! position ([`position`], P) -> velocity ([`velocity`], PID, acceleration and tilt limits)
//! -> thrust vector + yaw -> attitude ([`attitude`], quaternion P, yaw de-prioritised)
//! -> body rate ([`rate`], PID) -> [`mixer`] (X frame, saturation) -> rotor speed commands.
//!
//! [`Cascade`] runs each loop at its own rate (a whole number of physics steps), holding each
//! loop's output in between, as the separate PX4 modules do. It only sees the *estimate*.
//! No I/O, no randomness, no clock: the step index and the state come in as arguments.

pub mod attitude;
pub mod limits;
pub mod mixer;
pub mod position;
pub mod rate;
pub mod response;
pub mod velocity;

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::contract::config::{Check, ConfigError};
use crate::contract::geometry::{wrap_pi, Vec3};
use crate::dynamics::VehicleConfig;
use crate::state::Estimate;

use attitude::{AttitudeController, AttitudeGains, AttitudeSetpoint};
use mixer::Mixer;
use position::{PositionController, PositionGains};
use rate::{RateController, RateGains};
use velocity::{VelocityController, VelocityGains};

pub use limits::Limits;
pub use response::{Response, ResponseRanges};

/// `[control]`: gains and rates of every loop.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ControlConfig {
    pub position: PositionGains,
    pub velocity: VelocityGains,
    pub attitude: AttitudeGains,
    pub rate: RateGains,
}

impl ControlConfig {
    /// Checks gains and that every loop rate divides the physics rate `1 / physics_dt_s`.
    pub fn validate(&self, path: &Path, physics_dt_s: f64) -> Result<(), ConfigError> {
        let c = Check::new(path);
        let physics_hz = 1.0 / physics_dt_s;
        for (name, hz) in [
            ("control.position.rate_hz", self.position.rate_hz),
            ("control.velocity.rate_hz", self.velocity.rate_hz),
            ("control.attitude.rate_hz", self.attitude.rate_hz),
            ("control.rate.rate_hz", self.rate.rate_hz),
        ] {
            c.positive(name, hz)?;
            c.require(
                decimation(physics_dt_s, hz).is_some(),
                name,
                hz,
                &format!(
                    "must divide the physics rate {physics_hz} Hz (physics_dt_s = \
                     {physics_dt_s}): use {physics_hz}/k Hz for a whole k >= 1 (a loop \
                     cannot run between physics steps)"
                ),
            )?;
        }
        let p = &self.position;
        c.range("control.position.kp_horizontal", p.kp_horizontal, 0.0, 20.0)?;
        c.range("control.position.kp_vertical", p.kp_vertical, 0.0, 20.0)?;
        let v = &self.velocity;
        for (n, x, hi) in [
            ("kp_horizontal", v.kp_horizontal, 50.0),
            ("ki_horizontal", v.ki_horizontal, 50.0),
            ("kd_horizontal", v.kd_horizontal, 5.0),
            ("kp_vertical", v.kp_vertical, 50.0),
            ("ki_vertical", v.ki_vertical, 50.0),
            ("kd_vertical", v.kd_vertical, 5.0),
            ("integrator_limit_mps2", v.integrator_limit_mps2, 20.0),
        ] {
            c.range(&format!("control.velocity.{n}"), x, 0.0, hi)?;
        }
        c.range(
            "control.velocity.max_horizontal_accel_mps2",
            v.max_horizontal_accel_mps2,
            0.1,
            30.0,
        )?;
        c.range("control.velocity.max_tilt_deg", v.max_tilt_deg, 1.0, 80.0)?;
        c.range(
            "control.velocity.min_thrust_ratio",
            v.min_thrust_ratio,
            0.0,
            0.8,
        )?;
        let a = &self.attitude;
        c.range("control.attitude.kp_roll_pitch", a.kp_roll_pitch, 0.1, 50.0)?;
        c.range("control.attitude.kp_yaw", a.kp_yaw, 0.0, 50.0)?;
        c.range(
            "control.attitude.max_roll_pitch_rate_degps",
            a.max_roll_pitch_rate_degps,
            1.0,
            2000.0,
        )?;
        let r = &self.rate;
        for (n, x, hi) in [
            ("kp_roll_pitch", r.kp_roll_pitch, 500.0),
            ("ki_roll_pitch", r.ki_roll_pitch, 500.0),
            ("kd_roll_pitch", r.kd_roll_pitch, 5.0),
            ("kp_yaw", r.kp_yaw, 500.0),
            ("ki_yaw", r.ki_yaw, 500.0),
            ("integrator_limit_radps2", r.integrator_limit_radps2, 200.0),
        ] {
            c.range(&format!("control.rate.{n}"), x, 0.0, hi)?;
        }
        Ok(())
    }
}

/// Physics steps per loop period when `hz` divides `1 / dt_s` (to 1e-6), else `None`.
pub fn decimation(dt_s: f64, hz: f64) -> Option<u32> {
    if !(hz > 0.0 && dt_s > 0.0) {
        return None;
    }
    let k = 1.0 / (dt_s * hz);
    let r = k.round();
    if r >= 1.0 && r <= u32::MAX as f64 && (k - r).abs() <= 1e-6 * r {
        Some(r as u32)
    } else {
        None
    }
}

/// The setpoint as the cascade tracks it (resolved from the user's [`crate::state::Setpoint`]:
/// holds filled in, yaw-rate mode integrated).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Target {
    pub pos_ned_m: Option<Vec3>,
    pub vel_ned_mps: Option<Vec3>,
    pub acc_ned_mps2: Option<Vec3>,
    /// Yaw setpoint, rad; advanced by `yaw_rate_radps` in yaw-rate mode.
    pub yaw_rad: f64,
    /// Yaw-rate feed-forward (or the commanded rate in yaw-rate mode), rad/s.
    pub yaw_rate_radps: f64,
    /// True when the yaw setpoint follows the rate (no absolute yaw given).
    pub integrate_yaw: bool,
}

/// The whole cascade with its held intermediate setpoints.
#[derive(Debug, Clone)]
pub struct Cascade {
    position: PositionController,
    velocity: VelocityController,
    attitude: AttitudeController,
    rate: RateController,
    mixer: Mixer,
    limits: Limits,
    /// Physics steps per period: position, velocity, attitude, rate.
    decim: [u32; 4],
    dt: [f64; 4],
    mass_kg: f64,
    max_total_thrust_n: f64,
    inertia: Vec3,
    // Held outputs of each loop.
    vel_sp: Option<Vec3>,
    att_sp: AttitudeSetpoint,
    rate_sp: Vec3,
    out: mixer::MixerOutput,
    /// The target being tracked.
    pub target: Target,
}

impl Cascade {
    /// A cascade for `vehicle`, its loops stepped in units of `physics_dt_s` (the config must
    /// have been validated: every rate divides the physics rate).
    pub fn new(
        control: &ControlConfig,
        limits: &Limits,
        vehicle: &VehicleConfig,
        physics_dt_s: f64,
    ) -> Self {
        let d = |hz| decimation(physics_dt_s, hz).unwrap_or(1);
        let decim = [
            d(control.position.rate_hz),
            d(control.velocity.rate_hz),
            d(control.attitude.rate_hz),
            d(control.rate.rate_hz),
        ];
        let hover = AttitudeSetpoint::from_thrust(
            &Vec3::new(0.0, 0.0, -vehicle.mass_kg * crate::dynamics::GRAVITY_MPS2),
            0.0,
            0.0,
        );
        Self {
            position: PositionController::new(control.position.clone()),
            velocity: VelocityController::new(control.velocity.clone()),
            attitude: AttitudeController::new(control.attitude.clone()),
            rate: RateController::new(control.rate.clone()),
            mixer: Mixer::new(vehicle),
            limits: limits.clone(),
            decim,
            dt: decim.map(|k| k as f64 * physics_dt_s),
            mass_kg: vehicle.mass_kg,
            max_total_thrust_n: 4.0 * vehicle.max_motor_thrust_n(),
            inertia: Vec3::new(
                vehicle.inertia_kgm2[0],
                vehicle.inertia_kgm2[1],
                vehicle.inertia_kgm2[2],
            ),
            vel_sp: Some(Vec3::zeros()),
            att_sp: hover,
            rate_sp: Vec3::zeros(),
            out: mixer::MixerOutput {
                motor_radps: [0.0; 4],
                saturated: false,
            },
            target: Target {
                pos_ned_m: None,
                vel_ned_mps: Some(Vec3::zeros()),
                acc_ned_mps2: None,
                yaw_rad: 0.0,
                yaw_rate_radps: 0.0,
                integrate_yaw: false,
            },
        }
    }

    /// Forgets integrators and held outputs (on arming, reset, teleport).
    pub fn reset(&mut self) {
        self.velocity.reset();
        self.rate.reset();
        self.vel_sp = self.target.vel_ned_mps.or(Some(Vec3::zeros()));
        self.rate_sp = Vec3::zeros();
        self.att_sp = AttitudeSetpoint::from_thrust(
            &Vec3::new(0.0, 0.0, -self.mass_kg * crate::dynamics::GRAVITY_MPS2),
            self.target.yaw_rad,
            0.0,
        );
    }

    pub fn limits(&self) -> &Limits {
        &self.limits
    }

    /// Smallest loop period in physics steps (the estimator samples at this rate).
    pub fn fastest_decimation(&self) -> u32 {
        self.decim.iter().copied().min().unwrap_or(1)
    }

    /// Does any loop run at physics step `k`?
    pub fn due(&self, k: u64) -> bool {
        self.decim.iter().any(|&d| k.is_multiple_of(d as u64))
    }

    /// The last rotor speed commands, rad/s.
    pub fn motor_commands(&self) -> &[f64; 4] {
        &self.out.motor_radps
    }

    /// Runs the loops due at physics step `k` on the estimate `est`; returns the rotor speed
    /// commands (held from the last rate-loop run when it is not due).
    pub fn run(&mut self, k: u64, est: &Estimate, on_ground: bool) -> [f64; 4] {
        let due = |i: usize| k.is_multiple_of(self.decim[i] as u64);
        if due(0) {
            if self.target.integrate_yaw {
                self.target.yaw_rad =
                    wrap_pi(self.target.yaw_rad + self.target.yaw_rate_radps * self.dt[0]);
            }
            self.vel_sp = match (self.target.pos_ned_m, self.target.vel_ned_mps) {
                (Some(p), ff) => Some(self.position.update(
                    &p,
                    &ff.unwrap_or_else(Vec3::zeros),
                    &est.pos_ned_m,
                    &self.limits,
                )),
                (None, Some(v)) => Some(self.limits.clamp_velocity(&v)),
                (None, None) => None,
            };
        }
        if due(1) {
            let acc_ff = self.target.acc_ned_mps2.unwrap_or_else(Vec3::zeros);
            let t = self.velocity.update(
                self.vel_sp.as_ref(),
                &acc_ff,
                &est.vel_ned_mps,
                self.dt[1],
                on_ground,
                self.mass_kg,
                self.max_total_thrust_n,
            );
            // Yaw rate: the commanded rate in yaw-rate mode, the feed-forward with a yaw.
            let yaw_ff = self.target.yaw_rate_radps;
            self.att_sp =
                AttitudeSetpoint::from_thrust(&t.thrust_ned_n, self.target.yaw_rad, yaw_ff);
        }
        if due(2) {
            self.rate_sp =
                self.attitude
                    .update(&self.att_sp, &est.att, self.limits.max_yaw_rate_radps());
        }
        if due(3) {
            let tau = self.rate.update(
                &self.rate_sp,
                &est.rate_frd_radps,
                &self.inertia,
                self.dt[3],
                on_ground || self.out.saturated,
            );
            self.out = self.mixer.mix(self.att_sp.thrust_n, &tau);
        }
        self.out.motor_radps
    }
}
