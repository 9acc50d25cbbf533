//! A [`DesignTable`] as a [`Policy`]: scan (as delivered) -> row -> columns best first (greedy,
//! ties in column order) -> next poses, each an [`ActionId`] (the column and its name). Which
//! move is flown is NOT decided here: flight, evaluation, the sweep and training with the shield
//! all hand the proposal to the one decision rule, [`crate::flight::safety::choose`].

use std::collections::HashSet;
use std::sync::{Mutex, OnceLock};

use qavoid_sitl::contract::scan::Scan;

use crate::flight::goal::geo::PointNe;
use crate::flight::policy::action_design::ActionDesign;
use crate::flight::policy::proposal::{ActionId, Candidate, Policy, Proposal};
use crate::flight::policy::table::DesignTable;
use crate::flight::pose::Pose;
use crate::flight::sense::memory::Recall;
use crate::flight::sense::sensor::{reduce, ScanFit, SensorLayout, PROXIMITY_SECTOR_DEG};
use crate::flight::sense::state::{StateDesign, StateEncoder};

/// The proposal of `cols` (best first) from `pose` under `actions` (names from `names`, one
/// per column), with `state_id` as the state the decision log shows.
pub fn proposal_of(
    state_id: u32,
    cols: impl IntoIterator<Item = usize>,
    pose: &Pose,
    actions: &ActionDesign,
    names: &[&'static str],
) -> Proposal {
    Proposal {
        state_id,
        candidates: cols
            .into_iter()
            .map(|col| {
                let (p, yaw) = actions.next_pose(col, pose.pos_ned_m, pose.yaw_rad);
                Candidate {
                    action: ActionId {
                        index: col,
                        name: names[col],
                    },
                    next: Pose {
                        pos_ned_m: p,
                        yaw_rad: yaw,
                    },
                }
            })
            .collect(),
    }
}

/// The decision-log names of a design's columns, in column order.
pub fn action_names(actions: &ActionDesign) -> Vec<&'static str> {
    (0..actions.count())
        .map(|i| interned(actions.name(i)))
        .collect()
}

/// A table's greedy policy.
#[derive(Debug, Clone)]
pub struct DesignPolicy {
    pub table: DesignTable,
    encoder: StateEncoder,
    names: Vec<&'static str>,
    /// A flown scan reduced to the table's sectors (kept between decisions: no allocation).
    reduced: Scan,
    /// Where a goal-conditioned table is flying to (`goal::follow::Seeker::aim` sets it).
    goal: Option<PointNe>,
    /// The previous decision, for a design with memory digits ([`Recall`]).
    recall: Recall,
}

/// Column names as `&'static str` for [`Candidate`]: each distinct name is stored once for
/// the life of the process (a handful of names: a bounded set, not a leak per decision).
pub(crate) fn interned(name: String) -> &'static str {
    static NAMES: OnceLock<Mutex<HashSet<&'static str>>> = OnceLock::new();
    let mut set = NAMES
        .get_or_init(Default::default)
        .lock()
        .unwrap_or_else(|p| p.into_inner());
    if let Some(s) = set.get(name.as_str()) {
        return s;
    }
    let s: &'static str = Box::leak(name.into_boxed_str());
    set.insert(s);
    s
}

impl DesignPolicy {
    pub fn new(table: DesignTable) -> Self {
        let encoder = StateEncoder::new(&table.design().state);
        let names = action_names(&table.design().actions);
        Self {
            table,
            encoder,
            names,
            reduced: Scan::default(),
            goal: None,
            recall: Recall::default(),
        }
    }

    /// The row of a (delivered) scan seen from `pose`: the obstacle state's row with its
    /// memory digits (which remember this decision for the next: call once per decision). A
    /// goal-conditioned table's row adds where the goal lies ([`DesignPolicy::row_at`]).
    pub fn row(&mut self, scan: &Scan, pose: &Pose) -> usize {
        let r = self.encoder.encode(scan);
        self.remember(r, scan, pose)
    }

