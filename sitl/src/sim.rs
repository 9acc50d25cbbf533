//! The simulator facade: world + 6-DOF quadrotor + control cascade + estimator + lidar, stepped
//! at a fixed physics rate. No I/O and no tokio: the trainer drives it in-process, the MAVLink
//! autopilot (`autopilot/`) drives it from its server loop.
//!
//! API CONTRACT (other work packages build against these signatures; keep them):
//! - `SimConfig` (serde, deny_unknown_fields): `SimConfig::load(path)`, `SimConfig::default()`
//!   (the defaults of `configs/vehicle/quad.toml`), `validate(path)`, and public fields
//!   `physics_dt_s: f64`, `body_radius_m: f64`, `lidar: LidarConfig`, plus vehicle, control,
//!   estimator and wind sections.
//! - `Setpoint` with optional position / velocity / acceleration / yaw / yaw rate.
//! - `Sim::new(config, world, seed)`, `reset_hover`, `reset_landed`, `set_armed`, `set_setpoint`,
//!   `step`, `run_for`, `fly_to`, `teleport`, `truth`, `estimate`, `scan`, `in_contact`,
//!   `crashed`, `on_ground`, `time_s`, `world`.
//! - Added for the autopilot and the trainer: `config`, `armed`, `setpoint`, `contacts`,
//!   `set_world`, `set_wind`, `wind_ned_mps`, `motor_speeds_radps`, `motor_outputs`,
//!   `estimate_drift_m`.
//!
//! Truth and estimate are separate: the controller flies on [`Sim::estimate`] (truth plus the
//! configured noise and drift), contact and the lidar use [`Sim::truth`]. Everything random is
//! drawn from streams of one seed, so the same config, seed and calls give a bit-identical run.
//!
//! Crash semantics (what a real vehicle does, and what the MAVLink autopilot reports): at the
//! first physical contact with an obstacle the motors are cut, the vehicle falls to the floor and
//! stays there disarmed; `set_armed(true)` is ignored until a `reset_*`.

use std::path::Path;
use std::sync::Arc;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::contract::config::ConfigError;
use crate::contract::geometry::{wrap_pi, yaw_of, Vec3};
use crate::contract::scan::Scan;
use crate::control::response::SetpointDelay;
use crate::control::{Cascade, Response, Target};
use crate::dynamics::Quadrotor;
use crate::estimator::Estimator;
use crate::lidar::Lidar;
use crate::wind::{Wind, WindConfig};
use crate::world::World;

/// The state types the parts share live in [`crate::state`]; the facade's API names them here.
pub use crate::state::{BodyState, Estimate, Setpoint};

mod config;
mod moves;
pub use config::{SimConfig, PHYSICS_DT_RANGE_S};
use moves::finite_pose;
pub use moves::{MoveOutcome, MoveResult, Tolerance};

/// RNG stream ids: one seed, independent streams per consumer, so enabling noise in one place
/// does not change the random numbers another sees.
const STREAM_ESTIMATOR: u64 = 1;
const STREAM_WIND: u64 = 2;
const STREAM_LIDAR: u64 = 3;

fn stream(seed: u64, id: u64) -> ChaCha8Rng {
    let mut r = ChaCha8Rng::seed_from_u64(seed);
    r.set_stream(id);
    r
}

