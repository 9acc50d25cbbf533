//! Attitude loop (PX4 `AttitudeControl`): attitude error (quaternion) -> body-rate setpoint.
//!
//! First the thrust vector and yaw become a full attitude setpoint (PX4 `bodyzToAttitude`). The
//! error is then split the PX4 way: the *reduced* attitude (tilt only, the shortest rotation
//! of body z onto the desired body z) is tracked at full gain, and yaw is blended in with the
//! weight `kp_yaw / kp_roll_pitch`, so a large yaw error never steals authority from the tilt
//! that keeps the vehicle in the air.

use serde::{Deserialize, Serialize};

use crate::math::{Mat3, Quat, Vec3};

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
        let qd_red = match Quat::rotation_between(&e_z, &e_z_d) {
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
        let ang_w = mix.w.clamp(-1.0, 1.0).acos() * yaw_w;
        let ang_z = mix.k.clamp(-1.0, 1.0).asin() * yaw_w;
        let q_yaw = Quat::new_normalize(nalgebra::Quaternion::new(
            ang_w.cos(),
            0.0,
            0.0,
            ang_z.sin(),
        ));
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::{quat_from_rpy, yaw_of};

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
}
