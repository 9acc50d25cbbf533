//! ArduCopter (4.7): its profile file, parameters, identity and fixed answers.

use crate::contract::mav::{MavAutopilot, MavProtocolCapability, MavResult};
use crate::contract::modes::Mode;

use super::traits::{ProfileRules, Quantity, Source, Timing};
use crate::autopilot::params::table::{names::*, p, Param, ParamKind::*};

/// ArduCopter's rules.
pub(super) struct ArduPilot;

impl ProfileRules for ArduPilot {
    fn builtin_file(&self) -> (&'static str, &'static str) {
        (
            include_str!("../../../../configs/autopilot/ardupilot.toml"),
            "configs/autopilot/ardupilot.toml",
        )
    }

    /// Types as ArduCopter 4.7 reports them (fidelity probe): MAV_SYSID INT16,
    /// PILOT_SPEED_UP / LAND_SPEED INT16, RTL_ALT INT32, DISARM_DELAY INT8.
    fn default_params(&self) -> Vec<Param> {
        vec![
            p(AP_SYSID, 1.0, Int16, 1.0, 1.0),
            p(AP_WPNAV_SPEED, 1000.0, Float, 10.0, 2000.0),
            p(AP_WPNAV_SPEED_UP, 250.0, Float, 10.0, 1000.0),
            p(AP_WPNAV_ACCEL, 250.0, Float, 50.0, 500.0),
            p(AP_PILOT_SPEED_UP, 250.0, Int16, 50.0, 500.0),
            p(AP_LAND_SPEED, 50.0, Int16, 30.0, 200.0),
            p(AP_RTL_ALT, 1500.0, Int, 0.0, 8000.0),
            p(AP_DISARM_DELAY, 10.0, Int8, 0.0, 127.0),
            p(AP_GUID_TIMEOUT, 3.0, Float, 0.1, 5.0),
            p(AP_PILOT_TKOFF_ALT, 0.0, Float, 0.0, 1000.0),
            p(AP_SIM_EKF_READY, 5.0, Float, 0.0, 120.0),
        ]
    }

    fn mav_autopilot(&self) -> MavAutopilot {
        MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA
    }

    /// `GCS_MAVLINK_Copter::capabilities` (ArduCopter/GCS_MAVLink_Copter.cpp) and
    /// `GCS_MAVLINK::capabilities` (GCS_Common.cpp): PARAM_FLOAT, and no PARAM_ENCODE_* bit
    /// (clients know ArduPilot casts).
    // PARAM_FLOAT is deprecated in the spec (for PARAM_ENCODE_C_CAST), but it is what
    // ArduCopter 4.7 advertises.
    #[allow(deprecated)]
    fn version(&self) -> (u32, MavProtocolCapability) {
        (
            0x0405_00FF,
            MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT,
        )
    }

    /// STABILIZE.
    fn boot_mode(&self) -> Mode {
        Mode::Manual
    }

    /// ArduPilot stays in LAND.
    fn mode_after_land(&self) -> Mode {
        Mode::Land
    }

    /// Its arming, take-off, disarm and mode handlers answer MAV_RESULT_FAILED
    /// (`ArduCopter/GCS_MAVLink_Copter.cpp`, `libraries/GCS_MAVLink/GCS_Common.cpp`).
    fn refused(&self) -> MavResult {
        MavResult::MAV_RESULT_FAILED
    }

    /// `libraries/GCS_MAVLink/MissionItemProtocol.cpp`: re-request after 1000 ms, cancel after
    /// `upload_timeout_ms` = 8 s.
    fn mission_timing(&self) -> Timing {
        Timing {
            retry_s: 1.0,
            timeout_s: 8.0,
        }
    }

    fn arming_denied(&self, reason: &str) -> String {
        format!("PreArm: {reason}")
    }

    /// Integers are cast to the float (clients know ArduPilot casts).
    fn params_bytewise(&self) -> bool {
        false
    }

    /// WPNAV_* / PILOT_* / LAND_* / RTL_* in cm/s and cm; DISARM_DELAY in seconds; no landing
    /// disarm delay parameter (it disarms right after the land detector fires, about a second).
    fn source(&self, q: Quantity) -> Source {
        let cm = |name, default| Source::Param {
            name,
            default,
            per_si: 100.0,
        };
        match q {
            Quantity::XyVelMax | Quantity::Cruise => cm(AP_WPNAV_SPEED, 1000.0),
            Quantity::TakeoffSpeed => cm(AP_PILOT_SPEED_UP, 250.0),
            Quantity::ClimbSpeed => cm(AP_WPNAV_SPEED_UP, 250.0),
            Quantity::LandSpeed => cm(AP_LAND_SPEED, 50.0),
            Quantity::RtlAlt => cm(AP_RTL_ALT, 1500.0),
            Quantity::DisarmPreflight => Source::Param {
                name: AP_DISARM_DELAY,
                default: 10.0,
                per_si: 1.0,
            },
            Quantity::DisarmLand => Source::Fixed(1.0),
        }
    }
}