/// The simulator.
///
/// ```
/// use std::sync::Arc;
/// use qavoid_sitl::contract::geometry::Vec3;
/// use qavoid_sitl::sim::{MoveResult, Sim, SimConfig, Tolerance};
/// use qavoid_sitl::world::World;
///
/// let world: World = qavoid_sitl::contract::config::parse_toml(r#"
///     name = "open"
///     altitude_m = 2.0
///     bounds = { north_min_m = -10.0, north_max_m = 10.0, east_min_m = -10.0, east_max_m = 10.0 }
///     spawn = { north_min_m = -1.0, north_max_m = 1.0, east_min_m = -1.0, east_max_m = 1.0 }
/// "#, std::path::Path::new("open.toml"))?;
/// // The paper's training step: 0.01 s.
/// let config = SimConfig { physics_dt_s: 0.01, ..SimConfig::default() };
/// let mut sim = Sim::new(config, Arc::new(world), 42)?;
/// sim.reset_hover(Vec3::new(0.0, 0.0, -2.0), 0.0);
/// // The paper's diagonal-right action, in NED (yaw clockwise-positive): 1 m at +45°.
/// let yaw = 45f64.to_radians();
/// let moved = sim.fly_to(Vec3::new(yaw.cos(), yaw.sin(), -2.0), yaw, &Tolerance::default(), 5.0);
/// assert_eq!(moved.result, MoveResult::Reached);
/// assert!(moved.time_s < 1.5);
/// # Ok::<(), qavoid_sitl::contract::config::ConfigError>(())
/// ```
pub struct Sim {
    config: SimConfig,
    world: Arc<World>,
    quad: Quadrotor,
    cascade: Cascade,
    estimator: Estimator,
    wind: Wind,
    lidar: Lidar,
    lidar_rng: ChaCha8Rng,
    scan: Scan,
    setpoint: Setpoint,
    armed: bool,
    crashed: bool,
    in_contact: bool,
    contacts: u64,
    /// Contact is re-evaluated only once the vehicle has moved `contact_margin_m` from
    /// `contact_ref_m` (the clearance at the last evaluation): exact, and cheap in the open.
    contact_ref_m: Vec3,
    contact_margin_m: f64,
    /// Physics steps since `new` (time never rewinds, so telemetry stays monotonic).
    steps: u64,
    /// Physics steps since the last reset/teleport: aligns the control loops' phase.
    local_steps: u64,
    est_decim: u64,
    est_dt_s: f64,
    /// Setpoints given by [`Sim::command`], waiting out the response's latency.
    delay: SetpointDelay,
}

impl Sim {
    /// A simulator over `world`, seeded (noise, gusts, lidar). Validates `config`. The vehicle
    /// starts landed and disarmed at the origin, heading north.
    pub fn new(config: SimConfig, world: Arc<World>, seed: u64) -> Result<Sim, ConfigError> {
        config.validate(Path::new("<config given to Sim::new>"))?;
        let dt = config.physics_dt_s;
        let cascade = Cascade::new(&config.control, &config.limits, &config.vehicle, dt);
        let est_decim = cascade.fastest_decimation() as u64;
        let mut sim = Sim {
            quad: Quadrotor::new(&config.vehicle, dt),
            cascade,
            estimator: Estimator::new(config.estimator.clone(), stream(seed, STREAM_ESTIMATOR)),
            wind: Wind::new(config.wind.clone(), stream(seed, STREAM_WIND)),
            lidar: Lidar::new(config.lidar.clone()),
            lidar_rng: stream(seed, STREAM_LIDAR),
            scan: Scan::default(),
            setpoint: Setpoint::default(),
            armed: false,
            crashed: false,
            in_contact: false,
            contacts: 0,
            contact_ref_m: Vec3::zeros(),
            contact_margin_m: f64::NEG_INFINITY,
            steps: 0,
            local_steps: 0,
            est_decim,
            est_dt_s: est_decim as f64 * dt,
            delay: SetpointDelay::default(),
            world,
            config,
        };
        sim.reset_landed(0.0, 0.0, 0.0);
        Ok(sim)
    }

    /// The validated configuration.
    pub fn config(&self) -> &SimConfig {
        &self.config
    }

    fn reset_common(&mut self) {
        self.crashed = false;
        self.contacts = 0;
        self.in_contact = false;
        self.contact_margin_m = f64::NEG_INFINITY;
        self.estimator.reset();
        self.wind.reset();
        self.local_steps = 0;
        self.delay.clear();
    }

    /// Another vehicle response (issue 19's domain randomization): the position gain and the
    /// acceleration limit of the cascade (rebuilt, keeping its target) and the latency with
    /// which [`Sim::command`] setpoints take effect. Setpoints still waiting are dropped.
    pub fn set_response(&mut self, r: &Response) {
        let c = &mut self.config.control;
        r.apply(&mut c.position, &mut c.velocity);
        let target = self.cascade.target;
        self.cascade = Cascade::new(
            &self.config.control,
            &self.config.limits,
            &self.config.vehicle,
            self.config.physics_dt_s,
        );
        self.cascade.target = target;
        self.cascade.reset();
        self.delay = SetpointDelay::new(r.latency_s, self.config.physics_dt_s);
    }

    /// A setpoint as a link delivers it: tracked after the response's latency
    /// ([`Sim::set_response`]; at once without one), in the order given.
    pub fn command(&mut self, sp: Setpoint) {
        if let Some(now) = self.delay.hold(self.steps, sp) {
            self.set_setpoint(now);
        }
    }

