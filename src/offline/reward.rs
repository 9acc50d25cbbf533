//! The paper's reward (eqs. 7-12, SPEC "Reward"), pure: r1 (forward vs diagonal), r2 (did the
//! weighted view ahead open or close in), r3 (zig-zag), r4 (four turns the same way in a row),
//! and the collision rule (min over all beams of `w_t * d` < d_collision -> -100, terminal).
//!
//! [`RewardTracker`] holds what the reward needs from the past: `D_{t-1}` and the last three
//! actions of the episode.

use qavoid_sitl::contract::scan::Scan;

use crate::config::RewardConfig;
use crate::flight::policy::actions::Action;
use crate::flight::sense::perception::{min_range, BeamLayout};

/// Eq. 7.
pub fn r1(a: Action, cfg: &RewardConfig) -> f64 {
    if a.is_diagonal() {
        cfg.r1_diagonal
    } else {
        cfg.r1_forward
    }
}

/// Eq. 8, literal (SPEC): `delta = D_{t-1} - D_t`; +r2_opening if delta < 0, else r2_closing
/// (so in open space, where D does not change, every action gets the negative value).
pub fn r2(delta: f64, cfg: &RewardConfig) -> f64 {
    if delta < 0.0 {
        cfg.r2_opening
    } else {
        cfg.r2_closing
    }
}

/// Eq. 9: a diagonal right after the opposite diagonal.
pub fn r3(a: Action, prev: Option<Action>, cfg: &RewardConfig) -> f64 {
    match (a, prev) {
        (Action::Left, Some(Action::Right)) | (Action::Right, Some(Action::Left)) => cfg.r3_zigzag,
        _ => 0.0,
    }
}

/// Eq. 10: the last four actions (`a` and the three before it, most recent first) all left or
/// all right. Fewer than three earlier actions in the episode: no penalty.
pub fn r4(a: Action, prev3: &[Option<Action>; 3], cfg: &RewardConfig) -> f64 {
    if a.is_diagonal() && prev3.iter().all(|p| *p == Some(a)) {
        cfg.r4_circle
    } else {
        0.0
    }
}

/// `D_t` of eq. 8: sum over the field-of-view beams of `w2(g) * d`, with `d` clipped to the
/// sensor range where nothing returns. `layout` must match `scan` (weights are 0 outside the
/// field of view).
pub fn view_sum(scan: &Scan, layout: &BeamLayout) -> f64 {
    let max = scan.max_range_m;
    scan.beams
        .iter()
        .zip(&layout.w2)
        .map(|(b, w)| w * b.range_m.map_or(max, |d| d.min(max)))
        .sum()
}

/// Eq. 12: the smallest weighted return over **all** beams is closer than d_collision.
pub fn is_collision(scan: &Scan, cfg: &RewardConfig) -> bool {
    min_range(scan).is_some_and(|d| cfg.w_t * d < cfg.d_collision_m)
}

/// The terms of one step's reward.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize)]
pub struct RewardTerms {
    pub r1: f64,
    pub r2: f64,
    pub r3: f64,
    pub r4: f64,
    /// Eq. 12 fired: `total` is the collision reward and the episode ends.
    pub collision: bool,
    /// Eq. 11.
    pub total: f64,
}

/// What the reward remembers inside an episode.
#[derive(Debug, Clone, Default)]
pub struct RewardTracker {
    prev_view: f64,
    /// The last three actions, most recent first.
    prev: [Option<Action>; 3],
}

impl RewardTracker {
    /// A new episode whose first scan has view sum `d0`.
    pub fn reset(&mut self, d0: f64) {
        self.prev_view = d0;
        self.prev = [None; 3];
    }

