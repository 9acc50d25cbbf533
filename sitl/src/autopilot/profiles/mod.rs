//! Each firmware's identity and fixed answers in one place: one file per profile implementing
//! [`ProfileRules`] (its built-in profile file, its parameter table, what HEARTBEAT and
//! AUTOPILOT_VERSION say it is, its boot modes, how it refuses a command, its mission
//! microservice's timing, how it words an arming refusal). A new profile is one file here, its
//! TOML under `configs/autopilot/`, and its arm in [`rules`].
//!
//! Behaviour that still branches on [`Profile`] in the logic itself (the mission protocol's
//! per-message answers, the offboard frames, the flight logic's take-off and auto-disarm
//! clocks, the parameter encodings) reads `Profile` where it acts; see the module of each.

use crate::contract::mav::{MavAutopilot, MavProtocolCapability, MavResult};
use crate::contract::modes::Mode;
use crate::contract::Profile;

use super::mission_protocol::Timing;
use super::params::Param;

mod ardupilot;
mod px4;

/// What one firmware is and answers, wherever that is fixed (no state, no clock).
pub trait ProfileRules: Sync {
    /// The built-in profile file's text and its name in the repository (for errors).
    fn builtin_file(&self) -> (&'static str, &'static str);
    /// The parameters the logic reads, with the firmware's defaults, types and ranges.
    fn default_params(&self) -> Vec<Param>;
    /// HEARTBEAT.autopilot.
    fn mav_autopilot(&self) -> MavAutopilot;
    /// AUTOPILOT_VERSION: the flight software version and the capability bits this firmware
    /// adds to the ones both advertise.
    fn version(&self) -> (u32, MavProtocolCapability);
    /// The mode the firmware boots in.
    fn boot_mode(&self) -> Mode;
    /// The mode after an automatic landing disarms.
    fn mode_after_land(&self) -> Mode;
    /// The answer to a command whose precondition fails.
    fn refused(&self) -> MavResult;
    /// Re-request period and transfer timeout of the mission microservice, wall seconds.
    fn mission_timing(&self) -> Timing;
    /// The STATUSTEXT for an arming refused for `reason`.
    fn arming_denied(&self, reason: &str) -> String;
}

/// The rules of `profile`.
pub fn rules(profile: Profile) -> &'static dyn ProfileRules {
    match profile {
        Profile::Px4 => &px4::Px4,
        Profile::ArduPilot => &ardupilot::ArduPilot,
    }
}
