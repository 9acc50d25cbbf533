//! The MAVLink autopilot: the built-in simulator served like a PX4 or ArduPilot SITL.
//!
//! # Layout
//! - [`modes`]: flight modes and their PX4 / ArduCopter encodings (pure).
//! - [`params`]: the parameter subset the logic reads, with its wire encoding (pure).
//! - [`offboard`]: SET_POSITION_TARGET_LOCAL_NED rules and the setpoint-stream monitor (pure).
//! - [`flight`]: arming, modes, take-off / land / RTL, failsafes, collisions (pure, clocks as
//!   arguments).
//!
//! Nothing here but `server` touches tokio or sockets.

pub mod codec;
pub mod commands;
pub mod flight;
pub mod modes;
pub mod offboard;
pub mod params;
pub mod streams;

/// The MAVLink dialect used on every link (ardupilotmega includes all common messages).
pub use mavlink::dialects::ardupilotmega as mav;

/// Which firmware the autopilot imitates on the wire.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Profile {
    /// PX4: UDP links like its SITL, OFFBOARD mode, bytewise parameters, OBSTACLE_DISTANCE.
    Px4,
    /// ArduCopter: TCP like its SITL's SERIAL0, GUIDED mode, streams only on request.
    #[serde(rename = "ardupilot")]
    ArduPilot,
}

impl std::str::FromStr for Profile {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s.to_ascii_lowercase().as_str() {
            "px4" => Ok(Profile::Px4),
            "ardupilot" | "arducopter" | "apm" => Ok(Profile::ArduPilot),
            other => Err(format!("unknown profile `{other}`: use px4 or ardupilot")),
        }
    }
}

impl std::fmt::Display for Profile {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Profile::Px4 => "px4",
            Profile::ArduPilot => "ardupilot",
        })
    }
}
