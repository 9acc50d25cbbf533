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

use std::sync::Arc;

use crate::config::ConfigError;
use crate::lidar::{LidarConfig, Scan};
use crate::math::{Quat, Vec3};
use crate::world::World;

/// Full simulator configuration (`configs/vehicle/quad.toml`).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SimConfig {
    /// Physics integration step, seconds (default 0.001; the paper's trainer used 0.01).
    pub physics_dt_s: f64,
    /// Radius of the vehicle's body sphere for contact, metres (default 0.25).
    pub body_radius_m: f64,
    /// The lidar.
    #[serde(default)]
    pub lidar: LidarConfig,
}

impl SimConfig {
    pub fn load(path: &std::path::Path) -> Result<SimConfig, ConfigError> {
        let c: SimConfig = crate::config::load_toml(path)?;
        c.validate(path)?;
        Ok(c)
    }
    pub fn validate(&self, path: &std::path::Path) -> Result<(), ConfigError> {
        let _ = path;
        todo!("vehicle config validation: sitl dynamics work package")
    }
}

impl Default for SimConfig {
    fn default() -> Self {
        todo!("defaults of configs/vehicle/quad.toml: sitl dynamics work package")
    }
}

/// What the controller is asked to track. Unset fields are `None` (NaN only in the MAVLink
/// codec). Position with optional velocity/acceleration feed-forward; or velocity only.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Setpoint {
    pub pos_ned_m: Option<Vec3>,
    pub vel_ned_mps: Option<Vec3>,
    pub acc_ned_mps2: Option<Vec3>,
    pub yaw_rad: Option<f64>,
    pub yaw_rate_radps: Option<f64>,
}

/// Ground-truth rigid-body state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BodyState {
    pub pos_ned_m: Vec3,
    pub vel_ned_mps: Vec3,
    /// Body FRD -> NED.
    pub att: Quat,
    /// Body rates, FRD, rad/s.
    pub rate_frd_radps: Vec3,
}

/// What the controller (and the MAVLink telemetry) sees: truth plus configured noise and drift.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Estimate {
    pub pos_ned_m: Vec3,
    pub vel_ned_mps: Vec3,
    pub att: Quat,
    pub rate_frd_radps: Vec3,
}

/// When a next pose counts as reached (SPEC: 0.15 m and 5°).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tolerance {
    pub pos_m: f64,
    pub yaw_deg: f64,
}

impl Default for Tolerance {
    fn default() -> Self {
        Self {
            pos_m: 0.15,
            yaw_deg: 5.0,
        }
    }
}

/// How an event-based move ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MoveResult {
    Reached,
    TimedOut,
    Contact,
}

/// The outcome of [`Sim::fly_to`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MoveOutcome {
    pub result: MoveResult,
    /// Simulated time the move took, seconds.
    pub time_s: f64,
}

/// The simulator.
pub struct Sim {
    _world: Arc<World>,
}

impl Sim {
    /// A simulator over `world`, seeded (noise, gusts, lidar). Validates `config`.
    pub fn new(config: SimConfig, world: Arc<World>, seed: u64) -> Result<Sim, ConfigError> {
        let _ = (config, seed);
        let _ = world;
        todo!("sitl dynamics work package")
    }
    /// Places the vehicle hovering at rest at a pose (armed, motors at hover thrust).
    pub fn reset_hover(&mut self, pos_ned_m: Vec3, yaw_rad: f64) {
        let _ = (pos_ned_m, yaw_rad);
        todo!()
    }
    /// Places the vehicle landed and disarmed on the floor at (north, east), heading `yaw_rad`.
    pub fn reset_landed(&mut self, north_m: f64, east_m: f64, yaw_rad: f64) {
        let _ = (north_m, east_m, yaw_rad);
        todo!()
    }
    /// Motors on (armed) or off.
    pub fn set_armed(&mut self, armed: bool) {
        let _ = armed;
        todo!()
    }
    pub fn set_setpoint(&mut self, sp: Setpoint) {
        let _ = sp;
        todo!()
    }
    /// One physics step (controllers run at their own rates inside).
    pub fn step(&mut self) {
        todo!()
    }
    /// Steps for `seconds` of simulated time.
    pub fn run_for(&mut self, seconds: f64) {
        let _ = seconds;
        todo!()
    }
    /// Event-based move for the trainer: track the pose until reached (tolerance), `timeout_s`
    /// elapsed, or physical contact.
    pub fn fly_to(
        &mut self,
        pos_ned_m: Vec3,
        yaw_rad: f64,
        tol: &Tolerance,
        timeout_s: f64,
    ) -> MoveOutcome {
        let _ = (pos_ned_m, yaw_rad, tol, timeout_s);
        todo!()
    }
    /// Puts the vehicle at a pose, level and at rest (kinematic fidelity: an ideal controller).
    pub fn teleport(&mut self, pos_ned_m: Vec3, yaw_rad: f64) {
        let _ = (pos_ned_m, yaw_rad);
        todo!()
    }
    pub fn truth(&self) -> &BodyState {
        todo!()
    }
    pub fn estimate(&self) -> Estimate {
        todo!()
    }
    /// A lidar scan from the true pose, at the current time.
    pub fn scan(&mut self) -> &Scan {
        todo!()
    }
    pub fn in_contact(&self) -> bool {
        todo!()
    }
    pub fn crashed(&self) -> bool {
        todo!()
    }
    pub fn on_ground(&self) -> bool {
        todo!()
    }
    pub fn time_s(&self) -> f64 {
        todo!()
    }
    pub fn world(&self) -> &World {
        &self._world
    }
}
