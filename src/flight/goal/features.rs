//! Goal-conditioned state pieces, pure functions: where the goal lies, as a digit
//! ([`GoalStateDesign::encode`]): its bearing relative to the heading in `sectors` equal
//! sectors (sector 0 centred straight ahead, counting to the left, SPEC "Frames") and a coarse
//! distance bin; a table's row is the obstacle state's row times [`GoalStateDesign::count`]
//! plus the goal digit ([`GoalStateDesign::row`]), so it composes with any obstacle state that
//! is a row index (the paper's 144 or a designable one). The goal's reward terms, added to the
//! paper's in training, are `crate::offline::train::goal_reward`'s.

use std::path::Path;

use qavoid_sitl::contract::config::{Check, ConfigError};
use qavoid_sitl::contract::geometry::wrap_180;

use super::geo::PointNe;
use crate::flight::pose::Pose;

/// The goal's part of the state.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GoalStateDesign {
    /// Equal bearing sectors over 360°, sector 0 centred straight ahead.
    pub sectors: u32,
    /// Distance bin edges, metres, increasing: value 0 nearer than the first edge, ...,
    /// `distance_bins_m.len()` at or beyond the last.
    pub distance_bins_m: Vec<f64>,
}

impl Default for GoalStateDesign {
    /// 8 sectors of 45° (the paper's turn), near (< 3 m: the next step or two) / mid (< 10 m) /
    /// far.
    fn default() -> Self {
        Self {
            sectors: 8,
            distance_bins_m: vec![3.0, 10.0],
        }
    }
}

/// The goal's bearing from `pose`, degrees from the heading, left positive, in (-180, 180].
pub fn goal_bearing_left_deg(pose: &Pose, goal: &PointNe) -> f64 {
    let dn = goal.north_m - pose.pos_ned_m.x;
    let de = goal.east_m - pose.pos_ned_m.y;
    let bearing_ned = de.atan2(dn);
    // NED yaw grows clockwise; the left-positive angle is the opposite of the NED difference.
    wrap_180(-(bearing_ned - pose.yaw_rad).to_degrees())
}

/// Horizontal distance from `pose` to `goal`, metres.
pub fn goal_distance_m(pose: &Pose, goal: &PointNe) -> f64 {
    (goal.north_m - pose.pos_ned_m.x).hypot(goal.east_m - pose.pos_ned_m.y)
}

impl GoalStateDesign {
    pub fn validate(&self, path: &Path, prefix: &str) -> Result<(), ConfigError> {
        let c = Check::new(path);
        c.int_range(&format!("{prefix}.sectors"), self.sectors as u64, 1, 36)?;
        c.int_range(
            &format!("{prefix}.distance_bins_m"),
            self.distance_bins_m.len() as u64,
            0,
            9,
        )?;
        for (i, &e) in self.distance_bins_m.iter().enumerate() {
            c.positive_max(&format!("{prefix}.distance_bins_m[{i}]"), e, 10_000.0)?;
            if i > 0 {
                c.require(
                    e > self.distance_bins_m[i - 1],
                    &format!("{prefix}.distance_bins_m[{i}]"),
                    e,
                    "bin edges must be increasing",
                )?;
            }
        }
        Ok(())
    }

    /// Number of goal digits: sectors x (bins + 1).
    pub fn count(&self) -> usize {
        self.sectors as usize * (self.distance_bins_m.len() + 1)
    }

    /// The bearing sector of a left-positive bearing.
    pub fn sector(&self, bearing_left_deg: f64) -> u32 {
        let w = 360.0 / self.sectors as f64;
        let k = ((bearing_left_deg + w / 2.0).rem_euclid(360.0) / w).floor() as u32;
        k.min(self.sectors - 1)
    }

    /// The distance bin of a distance.
    pub fn distance_bin(&self, distance_m: f64) -> u32 {
        self.distance_bins_m
            .iter()
            .take_while(|&&e| e <= distance_m)
            .count() as u32
    }

    /// The goal digit in `0..count()`: `sector * (bins + 1) + distance bin`.
    pub fn encode(&self, pose: &Pose, goal: &PointNe) -> usize {
        let s = self.sector(goal_bearing_left_deg(pose, goal)) as usize;
        let b = self.distance_bin(goal_distance_m(pose, goal)) as usize;
        s * (self.distance_bins_m.len() + 1) + b
    }

    /// The table row of an obstacle row and a goal digit.
    /// The digit of the goal seen in a left-right mirror image: the bearing sector the other
    /// way round (sector 0, ahead, stays), the distance bin the same (`training.mirror`).
    pub fn mirror_digit(&self, digit: usize) -> usize {
        let bins = self.distance_bins_m.len() + 1;
        let (s, b) = (digit / bins, digit % bins);
        let n = self.sectors as usize;
        ((n - s % n) % n) * bins + b
    }