    /// The reward of taking `a`, which led to a scan with view sum `d_t` and collision flag
    /// `collision` (eq. 12, or a physical contact the caller counts as one).
    pub fn step(
        &mut self,
        a: Action,
        d_t: f64,
        collision: bool,
        cfg: &RewardConfig,
    ) -> RewardTerms {
        let delta = self.prev_view - d_t;
        let mut t = RewardTerms {
            r1: r1(a, cfg),
            r2: r2(delta, cfg),
            r3: r3(a, self.prev[0], cfg),
            r4: r4(a, &self.prev, cfg),
            collision,
            total: 0.0,
        };
        t.total = if collision {
            cfg.collision
        } else {
            t.r1 + t.r2 + t.r3 + t.r4
        };
        self.prev_view = d_t;
        self.prev = [Some(a), self.prev[0], self.prev[1]];
        t
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::{PerceptionConfig, W2};
    use qavoid_sitl::contract::scan::Beam;
    use Action::*;

    fn cfg() -> RewardConfig {
        RewardConfig::default()
    }

    fn scan(returns: &[(usize, f64)]) -> Scan {
        let mut beams: Vec<Beam> = (0..360)
            .map(|i| Beam {
                angle_deg: qavoid_sitl::contract::geometry::wrap_180(i as f64),
                range_m: None,
            })
            .collect();
        for &(i, d) in returns {
            beams[i].range_m = Some(d);
        }
        Scan {
            beams,
            max_range_m: 8.0,
        }
    }

    #[test]
    fn r1_favours_forward() {
        assert_eq!(r1(Forward, &cfg()), 0.2);
        assert_eq!(r1(Left, &cfg()), -0.1);
        assert_eq!(r1(Right, &cfg()), -0.1);
    }

    #[test]
    fn r2_is_literal_positive_only_when_the_view_opened() {
        assert_eq!(r2(-0.01, &cfg()), 0.2);
        assert_eq!(r2(0.0, &cfg()), -0.2);
        assert_eq!(r2(3.0, &cfg()), -0.2);
    }

    #[test]
    fn r3_penalises_opposite_diagonals_only() {
        assert_eq!(r3(Left, Some(Right), &cfg()), -0.8);
        assert_eq!(r3(Right, Some(Left), &cfg()), -0.8);
        assert_eq!(r3(Left, Some(Left), &cfg()), 0.0);
        assert_eq!(r3(Left, Some(Forward), &cfg()), 0.0);
        assert_eq!(r3(Forward, Some(Left), &cfg()), 0.0);
        assert_eq!(r3(Right, None, &cfg()), 0.0);
    }

    #[test]
    fn r4_needs_four_in_a_row_including_the_current() {
        let l = Some(Left);
        assert_eq!(r4(Left, &[l, l, l], &cfg()), -0.8);
        assert_eq!(r4(Right, &[Some(Right); 3], &cfg()), -0.8);
        assert_eq!(r4(Left, &[l, l, None], &cfg()), 0.0, "only three so far");
        assert_eq!(r4(Left, &[l, Some(Forward), l], &cfg()), 0.0);
        assert_eq!(r4(Right, &[l, l, l], &cfg()), 0.0);
        assert_eq!(r4(Forward, &[Some(Forward); 3], &cfg()), 0.0);
    }

    #[test]
    fn view_sum_weights_by_cos_and_clips_nothing_to_range() {
        let p = PerceptionConfig::default();
        let empty = scan(&[]);
        let l = BeamLayout::new(&empty, &p, W2::Cos);
        let all_clear: f64 = (-75..=75)
            .map(|g: i32| 8.0 * (g as f64).to_radians().cos())
            .sum();
        assert!((view_sum(&empty, &l) - all_clear).abs() < 1e-9);
        // GIVEN a return of 2 m dead ahead and one behind (outside the view)
        let s = scan(&[(0, 2.0), (180, 1.0)]);
        // THEN only the one ahead changes D, by (2 - 8) * cos 0
        assert!((view_sum(&s, &l) - (all_clear - 6.0)).abs() < 1e-9);
        let u = BeamLayout::new(&empty, &p, W2::Uniform);
        assert!((view_sum(&empty, &u) - 151.0 * 8.0).abs() < 1e-9);
    }

    #[test]
    fn collision_uses_all_beams_and_the_threshold() {
        assert!(!is_collision(&scan(&[]), &cfg()));
        assert!(is_collision(&scan(&[(180, 1.19)]), &cfg()), "behind counts");
        assert!(
            !is_collision(&scan(&[(90, 1.2)]), &cfg()),
            "1.2 is not < 1.2"
        );
        let w = RewardConfig { w_t: 0.5, ..cfg() };
        assert!(is_collision(&scan(&[(90, 2.0)]), &w));
        assert_eq!(min_range(&scan(&[(3, 4.0), (7, 2.5)])), Some(2.5));
    }

    #[test]
    fn tracker_sums_terms_and_collision_overrides_them() {
        let c = cfg();
        let mut t = RewardTracker::default();
        t.reset(100.0);
        // forward, view opened (D 100 -> 110): 0.2 + 0.2
        let a = t.step(Forward, 110.0, false, &c);
        assert!((a.total - 0.4).abs() < 1e-12);
        // left, view closed (110 -> 90): -0.1 - 0.2
        let b = t.step(Left, 90.0, false, &c);
        assert!((b.total + 0.3).abs() < 1e-12);
        // right after left: zig-zag -0.1 - 0.2 - 0.8
        let z = t.step(Right, 90.0, false, &c);
        assert!((z.total + 1.1).abs() < 1e-12);
        assert_eq!(z.r3, -0.8);
        // collision: -100 whatever the terms
        let k = t.step(Forward, 200.0, true, &c);
        assert_eq!(k.total, -100.0);
        assert!(k.collision);
    }

    #[test]
    fn tracker_fires_r4_on_the_fourth_left() {
        let c = cfg();
        let mut t = RewardTracker::default();
        t.reset(0.0);
        let r: Vec<f64> = (0..5).map(|_| t.step(Left, 0.0, false, &c).r4).collect();
        assert_eq!(r, vec![0.0, 0.0, 0.0, -0.8, -0.8]);
        t.reset(0.0);
        assert_eq!(
            t.step(Left, 0.0, false, &c).r4,
            0.0,
            "reset forgets history"
        );
    }
}