    /// Places the vehicle hovering at rest at a pose (armed, motors at hover speed, holding
    /// that pose). Clears a crash.
    pub fn reset_hover(&mut self, pos_ned_m: Vec3, yaw_rad: f64) {
        if !finite_pose(&pos_ned_m, yaw_rad) {
            tracing::warn!(
                ?pos_ned_m,
                yaw_rad,
                "reset_hover to a non-finite pose ignored"
            );
            return;
        }
        self.reset_common();
        self.quad.place(
            pos_ned_m,
            yaw_rad,
            self.config.vehicle.hover_motor_speed_radps(),
        );
        self.armed = true;
        self.hold_here();
        self.update_contact();
    }

    /// Places the vehicle landed and disarmed on the floor at (north, east), heading `yaw_rad`.
    /// Clears a crash.
    pub fn reset_landed(&mut self, north_m: f64, east_m: f64, yaw_rad: f64) {
        if !finite_pose(&Vec3::new(north_m, east_m, 0.0), yaw_rad) {
            tracing::warn!(
                north_m,
                east_m,
                yaw_rad,
                "reset_landed to a non-finite pose ignored"
            );
            return;
        }
        self.reset_common();
        self.quad
            .place(Vec3::new(north_m, east_m, 0.0), yaw_rad, 0.0);
        self.armed = false;
        self.hold_here();
        self.update_contact();
    }

    /// Sets the setpoint to hold the current estimated pose, and resets the controllers.
    fn hold_here(&mut self) {
        let est = self.estimate();
        self.set_setpoint(Setpoint {
            pos_ned_m: Some(est.pos_ned_m),
            yaw_rad: Some(yaw_of(&est.att)),
            ..Setpoint::default()
        });
        self.cascade.reset();
    }

    /// Motors on (armed) or off. Arming is ignored while crashed (until a `reset_*`). Arming
    /// keeps the current setpoint (the one given after the last reset, or holding the reset
    /// pose); disarming in the air lets the vehicle fall.
    pub fn set_armed(&mut self, armed: bool) {
        if armed && self.crashed {
            return;
        }
        if armed && !self.armed {
            self.cascade.reset();
        }
        self.armed = armed;
    }

    /// Is the vehicle armed (motors running)?
    pub fn armed(&self) -> bool {
        self.armed
    }

    /// What to track (see [`Setpoint`]): position (+ optional velocity/acceleration
    /// feed-forward), else velocity (+ acceleration feed-forward), else acceleration only, else
    /// hold the current position. Yaw: absolute if given (with the rate as feed-forward), else
    /// the yaw rate is integrated from the current heading, else the heading is held.
    ///
    /// A field with a non-finite component (NaN, infinity) counts as unset: NaN means "ignore"
    /// on the MAVLink wire, and it must never reach the integrators.
    pub fn set_setpoint(&mut self, sp: Setpoint) {
        let sp = sp.finite_only();
        let est = self.estimate();
        let cur_yaw = yaw_of(&est.att);
        let no_translation =
            sp.pos_ned_m.is_none() && sp.vel_ned_mps.is_none() && sp.acc_ned_mps2.is_none();
        let pos = if no_translation {
            Some(est.pos_ned_m)
        } else {
            sp.pos_ned_m
        };
        let (yaw_rad, integrate_yaw) = match (sp.yaw_rad, sp.yaw_rate_radps) {
            (Some(y), _) => (wrap_pi(y), false),
            (None, Some(_)) => {
                // Keep integrating from the current setpoint when already in rate mode, so a
                // stream of identical rate setpoints does not reset the heading each time.
                if self.cascade.target.integrate_yaw {
                    (self.cascade.target.yaw_rad, true)
                } else {
                    (cur_yaw, true)
                }
            }
            (None, None) => (cur_yaw, false),
        };
        let max_rate = self.config.limits.max_yaw_rate_radps();
        self.cascade.target = Target {
            pos_ned_m: pos,
            vel_ned_mps: sp.vel_ned_mps,
            acc_ned_mps2: sp.acc_ned_mps2,
            yaw_rad,
            yaw_rate_radps: sp.yaw_rate_radps.unwrap_or(0.0).clamp(-max_rate, max_rate),
            integrate_yaw,
        };
        self.setpoint = sp;
    }

    /// The last setpoint given (as given, before holds were filled in).
    pub fn setpoint(&self) -> &Setpoint {
        &self.setpoint
    }

