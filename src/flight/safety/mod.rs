//! The safety step of the data flow (scan -> state -> policy -> **safety** -> setpoint): the
//! shield (a return ahead blocks a move), the geofence, and the ONE decision rule that picks
//! the move to fly from the policy's proposal, [`choose`]. Flight (`Mission::decide`) and every
//! evaluation path call it, so evaluation flies exactly the rule that flight flies.
//!
//! Cruise tables (issue 19) decide on the move by [`choose_cruise`]: the same skeleton
//! (`shield::first_allowed`) with a speed-aware shield, braking when the stopping distance plus a
//! margin reaches the nearest return in the way.
//!
//! Pure: no clock, no I/O; the scan and pose come in as arguments.

mod cruise;
mod shield;

pub use cruise::{brake_command, choose_cruise, CruiseDecision, CruiseRules};
pub use shield::*;
