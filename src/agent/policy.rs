//! The policy step of the data flow (scan -> state -> **policy** -> safety -> setpoint): the
//! [`Policy`] trait flight and evaluation decide through, its answer ([`Proposal`]: moves best
//! first, each a [`Candidate`]) and the Q-table as a policy ([`QPolicy`]). Perception and
//! action geometry come from the table's own training config (the SAME perception as
//! training, whatever `configs/paper.toml` says today). Which candidate is flown is the safety
//! rule's choice (`safety::choose`), not the policy's.

use std::path::Path;

use qavoid_sitl::contract::scan::Scan;

use crate::agent::actions::{Action, ActionConfig};
use crate::agent::qtable::{QTable, QTableError};
use crate::config::{PaperConfig, PerceptionConfig};
use crate::perception::state_of;
use crate::pose::Pose;

/// Which action a candidate is: its column in the policy's table and its name in the decision
/// log. The paper's three actions are columns 0..3 with their own names ([`From<Action>`]); a
/// design of the study (`crate::design`) has its own columns and names, and flies through the
/// same decision rule.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct ActionId {
    /// The column of the table (for the paper: [`Action::index`]).
    pub index: usize,
    /// The name the decision log writes.
    pub name: &'static str,
}

impl From<Action> for ActionId {
    fn from(a: Action) -> Self {
        ActionId {
            index: a.index(),
            name: a.name(),
        }
    }
}

impl ActionId {
    /// The paper's action of this column, if it is one of the paper's (by index and name).
    pub fn paper(self) -> Option<Action> {
        Action::from_index(self.index).filter(|a| a.name() == self.name)
    }
}

/// One move the policy proposes: an action and the pose it leads to.
#[derive(Debug, Clone, PartialEq)]
pub struct Candidate {
    pub action: ActionId,
    pub next: Pose,
}

/// The policy's answer for one decision: the state it saw and its moves, best first.
#[derive(Debug, Clone, PartialEq)]
pub struct Proposal {
    /// eq. 6 state_id.
    pub state_id: u32,
    /// Best first; the mission takes the first one the shield and the fence allow.
    pub candidates: Vec<Candidate>,
}

/// What a policy with somewhere to go (`crate::goal::follow`) tells the mission before a
/// decision: lines for the ground station, and whether the flight is over. The paper's
/// goal-free policy has nothing to say and never ends a flight ([`Policy::report`]'s default).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct PolicyReport {
    /// Progress worth telling the ground station (STATUSTEXT) and the log.
    pub messages: Vec<String>,
    /// The flight is over: why, and whether to land (`false`: hold).
    pub end: Option<PolicyEnd>,
}

/// See [`PolicyReport::end`].
#[derive(Debug, Clone, PartialEq)]
pub struct PolicyEnd {
    pub reason: String,
    pub land: bool,
}

/// Decides a move from a scan and a pose (the Q-table, in flight).
pub trait Policy {
    fn propose(&mut self, scan: &Scan, pose: &Pose) -> Proposal;

    /// Whether this policy can read scans like `scan` (the sensor layout the vehicle sends),
    /// asked before take-off; `Err` says why not and what to do. Default: any scan.
    fn check_scan(&self, _scan: &Scan) -> Result<(), String> {
        Ok(())
    }

    /// What this policy loses reading scans like `scan` although it can ([`Policy::check_scan`]
    /// passed), said before arming; `None`: nothing. Default: nothing.
    fn scan_warning(&self, _scan: &Scan) -> Option<String> {
        None
    }

    /// Called by the mission at each decision point, before [`Policy::propose`], with the time
    /// (the mission's clock, seconds): a goal-following policy reports arrivals and ends the
    /// flight at the last waypoint or when the goal stays unreachable. Default: nothing.
    fn report(&mut self, _pose: &Pose, _now_s: f64) -> PolicyReport {
        PolicyReport::default()
    }
}

/// The greedy Q-policy (forward first on ties), with the other actions as fallbacks in
/// order of value for the shield and the geofence.
#[derive(Debug, Clone)]
pub struct QPolicy {
    pub table: QTable,
    perception: PerceptionConfig,
    actions: ActionConfig,
}

impl QPolicy {
    pub fn new(table: QTable) -> Self {
        let perception = table.meta.config.perception.clone();
        let actions = table.meta.config.actions.clone();
        Self {
            table,
            perception,
            actions,
        }
    }

    pub fn load(path: &Path) -> Result<Self, QTableError> {
        Ok(Self::new(QTable::load(path)?))
    }

    /// The training config the table carries.
    pub fn config(&self) -> &PaperConfig {
        &self.table.meta.config
    }

    /// Actions best first: the greedy one (forward first on ties), then by value.
    pub fn ranked(row: &[f64; 3]) -> [Action; 3] {
        let greedy_first = |a: &Action, b: &Action| {
            row[b.index()]
                .total_cmp(&row[a.index()])
                .then(a.index().cmp(&b.index()))
        };
        let mut all = Action::ALL;
        all.sort_by(greedy_first);
        all
    }
}

