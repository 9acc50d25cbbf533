//! The vehicle's pose as the companion sees and commands it: the one pose type the link,
//! the policy, the safety rules and the mission share (it names no simulator part).

use qavoid_sitl::contract::geometry::Vec3;

/// A pose: position in local NED, yaw in NED (from north, clockwise), radians.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Pose {
    pub pos_ned_m: Vec3,
    pub yaw_rad: f64,
}