    /// The obstacle state's row of a scan alone (no memory digits, no goal; remembers nothing).
    pub fn scan_row(&mut self, scan: &Scan) -> usize {
        self.encoder.encode(scan)
    }

    /// A new flight or episode: the memory digits remember nothing of the one before.
    pub fn forget(&mut self) {
        self.recall.forget();
    }

    fn remember(&mut self, obstacle_row: usize, scan: &Scan, pose: &Pose) -> usize {
        let m = &self.table.design().memory;
        if m.is_off() {
            return obstacle_row;
        }
        let digit = self.recall.digit(m, scan, pose);
        m.row(obstacle_row, digit)
    }

    /// Aims a goal-conditioned table (ignored by a goal-free one).
    pub fn set_goal(&mut self, goal: Option<PointNe>) {
        self.goal = goal;
    }

    pub fn goal(&self) -> Option<PointNe> {
        self.goal
    }

    /// The table row of an obstacle row seen from `pose`: the obstacle row itself for a
    /// goal-free design; with the goal's digit (bearing sector, distance bin) for a
    /// goal-conditioned one (digit 0, the goal dead ahead and near, while no goal is set: flight
    /// refuses that before take-off, [`Policy::check_scan`]).
    pub fn row_at(&self, obstacle_row: usize, pose: &Pose) -> usize {
        match &self.table.design().goal {
            None => obstacle_row,
            Some(g) => g.row(obstacle_row, self.goal.map_or(0, |at| g.encode(pose, &at))),
        }
    }

    /// The row of a scan as the vehicle sends it: reduced first to the table's sectors when it
    /// is finer than what the table was trained on ([`SensorLayout::fit`]), else as it is.
    pub fn row_of_flown(&mut self, scan: &Scan, pose: &Pose) -> usize {
        let trained = self.table.design().sensor;
        match SensorLayout::of_scan(scan).map(|flown| trained.fit(flown)) {
            Some(ScanFit::Reduce) => {
                reduce(scan, trained, &mut self.reduced);
                let r = self.encoder.encode(&self.reduced);
                let reduced = std::mem::take(&mut self.reduced);
                let row = self.remember(r, &reduced, pose);
                self.reduced = reduced;
                row
            }
            _ => self.row(scan, pose),
        }
    }

    /// The paper's state (eqs. 4-6) without a goal: the table the project has always flown
    /// on any scan, warned about (not refused) where the scan is coarser than its zones.
    fn is_paper(&self) -> bool {
        let d = self.table.design();
        matches!(d.state, StateDesign::Paper(_)) && d.goal.is_none()
    }

    /// The decision-log names of the table's columns.
    pub fn names(&self) -> &[&'static str] {
        &self.names
    }

    /// The state id the decision log shows for `row`: eq. 6 for the paper design, the row
    /// number for other designs (and every goal-conditioned one or one with memory digits).
    pub fn state_id(&self, row: usize) -> u32 {
        let d = self.table.design();
        if d.goal.is_some() || !d.memory.is_off() {
            return row as u32;
        }
        match &self.table.design().state {
            StateDesign::Paper(_) => crate::flight::sense::perception::State::from_index(row)
                .map_or(row as u32, |s| s.id()),
            _ => row as u32,
        }
    }

    /// The proposal of row `row` from `pose`: `first` (the explorer's pick, in training) if
    /// given, then the other columns best first; without `first`, all columns best first.
    pub fn proposal(&self, row: usize, pose: &Pose, first: Option<usize>) -> Proposal {
        let mut cols = self.table.ranked(row);
        if let Some(i) = first.and_then(|a| cols.iter().position(|c| *c == a)) {
            let c = cols.remove(i);
            cols.insert(0, c);
        }
        proposal_of(
            self.state_id(row),
            cols,
            pose,
            &self.table.design().actions,
            &self.names,
        )
    }
}

