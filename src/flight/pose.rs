//! The vehicle's pose as the companion sees and commands it: the one pose type the link,
//! the policy, the safety rules and the mission share (it names no simulator part).

use qavoid_sitl::contract::geometry::Vec3;

/// A pose: position in local NED, yaw in NED (from north, clockwise), radians.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Pose {
    pub pos_ned_m: Vec3,
    pub yaw_rad: f64,
}

impl Pose {
    /// The pose the agent plans from: the horizontal position of `p` (its own height left
    /// out) at `altitude_m` above the local origin, NED yaw `yaw_rad`. Offline, every
    /// decision and every look during a move holds the world's altitude this way.
    pub fn at_altitude(p: Vec3, yaw_rad: f64, altitude_m: f64) -> Pose {
        Pose {
            pos_ned_m: Vec3::new(p.x, p.y, -altitude_m),
            yaw_rad,
        }
    }
}
