//! Attitude loop (PX4 `AttitudeControl`): attitude error (quaternion) -> body-rate setpoint.
//!
//! First the thrust vector and yaw become a full attitude setpoint (PX4 `bodyzToAttitude`). The
//! error is then split the PX4 way: the *reduced* attitude (tilt only, the shortest rotation
//! of body z onto the desired body z) is tracked at full gain, and yaw is blended in with the
//! weight `kp_yaw / kp_roll_pitch`, so a large yaw error never steals authority from the tilt
//! that keeps the vehicle in the air.

use serde::{Deserialize, Serialize};

use crate::contract::geometry::{Mat3, Quat, Vec3};

/// `[control.attitude]`: attitude error (rad) -> body-rate setpoint (rad/s).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AttitudeGains {
    /// Loop rate, Hz (must divide the physics rate).
    pub rate_hz: f64,
    /// Roll and pitch: (rad/s) per rad.
    pub kp_roll_pitch: f64,
    /// Yaw: (rad/s) per rad.
    pub kp_yaw: f64,
    /// Roll and pitch rate limit, deg/s.
    pub max_roll_pitch_rate_degps: f64,
}

impl Default for AttitudeGains {
    fn default() -> Self {
        Self {
            rate_hz: 100.0,
            kp_roll_pitch: 6.5,
            kp_yaw: 2.8,
            max_roll_pitch_rate_degps: 220.0,
        }
    }
}

/// A full attitude setpoint.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AttitudeSetpoint {
    /// Desired attitude, body FRD -> NED.
    pub att: Quat,
    /// Yaw-rate feed-forward (about the world down axis), rad/s.
    pub yaw_rate_ff_radps: f64,
    /// Collective thrust, N.
    pub thrust_n: f64,
}

impl AttitudeSetpoint {
    /// The attitude whose body -z points along `thrust_ned_n` and whose heading is `yaw_rad`
    /// (PX4 `bodyzToAttitude`).
    pub fn from_thrust(thrust_ned_n: &Vec3, yaw_rad: f64, yaw_rate_ff_radps: f64) -> Self {
        let t = thrust_ned_n.norm();
        let body_z = if t > 1e-9 {
            -thrust_ned_n / t
        } else {
            Vec3::new(0.0, 0.0, 1.0)
        };
        let (sy, cy) = yaw_rad.sin_cos();
        let y_c = Vec3::new(-sy, cy, 0.0);
        let mut body_x = y_c.cross(&body_z);
        if body_z.z < 0.0 {
            // Upside down: keep the heading meaning of yaw.
            body_x = -body_x;
        }
        let n = body_x.norm();
        let body_x = if n > 1e-9 {
            body_x / n
        } else {
            // Body z horizontal along y_c (cannot happen within a tilt limit): pick any x.
            Vec3::new(0.0, 0.0, 1.0).cross(&body_z).normalize()
        };
        let body_y = body_z.cross(&body_x);
        let m = Mat3::from_columns(&[body_x, body_y, body_z]);
        let att = Quat::from_rotation_matrix(&nalgebra::Rotation3::from_matrix_unchecked(m));
        Self {
            att,
            yaw_rate_ff_radps,
            thrust_n: t,
        }
    }
}

/// The attitude controller (stateless).
#[derive(Debug, Clone)]
pub struct AttitudeController {
    pub gains: AttitudeGains,
    max_rp_rate_radps: f64,
}

impl AttitudeController {
    pub fn new(gains: AttitudeGains) -> Self {
        Self {
            max_rp_rate_radps: gains.max_roll_pitch_rate_degps.to_radians(),
            gains,
        }
    }

    /// Body-rate setpoint (FRD, rad/s) towards `sp` from the estimated attitude `q`, yaw rate
    /// limited to `max_yaw_rate_radps`.
    pub fn update(&self, sp: &AttitudeSetpoint, q: &Quat, max_yaw_rate_radps: f64) -> Vec3 {
        let g = &self.gains;
        let qd = sp.att;
        let e_z = q * Vec3::z();
        let e_z_d = qd * Vec3::z();
        // Reduced attitude: rotate the current attitude by the shortest arc e_z -> e_z_d.
        let qd_red = match shortest_arc(&e_z, &e_z_d) {
            Some(r) => r * q,
            // Exactly opposite: no unique shortest arc, track the full setpoint.
            None => qd,
        };
        // The yaw left over, blended in with a reduced weight.
        let yaw_w = if g.kp_roll_pitch > 0.0 {
            (g.kp_yaw / g.kp_roll_pitch).clamp(0.0, 1.0)
        } else {
            0.0
        };
        let q_mix = qd_red.inverse() * qd;
        let mut mix = *q_mix.quaternion();
        if mix.w < 0.0 {
            mix = -mix;
        }
        // q_mix is a pure yaw rotation (w, 0, 0, z) = (cos h, 0, 0, sin h): scale its half
        // angle h by the weight. PX4 takes acos(w) and asin(z) separately; one atan2 and one
        // sin_cos give the same rotation with half the trigonometry.
        let half = mix.k.atan2(mix.w) * yaw_w;
        let (sh, ch) = half.sin_cos();
        let q_yaw = Quat::new_unchecked(nalgebra::Quaternion::new(ch, 0.0, 0.0, sh));
        let qd_blend = qd_red * q_yaw;

        let qe = q.inverse() * qd_blend;
        let mut v = qe.quaternion().imag() * 2.0;
        if qe.quaternion().w < 0.0 {
            v = -v;
        }
        // The yaw gain is applied through the blend weight, so all axes use kp_roll_pitch
        // (PX4 does the same).
        let mut rate = v * g.kp_roll_pitch;
        // Yaw-rate feed-forward about world down, expressed in the body frame.
        rate += q.inverse_transform_vector(&Vec3::new(0.0, 0.0, sp.yaw_rate_ff_radps));
        rate.x = rate
            .x
            .clamp(-self.max_rp_rate_radps, self.max_rp_rate_radps);
        rate.y = rate
            .y
            .clamp(-self.max_rp_rate_radps, self.max_rp_rate_radps);
        rate.z = rate.z.clamp(-max_yaw_rate_radps, max_yaw_rate_radps);
        rate
    }
}