impl Policy for DesignPolicy {
    fn propose(&mut self, scan: &Scan, pose: &Pose) -> Proposal {
        let obstacle_row = self.row_of_flown(scan, pose);
        let row = self.row_at(obstacle_row, pose);
        self.proposal(row, pose, None)
    }

    fn check_scan(&self, scan: &Scan) -> Result<(), String> {
        if self.table.design().goal.is_some() && self.goal.is_none() {
            return Err(
                "the table was trained to fly to goals (its state holds where the goal lies): \
                 give --goal N,E, --goal-geo LAT,LON, --waypoints FILE or --mission, or fly a \
                 goal-free table"
                    .into(),
            );
        }
        let trained = self.table.design().sensor;
        match SensorLayout::of_scan(scan) {
            // The paper's table has always flown whatever the vehicle sends; what it loses on
            // a coarse scan is said before arming instead ([`Policy::scan_warning`]).
            _ if self.is_paper() => Ok(()),
            Some(flown) if trained.fit(flown) == ScanFit::Refuse => {
                Err(format!(
                "the table was trained on {} scans ({}) but the vehicle sends {} ({} beams): a \
                 coarser scan, from which the table's inputs cannot be read. Train a table for \
                 this vehicle: `{}`",
                trained.name(),
                trained.describe(),
                flown.describe(),
                scan.beams.len(),
                if self.table.design().goal.is_some() {
                    format!("qavoid train --config configs/goal.toml --sensor {}", flown.name())
                } else {
                    format!(
                        "qavoid train --config configs/long-flight.toml --sensor {}",
                        flown.name()
                    )
                }
            ))
            }
            _ => Ok(()),
        }
    }

