//! The flight state machine: pre-flight -> arm -> take-off -> avoid -> hold/land, with the
//! safety rules as named timeouts with units (PX4's habit: `RANGE_STREAM_TIMEOUT_US`).
//!
//! Pure: no tokio, no sockets, no clock. The driver (`link::pilot`) calls [`Mission::step`]
//! with what the link saw ([`Inputs`], with `now_s`) and sends what comes out ([`Output`]).
//! The policy is a trait ([`Policy`], in `agent::policy`) so that these rules are tested with
//! scripted telemetry and a fake clock, and flown with the Q-table.
//!
//! Safety rules (each has a test in `tests`):
//! - no fresh lidar for [`LIDAR_STALE_TIMEOUT_S`]: stop advancing, hold the current position
//!   until it returns, then decide anew;
//! - autopilot HEARTBEAT lost for [`HEARTBEAT_LOST_TIMEOUT_S`]: stop commanding; when it
//!   returns, resume only if still in OFFBOARD/GUIDED and armed, otherwise yield;
//! - someone else changed the mode away from OFFBOARD/GUIDED (or disarmed): yield at once,
//!   never fight the pilot;
//! - shield: a return nearer than `shield_distance_m` (default: the paper's collision distance)
//!   within [`crate::flight::safety::SHIELD_CONE_HALF_DEG`] of the direction of travel: stop and hold;
//!   at the next decision, actions whose direction is blocked are skipped (all blocked: turn in
//!   place) — the one decision rule, [`crate::flight::safety::choose`], that evaluation flies too;
//! - geofence: no setpoint outside it, ever (decisions leaving it are skipped, holds clamped);
//! - interrupt (Ctrl-C): hold, or land when asked.
//!
//! Files: [`machine`] (the machine, its stop-and-go avoidance loop), `takeoff` (pre-flight and
//! take-off), `ending` (hold / land), `cruising` (the cruise loop; [`cruise`] what it
//! exchanges with a cruise rule, [`target`] its moving target), [`types`] (what goes in and out), [`rules`] (the named timeouts).

pub mod config;
pub mod cruise;
mod cruising;
mod ending;
pub mod machine;
pub mod record;
pub mod rules;
pub mod settings;
mod takeoff;
pub mod target;
pub mod types;

pub use config::MissionConfig;
pub use machine::{decide_once, Mission};
pub use record::{DecisionRecord, ScanSummary};
pub use rules::*;
pub use types::{Command, Event, Inputs, MissionStats, Outcome, Output, VehicleStatus};

#[cfg(test)]
mod tests;
