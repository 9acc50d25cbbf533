//! What the monitor page is sent: a [`Scene`] once per connection (the world's obstacles when
//! known, the geofence, goals, the perception geometry) and a [`Frame`] at 10 Hz or more (the
//! pose, the lidar returns, the state they give and its Q-values, the last decision, mode,
//! link health, lidar age, the sense-to-act histogram, events). JSON, serde.
//!
//! The flying side publishes a [`Sample`] (`crate::flight::feed::sample`): plain data it already holds,
//! copied in microseconds. Turning it into a frame (perception's decode, the Q-row, the
//! histogram, JSON) is the monitor thread's work here, off the sense-to-act path.
//!
//! Pure: no I/O, no clock, no tokio.

use qavoid_sitl::contract::scan::Scan;
use qavoid_sitl::world::{Obstacle, Rect, World};

use crate::config::PerceptionConfig;
use crate::flight::feed::sample::{EventView, Sample};
use crate::flight::mission::MissionStats;
use crate::flight::policy::actions::Action;
use crate::flight::policy::design_policy::DesignPolicy;
use crate::flight::policy::table::DesignTable;
use crate::flight::pose::Pose;
use crate::flight::safety::Fence;
use crate::flight::sense::perception::{state_of, State};
use crate::flight::sense::state::StateDesign;
use crate::flight::summary::LatencyHistogram;

/// Where the frames come from (the page says it).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Source {
    /// The companion flying (`qavoid fly`, `qavoid demo`).
    Fly,
    /// The simulator's truth (`qavoid sitl`): no Q-values, the real world and vehicle.
    Sitl,
    /// A tlog played back (`qavoid replay`).
    Replay,
}

/// Sent once per connection (and again if it changes).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Scene {
    pub source: Source,
    /// The world, when it is known (the SITL, `--world`, the demo).
    pub world: Option<WorldView>,
    pub fence: Option<Fence>,
    /// Goals / waypoints (north, east), metres: none yet, a field for the mission to come.
    pub goals_ne_m: Vec<[f64; 2]>,
    /// The paper's zones and bins the state is read with (`None`: the table reads its state
    /// another way, a design of `crate::flight::policy::spec`; the page then draws no zones).
    pub perception: Option<PerceptionConfig>,
    /// The Q-table's columns, in order (the paper's three, or a design table's own).
    pub actions: Vec<&'static str>,
    /// The shield's threshold, metres (`None`: shield off or not known).
    pub shield_distance_m: Option<f64>,
    /// A line under the title: the file replayed, the address flown over.
    pub title: String,
}

/// The part of a world the map draws.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct WorldView {
    pub name: String,
    pub bounds: Rect,
    pub obstacles: Vec<Obstacle>,
}

impl WorldView {
    pub fn of(w: &World) -> Self {
        Self {
            name: w.name.clone(),
            bounds: w.bounds,
            obstacles: w.obstacles.clone(),
        }
    }
}

impl Scene {
    pub fn new(source: Source, title: impl Into<String>) -> Self {
        Self {
            source,
            world: None,
            fence: None,
            goals_ne_m: Vec::new(),
            perception: Some(PerceptionConfig::default()),
            actions: Action::ALL.map(Action::name).to_vec(),
            shield_distance_m: None,
            title: title.into(),
        }
    }
}

/// A pose for the page: north, east, down, metres; heading, degrees clockwise from north.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct PoseView {
    pub n_m: f64,
    pub e_m: f64,
    pub d_m: f64,
    pub yaw_deg: f64,
}

/// The state a scan gives: the id the decision log shows (eq. 6 for the paper's states, the
/// row for a design's) and, for the paper's states, the digits.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct StateView {
    pub id: u32,
    /// x1..x4 (eqs. 4-5); `None` for a design whose state is not the paper's.
    pub x: Option<[u8; 4]>,
}

