//! What the server needs from the simulated vehicle. [`crate::sim::Sim`] is the real one; the
//! trait lets a benchmark or a test stand in a cheaper model (say, a kinematic point) without
//! touching the protocol layer.

use crate::contract::scan::Scan;
use crate::sim::Sim;
use crate::state::{Estimate, Setpoint};

pub trait Vehicle: Send {
    /// Landed, disarmed, at rest on the floor at (north, east), heading `yaw_rad`.
    fn reset_landed(&mut self, north_m: f64, east_m: f64, yaw_rad: f64);
    fn set_armed(&mut self, armed: bool);
    fn set_setpoint(&mut self, sp: Setpoint);
    /// One physics step of [`Vehicle::physics_dt_s`].
    fn step(&mut self);
    fn physics_dt_s(&self) -> f64;
    /// Simulated seconds since creation.
    fn time_s(&self) -> f64;
    /// The estimated state (what telemetry reports), not the truth.
    fn estimate(&self) -> Estimate;
    /// A lidar scan from the true pose now.
    fn scan(&mut self) -> &Scan;
    /// Physical contact happened (latched until reset).
    fn crashed(&self) -> bool;
    fn on_ground(&self) -> bool;
}

/// The simulator as the server's vehicle.
pub struct SimVehicle {
    pub sim: Sim,
    physics_dt_s: f64,
}

impl SimVehicle {
    pub fn new(sim: Sim, physics_dt_s: f64) -> Self {
        Self { sim, physics_dt_s }
    }
}

impl Vehicle for SimVehicle {
    fn reset_landed(&mut self, north_m: f64, east_m: f64, yaw_rad: f64) {
        self.sim.reset_landed(north_m, east_m, yaw_rad)
    }
    fn set_armed(&mut self, armed: bool) {
        self.sim.set_armed(armed)
    }
    fn set_setpoint(&mut self, sp: Setpoint) {
        self.sim.set_setpoint(sp)
    }
    fn step(&mut self) {
        self.sim.step()
    }
    fn physics_dt_s(&self) -> f64 {
        self.physics_dt_s
    }
    fn time_s(&self) -> f64 {
        self.sim.time_s()
    }
    fn estimate(&self) -> Estimate {
        self.sim.estimate()
    }
    fn scan(&mut self) -> &Scan {
        self.sim.scan()
    }
    fn crashed(&self) -> bool {
        self.sim.crashed()
    }
    fn on_ground(&self) -> bool {
        self.sim.on_ground()
    }
}
