//! The flight logic: arming, modes, take-off / land / RTL sequences, offboard and guided
//! setpoints, failsafes, collision handling. PURE: it reads a [`VehicleView`] and two clocks
//! ([`Clock`]: simulated and wall seconds) and says what the motors and the controller should do
//! ([`Actuation`]) plus STATUSTEXT notices. The server (`server.rs`) owns the I/O and the `Sim`.
//!
//! The time rule (docs/SITL.md): whatever waits for the *client* (offboard setpoint freshness and
//! loss, ArduPilot's velocity-target timeout, the auto-disarm that waits for a take-off command)
//! runs on the wall clock, so a client streaming at 20 Hz of its own clock flies at any speedup;
//! whatever the *vehicle* does by itself (climb and descent speeds, EKF warm-up, disarm after
//! landing, telemetry rates) runs on simulated time.

mod guidance;
mod logic;
mod step;
mod takeoff;
mod types;
pub use logic::FlightLogic;
pub use takeoff::MAX_TAKEOFF_ALT_M;
pub use types::{
    boot_mode, Actuation, Clock, FlightCommand, FlightCounters, FlightSettings, Notice, VehicleView,
};

#[cfg(test)]
mod tests;