/// The shortest rotation taking unit vector `a` onto unit vector `b`, `None` when they are
/// opposite. The half-way quaternion (1 + a·b, a×b), normalised, needs no trigonometry
/// (nalgebra's `rotation_between` goes through acos and sin_cos; this runs every control tick).
fn shortest_arc(a: &Vec3, b: &Vec3) -> Option<Quat> {
    let w = 1.0 + a.dot(b);
    if w < 1e-12 {
        return None;
    }
    let c = a.cross(b);
    Some(Quat::new_normalize(nalgebra::Quaternion::new(
        w, c.x, c.y, c.z,
    )))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::contract::geometry::{quat_from_rpy, yaw_of};

    #[test]
    fn vertical_thrust_gives_level_attitude_with_yaw() {
        // GIVEN thrust straight up and a heading of 1 rad
        let sp = AttitudeSetpoint::from_thrust(&Vec3::new(0.0, 0.0, -14.0), 1.0, 0.0);
        // THEN the attitude is level with that heading and the thrust is the norm
        let (r, p, y) = sp.att.euler_angles();
        assert!(r.abs() < 1e-12 && p.abs() < 1e-12 && (y - 1.0).abs() < 1e-12);
        assert!((sp.thrust_n - 14.0).abs() < 1e-12);
    }

    #[test]
    fn forward_thrust_pitches_nose_down() {
        // GIVEN thrust tilted north at heading 0
        let sp = AttitudeSetpoint::from_thrust(&Vec3::new(3.0, 0.0, -14.0), 0.0, 0.0);
        // THEN pitch is negative (nose down in FRD) and heading is kept
        let (_, p, y) = sp.att.euler_angles();
        assert!(p < -0.1 && y.abs() < 1e-12, "{p} {y}");
    }

    #[test]
    fn yaw_error_gives_yaw_rate_of_right_sign() {
        // GIVEN a level vehicle heading north asked to head 45 deg east (clockwise)
        let c = AttitudeController::new(AttitudeGains::default());
        let sp = AttitudeSetpoint::from_thrust(&Vec3::new(0.0, 0.0, -14.0), 0.785, 0.0);
        let r = c.update(&sp, &quat_from_rpy(0.0, 0.0, 0.0), 10.0);
        // THEN it yaws positive (clockwise) and does not roll or pitch
        assert!(r.z > 0.0 && r.x.abs() < 1e-9 && r.y.abs() < 1e-9, "{r:?}");
        assert!(yaw_of(&sp.att) > 0.78);
    }

    #[test]
    fn yaw_blend_equals_px4s_acos_asin_form() {
        // GIVEN pure-yaw mixing rotations of many angles and a weight of 0.43
        let w = 0.43;
        for deg in [-179.0, -120.0, -45.0, -3.0, 0.0, 2.0, 60.0, 135.0, 179.0] {
            let m = Quat::from_euler_angles(0.0, 0.0, f64::to_radians(deg));
            let mut q = *m.quaternion();
            if q.w < 0.0 {
                q = -q;
            }
            // THEN atan2 + sin_cos gives PX4's cos(w acos(qw)), sin(w asin(qz))
            let px4 = (
                (w * q.w.clamp(-1.0, 1.0).acos()).cos(),
                (w * q.k.clamp(-1.0, 1.0).asin()).sin(),
            );
            let half = q.k.atan2(q.w) * w;
            assert!((half.cos() - px4.0).abs() < 1e-12 && (half.sin() - px4.1).abs() < 1e-12);
        }
    }

    #[test]
    fn shortest_arc_matches_nalgebra() {
        for (a, b) in [
            (Vec3::z(), Vec3::new(0.3, -0.2, 0.9).normalize()),
            (
                Vec3::new(0.1, 0.2, 0.97).normalize(),
                Vec3::new(-0.5, 0.1, 0.8).normalize(),
            ),
            (Vec3::x(), Vec3::y()),
            (Vec3::z(), Vec3::z()),
        ] {
            let mine = shortest_arc(&a, &b).expect("not opposite");
            let theirs = Quat::rotation_between(&a, &b).unwrap_or_else(Quat::identity);
            assert!(mine.angle_to(&theirs) < 1e-9, "{a:?} {b:?}");
            assert!((mine * a - b).norm() < 1e-12);
        }
        assert!(shortest_arc(&Vec3::z(), &-Vec3::z()).is_none());
    }
}
