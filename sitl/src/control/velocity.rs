//! Velocity loop (PX4 `PositionControl::_velocityControl` + `_accelerationControl`): velocity
//! error -> acceleration setpoint (PID) -> thrust vector, with the acceleration and tilt limits.
//!
//! The thrust vector is `m (a_sp - g)` in NED. Limits are applied the PX4 way: the vertical
//! component first (collective thrust between a floor that keeps attitude authority and the
//! maximum), then the horizontal one by the tilt limit and the thrust left over. Anti-windup is
//! PX4's back-calculation: the integrator sees the error reduced by what the limits cut off.

use serde::{Deserialize, Serialize};

use crate::contract::geometry::Vec3;
use crate::dynamics::GRAVITY_MPS2;

/// `[control.velocity]`: velocity error (m/s) -> acceleration setpoint (m/s²) -> thrust (N).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct VelocityGains {
    /// Loop rate, Hz (must divide the physics rate).
    pub rate_hz: f64,
    /// Horizontal P: (m/s²) per (m/s) of velocity error.
    pub kp_horizontal: f64,
    /// Horizontal I: (m/s²) per (m/s · s).
    pub ki_horizontal: f64,
    /// Horizontal D: (m/s²) per (m/s²) of measured acceleration (on the measurement).
    pub kd_horizontal: f64,
    /// Vertical P: (m/s²) per (m/s).
    pub kp_vertical: f64,
    /// Vertical I: (m/s²) per (m/s · s).
    pub ki_vertical: f64,
    /// Vertical D: (m/s²) per (m/s²).
    pub kd_vertical: f64,
    /// Bound on each integrator's contribution, m/s².
    pub integrator_limit_mps2: f64,
    /// Horizontal acceleration limit, m/s².
    pub max_horizontal_accel_mps2: f64,
    /// Tilt limit (angle between body z and the vertical), degrees.
    pub max_tilt_deg: f64,
    /// Minimum collective thrust as a fraction of the maximum (keeps attitude authority when
    /// descending fast), 0..1.
    pub min_thrust_ratio: f64,
}

impl Default for VelocityGains {
    fn default() -> Self {
        Self {
            rate_hz: 100.0,
            kp_horizontal: 4.0,
            ki_horizontal: 1.0,
            kd_horizontal: 0.0,
            kp_vertical: 5.0,
            ki_vertical: 2.0,
            kd_vertical: 0.0,
            integrator_limit_mps2: 4.0,
            max_horizontal_accel_mps2: 5.0,
            max_tilt_deg: 35.0,
            min_thrust_ratio: 0.12,
        }
    }
}

/// The velocity controller: PID state (integrator, previous velocity for the D term).
#[derive(Debug, Clone)]
pub struct VelocityController {
    pub gains: VelocityGains,
    tan_tilt: f64,
    /// PX4's back-calculation gain 2 / kp per axis (0 when kp is 0).
    arw_gain: Vec3,
    integral_mps2: Vec3,
    prev_vel: Option<Vec3>,
}

/// What the velocity loop asks of the attitude loop.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ThrustSetpoint {
    /// Desired thrust force, NED, N (points mostly up, i.e. negative z).
    pub thrust_ned_n: Vec3,
}

impl VelocityController {
    pub fn new(gains: VelocityGains) -> Self {
        let arw = |kp: f64| if kp > 0.0 { 2.0 / kp } else { 0.0 };
        Self {
            tan_tilt: gains.max_tilt_deg.to_radians().tan(),
            arw_gain: Vec3::new(
                arw(gains.kp_horizontal),
                arw(gains.kp_horizontal),
                arw(gains.kp_vertical),
            ),
            gains,
            integral_mps2: Vec3::zeros(),
            prev_vel: None,
        }
    }

    /// Forgets the integrator and the derivative history.
    pub fn reset(&mut self) {
        self.integral_mps2 = Vec3::zeros();
        self.prev_vel = None;
    }

    /// The integrator's contribution, m/s² (for tests and telemetry).
    pub fn integral_mps2(&self) -> Vec3 {
        self.integral_mps2
    }

