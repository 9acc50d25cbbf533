//! Each firmware's identity and fixed answers in one place: one file per profile implementing
//! [`ProfileRules`] (its built-in profile file, its parameter table, what HEARTBEAT and
//! AUTOPILOT_VERSION say it is, its boot modes, how it refuses a command, its mission
//! microservice's timing, how it words an arming refusal). A new profile is one file here, its
//! TOML under `configs/autopilot/`, and its arm in [`rules`].
//!
//! Behaviour that still branches on [`Profile`] in the logic itself (the mission protocol's
//! per-message answers, the offboard frames, the flight logic's take-off and auto-disarm
//! clocks, the parameter encodings) reads `Profile` where it acts; see the module of each.

use crate::contract::Profile;

mod ardupilot;
mod px4;
mod traits;
pub use traits::{ProfileRules, Quantity, Source, Timing};

/// The rules of `profile`.
pub fn rules(profile: Profile) -> &'static dyn ProfileRules {
    match profile {
        Profile::Px4 => &px4::Px4,
        Profile::ArduPilot => &ardupilot::ArduPilot,
    }
}