    pub fn row(&self, obstacle_row: usize, goal_digit: usize) -> usize {
        obstacle_row * self.count() + goal_digit
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use qavoid_sitl::contract::geometry::Vec3;

    /// A pose at 2 m altitude, yaw in degrees (shared by the goal modules' tests).
    pub(crate) fn pose(n: f64, e: f64, yaw_deg: f64) -> Pose {
        Pose {
            pos_ned_m: Vec3::new(n, e, -2.0),
            yaw_rad: yaw_deg.to_radians(),
        }
    }

    #[test]
    fn bearing_is_left_positive_from_the_heading() {
        let p = pose(0.0, 0.0, 0.0); // facing north
        let b = |n, e| goal_bearing_left_deg(&p, &PointNe::new(n, e));
        assert!(b(10.0, 0.0).abs() < 1e-9);
        assert!((b(0.0, -10.0) - 90.0).abs() < 1e-9, "west is left of north");
        assert!((b(0.0, 10.0) + 90.0).abs() < 1e-9, "east is right");
        assert!((b(-10.0, 0.0).abs() - 180.0).abs() < 1e-9);
        // Facing east, north is on the left.
        let q = pose(0.0, 0.0, 90.0);
        assert!((goal_bearing_left_deg(&q, &PointNe::new(10.0, 0.0)) - 90.0).abs() < 1e-9);
    }

    #[test]
    fn sectors_centre_on_ahead_and_count_left() {
        let d = GoalStateDesign::default();
        assert_eq!(d.count(), 24);
        assert_eq!(d.sector(0.0), 0);
        assert_eq!(d.sector(22.4), 0);
        assert_eq!(d.sector(-22.4), 0);
        assert_eq!(d.sector(22.6), 1);
        assert_eq!(d.sector(90.0), 2);
        assert_eq!(d.sector(180.0), 4);
        assert_eq!(d.sector(-180.0), 4);
        assert_eq!(d.sector(-90.0), 6);
        assert_eq!(d.sector(-22.6), 7);
        assert_eq!(d.distance_bin(0.5), 0);
        assert_eq!(d.distance_bin(3.0), 1);
        assert_eq!(d.distance_bin(25.0), 2);
        // Goal 20 m east of a north-facing vehicle: sector 6 (right), far.
        let g = d.encode(&pose(0.0, 0.0, 0.0), &PointNe::new(0.0, 20.0));
        assert_eq!(g, 6 * 3 + 2);
        assert_eq!(d.row(5, g), 5 * 24 + 20);
        // Every digit is reachable and in range.
        let mut seen = vec![false; d.count()];
        for k in 0..720 {
            let a = (k as f64 * 0.5).to_radians();
            for r in [1.0, 5.0, 20.0] {
                seen[d.encode(
                    &pose(0.0, 0.0, 0.0),
                    &PointNe::new(r * a.cos(), r * a.sin()),
                )] = true;
            }
        }
        assert!(seen.iter().all(|s| *s));
    }

    #[test]
    fn a_mirrored_goal_digit_is_the_digit_of_the_mirrored_goal() {
        // GIVEN goals all round a vehicle facing north-east, and their mirror images across
        // its heading (the bearing's sign flipped)
        for d in [
            GoalStateDesign::default(),
            GoalStateDesign {
                sectors: 5,
                distance_bins_m: vec![],
            },
        ] {
            let p = pose(3.0, -2.0, 45.0);
            for k in 0..72 {
                let left = 1.3 + 5.0 * k as f64;
                let mirror_of = |bearing_left_deg: f64, r: f64| {
                    let ned = p.yaw_rad - bearing_left_deg.to_radians();
                    PointNe::new(p.pos_ned_m.x + r * ned.cos(), p.pos_ned_m.y + r * ned.sin())
                };
                for r in [1.0, 5.0, 20.0] {
                    let a = d.encode(&p, &mirror_of(left, r));
                    let b = d.encode(&p, &mirror_of(-left, r));
                    // THEN each is the other's mirror
                    assert_eq!(d.mirror_digit(a), b, "{d:?} {left} {r}");
                    assert_eq!(d.mirror_digit(b), a);
                }
            }
        }
    }

    #[test]
    fn designs_validate_with_field_names() {
        let p = Path::new("goal.toml");
        assert!(GoalStateDesign::default().validate(p, "goal.state").is_ok());
        let bad = GoalStateDesign {
            sectors: 0,
            distance_bins_m: vec![3.0],
        };
        assert!(bad
            .validate(p, "goal.state")
            .unwrap_err()
            .to_string()
            .contains("goal.state.sectors"));
        let bad = GoalStateDesign {
            sectors: 8,
            distance_bins_m: vec![3.0, 2.0],
        };
        let m = bad.validate(p, "goal.state").unwrap_err().to_string();
        assert!(
            m.contains("distance_bins_m[1]") && m.contains("increasing"),
            "{m}"
        );
    }
}
