//! Designable actions (issue 11): the moves a table's columns stand for, as a config choice.
//!
//! Column order: the headings (turn by `h`, then move `step_m` along the new heading, as the
//! paper's Fig. 1 moves), then the in-place turns, then hold. The default is the paper's
//! `[0, +45, -45]` at 1.0 m, exactly [`crate::flight::policy::actions::Action::ALL`] with the default
//! [`crate::flight::policy::actions::ActionConfig`]. Degrees **left positive** (SPEC "Frames"); NED yaw comes
//! out of [`crate::flight::policy::actions::ned_yaw_delta`], the one conversion.

use std::path::Path;

use qavoid_sitl::contract::config::{Check, ConfigError};
use qavoid_sitl::contract::geometry::{wrap_pi, Vec3};

use crate::flight::policy::actions::ned_yaw_delta;
use crate::flight::policy::actions::{Action, ActionConfig};

/// The most columns a design may have.
pub const MAX_ACTIONS: usize = 16;

/// What the columns of a table move.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ActionDesign {
    /// Headings relative to the current one, degrees, left positive: turn, then fly `step_m`.
    pub headings_deg: Vec<f64>,
    /// Length of a move, metres.
    pub step_m: f64,
    /// In-place turns, degrees left positive (e.g. `[90, -90]`): yaw changes, position held.
    pub turns_in_place_deg: Vec<f64>,
    /// A column that holds the pose.
    pub hold: bool,
}

impl Default for ActionDesign {
    fn default() -> Self {
        let a = ActionConfig::default();
        Self {
            headings_deg: vec![0.0, a.turn_deg, -a.turn_deg],
            step_m: a.step_m,
            turns_in_place_deg: Vec::new(),
            hold: false,
        }
    }
}

/// One column.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Move {
    /// Turn by this (left positive), then fly the step.
    Heading(f64),
    /// Turn by this in place.
    Turn(f64),
    Hold,
}

impl ActionDesign {
    /// The paper's three moves with another geometry (L, turn).
    pub fn paper(a: &ActionConfig) -> Self {
        Self {
            headings_deg: vec![0.0, a.turn_deg, -a.turn_deg],
            step_m: a.step_m,
            ..Self::default()
        }
    }

    /// The paper's geometry (L, turn) if these are the paper's three moves (forward, then a
    /// turn left and the same turn right, nothing else); `None` for any other design.
    pub fn paper_geometry(&self) -> Option<ActionConfig> {
        let h = &self.headings_deg;
        let paper = h.len() == 3 && h[0] == 0.0 && h[1] > 0.0 && h[2] == -h[1];
        (paper && self.turns_in_place_deg.is_empty() && !self.hold).then(|| ActionConfig {
            step_m: self.step_m,
            turn_deg: h[1],
        })
    }

    /// The columns, in order.
    pub fn moves(&self) -> Vec<Move> {
        let mut m: Vec<Move> = self
            .headings_deg
            .iter()
            .map(|&h| Move::Heading(h))
            .collect();
        m.extend(self.turns_in_place_deg.iter().map(|&t| Move::Turn(t)));
        if self.hold {
            m.push(Move::Hold);
        }
        m
    }

    /// The column a left-right mirror image of column `i` flies (the heading or turn the
    /// other way; hold is hold), `None` when the design has no such column
    /// ([`crate::flight::policy::spec::Design::mirror_check`]).
    pub fn mirror_column(&self, i: usize) -> Option<usize> {
        let same = |a: f64, b: f64| (a + b).abs() < 1e-9;
        match *self.moves().get(i)? {
            Move::Heading(h) => self.headings_deg.iter().position(|&g| same(g, h)),
            Move::Turn(t) => self
                .turns_in_place_deg
                .iter()
                .position(|&g| same(g, t))
                .map(|k| self.headings_deg.len() + k),
            Move::Hold => Some(i),
        }
    }

