//! The 6-DOF quadrotor: four motors with first-order lag, thrust and yaw torque from rotor speed,
//! linear drag on the air-relative velocity, gravity and a floor it can rest on.
//!
//! Pure numerics, no I/O and no randomness: the wind velocity and the motor commands come in as
//! arguments, so the same inputs always give the same (bit-identical) state.
//!
//! Frames: world NED (z down, the floor is z = 0), body FRD. Motor order and spin follow PX4's
//! quadrotor X: 1 front-right (CCW), 2 rear-left (CCW), 3 front-left (CW), 4 rear-right (CW).

use std::path::Path;

use crate::contract::config::{Check, ConfigError};
use crate::contract::geometry::{Quat, Vec3};
use crate::state::BodyState;

/// Standard gravity, m/s².
pub const GRAVITY_MPS2: f64 = 9.80665;

/// Below this speed, with a zero command, a rotor is stopped, rad/s.
const MOTOR_STOP_RADPS: f64 = 1.0;

/// Motor positions in units of the arm's projection `a = arm_length / sqrt(2)`, body FRD
/// (x forward, y right), PX4 quad X order.
pub(crate) const MOTOR_X: [f64; 4] = [1.0, -1.0, 1.0, -1.0];
pub(crate) const MOTOR_Y: [f64; 4] = [1.0, -1.0, -1.0, 1.0];
/// Yaw reaction torque sign of each rotor: a CCW rotor (seen from above) pushes the body
/// clockwise, which is positive yaw in FRD.
pub(crate) const MOTOR_YAW: [f64; 4] = [1.0, 1.0, -1.0, -1.0];

/// The airframe (`[vehicle]` in `configs/vehicle/quad.toml`). Defaults: a ~1.5 kg X quad of the
/// Iris class.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct VehicleConfig {
    /// Total mass, kg.
    pub mass_kg: f64,
    /// Principal moments of inertia about body x, y, z (FRD), kg m².
    pub inertia_kgm2: [f64; 3],
    /// Distance from the centre to each motor (X frame, arms at ±45°), m.
    pub arm_length_m: f64,
    /// Rotor thrust = k_f * w², N per (rad/s)².
    pub thrust_coeff_n_per_radps2: f64,
    /// Rotor drag torque = k_m * w², N m per (rad/s)².
    pub torque_coeff_nm_per_radps2: f64,
    /// First-order motor speed lag, s.
    pub motor_time_constant_s: f64,
    /// Maximum rotor speed, rad/s (max thrust per motor = k_f * w_max²).
    pub max_motor_speed_radps: f64,
    /// Linear drag on the air-relative velocity along body x, y, z, N per (m/s).
    pub linear_drag_n_per_mps: [f64; 3],
}

impl Default for VehicleConfig {
    fn default() -> Self {
        Self {
            mass_kg: 1.5,
            inertia_kgm2: [0.029, 0.029, 0.055],
            arm_length_m: 0.25,
            thrust_coeff_n_per_radps2: 7.0e-6,
            torque_coeff_nm_per_radps2: 1.1e-7,
            motor_time_constant_s: 0.02,
            max_motor_speed_radps: 1100.0,
            linear_drag_n_per_mps: [0.25, 0.25, 0.5],
        }
    }
}

impl VehicleConfig {
    /// Maximum thrust of one motor, N.
    pub fn max_motor_thrust_n(&self) -> f64 {
        self.thrust_coeff_n_per_radps2 * self.max_motor_speed_radps.powi(2)
    }

    /// Rotor speed that holds the vehicle in hover, rad/s.
    pub fn hover_motor_speed_radps(&self) -> f64 {
        (self.mass_kg * GRAVITY_MPS2 / 4.0 / self.thrust_coeff_n_per_radps2).sqrt()
    }

