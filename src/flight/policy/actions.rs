//! The three actions of Fig. 1 and the next pose each one asks for (SPEC "Actions").
//!
//! The paper counts turns **left positive**; the world is local NED, where yaw is positive
//! clockwise (towards east). [`ned_yaw_delta`] is the one place that converts between them.

use qavoid_sitl::contract::geometry::{wrap_pi, Vec3};

pub use crate::config::ActionConfig;

/// Forward, diagonal-left, diagonal-right (Fig. 1). The discriminant is the Q-table column.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Action {
    Forward = 0,
    Left = 1,
    Right = 2,
}

impl Action {
    /// All actions in column order; forward first, which is also the flight tie-break order.
    pub const ALL: [Action; 3] = [Action::Forward, Action::Left, Action::Right];

    /// The Q-table column.
    pub fn index(self) -> usize {
        self as usize
    }

    /// The action of a column; `None` outside 0..3.
    pub fn from_index(i: usize) -> Option<Action> {
        Self::ALL.get(i).copied()
    }

    /// Name used in files and logs.
    pub fn name(self) -> &'static str {
        match self {
            Action::Forward => "forward",
            Action::Left => "left",
            Action::Right => "right",
        }
    }

    /// A diagonal move (left or right).
    pub fn is_diagonal(self) -> bool {
        self != Action::Forward
    }

    /// The yaw change, degrees, **left positive** (SPEC: 0, +turn, -turn).
    pub fn turn_left_deg(self, cfg: &ActionConfig) -> f64 {
        match self {
            Action::Forward => 0.0,
            Action::Left => cfg.turn_deg,
            Action::Right => -cfg.turn_deg,
        }
    }

    /// The next pose from `(pos_ned, yaw_rad)` (NED yaw): turn first, then move `step_m` along
    /// the new heading in the horizontal plane; altitude held (`pos_ned.z` unchanged).
    pub fn next_pose(self, pos_ned: Vec3, yaw_rad: f64, cfg: &ActionConfig) -> (Vec3, f64) {
        let yaw_next = wrap_pi(yaw_rad + ned_yaw_delta(self.turn_left_deg(cfg).to_radians()));
        let (s, c) = yaw_next.sin_cos();
        let next = Vec3::new(
            pos_ned.x + cfg.step_m * c,
            pos_ned.y + cfg.step_m * s,
            pos_ned.z,
        );
        (next, yaw_next)
    }
}

impl std::fmt::Display for Action {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// A left-positive yaw change (the paper's) as a NED yaw change (clockwise positive): a left
/// turn decreases NED yaw.
pub fn ned_yaw_delta(turn_left_rad: f64) -> f64 {
    -turn_left_rad
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::FRAC_PI_2;

    const EPS: f64 = 1e-12;

    #[test]
    fn heading_north_a_left_turn_goes_north_west() {
        // GIVEN heading north (NED yaw 0) at the origin, 5 m up
        let p = Vec3::new(0.0, 0.0, -5.0);
        let cfg = ActionConfig::default();
        // WHEN turning diagonal-left
        let (q, yaw) = Action::Left.next_pose(p, 0.0, &cfg);
        // THEN it ends north-west (east < 0), yaw -45° in NED, same altitude, 1 m away
        let h = 0.5f64.sqrt();
        assert!((q.x - h).abs() < EPS && (q.y + h).abs() < EPS, "{q:?}");
        assert!((yaw + 45f64.to_radians()).abs() < EPS);
        assert_eq!(q.z, -5.0);
        assert!(((q - p).norm() - 1.0).abs() < EPS);
    }

    #[test]
    fn heading_east_right_goes_south_east_and_forward_goes_east() {
        let cfg = ActionConfig::default();
        let (q, yaw) = Action::Right.next_pose(Vec3::zeros(), FRAC_PI_2, &cfg);
        let h = 0.5f64.sqrt();
        assert!((q.x + h).abs() < EPS && (q.y - h).abs() < EPS, "{q:?}");
        assert!((yaw - 135f64.to_radians()).abs() < EPS);
        let (q, yaw) = Action::Forward.next_pose(Vec3::zeros(), FRAC_PI_2, &cfg);
        assert!(q.x.abs() < EPS && (q.y - 1.0).abs() < EPS);
        assert_eq!(yaw, FRAC_PI_2);
    }

    #[test]
    fn four_left_turns_are_a_half_turn_and_l2_moves_two_metres() {
        let cfg = ActionConfig {
            step_m: 2.0,
            turn_deg: 45.0,
        };
        let (mut p, mut yaw) = (Vec3::zeros(), 0.0);
        for _ in 0..4 {
            (p, yaw) = Action::Left.next_pose(p, yaw, &cfg);
        }
        assert!((yaw.abs() - std::f64::consts::PI).abs() < 1e-9, "{yaw}");
        let (q, _) = Action::Forward.next_pose(Vec3::zeros(), 0.0, &cfg);
        assert!((q.x - 2.0).abs() < EPS);
        assert!(p.norm() > 0.0);
    }

    #[test]
    fn index_round_trips() {
        for a in Action::ALL {
            assert_eq!(Action::from_index(a.index()), Some(a));
        }
        assert_eq!(Action::from_index(3), None);
    }
}