    /// Number of columns.
    pub fn count(&self) -> usize {
        self.headings_deg.len() + self.turns_in_place_deg.len() + self.hold as usize
    }

    /// The column flying straight ahead, if there is one (the `forward` baseline).
    pub fn forward(&self) -> Option<usize> {
        self.headings_deg.iter().position(|&h| h == 0.0)
    }

    /// Checks every field; `prefix` is the table holding the design (`actions`).
    pub fn validate(&self, path: &Path, prefix: &str) -> Result<(), ConfigError> {
        let c = Check::new(path);
        c.range(&format!("{prefix}.step_m"), self.step_m, 0.01, 100.0)?;
        c.int_range(
            &format!("{prefix}.headings_deg"),
            self.headings_deg.len() as u64,
            1,
            MAX_ACTIONS as u64,
        )?;
        for (i, &h) in self.headings_deg.iter().enumerate() {
            c.range(&format!("{prefix}.headings_deg[{i}]"), h, -180.0, 180.0)?;
        }
        for (i, &t) in self.turns_in_place_deg.iter().enumerate() {
            c.range(
                &format!("{prefix}.turns_in_place_deg[{i}]"),
                t,
                -180.0,
                180.0,
            )?;
            c.require(
                t != 0.0,
                &format!("{prefix}.turns_in_place_deg[{i}]"),
                t,
                "a turn of 0° is a hold: use hold = true",
            )?;
        }
        c.require(
            self.count() <= MAX_ACTIONS,
            &format!("{prefix}.turns_in_place_deg"),
            self.count() as f64,
            &format!("at most {MAX_ACTIONS} actions in all"),
        )?;
        let mut seen: Vec<f64> = Vec::new();
        for (i, &h) in self.headings_deg.iter().enumerate() {
            c.require(
                !seen.contains(&h),
                &format!("{prefix}.headings_deg[{i}]"),
                h,
                "appears twice: each heading is one column",
            )?;
            seen.push(h);
        }
        Ok(())
    }

    /// The next pose of column `i` from `(pos_ned, yaw_rad)` (NED yaw): turn, then (for a
    /// heading) move `step_m` along the new heading; altitude held. Columns out of range hold.
    pub fn next_pose(&self, i: usize, pos_ned: Vec3, yaw_rad: f64) -> (Vec3, f64) {
        match self.moves().get(i).copied().unwrap_or(Move::Hold) {
            // One geometry for every heading: the paper's next pose, with the turn set to |h|.
            Move::Heading(h) => {
                let a = match h {
                    h if h > 0.0 => Action::Left,
                    h if h < 0.0 => Action::Right,
                    _ => Action::Forward,
                };
                let cfg = ActionConfig {
                    step_m: self.step_m,
                    turn_deg: h.abs(),
                };
                a.next_pose(pos_ned, yaw_rad, &cfg)
            }
            Move::Turn(t) => (pos_ned, wrap_pi(yaw_rad + ned_yaw_delta(t.to_radians()))),
            Move::Hold => (pos_ned, yaw_rad),
        }
    }

    /// What the paper's reward (eqs. 7, 9, 10) calls column `i`: straight ahead (and hold) is
    /// `forward`, a turn to the left (positive) `left`, to the right `right`.
    pub fn reward_class(&self, i: usize) -> Action {
        match self.moves().get(i).copied().unwrap_or(Move::Hold) {
            Move::Heading(a) | Move::Turn(a) if a > 0.0 => Action::Left,
            Move::Heading(a) | Move::Turn(a) if a < 0.0 => Action::Right,
            _ => Action::Forward,
        }
    }

