//! PX4 (v1.15): its profile file, parameters, identity and fixed answers.

use crate::contract::mav::{MavAutopilot, MavProtocolCapability, MavResult};
use crate::contract::modes::Mode;

use super::traits::{ProfileRules, Quantity, Source, Timing};
use crate::autopilot::params::table::{names::*, p, Param, ParamKind::*};

/// PX4's rules.
pub(super) struct Px4;

impl ProfileRules for Px4 {
    fn builtin_file(&self) -> (&'static str, &'static str) {
        (
            include_str!("../../../../configs/autopilot/px4.toml"),
            "configs/autopilot/px4.toml",
        )
    }

    fn default_params(&self) -> Vec<Param> {
        vec![
            p(SYSID, 1.0, Int, 1.0, 1.0),
            p(PX4_TAKEOFF_ALT, 2.5, Float, 0.5, 100.0),
            p(PX4_OF_LOSS_T, 1.0, Float, 0.0, 60.0),
            p(PX4_OBL_ACT, 0.0, Int, 0.0, 7.0),
            p(PX4_XY_VEL_MAX, 12.0, Float, 0.5, 20.0),
            p(PX4_XY_CRUISE, 5.0, Float, 0.5, 20.0),
            p(PX4_ACC_HOR, 3.0, Float, 2.0, 15.0),
            p(PX4_Z_VEL_UP, 3.0, Float, 0.5, 8.0),
            p(PX4_TKO_SPEED, 1.5, Float, 0.1, 5.0),
            p(PX4_LAND_SPEED, 0.7, Float, 0.1, 3.0),
            p(PX4_RTL_ALT, 30.0, Float, 0.0, 150.0),
            p(PX4_DISARM_PRFLT, 10.0, Float, -1.0, 20.0),
            p(PX4_DISARM_LAND, 2.0, Float, -1.0, 20.0),
        ]
    }

    fn mav_autopilot(&self) -> MavAutopilot {
        MavAutopilot::MAV_AUTOPILOT_PX4
    }

    /// `src/modules/mavlink/streams/AUTOPILOT_VERSION.hpp`: v1.15.0 release (major << 24 |
    /// minor << 16 | patch << 8 | 255 = release), bytewise parameter encoding.
    fn version(&self) -> (u32, MavProtocolCapability) {
        (
            0x010F_00FF,
            MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE,
        )
    }

    /// Hold (no RC: QGroundControl shows "Hold").
    fn boot_mode(&self) -> Mode {
        Mode::Hold
    }

    /// PX4 stays in its land mode family (Hold).
    fn mode_after_land(&self) -> Mode {
        Mode::Hold
    }

    fn refused(&self) -> MavResult {
        MavResult::MAV_RESULT_DENIED
    }

    /// `mavlink_mission.h`: MAVLINK_MISSION_RETRY_TIMEOUT_DEFAULT 250 ms,
    /// MAVLINK_MISSION_PROTOCOL_TIMEOUT_DEFAULT 5 s.
    fn mission_timing(&self) -> Timing {
        Timing {
            retry_s: 0.25,
            timeout_s: 5.0,
        }
    }

    fn arming_denied(&self, reason: &str) -> String {
        format!("Arming denied: {reason}")
    }

    /// `PARAM_ENCODE_BYTEWISE`.
    fn params_bytewise(&self) -> bool {
        true
    }

    /// MPC_* / MIS_* / RTL_* / COM_* in SI units already.
    fn source(&self, q: Quantity) -> Source {
        let (name, default) = match q {
            Quantity::XyVelMax => (PX4_XY_VEL_MAX, 12.0),
            Quantity::Cruise => (PX4_XY_CRUISE, 5.0),
            Quantity::TakeoffSpeed => (PX4_TKO_SPEED, 1.5),
            Quantity::ClimbSpeed => (PX4_Z_VEL_UP, 3.0),
            Quantity::LandSpeed => (PX4_LAND_SPEED, 0.7),
            Quantity::RtlAlt => (PX4_RTL_ALT, 30.0),
            Quantity::DisarmPreflight => (PX4_DISARM_PRFLT, 10.0),
            Quantity::DisarmLand => (PX4_DISARM_LAND, 2.0),
        };
        Source::Param {
            name,
            default,
            per_si: 1.0,
        }
    }
}
