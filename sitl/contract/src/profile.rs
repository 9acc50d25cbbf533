//! Which firmware the autopilot imitates on the wire (PX4 or ArduCopter): the simulator serves
//! one, the companion's link talks to one. Pure.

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