/// The latest decision.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct DecisionView {
    pub n: u32,
    pub t_s: f64,
    pub state_id: u32,
    /// What the table chose.
    pub greedy: &'static str,
    /// What was flown.
    pub action: &'static str,
    /// The shield (or the fence) overrode the table: `action` differs from `greedy`.
    pub shield_override: bool,
    pub fence_override: bool,
    pub next: PoseView,
}

/// Link health.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct LinkView {
    pub heartbeat_age_s: Option<f64>,
    /// No HEARTBEAT for [`crate::flight::mission::HEARTBEAT_LOST_TIMEOUT_S`].
    pub lost: bool,
    pub ignored_foreign: u64,
    pub lidar_rejected: u64,
}

/// The sense-to-act times so far, for the page's histogram.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct LatencyView {
    pub count: u64,
    pub p50_us: Option<f64>,
    pub p99_us: Option<f64>,
    pub max_us: Option<f64>,
    /// Non-empty bins: `[lower_us, upper_us, count]`.
    pub bins: Vec<(f64, f64, u64)>,
}

impl LatencyView {
    pub fn of(h: &LatencyHistogram) -> Self {
        Self {
            count: h.count,
            p50_us: h.quantile_us(0.5),
            p99_us: h.quantile_us(0.99),
            max_us: h.max_us,
            bins: h.bins(),
        }
    }
}

/// One update of the page.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Frame {
    /// 1, 2, ... (gaps: frames this client skipped).
    pub seq: u64,
    pub t_s: f64,
    pub pose: Option<PoseView>,
    /// The returns of the current scan: `[angle_deg (left positive), range_m]`, centimetres.
    pub returns: Vec<[f64; 2]>,
    pub beams: usize,
    pub max_range_m: f64,
    pub state: Option<StateView>,
    /// Q-values of the current state, in [`Scene::actions`] order (`None`: no table).
    pub q: Option<Vec<f64>>,
    /// What the table would choose in the current state.
    pub greedy_now: Option<&'static str>,
    pub decision: Option<DecisionView>,
    pub mode: String,
    pub armed: bool,
    pub phase: String,
    pub link: LinkView,
    pub lidar_age_s: Option<f64>,
    pub stats: Option<MissionStats>,
    /// The sense-to-act histogram so far. Live frames carry it; the history's frames do not
    /// (it is cumulative: one per frame would make the history grow with the histogram).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub latency: Option<LatencyView>,
    pub events: Vec<EventView>,
}

fn pose_view(p: &Pose) -> PoseView {
    PoseView {
        n_m: round_to(p.pos_ned_m.x, 1e3),
        e_m: round_to(p.pos_ned_m.y, 1e3),
        d_m: round_to(p.pos_ned_m.z, 1e3),
        yaw_deg: round_to(p.yaw_rad.to_degrees(), 10.0),
    }
}

/// Rounds to `1/per` (short JSON: centimetres print as `2.35`, not `2.3499999046325684`).
fn round_to(v: f64, per: f64) -> f64 {
    (v * per).round() / per
}

/// Turns samples into frames: the state and the Q-row (with a table: a paper table or a
/// design table, both read as a [`DesignTable`]), and the sense-to-act histogram over
/// everything seen.
#[derive(Debug, Clone)]
pub struct Decoder {
    /// The paper's perception, when the state is the paper's (also without a table).
    perception: Option<PerceptionConfig>,
    policy: Option<DesignPolicy>,
    latency: LatencyHistogram,
    seq: u64,
}

impl Decoder {
    /// With a table, frames carry the state's Q-values and the state is read the table's own
    /// way (the one it was trained and is flown with); without one, the paper's way.
    pub fn new(table: Option<DesignTable>) -> Self {
        let perception = match table.as_ref().map(|t| &t.design().state) {
            None => Some(PerceptionConfig::default()),
            Some(StateDesign::Paper(pc)) => Some(pc.clone()),
            Some(_) => None,
        };
        Self {
            perception,
            policy: table.map(DesignPolicy::new),
            latency: LatencyHistogram::default(),
            seq: 0,
        }
    }

    /// The paper's zones and bins the state is read with (`None`: a design's own state).
    pub fn perception(&self) -> Option<&PerceptionConfig> {
        self.perception.as_ref()
    }