    /// The paper's state reads zones 25° wide (eq. 5) from a 1°-beam lidar; a sensor whose
    /// beams lie further apart than the narrowest zone (ArduPilot's 8 DISTANCE_SENSOR sectors,
    /// 45° apart) leaves a zone read from one sector or none, so an obstacle between sectors
    /// is seen late or not at all.
    fn scan_warning(&self, scan: &Scan) -> Option<String> {
        let StateDesign::Paper(p) = &self.table.design().state else {
            return None;
        };
        let zone_deg = p.zone_split_deg.min(p.zone_outer_deg - p.zone_split_deg);
        // ArduPilot's proximity sectors arrive one DISTANCE_SENSOR at a time: before two are
        // heard the spacing cannot be measured, but their orientations are 45° steps.
        let gap_deg = match SensorLayout::of_scan(scan) {
            Some(SensorLayout::DistanceSensor8) => PROXIMITY_SECTOR_DEG,
            _ => beam_spacing_deg(scan)?,
        };
        (gap_deg > zone_deg).then(|| {
            format!(
                "the paper's table reads zones {zone_deg:.0}° wide from a 1°-beam lidar, but the \
                 vehicle's sensor sends beams {gap_deg:.0}° apart ({} heard so far): a zone is \
                 read from one sector or none, so an obstacle between sectors is seen late or \
                 not at all (on \
                 ArduCopter's 8 proximity sectors the paper's table passed a post nearer than \
                 1.2 m in 3 of 8 runs). A table trained for this sensor: `qavoid train \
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
    use crate::flight::policy::actions::Action;
    use crate::flight::policy::qtable::V1Table;
    use crate::flight::safety::{choose, turn_in_place, SafetyRules};
    use crate::offline::train::long_flight::LongFlightConfig;
    use qavoid_sitl::contract::geometry::Vec3;
    use qavoid_sitl::contract::scan::Beam;

    #[test]
    fn the_paper_design_proposes_exactly_the_papers_rule() {
        // GIVEN a version-1 paper table with values, read as the paper design
        let mut old = V1Table::new(crate::flight::policy::qtable::tests::meta());
        for i in 0..144 {
            let s = crate::flight::sense::perception::State::from_index(i).unwrap();
            old.set(s, Action::ALL[(i * 7) % 3], ((i * 13) % 5) as f64);
        }
        let perception = old.meta.config.perception.clone();
        let geometry = old.meta.config.actions.clone();
        let mut d = DesignPolicy::new(DesignTable::from_v1(&old));
        let pose = Pose {
            pos_ned_m: Vec3::new(1.0, 2.0, -2.0),
            yaw_rad: 0.7,
        };
        for k in 0..40 {
            let scan = Scan {
                beams: (0..72)
                    .map(|i| Beam {
                        angle_deg: qavoid_sitl::contract::geometry::wrap_180(2.5 + 5.0 * i as f64),
                        range_m: ((i * 31 + k * 17) % 11 < 3).then_some(1.0 + ((i + k) % 7) as f64),
                    })
                    .collect(),
                max_range_m: 8.0,
            };
            // THEN the state is eq. 6's, the moves are the paper's greedy action first (ties
            // forward first), then by value, with the paper's next poses and names
            let s = crate::flight::sense::perception::state_of(&scan, &perception);
            let p = d.propose(&scan, &pose);
            assert_eq!(p.state_id, s.id(), "scan {k}");
            let row = old.row(s);
            let mut want = Action::ALL;
            want.sort_by(|a, b| {
                row[b.index()]
                    .total_cmp(&row[a.index()])
                    .then(a.index().cmp(&b.index()))
            });
            assert_eq!(want[0], old.greedy(s));
            for (c, a) in p.candidates.iter().zip(want) {
                let (pos, yaw) = a.next_pose(pose.pos_ned_m, pose.yaw_rad, &geometry);
                assert_eq!(c.action, ActionId::from(a), "scan {k}");
                assert_eq!((c.next.pos_ned_m, c.next.yaw_rad), (pos, yaw), "scan {k}");
            }
        }
    }

    #[test]
    fn the_shield_takes_the_first_clear_move_and_turns_when_none_is() {
        let mut config = LongFlightConfig::paper("w.toml");
        config.design.actions.headings_deg = vec![0.0, 90.0, -90.0];
        let p = DesignPolicy::new(crate::offline::fixtures::design_table(config));
        let pose = Pose {
            pos_ned_m: Vec3::new(0.0, 0.0, -2.0),
            yaw_rad: 0.0,
        };
        let proposal = p.proposal(0, &pose, None);
        let beam = |g: f64, r: f64| Beam {
            angle_deg: g,
            range_m: Some(r),
        };
        let shield = SafetyRules {
            shield_distance_m: Some(1.5),
            ..SafetyRules::NONE
        };
        // something 1 m dead ahead: forward is blocked at 1.5 m, +90 (left) is next
        let scan = Scan {
            beams: vec![beam(0.0, 1.0)],
            max_range_m: 8.0,
        };
        let d = choose(&proposal, &scan, &pose, &shield);
        assert_eq!(d.action.map(|a| a.index), Some(1));
        assert_eq!(d.greedy.map(|a| a.index), Some(0));
        assert!(d.shield_override());
        let d = choose(&proposal, &scan, &pose, &SafetyRules::NONE);
        assert_eq!(d.action.map(|a| a.index), Some(0));
        assert!(!d.shield_override());
        // the explorer's pick goes first in training
        let explored = p.proposal(0, &pose, Some(2));
        assert_eq!(explored.candidates[0].action.index, 2);
        assert_eq!(explored.candidates.len(), 3);
        let boxed = Scan {
            beams: vec![beam(0.0, 1.0), beam(90.0, 1.0), beam(-90.0, 1.0)],
            max_range_m: 8.0,
        };
        let d = choose(&proposal, &boxed, &pose, &shield);
        assert_eq!(d.action, None);
        assert_eq!(d.next, turn_in_place(&pose));
        assert_eq!(d.action_name(), "turn_in_place");
    }

    /// The simulator's 360 beams, nothing in range (what the paper design trained on).
    fn open_scan() -> Scan {
        Scan {
            beams: (0..360)
                .map(|i| Beam {
                    angle_deg: qavoid_sitl::contract::geometry::wrap_180(i as f64),
                    range_m: None,
                })
                .collect(),
            max_range_m: 8.0,
        }
    }

    #[test]
    fn a_table_with_memory_reads_the_turn_flown_into_its_row_and_forgets_between_flights() {
        let mut config = LongFlightConfig::paper("w.toml");
        config.design.memory.previous_turn = true;
        let mut p = DesignPolicy::new(crate::offline::fixtures::design_table(config));
        assert_eq!(p.table.states(), 144 * 5);
        let scan = open_scan();
        let at = |n: f64, yaw_deg: f64| Pose {
            pos_ned_m: Vec3::new(n, 0.0, -2.0),
            yaw_rad: yaw_deg.to_radians(),
        };
        // the first decision remembers nothing (straight: digit 2); then a 45° left turn
        // (NED yaw -45°) is digit 3 of the same obstacle row
        let first = p.propose(&scan, &at(0.0, 0.0)).state_id as usize;
        assert_eq!(first % 5, 2);
        let turned = p.propose(&scan, &at(1.0, -45.0)).state_id as usize;
        assert_eq!((turned / 5, turned % 5), (first / 5, 3));
        assert!(p.table.design().describe_row(turned).ends_with("t:L45"));
        // a new flight starts from nothing again
        p.forget();
        assert_eq!(p.propose(&scan, &at(1.5, 90.0)).state_id as usize, first);
    }

    #[test]
    fn a_goal_table_reads_the_goal_into_its_row_and_refuses_to_fly_without_one() {
        use crate::flight::goal::features::GoalStateDesign;
        let mut config = LongFlightConfig::paper("w.toml");
        config.design.goal = Some(GoalStateDesign::default());
        let mut p = DesignPolicy::new(crate::offline::fixtures::design_table(config));
        assert_eq!(p.table.states(), 144 * 24);
        let scan = open_scan();
        let pose = Pose {
            pos_ned_m: Vec3::new(0.0, 0.0, -2.0),
            yaw_rad: 0.0,
        };
        let e = p.check_scan(&scan).unwrap_err();
        assert!(e.contains("--goal") && e.contains("goals"), "{e}");
        // A goal 20 m east of a north-facing vehicle: sector 6 (right), far -> digit 20.
        p.set_goal(Some(PointNe::new(0.0, 20.0)));
        assert!(p.check_scan(&scan).is_ok());
        let obstacle = p.row(&scan, &pose);
        assert_eq!(p.row_at(obstacle, &pose), obstacle * 24 + 20);
        assert_eq!(
            p.propose(&scan, &pose).state_id as usize,
            obstacle * 24 + 20
        );
        assert!(p
            .table
            .design()
            .describe_row(obstacle * 24 + 20)
            .ends_with("g:6/2"));
    }

    #[test]
    fn the_paper_table_warns_about_a_sensor_coarser_than_its_zones_only() {
        let p = DesignPolicy::new(DesignTable::from_v1(&V1Table::new(
            crate::flight::policy::qtable::tests::meta(),
        )));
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
        // THEN the paper's table flies them (as it always has), warned: what is lost, what to train
        assert_eq!(p.check_scan(&scan(&eight)), Ok(()));
        let w = p.scan_warning(&scan(&eight)).expect("a warning");
        assert!(
            w.contains("beams 45° apart") && w.contains("distance_sensor8"),
            "{w}"
        );
        assert!(p.scan_warning(&scan(&eight[..5])).is_some());
        // (also when only one sector has been heard before arming: the pre-flight scan of a
        // loaded machine; its spacing is the sectors' 45°, not unmeasurable)
        let one = p
            .scan_warning(&scan(&eight[3..4]))
            .expect("a warning on one sector");
        assert!(one.contains("beams 45° apart"), "{one}");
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