    /// Checks every field; `path` names the file in errors.
    pub fn validate(&self, path: &Path) -> Result<(), ConfigError> {
        let c = Check::new(path);
        c.range("vehicle.mass_kg", self.mass_kg, 0.05, 100.0)?;
        for (i, j) in self.inertia_kgm2.iter().enumerate() {
            c.range(&format!("vehicle.inertia_kgm2[{i}]"), *j, 1e-5, 100.0)?;
        }
        c.range("vehicle.arm_length_m", self.arm_length_m, 0.02, 5.0)?;
        // Generous bounds around real airframes (a 1.5 kg quad: 7e-6 and 1.1e-7); they refuse a
        // typo's thousand-fold error rather than fly it.
        c.positive_max(
            "vehicle.thrust_coeff_n_per_radps2",
            self.thrust_coeff_n_per_radps2,
            1.0,
        )?;
        c.positive_max(
            "vehicle.torque_coeff_nm_per_radps2",
            self.torque_coeff_nm_per_radps2,
            1.0,
        )?;
        c.range(
            "vehicle.motor_time_constant_s",
            self.motor_time_constant_s,
            1e-4,
            1.0,
        )?;
        c.positive_max(
            "vehicle.max_motor_speed_radps",
            self.max_motor_speed_radps,
            1e5,
        )?;
        for (i, d) in self.linear_drag_n_per_mps.iter().enumerate() {
            c.range(
                &format!("vehicle.linear_drag_n_per_mps[{i}]"),
                *d,
                0.0,
                100.0,
            )?;
        }
        let twr = 4.0 * self.max_motor_thrust_n() / (self.mass_kg * GRAVITY_MPS2);
        c.require(
            twr >= 1.2,
            "vehicle.max_motor_speed_radps",
            self.max_motor_speed_radps,
            &format!(
                "gives a thrust-to-weight ratio of {twr:.2}; the vehicle needs >= 1.2 to hover \
                 and manoeuvre (raise max_motor_speed_radps or thrust_coeff_n_per_radps2, or \
                 lower mass_kg)"
            ),
        )
    }
}

/// The quadrotor's physical state and its integrator.
#[derive(Debug, Clone)]
pub struct Quadrotor {
    /// Ground truth.
    pub state: BodyState,
    /// Actual rotor speeds, rad/s (after the motor lag).
    pub motor_radps: [f64; 4],
    on_ground: bool,
    // Precomputed from the config: the inner loop runs a million times per simulated second
    // at the finest step, so nothing here is recomputed per step.
    inv_mass: f64,
    inertia: Vec3,
    inv_inertia: Vec3,
    kf: f64,
    /// k_m / k_f: yaw torque per newton of rotor thrust, m.
    yaw_arm_m: f64,
    arm_xy_m: f64,
    drag: Vec3,
    max_radps: f64,
    dt_s: f64,
    /// exp(-dt / tau): the exact discrete motor lag for a command held over one step.
    motor_alpha: f64,
}

impl Quadrotor {
    /// A vehicle at rest on the floor at the origin, stepped at `dt_s`.
    pub fn new(v: &VehicleConfig, dt_s: f64) -> Self {
        let inertia = Vec3::new(v.inertia_kgm2[0], v.inertia_kgm2[1], v.inertia_kgm2[2]);
        Self {
            state: BodyState {
                pos_ned_m: Vec3::zeros(),
                vel_ned_mps: Vec3::zeros(),
                att: Quat::identity(),
                rate_frd_radps: Vec3::zeros(),
            },
            motor_radps: [0.0; 4],
            on_ground: true,
            inv_mass: 1.0 / v.mass_kg,
            inertia,
            inv_inertia: inertia.map(|j| 1.0 / j),
            kf: v.thrust_coeff_n_per_radps2,
            yaw_arm_m: v.torque_coeff_nm_per_radps2 / v.thrust_coeff_n_per_radps2,
            arm_xy_m: v.arm_length_m / std::f64::consts::SQRT_2,
            drag: Vec3::new(
                v.linear_drag_n_per_mps[0],
                v.linear_drag_n_per_mps[1],
                v.linear_drag_n_per_mps[2],
            ),
            max_radps: v.max_motor_speed_radps,
            dt_s,
            motor_alpha: (-dt_s / v.motor_time_constant_s).exp(),
        }
    }

