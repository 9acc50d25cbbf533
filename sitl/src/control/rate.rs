//! Body-rate loop (PX4 `RateControl`): body-rate error (rad/s) -> torque (N m).
//!
//! A PID per axis on the rate error, in units of angular acceleration and multiplied by the
//! inertia, so the gains mean the same on any airframe. The D term acts on the measurement
//! (no kick on setpoint steps). The integrator is frozen while the mixer saturates or the
//! vehicle rests on the ground (PX4 does both).

use serde::{Deserialize, Serialize};

use crate::contract::geometry::Vec3;

/// `[control.rate]`: body-rate error (rad/s) -> angular acceleration (rad/s²) -> torque (N m).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RateGains {
    /// Loop rate, Hz (must divide the physics rate).
    pub rate_hz: f64,
    /// Roll and pitch P: (rad/s²) per (rad/s).
    pub kp_roll_pitch: f64,
    /// Roll and pitch I: (rad/s²) per (rad/s · s).
    pub ki_roll_pitch: f64,
    /// Roll and pitch D: (rad/s²) per (rad/s²) of measured angular acceleration.
    pub kd_roll_pitch: f64,
    /// Yaw P: (rad/s²) per (rad/s).
    pub kp_yaw: f64,
    /// Yaw I: (rad/s²) per (rad/s · s).
    pub ki_yaw: f64,
    /// Bound on each integrator's contribution, rad/s².
    pub integrator_limit_radps2: f64,
}

impl Default for RateGains {
    fn default() -> Self {
        Self {
            rate_hz: 100.0,
            kp_roll_pitch: 20.0,
            ki_roll_pitch: 5.0,
            kd_roll_pitch: 0.0,
            kp_yaw: 10.0,
            ki_yaw: 2.0,
            integrator_limit_radps2: 10.0,
        }
    }
}

/// The rate controller: integrator and previous rate.
#[derive(Debug, Clone)]
pub struct RateController {
    pub gains: RateGains,
    integral_radps2: Vec3,
    prev_rate: Option<Vec3>,
}

impl RateController {
    pub fn new(gains: RateGains) -> Self {
        Self {
            gains,
            integral_radps2: Vec3::zeros(),
            prev_rate: None,
        }
    }

    pub fn reset(&mut self) {
        self.integral_radps2 = Vec3::zeros();
        self.prev_rate = None;
    }

    /// Torque (body FRD, N m) for the inertia `inertia_kgm2`. `freeze_integrator` holds the I
    /// term (mixer saturated, or on the ground).
    pub fn update(
        &mut self,
        rate_sp: &Vec3,
        rate_est: &Vec3,
        inertia_kgm2: &Vec3,
        dt_s: f64,
        freeze_integrator: bool,
    ) -> Vec3 {
        let g = &self.gains;
        let kp = Vec3::new(g.kp_roll_pitch, g.kp_roll_pitch, g.kp_yaw);
        let ki = Vec3::new(g.ki_roll_pitch, g.ki_roll_pitch, g.ki_yaw);
        let kd = Vec3::new(g.kd_roll_pitch, g.kd_roll_pitch, 0.0);
        let err = rate_sp - rate_est;
        let ang_acc = match self.prev_rate {
            Some(p) if dt_s > 0.0 => (rate_est - p) / dt_s,
            _ => Vec3::zeros(),
        };
        self.prev_rate = Some(*rate_est);
        let out = kp.component_mul(&err) + self.integral_radps2 - kd.component_mul(&ang_acc);
        if !freeze_integrator {
            let lim = g.integrator_limit_radps2;
            self.integral_radps2 =
                (self.integral_radps2 + ki.component_mul(&err) * dt_s).map(|v| v.clamp(-lim, lim));
        }
        out.component_mul(inertia_kgm2)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rate_error_gives_torque_of_right_sign_and_size() {
        // GIVEN a roll-rate error of 1 rad/s on a 0.03 kg m² airframe
        let mut c = RateController::new(RateGains::default());
        let j = Vec3::new(0.03, 0.03, 0.05);
        let t = c.update(&Vec3::new(1.0, 0.0, 0.0), &Vec3::zeros(), &j, 0.01, true);
        // THEN the roll torque is kp * J (no integrator while frozen)
        assert!((t.x - 20.0 * 0.03).abs() < 1e-12 && t.y == 0.0 && t.z == 0.0);
    }
}
