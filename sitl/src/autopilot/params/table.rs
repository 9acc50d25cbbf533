//! What a parameter is: its wire type, its record (name, value, range), the names the logic
//! reads, and the constructor the profiles' tables use (`autopilot/profiles/`).

use mavlink::dialects::ardupilotmega::MavParamType;

/// How a parameter is typed on the wire. ArduPilot keeps each parameter in its own width
/// (AP_Int8 / AP_Int16 / AP_Int32, `libraries/AP_Param/AP_Param.h`) and says so in PARAM_VALUE;
/// clients (QGC, MAVSDK) write back with the type they read.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ParamKind {
    Float,
    /// INT32 (every PX4 integer parameter).
    Int,
    Int8,
    Int16,
}

impl ParamKind {
    pub fn mav_type(self) -> MavParamType {
        match self {
            ParamKind::Float => MavParamType::MAV_PARAM_TYPE_REAL32,
            ParamKind::Int => MavParamType::MAV_PARAM_TYPE_INT32,
            ParamKind::Int8 => MavParamType::MAV_PARAM_TYPE_INT8,
            ParamKind::Int16 => MavParamType::MAV_PARAM_TYPE_INT16,
        }
    }

    pub(super) fn is_int(self) -> bool {
        self != ParamKind::Float
    }
}

/// One parameter: name (<= 16 chars), value, allowed range.
#[derive(Debug, Clone, PartialEq)]
pub struct Param {
    pub name: &'static str,
    pub value: f64,
    pub kind: ParamKind,
    pub min: f64,
    pub max: f64,
}

/// The names the logic reads, per profile (PX4 name, ArduPilot name). ArduPilot stores some in
/// centimetres; [`Params`] converts so the logic always reads SI units.
pub mod names {
    pub const PX4_TAKEOFF_ALT: &str = "MIS_TAKEOFF_ALT";
    pub const PX4_OF_LOSS_T: &str = "COM_OF_LOSS_T";
    pub const PX4_OBL_ACT: &str = "COM_OBL_RC_ACT";
    pub const PX4_XY_VEL_MAX: &str = "MPC_XY_VEL_MAX";
    pub const PX4_XY_CRUISE: &str = "MPC_XY_CRUISE";
    pub const PX4_ACC_HOR: &str = "MPC_ACC_HOR";
    pub const PX4_Z_VEL_UP: &str = "MPC_Z_VEL_MAX_UP";
    pub const PX4_TKO_SPEED: &str = "MPC_TKO_SPEED";
    pub const PX4_LAND_SPEED: &str = "MPC_LAND_SPEED";
    pub const PX4_RTL_ALT: &str = "RTL_RETURN_ALT";
    pub const PX4_DISARM_PRFLT: &str = "COM_DISARM_PRFLT";
    pub const PX4_DISARM_LAND: &str = "COM_DISARM_LAND";
    pub const AP_WPNAV_SPEED: &str = "WPNAV_SPEED";
    pub const AP_WPNAV_SPEED_UP: &str = "WPNAV_SPEED_UP";
    pub const AP_WPNAV_ACCEL: &str = "WPNAV_ACCEL";
    pub const AP_LAND_SPEED: &str = "LAND_SPEED";
    pub const AP_RTL_ALT: &str = "RTL_ALT";
    pub const AP_DISARM_DELAY: &str = "DISARM_DELAY";
    pub const AP_GUID_TIMEOUT: &str = "GUID_TIMEOUT";
    pub const AP_PILOT_TKOFF_ALT: &str = "PILOT_TKOFF_ALT";
    pub const AP_PILOT_SPEED_UP: &str = "PILOT_SPEED_UP";
    /// Our own (real ArduPilot has no such parameter; its EKF takes ~40 s of simulated time).
    pub const AP_SIM_EKF_READY: &str = "SIM_EKF_READY_S";
    pub const SYSID: &str = "MAV_SYS_ID";
    /// ArduPilot 4.7 renamed SYSID_THISMAV to MAV_SYSID (its MAV_ parameter series).
    pub const AP_SYSID: &str = "MAV_SYSID";
}

/// A parameter record (the profiles' tables are lists of these).
pub(crate) fn p(name: &'static str, value: f64, kind: ParamKind, min: f64, max: f64) -> Param {
    Param {
        name,
        value,
        kind,
        min,
        max,
    }
}