    /// Is the vehicle resting on the floor (held by it, not flying)?
    pub fn on_ground(&self) -> bool {
        self.on_ground
    }

    /// Places the vehicle at a pose, level and at rest, rotors at `motor_radps`.
    pub fn place(&mut self, pos_ned_m: Vec3, yaw_rad: f64, motor_radps: f64) {
        let mut pos = pos_ned_m;
        if pos.z >= 0.0 {
            pos.z = 0.0;
        }
        self.state = BodyState {
            pos_ned_m: pos,
            vel_ned_mps: Vec3::zeros(),
            att: Quat::from_euler_angles(0.0, 0.0, yaw_rad),
            rate_frd_radps: Vec3::zeros(),
        };
        self.motor_radps = [motor_radps.clamp(0.0, self.max_radps); 4];
        self.on_ground = pos.z >= 0.0;
    }

    /// One physics step: motors approach `cmd_radps` (exact first-order lag), then the rigid
    /// body is integrated (semi-implicit Euler, exact quaternion exponential) with the floor as
    /// a unilateral, inelastic, high-friction contact.
    pub fn step(&mut self, cmd_radps: &[f64; 4], wind_ned_mps: &Vec3) {
        let dt = self.dt_s;
        let a = self.motor_alpha;
        let mut f = [0.0; 4];
        for i in 0..4 {
            let cmd = cmd_radps[i].clamp(0.0, self.max_radps);
            let mut w = cmd + (self.motor_radps[i] - cmd) * a;
            if w < MOTOR_STOP_RADPS && cmd == 0.0 {
                // A spinning-down rotor stops (bearing friction) instead of decaying forever
                // towards subnormal floats, which are also slow to compute with.
                w = 0.0;
            }
            self.motor_radps[i] = w;
            f[i] = self.kf * w * w;
        }
        let thrust_n = f[0] + f[1] + f[2] + f[3];
        let mut tau = Vec3::zeros();
        let mut yaw_sum = 0.0;
        for i in 0..4 {
            tau.x -= MOTOR_Y[i] * f[i];
            tau.y += MOTOR_X[i] * f[i];
            yaw_sum += MOTOR_YAW[i] * f[i];
        }
        tau.x *= self.arm_xy_m;
        tau.y *= self.arm_xy_m;
        tau.z = yaw_sum * self.yaw_arm_m;

        let s = &mut self.state;
        let rot = s.att.to_rotation_matrix();
        let v_air_body = rot.inverse_transform_vector(&(s.vel_ned_mps - wind_ned_mps));
        let force_body = Vec3::new(0.0, 0.0, -thrust_n) - self.drag.component_mul(&v_air_body);
        let mut acc = rot * force_body * self.inv_mass;
        acc.z += GRAVITY_MPS2;

        // Resting on the floor: the floor pushes back as long as the net force points into it,
        // and friction holds the vehicle still (no sliding, no tipping).
        if self.on_ground && acc.z >= -1e-9 {
            s.vel_ned_mps = Vec3::zeros();
            s.rate_frd_radps = Vec3::zeros();
            s.pos_ned_m.z = 0.0;
            let yaw = crate::contract::geometry::yaw_of(&s.att);
            s.att = Quat::from_euler_angles(0.0, 0.0, yaw);
            return;
        }

        let w = s.rate_frd_radps;
        let jw = self.inertia.component_mul(&w);
        let w_dot = self.inv_inertia.component_mul(&(tau - w.cross(&jw)));

        s.vel_ned_mps += acc * dt;
        s.pos_ned_m += s.vel_ned_mps * dt;
        s.rate_frd_radps += w_dot * dt;
        s.att *= quat_exp(&(s.rate_frd_radps * dt));
        s.att.renormalize_fast();

        // Touch-down: inelastic (no bounce, no sinking); the next step decides whether it rests.
        self.on_ground = false;
        if s.pos_ned_m.z >= 0.0 {
            s.pos_ned_m.z = 0.0;
            if s.vel_ned_mps.z > 0.0 {
                s.vel_ned_mps.z = 0.0;
            }
            self.on_ground = true;
        }
    }
}