    /// One physics step (controllers run at their own rates inside).
    pub fn step(&mut self) {
        while let Some(sp) = self.delay.due(self.steps) {
            self.set_setpoint(sp);
        }
        let k = self.local_steps;
        if k.is_multiple_of(self.est_decim) {
            self.estimator.advance(self.est_dt_s);
            self.wind.advance(self.est_dt_s);
        }
        let cmd = if self.armed {
            if self.cascade.due(k) {
                let est = self.estimator.apply(&self.quad.state);
                self.cascade.run(k, &est, self.quad.on_ground())
            } else {
                *self.cascade.motor_commands()
            }
        } else {
            [0.0; 4]
        };
        self.quad.step(&cmd, self.wind.velocity_ned_mps());
        if self.crashed {
            // The wreck slides down the obstacle it hit; wind and a tilted fall would
            // otherwise carry it into (or through) the obstacle.
            let s = &mut self.quad.state;
            s.vel_ned_mps.x = 0.0;
            s.vel_ned_mps.y = 0.0;
        }
        self.steps += 1;
        self.local_steps += 1;
        self.update_contact();
    }

    /// Re-evaluates contact (only when the vehicle may have reached an obstacle) and crashes
    /// the vehicle on a new contact.
    fn update_contact(&mut self) {
        let p = self.quad.state.pos_ned_m;
        let m = self.contact_margin_m;
        if m > 0.0 && (p - self.contact_ref_m).norm_squared() < m * m {
            // Moved less than the clearance at the last check: cannot touch anything yet.
            self.in_contact = false;
            return;
        }
        let clearance = self.world.distance_to_obstacles(&p) - self.config.body_radius_m;
        self.contact_ref_m = p;
        self.contact_margin_m = clearance;
        let now = clearance <= 0.0;
        if now && !self.in_contact {
            self.contacts += 1;
            self.crash();
        }
        self.in_contact = now;
    }

    /// A crash stops the body at the obstacle it hit: no rebound, no sliding on, no passing
    /// through. The wreck keeps only its vertical fall (see [`Self::step`]).
    fn crash(&mut self) {
        self.crashed = true;
        self.armed = false;
        let s = &mut self.quad.state;
        s.vel_ned_mps.x = 0.0;
        s.vel_ned_mps.y = 0.0;
        s.rate_frd_radps = Vec3::zeros();
    }

    /// Steps for `seconds` of simulated time (rounded to whole physics steps).
    pub fn run_for(&mut self, seconds: f64) {
        let n = (seconds / self.config.physics_dt_s).round().max(0.0) as u64;
        for _ in 0..n {
            self.step();
        }
    }

    /// Event-based move for the trainer: track the pose until reached (`tol`, judged on the
    /// estimate as a real vehicle would), `timeout_s` elapsed, or physical contact. The vehicle
    /// must be armed (a disarmed vehicle simply times out); a crashed one returns `Contact` at
    /// once.
    pub fn fly_to(
        &mut self,
        pos_ned_m: Vec3,
        yaw_rad: f64,
        tol: &Tolerance,
        timeout_s: f64,
    ) -> MoveOutcome {
        if self.crashed {
            return MoveOutcome {
                result: MoveResult::Contact,
                time_s: 0.0,
            };
        }
        if !finite_pose(&pos_ned_m, yaw_rad) {
            // Cannot be reached; flying towards it would poison the controller.
            return MoveOutcome {
                result: MoveResult::TimedOut,
                time_s: 0.0,
            };
        }
        self.set_setpoint(Setpoint {
            pos_ned_m: Some(pos_ned_m),
            yaw_rad: Some(yaw_rad),
            ..Setpoint::default()
        });
        let dt = self.config.physics_dt_s;
        let max_steps = (timeout_s / dt).ceil().max(0.0) as u64;
        let tol_yaw = tol.yaw_deg.to_radians();
        let contacts0 = self.contacts;
        let mut n = 0u64;
        loop {
            let est = self.estimate();
            // Position first: the heading (trigonometry) is only worked out once close.
            if (est.pos_ned_m - pos_ned_m).norm_squared() <= tol.pos_m * tol.pos_m
                && wrap_pi(yaw_of(&est.att) - yaw_rad).abs() <= tol_yaw
            {
                return MoveOutcome {
                    result: MoveResult::Reached,
                    time_s: n as f64 * dt,
                };
            }
            if n >= max_steps {
                return MoveOutcome {
                    result: MoveResult::TimedOut,
                    time_s: n as f64 * dt,
                };
            }
            self.step();
            n += 1;
            if self.contacts > contacts0 {
                return MoveOutcome {
                    result: MoveResult::Contact,
                    time_s: n as f64 * dt,
                };
            }
        }
    }

