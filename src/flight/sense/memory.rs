//! What the state remembers between decisions (issue 21): the scan alone shows a slot beside a
//! wall like a passage and a wall's end like its middle; the step before may tell them apart.
//! Two candidate digits, each a design option (`[design.memory]`), appended to the obstacle
//! state's row (before a goal's digit, [`crate::flight::policy::spec::Design::rows`]):
//! - `previous_turn`: the turn flown since the previous decision, read from the two poses
//!   (so flight, evaluation and training read it alike, whatever the shield chose): straight,
//!   about 45° or about 90° left or right (5 values);
//! - `nearest_trend_m`: whether the nearest return (every beam) came nearer or went away by more
//!   than this since the previous decision, while it is within `trend_within_m` (3 values).
//!
//! The first decision of a flight, or one after a jump of the pose (a new start), remembers
//! nothing: straight and steady. Pure code; the memory is the caller's ([`Recall`]).

use std::path::Path;

use qavoid_sitl::contract::config::{Check, ConfigError};
use qavoid_sitl::contract::geometry::wrap_pi;
use qavoid_sitl::contract::scan::Scan;

use crate::flight::policy::actions::ned_yaw_delta;
use crate::flight::pose::Pose;

/// A pose further than this from the previous decision's is a new start, not a move.
pub const JUMP_M: f64 = 3.0;
/// Turns are read in steps of this (the long-flight moves: 0, ±45, ±90 degrees).
const TURN_STEP_DEG: f64 = 45.0;

/// The memory digits of a design (`[design.memory]`); all off by default.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MemoryDesign {
    /// One more digit: the turn since the previous decision (straight, ~45° or ~90° each way).
    pub previous_turn: bool,
    /// One more digit when > 0: the nearest return came nearer / went away by more than this,
    /// metres, since the previous decision (while within `trend_within_m`), or neither.
    pub nearest_trend_m: f64,
    /// The nearest return's trend is read only while it is nearer than this, metres.
    pub trend_within_m: f64,
}

impl Default for MemoryDesign {
    fn default() -> Self {
        Self {
            previous_turn: false,
            nearest_trend_m: 0.0,
            trend_within_m: 3.0,
        }
    }
}

impl MemoryDesign {
    /// Whether any digit is on (a design without memory writes no `memory` section).
    pub fn is_off(&self) -> bool {
        !self.previous_turn && self.nearest_trend_m <= 0.0
    }

    fn turns(&self) -> usize {
        if self.previous_turn {
            5
        } else {
            1
        }
    }

    fn trends(&self) -> usize {
        if self.nearest_trend_m > 0.0 {
            3
        } else {
            1
        }
    }

    /// Values of the memory digit (1 when off).
    pub fn count(&self) -> usize {
        self.turns() * self.trends()
    }

    pub fn validate(&self, path: &Path, prefix: &str) -> Result<(), ConfigError> {
        let c = Check::new(path);
        c.range(
            &format!("{prefix}.nearest_trend_m"),
            self.nearest_trend_m,
            0.0,
            5.0,
        )?;
        c.range(
            &format!("{prefix}.trend_within_m"),
            self.trend_within_m,
            0.1,
            100.0,
        )
    }

    /// The row of `obstacle_row` with memory digit `digit`.
    pub fn row(&self, obstacle_row: usize, digit: usize) -> usize {
        obstacle_row * self.count() + digit
    }

    /// The digit a left-right mirror image of the previous decision would leave: the turn the
    /// other way, the trend the same (`training.mirror`, [`crate::flight::sense::state::StateDesign::mirror_row`]).
    pub fn mirror_digit(&self, digit: usize) -> usize {
        let (turn, trend) = (digit / self.trends(), digit % self.trends());
        let turn = if self.previous_turn {
            4 - turn.min(4)
        } else {
            turn
        };
        turn * self.trends() + trend
    }

    /// A memory digit in words (` t:L45 n:nearer`), empty when off.
    pub fn describe(&self, digit: usize) -> String {
        let mut out = String::new();
        let (turn, trend) = (digit / self.trends(), digit % self.trends());
        if self.previous_turn {
            out.push_str([" t:R90", " t:R45", " t:0", " t:L45", " t:L90"][turn.min(4)]);
        }
        if self.nearest_trend_m > 0.0 {
            out.push_str([" n:steady", " n:nearer", " n:away"][trend.min(2)]);
        }
        out
    }
}

/// What the previous decision saw: its pose and nearest return.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Recall {
    last: Option<(Pose, Option<f64>)>,
}

impl Recall {
    /// Forgets the previous decision (a new flight or episode).
    pub fn forget(&mut self) {
        self.last = None;
    }