impl Policy for QPolicy {
    fn propose(&mut self, scan: &Scan, pose: &Pose) -> Proposal {
        let s = state_of(scan, &self.perception);
        let ranked = Self::ranked(self.table.row(s));
        debug_assert_eq!(ranked[0], self.table.greedy(s));
        Proposal {
            state_id: s.id(),
            candidates: ranked
                .iter()
                .map(|a| {
                    let (pos, yaw) = a.next_pose(pose.pos_ned_m, pose.yaw_rad, &self.actions);
                    Candidate {
                        action: (*a).into(),
                        next: Pose {
                            pos_ned_m: pos,
                            yaw_rad: yaw,
                        },
                    }
                })
                .collect(),
        }
    }

    /// The paper's state reads zones 25° wide (Eq. 5) from a 1°-beam lidar; a sensor whose
    /// beams lie further apart than the narrowest zone (ArduPilot's 8
    /// DISTANCE_SENSOR sectors, 45° apart) leaves a zone read from one sector or none, so an
    /// obstacle between sectors is seen late or not at all.
    fn scan_warning(&self, scan: &Scan) -> Option<String> {
        let p = &self.perception;
        let zone_deg = p.zone_split_deg.min(p.zone_outer_deg - p.zone_split_deg);
        let gap_deg = beam_spacing_deg(scan)?;
        (gap_deg > zone_deg).then(|| {
            format!(
                "the paper's table reads zones {zone_deg:.0}° wide from a 1°-beam lidar, but the \
                 vehicle sends {} beams {gap_deg:.0}° apart: a zone is read from one \
                 sector or none, so an obstacle between sectors is seen late or not at all (on \
                 ArduCopter's 8 proximity sectors the paper's table passed a post nearer than \
                 1.2 m in 3 of 8 runs). A table trained for this sensor: `qavoid train-design \
                 --config configs/long-flight.toml --sensor distance_sensor8`",
                scan.beams.len()
            )
        })
    }
}

/// The sensor's resolution: the narrowest angle between neighbouring beams of `scan` round the
/// circle, degrees (a sector not heard yet only widens the other gaps); `None`: fewer than two
/// beams.
fn beam_spacing_deg(scan: &Scan) -> Option<f64> {
    let mut a: Vec<f64> = scan
        .beams
        .iter()
        .map(|b| b.angle_deg.rem_euclid(360.0))
        .collect();
    if a.len() < 2 {
        return None;
    }
    a.sort_by(f64::total_cmp);
    let wrap = a[0] + 360.0 - a[a.len() - 1];
    Some(a.windows(2).map(|w| w[1] - w[0]).fold(wrap, f64::min))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ranking_is_greedy_first_and_forward_first_on_ties() {
        use Action::*;
        assert_eq!(QPolicy::ranked(&[0.0, 0.0, 0.0]), [Forward, Left, Right]);
        assert_eq!(QPolicy::ranked(&[0.1, 0.5, 0.5]), [Left, Right, Forward]);
        assert_eq!(QPolicy::ranked(&[-1.0, -2.0, 3.0]), [Right, Forward, Left]);
    }

    #[test]
    fn the_paper_table_warns_about_a_sensor_coarser_than_its_zones_only() {
        use qavoid_sitl::contract::scan::Beam;
        let p = QPolicy::new(QTable::new(crate::agent::qtable::tests::meta()));
        let scan = |angles: &[f64]| Scan {
            beams: angles
                .iter()
                .map(|&angle_deg| Beam {
                    angle_deg,
                    range_m: Some(4.0),
                })
                .collect(),
            max_range_m: 8.0,
        };
        // GIVEN ArduPilot's 8 proximity sectors (45° apart), some not heard yet
        let eight: Vec<f64> = (0..8).map(|k| 45.0 * k as f64 - 135.0).collect();
        // THEN a warning says what is lost and what to train
        let w = p.scan_warning(&scan(&eight)).expect("a warning");
        assert!(
            w.contains("8 beams 45° apart") && w.contains("distance_sensor8"),
            "{w}"
        );
        assert!(p.scan_warning(&scan(&eight[..5])).is_some());
        // AND 72 OBSTACLE_DISTANCE sectors, even with gaps of unknown sectors, or 360 beams:
        // nothing
        let seventy_two: Vec<f64> = (0..72).map(|k| 2.5 + 5.0 * k as f64 - 180.0).collect();
        assert_eq!(p.scan_warning(&scan(&seventy_two)), None);
        let gappy: Vec<f64> = seventy_two
            .iter()
            .copied()
            .step_by(9)
            .chain([7.5])
            .collect();
        assert_eq!(p.scan_warning(&scan(&gappy[..])), None, "{gappy:?}");
        let all: Vec<f64> = (0..360).map(|k| k as f64 - 179.0).collect();
        assert_eq!(p.scan_warning(&scan(&all)), None);
    }
}