    /// The table's columns in order (the paper's three without a table).
    pub fn actions(&self) -> Vec<&'static str> {
        match &self.policy {
            Some(p) => p.names().to_vec(),
            None => Action::ALL.map(Action::name).to_vec(),
        }
    }

    /// The state of `scan` and, with a table, its Q-row and greedy column's name. A
    /// goal-conditioned row also needs where the goal lies, and a row with memory digits the
    /// decision before, which the scan does not tell: its row is the latest decision's (`decided_row`, the state id the decision logged).
    fn read(
        &mut self,
        scan: &Scan,
        decided_row: Option<u32>,
    ) -> (StateView, Option<(Vec<f64>, &'static str)>) {
        let Some(p) = self.policy.as_mut() else {
            let st = state_of(scan, &self.perception.clone().unwrap_or_default());
            return (
                StateView {
                    id: st.id(),
                    x: Some([st.x1, st.x2, st.x3, st.x4]),
                },
                None,
            );
        };
        let mut row = p.scan_row(scan);
        let d = p.table.design();
        if d.goal.is_some() || !d.memory.is_off() {
            match decided_row
                .map(|r| r as usize)
                .filter(|r| *r < p.table.states())
            {
                Some(r) => row = r,
                // No decision yet: the obstacle row is shown, no values (not another goal's).
                None => {
                    return (
                        StateView {
                            id: row as u32,
                            x: None,
                        },
                        None,
                    )
                }
            }
        }
        let digits = self
            .perception
            .as_ref()
            .and_then(|_| State::from_index(row))
            .map(|st| [st.x1, st.x2, st.x3, st.x4]);
        let q = p.table.row(row).iter().map(|v| round_to(*v, 1e4)).collect();
        let greedy = p
            .table
            .ranked(row)
            .first()
            .map_or("none", |c| p.names()[*c]);
        (
            StateView {
                id: p.state_id(row),
                x: digits,
            },
            Some((q, greedy)),
        )
    }

    pub fn frame(&mut self, s: Sample) -> Frame {
        for us in &s.sense_to_act_us {
            self.latency.record(*us);
        }
        self.seq += 1;
        let decided = s.decision.as_ref().map(|d| d.state_id);
        let read = (!s.scan.beams.is_empty()).then(|| self.read(&s.scan, decided));
        let (state, q, greedy_now) = match read {
            Some((st, Some((q, g)))) => (Some(st), Some(q), Some(g)),
            Some((st, None)) => (Some(st), None, None),
            None => (None, None, None),
        };
        Frame {
            seq: self.seq,
            t_s: round_to(s.t_s, 1e3),
            pose: s.pose.as_ref().map(pose_view),
            returns: s
                .scan
                .beams
                .iter()
                .filter_map(|b| {
                    b.range_m
                        .filter(|r| r.is_finite())
                        .map(|r| [round_to(b.angle_deg, 10.0), round_to(r, 100.0)])
                })
                .collect(),
            beams: s.scan.beams.len(),
            max_range_m: s.scan.max_range_m,
            state,
            q,
            greedy_now,
            decision: s.decision.as_ref().map(|d| DecisionView {
                n: d.decision,
                t_s: round_to(d.t_s, 1e3),
                state_id: d.state_id,
                greedy: d.greedy_action,
                action: d.action,
                shield_override: d.shield_override,
                fence_override: d.fence_override,
                next: pose_view(&d.next),
            }),
            mode: s.mode,
            armed: s.armed,
            phase: s.phase,
            link: LinkView {
                heartbeat_age_s: s.heartbeat_age_s.map(|a| round_to(a, 1e3)),
                lost: s
                    .heartbeat_age_s
                    .is_none_or(|a| a > crate::flight::mission::HEARTBEAT_LOST_TIMEOUT_S),
                ignored_foreign: s.ignored_foreign,
                lidar_rejected: s.lidar_rejected,
            },
            lidar_age_s: s.lidar_age_s.map(|a| round_to(a, 1e3)),
            stats: s.stats,
            latency: Some(LatencyView::of(&self.latency)),
            events: s.events,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use qavoid_sitl::contract::geometry::Vec3;
    use qavoid_sitl::contract::scan::Beam;

    fn scan_with_return_ahead(range_m: f64) -> Scan {
        Scan {
            beams: (0..72)
                .map(|i| Beam {
                    angle_deg: qavoid_sitl::contract::geometry::wrap_180(i as f64 * 5.0),
                    range_m: (i == 0).then_some(range_m),
                })
                .collect(),
            max_range_m: 8.0,
        }
    }

    #[test]
    fn a_frame_encodes_the_pose_returns_state_and_q_row() {
        // GIVEN a table whose row for "near ahead" prefers left, and a sample with a return
        // 1.0 m dead ahead
        let mut table = crate::flight::policy::qtable::V1Table::new(
            crate::flight::policy::qtable::tests::meta(),
        );
        let scan = scan_with_return_ahead(1.0);
        let st = state_of(&scan, &table.meta.config.perception);
        table.set(st, Action::Left, 0.75);
        let mut d = Decoder::new(Some(DesignTable::from_v1(&table)));
        let sample = Sample {
            t_s: 12.3456,
            pose: Some(Pose {
                pos_ned_m: Vec3::new(1.23456, -2.0, -2.0),
                yaw_rad: std::f64::consts::FRAC_PI_2,
            }),
            scan,
            lidar_age_s: Some(0.05),
            heartbeat_age_s: Some(0.2),
            mode: "OFFBOARD".into(),
            armed: true,
            phase: "avoid".into(),
            sense_to_act_us: vec![40.0, 60.0],
            ..Sample::default()
        };
        // WHEN it is decoded and encoded
        let f = d.frame(sample);
        let v: serde_json::Value = serde_json::to_value(&f).unwrap();
        // THEN the JSON carries what the page draws, rounded, with units in the names
        assert_eq!(v["seq"], 1);
        assert_eq!(v["t_s"], 12.346);
        assert_eq!(v["pose"]["n_m"], 1.235);
        assert_eq!(v["pose"]["yaw_deg"], 90.0);
        assert_eq!(v["returns"], serde_json::json!([[0.0, 1.0]]));
        assert_eq!(v["beams"], 72);
        // x1 = x2 = 0 (nearest < 3 m both sides: the 0° beam is in both), zones h1 and h3
        assert_eq!(v["state"]["x"], serde_json::json!([0, 0, 0, 0]));
        assert_eq!(v["state"]["id"], st.id());
        assert_eq!(v["q"], serde_json::json!([0.0, 0.75, 0.0]));
        assert_eq!(v["greedy_now"], "left");
        assert_eq!(v["link"]["lost"], false);
        assert_eq!(v["latency"]["count"], 2);
        assert_eq!(v["latency"]["max_us"], 60.0);
        // AND the next frame counts on
        assert_eq!(d.frame(Sample::default()).seq, 2);
    }

    #[test]
    fn a_design_table_gives_its_own_columns_its_row_and_no_paper_digits() {
        // GIVEN a design table: 4 sectors x 2 bins, five headings, a value in one column
        use crate::flight::sense::state::SectorState;
        use crate::offline::train::long_flight::LongFlightConfig;
        let mut config = LongFlightConfig::paper("w.toml");
        config.design.state = StateDesign::Sectors(SectorState {
            fov_deg: 180.0,
            zones: 4,
            bins_m: vec![2.0, 5.0],
            rear: false,
            nearest_side: false,
            nearest_bearing: 0,
            near_bins_m: vec![],
        });
        config.design.actions.headings_deg = vec![0.0, 45.0, -45.0, 90.0, -90.0];
        let mut table = crate::offline::fixtures::design_table(config);
        let scan = scan_with_return_ahead(1.0);
        let mut policy = DesignPolicy::new(table.clone());
        let row = policy.scan_row(&scan);
        table.set(row, 3, 0.5);
        let names = policy.names().to_vec();
        // WHEN a sample with that scan is decoded
        let mut d = Decoder::new(Some(table));
        let f = d.frame(Sample {
            scan,
            ..Sample::default()
        });
        // THEN the frame carries the table's five values, its choice by name, the row as the
        // state and no paper digits; the scene gets the five names and no paper zones
        assert_eq!(f.q, Some(vec![0.0, 0.0, 0.0, 0.5, 0.0]));
        assert_eq!(f.greedy_now, Some(names[3]));
        assert_eq!(
            f.state,
            Some(StateView {
                id: row as u32,
                x: None
            })
        );
        assert_eq!(d.actions(), names);
        assert!(d.perception().is_none());
    }

    #[test]
    fn a_goal_table_shows_the_row_its_last_decision_read_with_the_goal() {
        // GIVEN a goal-conditioned table, aimed at a goal 20 m east, with a value in the row
        // its decision reads (the obstacle row times the goal digits, plus the goal's digit)
        use crate::flight::goal::features::GoalStateDesign;
        use crate::offline::train::long_flight::LongFlightConfig;
        let mut config = LongFlightConfig::paper("w.toml");
        config.design.goal = Some(GoalStateDesign::default());
        let mut table = crate::offline::fixtures::design_table(config);
        let scan = scan_with_return_ahead(1.0);
        let pose = Pose {
            pos_ned_m: qavoid_sitl::contract::geometry::Vec3::new(0.0, 0.0, -2.0),
            yaw_rad: 0.0,
        };
        let mut policy = DesignPolicy::new(table.clone());
        policy.set_goal(Some(crate::flight::goal::geo::PointNe::new(0.0, 20.0)));
        let obstacle_row = policy.row(&scan, &pose);
        let row = policy.row_at(obstacle_row, &pose);
        table.set(row, 2, 0.7);
        policy.table = table.clone();
        let decision = crate::flight::mission::decide_once(
            &mut policy,
            &scan,
            &pose,
            &crate::flight::safety::SafetyRules::NONE,
            1.0,
            &mut Default::default(),
        );
        assert_eq!(decision.state_id as usize, row);
        let mut d = Decoder::new(Some(table));
        // WHEN a sample comes before any decision, and one with the decision
        let before = d.frame(Sample {
            scan: scan.clone(),
            ..Sample::default()
        });
        let after = d.frame(Sample {
            scan,
            decision: Some(decision),
            ..Sample::default()
        });
        // THEN the first shows no values (they depend on the goal), the second the decided row's
        assert_eq!(before.q, None);
        assert_eq!(after.q, Some(vec![0.0, 0.0, 0.7]));
        assert_eq!(after.state.map(|s| s.id as usize), Some(row));
    }

    #[test]
    fn without_a_table_or_a_scan_there_is_no_state_and_no_q() {
        let mut d = Decoder::new(None);
        let f = d.frame(Sample::default());
        assert_eq!(f.state, None);
        assert_eq!(f.q, None);
        assert!(f.link.lost, "no HEARTBEAT ever: the link counts as lost");
        let f = d.frame(Sample {
            scan: scan_with_return_ahead(4.0),
            ..Sample::default()
        });
        assert!(f.state.is_some());
        assert_eq!(f.q, None);
    }

    #[test]
    fn a_scene_encodes_the_world_and_an_empty_goal_list() {
        let mut s = Scene::new(Source::Replay, "flight.tlog");
        s.fence = Some(Fence {
            north_min_m: -1.0,
            north_max_m: 1.0,
            east_min_m: -2.0,
            east_max_m: 2.0,
        });
        let v: serde_json::Value = serde_json::to_value(&s).unwrap();
        assert_eq!(v["source"], "replay");
        assert_eq!(v["goals_ne_m"], serde_json::json!([]));
        assert_eq!(v["fence"]["east_max_m"], 2.0);
        assert_eq!(
            v["actions"],
            serde_json::json!(["forward", "left", "right"])
        );
        assert_eq!(v["perception"]["fov_deg"], 75.0);
    }
}