    /// The memory digit of this decision (`scan` seen from `pose`), remembered for the next.
    pub fn digit(&mut self, design: &MemoryDesign, scan: &Scan, pose: &Pose) -> usize {
        let nearest = nearest_m(scan);
        let last = self
            .last
            .filter(|(p, _)| (p.pos_ned_m - pose.pos_ned_m).xy().norm() <= JUMP_M);
        self.last = Some((*pose, nearest));
        if design.is_off() {
            return 0;
        }
        let turn = match last {
            Some((p, _)) if design.previous_turn => {
                let left_deg =
                    (wrap_pi(pose.yaw_rad - p.yaw_rad) / ned_yaw_delta(1.0)).to_degrees();
                ((left_deg / TURN_STEP_DEG).round().clamp(-2.0, 2.0) + 2.0) as usize
            }
            _ => design.turns() / 2,
        };
        let trend = match (last.and_then(|(_, d)| d), nearest) {
            (Some(before), Some(now))
                if design.nearest_trend_m > 0.0 && now < design.trend_within_m =>
            {
                if now < before - design.nearest_trend_m {
                    1
                } else if now > before + design.nearest_trend_m {
                    2
                } else {
                    0
                }
            }
            _ => 0,
        };
        turn * design.trends() + trend
    }
}

/// The nearest finite return of every beam.
fn nearest_m(scan: &Scan) -> Option<f64> {
    scan.beams
        .iter()
        .filter_map(|b| b.range_m.filter(|d| d.is_finite()))
        .min_by(f64::total_cmp)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::flight::sense::perception::tests::sim_scan as scan;
    use qavoid_sitl::contract::geometry::Vec3;

    fn pose(n: f64, e: f64, yaw_deg: f64) -> Pose {
        Pose {
            pos_ned_m: Vec3::new(n, e, -2.0),
            yaw_rad: yaw_deg.to_radians(),
        }
    }

    #[test]
    fn the_turn_is_read_from_the_poses_and_a_jump_forgets() {
        let d = MemoryDesign {
            previous_turn: true,
            ..MemoryDesign::default()
        };
        assert_eq!(d.count(), 5);
        let mut r = Recall::default();
        let s = scan(&[]);
        // the first decision: straight
        assert_eq!(d.describe(r.digit(&d, &s, &pose(0.0, 0.0, 0.0))), " t:0");
        // NED yaw grows to the right: -45° is a left turn of 45°
        assert_eq!(
            d.describe(r.digit(&d, &s, &pose(1.0, 0.0, -45.0))),
            " t:L45"
        );
        assert_eq!(d.describe(r.digit(&d, &s, &pose(1.5, 0.5, 45.0))), " t:R90");
        // across ±180°
        assert_eq!(
            d.describe(r.digit(&d, &s, &pose(2.0, 0.5, 170.0))),
            " t:R90"
        );
        assert_eq!(
            d.describe(r.digit(&d, &s, &pose(2.5, 0.5, -145.0))),
            " t:R45"
        );
        // a new start far away, or a forget: nothing remembered
        assert_eq!(d.describe(r.digit(&d, &s, &pose(20.0, 0.5, 0.0))), " t:0");
        r.forget();
        assert_eq!(d.describe(r.digit(&d, &s, &pose(20.0, 0.5, 90.0))), " t:0");
    }

    #[test]
    fn a_mirrored_memory_turns_the_other_way_and_keeps_its_trend() {
        let d = MemoryDesign {
            previous_turn: true,
            nearest_trend_m: 0.25,
            trend_within_m: 3.0,
        };
        let words = |digit| d.describe(d.mirror_digit(digit));
        for digit in 0..d.count() {
            let w = d.describe(digit);
            let want = w.replace('L', "x").replace('R', "L").replace('x', "R");
            assert_eq!(words(digit), want);
        }
        let trend_only = MemoryDesign {
            nearest_trend_m: 0.25,
            ..MemoryDesign::default()
        };
        assert!((0..3).all(|g| trend_only.mirror_digit(g) == g));
    }

    #[test]
    fn the_nearest_trend_is_read_only_near() {
        let d = MemoryDesign {
            previous_turn: true,
            nearest_trend_m: 0.25,
            trend_within_m: 3.0,
        };
        assert_eq!(d.count(), 15);
        let mut r = Recall::default();
        let p = pose(0.0, 0.0, 0.0);
        assert_eq!(
            d.describe(r.digit(&d, &scan(&[(10.0, 2.5)]), &p)),
            " t:0 n:steady"
        );
        assert_eq!(
            d.describe(r.digit(&d, &scan(&[(-80.0, 2.0)]), &p)),
            " t:0 n:nearer"
        );
        assert_eq!(
            d.describe(r.digit(&d, &scan(&[(170.0, 2.9)]), &p)),
            " t:0 n:away"
        );
        assert_eq!(
            d.describe(r.digit(&d, &scan(&[(0.0, 2.8)]), &p)),
            " t:0 n:steady"
        );
        // beyond trend_within_m: steady
        assert_eq!(
            d.describe(r.digit(&d, &scan(&[(0.0, 5.0)]), &p)),
            " t:0 n:steady"
        );
        assert_eq!(d.row(7, 4), 7 * 15 + 4);
        let off = MemoryDesign::default();
        assert!(off.is_off());
        assert_eq!((off.count(), off.describe(0)), (1, String::new()));
    }
}