    /// Thrust setpoint from a velocity setpoint (`None`: acceleration only) plus acceleration
    /// feed-forward. `freeze_integrator` holds the I term (vehicle on the ground).
    #[allow(clippy::too_many_arguments)]
    pub fn update(
        &mut self,
        vel_sp: Option<&Vec3>,
        acc_ff: &Vec3,
        vel_est: &Vec3,
        dt_s: f64,
        freeze_integrator: bool,
        mass_kg: f64,
        max_thrust_n: f64,
    ) -> ThrustSetpoint {
        let g = &self.gains;
        let err = vel_sp.map(|v| v - vel_est).unwrap_or_else(Vec3::zeros);
        let meas_acc = match self.prev_vel {
            Some(p) if dt_s > 0.0 => (vel_est - p) / dt_s,
            _ => Vec3::zeros(),
        };
        self.prev_vel = Some(*vel_est);
        let kp = Vec3::new(g.kp_horizontal, g.kp_horizontal, g.kp_vertical);
        let ki = Vec3::new(g.ki_horizontal, g.ki_horizontal, g.ki_vertical);
        let kd = Vec3::new(g.kd_horizontal, g.kd_horizontal, g.kd_vertical);
        let mut acc = *acc_ff;
        if vel_sp.is_some() {
            acc += kp.component_mul(&err) + self.integral_mps2 - kd.component_mul(&meas_acc);
        }
        let acc_unlimited = acc;

        // Horizontal acceleration limit (by norm: direction kept).
        let h = acc.xy().norm();
        if h > g.max_horizontal_accel_mps2 {
            let s = g.max_horizontal_accel_mps2 / h;
            acc.x *= s;
            acc.y *= s;
        }
        // Vertical first: collective thrust within [min, max].
        let min_t = g.min_thrust_ratio * max_thrust_n;
        let mut t = (acc - Vec3::new(0.0, 0.0, GRAVITY_MPS2)) * mass_kg;
        t.z = t.z.clamp(-max_thrust_n, -min_t);
        // Then horizontal: within the tilt limit and the thrust left over.
        let t_h_max =
            (-t.z * self.tan_tilt).min((max_thrust_n.powi(2) - t.z * t.z).max(0.0).sqrt());
        let t_h = t.xy().norm();
        if t_h > t_h_max {
            let s = t_h_max / t_h;
            t.x *= s;
            t.y *= s;
        }

        if vel_sp.is_some() && !freeze_integrator {
            // Back-calculation anti-windup (PX4: arw_gain = 2 / kp).
            let acc_achieved = t / mass_kg + Vec3::new(0.0, 0.0, GRAVITY_MPS2);
            let cut = acc_unlimited - acc_achieved;
            for i in 0..3 {
                let e = err[i] - self.arw_gain[i] * cut[i];
                let lim = g.integrator_limit_mps2;
                self.integral_mps2[i] = (self.integral_mps2[i] + ki[i] * e * dt_s).clamp(-lim, lim);
            }
        }
        ThrustSetpoint { thrust_ned_n: t }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn zero_error_gives_hover_thrust() {
        // GIVEN a vehicle at the velocity it is asked for
        let mut c = VelocityController::new(VelocityGains::default());
        // WHEN the loop runs
        let t = c.update(
            Some(&Vec3::zeros()),
            &Vec3::zeros(),
            &Vec3::zeros(),
            0.01,
            false,
            1.5,
            34.0,
        );
        // THEN the thrust is exactly the weight, straight up
        assert!((t.thrust_ned_n - Vec3::new(0.0, 0.0, -1.5 * GRAVITY_MPS2)).norm() < 1e-12);
    }

    #[test]
    fn large_error_respects_tilt_limit_and_does_not_wind_up() {
        // GIVEN a huge horizontal velocity error held for 10 s
        let g = VelocityGains::default();
        let mut c = VelocityController::new(g.clone());
        let mut t = Vec3::zeros();
        for _ in 0..1000 {
            t = c
                .update(
                    Some(&Vec3::new(50.0, 0.0, 0.0)),
                    &Vec3::zeros(),
                    &Vec3::zeros(),
                    0.01,
                    false,
                    1.5,
                    34.0,
                )
                .thrust_ned_n;
        }
        // THEN the tilt stays within the limit and the integrator within its bound
        let tilt = t.xy().norm().atan2(-t.z).to_degrees();
        assert!(tilt <= g.max_tilt_deg + 1e-9, "{tilt}");
        assert!(c.integral_mps2().norm() <= g.integrator_limit_mps2 * 3f64.sqrt());
    }
}
