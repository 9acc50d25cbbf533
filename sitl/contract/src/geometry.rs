//! Type aliases and small angle helpers shared by the whole workspace.
//!
//! One vector type everywhere: `nalgebra` in `f64` (parry3d-f64 uses the same types), in the
//! local NED frame (x north, y east, z down) unless a name says otherwise.

/// A 3-vector, metres or metres per second as the name says (NED unless noted).
pub type Vec3 = nalgebra::Vector3<f64>;
/// A horizontal 2-vector (north, east).
pub type Vec2 = nalgebra::Vector2<f64>;
/// An attitude: body FRD -> world NED rotation.
pub type Quat = nalgebra::UnitQuaternion<f64>;
/// A 3x3 matrix.
pub type Mat3 = nalgebra::Matrix3<f64>;

/// Wraps an angle in radians to (-pi, pi].
pub fn wrap_pi(a: f64) -> f64 {
    let two_pi = std::f64::consts::TAU;
    let mut r = a % two_pi;
    if r <= -std::f64::consts::PI {
        r += two_pi;
    } else if r > std::f64::consts::PI {
        r -= two_pi;
    }
    r
}

/// Wraps an angle in degrees to (-180, 180].
pub fn wrap_180(a: f64) -> f64 {
    let mut r = a % 360.0;
    if r <= -180.0 {
        r += 360.0;
    } else if r > 180.0 {
        r -= 360.0;
    }
    r
}

/// Yaw (rad, NED: 0 = north, positive = clockwise seen from above, i.e. towards east) of an
/// attitude, ZYX convention.
pub fn yaw_of(q: &Quat) -> f64 {
    q.euler_angles().2
}

/// An attitude from roll, pitch, yaw (rad, ZYX, NED/FRD).
pub fn quat_from_rpy(roll: f64, pitch: f64, yaw: f64) -> Quat {
    Quat::from_euler_angles(roll, pitch, yaw)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wrap_keeps_half_open_interval() {
        assert_eq!(wrap_180(180.0), 180.0);
        assert_eq!(wrap_180(-180.0), 180.0);
        assert_eq!(wrap_180(270.0), -90.0);
        assert!((wrap_pi(3.0 * std::f64::consts::PI) - std::f64::consts::PI).abs() < 1e-12);
    }
}