/// exp of a rotation vector (rad) as a unit quaternion. A Taylor series for the small angles of
/// one step (accurate to ~1e-16 below 0.01 rad, 1e-11 below 0.1 rad) avoids sin/cos in the
/// inner loop.
fn quat_exp(v: &Vec3) -> Quat {
    let th2 = v.norm_squared();
    let (w, s) = if th2 < 0.01 {
        // half angle h = th/2: cos h and sin(h)/th
        let h2 = th2 * 0.25;
        // Horner form with reciprocal constants: a division costs as much as the rest.
        const C2: f64 = 1.0 / 2.0;
        const C4: f64 = 1.0 / 24.0;
        const C6: f64 = 1.0 / 720.0;
        const S2: f64 = 1.0 / 6.0;
        const S4: f64 = 1.0 / 120.0;
        const S6: f64 = 1.0 / 5040.0;
        (
            1.0 - h2 * (C2 - h2 * (C4 - h2 * C6)),
            0.5 * (1.0 - h2 * (S2 - h2 * (S4 - h2 * S6))),
        )
    } else {
        let th = th2.sqrt();
        let (sh, ch) = (th / 2.0).sin_cos();
        (ch, sh / th)
    };
    Quat::new_unchecked(nalgebra::Quaternion::new(w, v.x * s, v.y * s, v.z * s))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quat_exp_matches_axis_angle() {
        for v in [
            Vec3::new(0.01, -0.02, 0.03),
            Vec3::new(0.0, 0.0, 0.0),
            Vec3::new(0.5, 0.2, -0.1),
            Vec3::new(0.04, 0.0, 0.05),
        ] {
            let a = quat_exp(&v);
            let b = Quat::from_scaled_axis(v);
            assert!(a.angle_to(&b) < 1e-12, "{v:?}");
        }
    }

    #[test]
    fn hover_speed_balances_weight() {
        // GIVEN the default airframe in the air with every rotor at hover speed
        let v = VehicleConfig::default();
        let mut q = Quadrotor::new(&v, 0.001);
        let w = v.hover_motor_speed_radps();
        q.place(Vec3::new(0.0, 0.0, -2.0), 0.3, w);
        // WHEN it is stepped for one second
        for _ in 0..1000 {
            q.step(&[w; 4], &Vec3::zeros());
        }
        // THEN it has not moved (torques cancel, thrust equals weight)
        assert!((q.state.pos_ned_m - Vec3::new(0.0, 0.0, -2.0)).norm() < 1e-9);
        assert!((crate::contract::geometry::yaw_of(&q.state.att) - 0.3).abs() < 1e-9);
    }

    #[test]
    fn motor_lag_is_exact_first_order() {
        // GIVEN rotors at rest and a step command
        let v = VehicleConfig::default();
        let mut q = Quadrotor::new(&v, 0.01);
        q.place(Vec3::new(0.0, 0.0, -5.0), 0.0, 0.0);
        // WHEN one time constant passes at a coarse step
        for _ in 0..2 {
            q.step(&[1000.0; 4], &Vec3::zeros());
        }
        // THEN the speed is 1 - 1/e of the command, as the continuous lag says
        let expect = 1000.0 * (1.0 - (-1.0f64).exp());
        assert!((q.motor_radps[0] - expect).abs() < 1e-9);
    }
}