    /// A column's name for files and logs: the paper's `forward`, `left`, `right` for its
    /// three moves, else `h+45`, `h-90`, `turn+90`, `hold`.
    pub fn name(&self, i: usize) -> String {
        let h = &self.headings_deg;
        let paper = h.len() == 3 && h[0] == 0.0 && h[1] > 0.0 && h[2] == -h[1];
        match self.moves().get(i).copied() {
            Some(Move::Heading(0.0)) => "forward".into(),
            Some(Move::Heading(h)) if paper => (if h > 0.0 { "left" } else { "right" }).into(),
            Some(Move::Heading(h)) => format!("h{h:+}"),
            Some(Move::Turn(t)) => format!("turn{t:+}"),
            Some(Move::Hold) => "hold".into(),
            None => format!("column {i}?"),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mirror_columns_turn_the_other_way() {
        let d = ActionDesign {
            headings_deg: vec![0.0, 45.0, -45.0, 90.0, -90.0],
            turns_in_place_deg: vec![-30.0, 30.0],
            hold: true,
            ..ActionDesign::default()
        };
        let m: Vec<_> = (0..d.count()).map(|i| d.mirror_column(i)).collect();
        assert_eq!(m, [0, 2, 1, 4, 3, 6, 5, 7].map(Some));
        assert_eq!(d.mirror_column(8), None);
        let lopsided = ActionDesign {
            headings_deg: vec![0.0, 30.0],
            ..ActionDesign::default()
        };
        assert_eq!(lopsided.mirror_column(1), None);
    }

    #[test]
    fn the_default_moves_exactly_as_the_papers_three_actions() {
        let d = ActionDesign::default();
        let cfg = ActionConfig::default();
        let p = Vec3::new(1.0, -2.0, -2.0);
        for a in Action::ALL {
            for yaw in [0.0, 1.0, -2.5] {
                assert_eq!(d.next_pose(a.index(), p, yaw), a.next_pose(p, yaw, &cfg));
            }
            assert_eq!(d.reward_class(a.index()), a);
        }
        assert_eq!(d.forward(), Some(0));
        assert_eq!(
            (d.name(0).as_str(), d.name(1).as_str()),
            ("forward", "left")
        );
    }

    #[test]
    fn turns_and_hold_keep_the_position() {
        let d = ActionDesign {
            headings_deg: vec![0.0, 90.0, -90.0],
            step_m: 2.0,
            turns_in_place_deg: vec![90.0],
            hold: true,
        };
        assert_eq!(d.count(), 5);
        let p = Vec3::new(0.0, 0.0, -2.0);
        // heading north, +90 (left) ends west: east = -2
        let (q, _) = d.next_pose(1, p, 0.0);
        assert!((q.y + 2.0).abs() < 1e-12 && q.x.abs() < 1e-12, "{q:?}");
        let (q, yaw) = d.next_pose(3, p, 0.0);
        assert_eq!(q, p);
        assert!((yaw + std::f64::consts::FRAC_PI_2).abs() < 1e-12);
        assert_eq!(d.next_pose(4, p, 0.3), (p, 0.3));
        assert_eq!(d.reward_class(3), Action::Left);
        assert_eq!(d.reward_class(2), Action::Right);
        assert_eq!(d.name(3), "turn+90");
    }

    #[test]
    fn bad_action_designs_name_the_field() {
        let p = Path::new("lf.toml");
        for (d, field) in [
            (
                ActionDesign {
                    headings_deg: vec![],
                    ..ActionDesign::default()
                },
                "actions.headings_deg",
            ),
            (
                ActionDesign {
                    headings_deg: vec![0.0, 0.0],
                    ..ActionDesign::default()
                },
                "actions.headings_deg[1]",
            ),
            (
                ActionDesign {
                    step_m: 0.0,
                    ..ActionDesign::default()
                },
                "actions.step_m",
            ),
            (
                ActionDesign {
                    turns_in_place_deg: vec![0.0],
                    ..ActionDesign::default()
                },
                "actions.turns_in_place_deg[0]",
            ),
        ] {
            let e = d.validate(p, "actions").unwrap_err().to_string();
            assert!(e.contains(field), "{field}: {e}");
        }
    }
}