    /// Puts the vehicle at a pose, level and at rest, hovering and holding it (kinematic
    /// fidelity: an ideal controller). The path is not swept: contact is judged at the new
    /// pose only (a teleport into an obstacle is a crash). Keeps the armed state.
    pub fn teleport(&mut self, pos_ned_m: Vec3, yaw_rad: f64) {
        if !finite_pose(&pos_ned_m, yaw_rad) {
            tracing::warn!(?pos_ned_m, yaw_rad, "teleport to a non-finite pose ignored");
            return;
        }
        let w = if self.armed {
            self.config.vehicle.hover_motor_speed_radps()
        } else {
            0.0
        };
        self.quad.place(pos_ned_m, yaw_rad, w);
        self.local_steps = 0;
        self.hold_here();
        self.contact_margin_m = f64::NEG_INFINITY;
        self.update_contact();
    }

    /// Ground truth.
    pub fn truth(&self) -> &BodyState {
        &self.quad.state
    }

    /// What the controller sees: truth plus the configured noise and drift.
    pub fn estimate(&self) -> Estimate {
        self.estimator.apply(&self.quad.state)
    }

    /// A lidar scan from the true pose, at the current time (into a reused buffer).
    pub fn scan(&mut self) -> &Scan {
        let s = &self.quad.state;
        self.lidar.scan_into(
            &self.world,
            &s.pos_ned_m,
            &s.att,
            &mut self.lidar_rng,
            &mut self.scan,
        );
        &self.scan
    }

    /// Is the body sphere touching an obstacle now?
    pub fn in_contact(&self) -> bool {
        self.in_contact
    }

    /// Has the vehicle touched an obstacle since the last reset?
    pub fn crashed(&self) -> bool {
        self.crashed
    }

    /// Number of separate contacts (touch-downs on obstacles) since the last reset.
    pub fn contacts(&self) -> u64 {
        self.contacts
    }

    /// Is the vehicle resting on the floor?
    pub fn on_ground(&self) -> bool {
        self.quad.on_ground()
    }

    /// Simulated time since [`Sim::new`], seconds (resets do not rewind it).
    pub fn time_s(&self) -> f64 {
        self.steps as f64 * self.config.physics_dt_s
    }

    pub fn world(&self) -> &World {
        &self.world
    }

    /// Replaces the world (e.g. a new generated forest per episode); contact is re-evaluated.
    pub fn set_world(&mut self, world: Arc<World>) {
        self.world = world;
        self.contact_margin_m = f64::NEG_INFINITY;
        self.update_contact();
    }

    /// Actual rotor speeds, rad/s, PX4 quad-X order (1 front-right, 2 rear-left, 3 front-left,
    /// 4 rear-right).
    pub fn motor_speeds_radps(&self) -> [f64; 4] {
        self.quad.motor_radps
    }

    /// Rotor speeds as a fraction of the maximum, 0..1 (for SERVO_OUTPUT_RAW-style telemetry).
    pub fn motor_outputs(&self) -> [f64; 4] {
        let m = self.config.vehicle.max_motor_speed_radps;
        self.quad.motor_radps.map(|w| w / m)
    }

    /// Replaces the wind model (gusts restart from calm; the gust RNG stream continues).
    pub fn set_wind(&mut self, wind: WindConfig) -> Result<(), ConfigError> {
        wind.validate(Path::new("<set_wind>"))?;
        self.wind.reconfigure(wind.clone());
        self.config.wind = wind;
        Ok(())
    }

    /// Current wind velocity, NED, m/s.
    pub fn wind_ned_mps(&self) -> Vec3 {
        *self.wind.velocity_ned_mps()
    }

    /// Estimated position drift (estimate minus truth without white noise), m.
    pub fn estimate_drift_m(&self) -> Vec3 {
        self.estimator.drift_pos_m()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn config_round_trips_through_toml() {
        let mut c = SimConfig {
            physics_dt_s: 0.01,
            ..SimConfig::default()
        };
        c.wind.constant_ned_mps = [1.0, -2.0, 0.0];
        let back: SimConfig =
            crate::contract::config::parse_toml(&c.to_toml(), Path::new("x.toml")).expect("parses");
        assert_eq!(back, c);
        back.validate(Path::new("x.toml")).expect("valid");
    }

    #[test]
    fn sim_can_move_to_another_thread() {
        // The MAVLink autopilot runs the simulator inside its server task.
        fn assert_send<T: Send + 'static>() {}
        assert_send::<Sim>();
    }
}
