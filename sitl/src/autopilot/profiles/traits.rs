//! What a profile answers ([`ProfileRules`]) and the small types its answers are made of.

use crate::contract::mav::{MavAutopilot, MavProtocolCapability, MavResult};
use crate::contract::modes::Mode;

use crate::autopilot::params::table::Param;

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
    /// Integer parameters travel bytewise in PARAM_VALUE / PARAM_SET's float (PX4), rather than
    /// cast to a float (ArduPilot).
    fn params_bytewise(&self) -> bool;
    /// Where the firmware keeps a speed, altitude or delay the flight logic reads.
    fn source(&self, q: Quantity) -> Source;
}

/// A speed, altitude or delay the flight logic reads, in SI units, whatever the profile.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Quantity {
    /// Maximum horizontal speed accepted in a velocity setpoint, m/s.
    XyVelMax,
    /// Horizontal cruise speed of autonomous legs (RTL), m/s.
    Cruise,
    /// Climb speed of a take-off, m/s.
    TakeoffSpeed,
    /// Climb speed of autonomous legs, m/s.
    ClimbSpeed,
    /// Final descent speed of a landing, m/s.
    LandSpeed,
    /// RTL return altitude above home, metres.
    RtlAlt,
    /// Disarm when armed but not taken off for this long, seconds (<= 0: never).
    DisarmPreflight,
    /// Disarm this long after touching down, seconds (<= 0: never).
    DisarmLand,
}

/// Where a profile keeps a [`Quantity`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Source {
    /// A parameter: its name, the value when it is missing, and how many of its units make
    /// one SI unit (ArduPilot's cm/s and cm: 100).
    Param {
        name: &'static str,
        default: f64,
        per_si: f64,
    },
    /// Not a parameter on this firmware: a fixed value.
    Fixed(f64),
}

/// Re-request period and transfer timeout of a profile's mission microservice, wall seconds.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Timing {
    pub retry_s: f64,
    pub timeout_s: f64,
}
