//! Position loop (PX4 `PositionControl::_positionControl`): position error -> velocity setpoint.
//!
//! A pure P controller with velocity feed-forward, then the speed limits: the horizontal
//! velocity is clamped by its norm (so a diagonal move is not faster than a straight one) and the
//! vertical one separately.

use serde::{Deserialize, Serialize};

use super::limits::Limits;
use crate::contract::geometry::Vec3;

/// `[control.position]`: position error (m) -> velocity setpoint (m/s).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PositionGains {
    /// Loop rate, Hz (must divide the physics rate).
    pub rate_hz: f64,
    /// Horizontal gain: (m/s) of velocity setpoint per m of position error.
    pub kp_horizontal: f64,
    /// Vertical gain: (m/s) per m.
    pub kp_vertical: f64,
}

impl Default for PositionGains {
    fn default() -> Self {
        Self {
            rate_hz: 100.0,
            kp_horizontal: 1.8,
            kp_vertical: 1.5,
        }
    }
}

/// The position controller (stateless).
#[derive(Debug, Clone)]
pub struct PositionController {
    pub gains: PositionGains,
}

impl PositionController {
    pub fn new(gains: PositionGains) -> Self {
        Self { gains }
    }

    /// Velocity setpoint (NED, m/s) that drives `pos_est` to `pos_sp`, with `vel_ff` added
    /// before the speed limits.
    pub fn update(&self, pos_sp: &Vec3, vel_ff: &Vec3, pos_est: &Vec3, limits: &Limits) -> Vec3 {
        let e = pos_sp - pos_est;
        let v = Vec3::new(
            self.gains.kp_horizontal * e.x + vel_ff.x,
            self.gains.kp_horizontal * e.y + vel_ff.y,
            self.gains.kp_vertical * e.z + vel_ff.z,
        );
        limits.clamp_velocity(&v)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn far_target_is_approached_at_the_speed_limit() {
        // GIVEN a target 10 m away diagonally and 10 m up
        let p = PositionController::new(PositionGains::default());
        let lim = Limits::default();
        // WHEN the velocity setpoint is computed
        let v = p.update(
            &Vec3::new(10.0, 10.0, -10.0),
            &Vec3::zeros(),
            &Vec3::zeros(),
            &lim,
        );
        // THEN the horizontal norm and the climb rate sit on their limits, direction kept
        assert!((v.xy().norm() - lim.max_horizontal_speed_mps).abs() < 1e-12);
        assert!((v.x - v.y).abs() < 1e-12);
        assert!((v.z + lim.max_vertical_speed_mps).abs() < 1e-12);
    }
}
