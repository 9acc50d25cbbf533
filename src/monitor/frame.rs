//! What the monitor page is sent: a [`Scene`] once per connection (the world's obstacles when
//! known, the geofence, goals, the perception geometry) and a [`Frame`] at 10 Hz or more (the
//! pose, the lidar returns, the state they give and its Q-values, the last decision, mode,
//! link health, lidar age, the sense-to-act histogram, events). JSON, serde.
//!
//! The flying side publishes a [`Sample`]: plain data it already holds (the scan, the pose,
//! the last decision), copied in microseconds. Turning it into a frame (perception's decode,
//! the Q-row, the histogram, JSON) is the monitor thread's work, off the sense-to-act path.
//!
//! Pure: no I/O, no clock, no tokio.

use qavoid_sitl::lidar::Scan;
use qavoid_sitl::world::{Obstacle, Rect, World};

use crate::agent::{Action, QTable};
use crate::mission::{DecisionRecord, Fence, MissionStats, Pose};
use crate::perception::{state_of, PerceptionConfig};
use crate::summary::LatencyHistogram;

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

/// What a flying (or replaying, or simulating) loop hands the monitor, as often as it likes;
/// the publisher thins it to the monitor's rate.
#[derive(Debug, Clone, Default)]
pub struct Sample {
    /// The loop's clock, seconds.
    pub t_s: f64,
    pub pose: Option<Pose>,
    /// The current merged scan, body frame (angles left positive).
    pub scan: Scan,
    /// Age of the newest lidar message, seconds (`None`: none yet).
    pub lidar_age_s: Option<f64>,
    /// Age of the newest autopilot HEARTBEAT, seconds (`None`: none yet).
    pub heartbeat_age_s: Option<f64>,
    pub mode: String,
    pub armed: bool,
    /// The mission's phase ("takeoff", "avoid", ...; the SITL: its flight state).
    pub phase: String,
    /// The latest decision, if any was made yet.
    pub decision: Option<DecisionRecord>,
    pub stats: Option<MissionStats>,
    /// Messages ignored from other systems/components, lidar messages refused.
    pub ignored_foreign: u64,
    pub lidar_rejected: u64,
    /// Sense-to-act times measured since the previous sample, microseconds.
    pub sense_to_act_us: Vec<f64>,
    /// Things worth a line that happened since the previous sample.
    pub events: Vec<EventView>,
}

/// One line of the page's event list.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct EventView {
    pub t_s: f64,
    /// "shield", "fence", "lidar", "link", "phase", "warning", "replay".
    pub kind: &'static str,
    pub text: String,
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
    /// The paper's zones and bins the state is read with.
    pub perception: PerceptionConfig,
    /// The Q-table's columns, in order.
    pub actions: [&'static str; 3],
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
            perception: PerceptionConfig::default(),
            actions: Action::ALL.map(Action::name),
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

/// The state a scan gives (eqs. 4-6), digits and id.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct StateView {
    pub id: u32,
    /// x1..x4.
    pub x: [u8; 4],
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
    /// No HEARTBEAT for [`crate::mission::HEARTBEAT_LOST_TIMEOUT_S`].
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
    pub q: Option<[f64; 3]>,
    /// What the table would choose in the current state.
    pub greedy_now: Option<&'static str>,
    pub decision: Option<DecisionView>,
    pub mode: String,
    pub armed: bool,
    pub phase: String,
    pub link: LinkView,
    pub lidar_age_s: Option<f64>,
    pub stats: Option<MissionStats>,
    pub latency: LatencyView,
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

/// Turns samples into frames: perception's decode and the Q-row (with a table), and the
/// sense-to-act histogram over everything seen.
#[derive(Debug, Clone)]
pub struct Decoder {
    perception: PerceptionConfig,
    table: Option<QTable>,
    latency: LatencyHistogram,
    seq: u64,
}

impl Decoder {
    /// With a table, frames carry the state's Q-values; perception is then the table's own
    /// (the one it was trained and is flown with).
    pub fn new(table: Option<QTable>) -> Self {
        let perception = table
            .as_ref()
            .map(|t| t.meta.config.perception.clone())
            .unwrap_or_default();
        Self {
            perception,
            table,
            latency: LatencyHistogram::default(),
            seq: 0,
        }
    }

    pub fn perception(&self) -> &PerceptionConfig {
        &self.perception
    }

    pub fn frame(&mut self, s: Sample) -> Frame {
        for us in &s.sense_to_act_us {
            self.latency.record(*us);
        }
        self.seq += 1;
        let has_scan = !s.scan.beams.is_empty();
        let state = has_scan.then(|| state_of(&s.scan, &self.perception));
        let q = match (&self.table, state) {
            (Some(t), Some(st)) => Some(t.row(st).map(|v| round_to(v, 1e4))),
            _ => None,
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
            state: state.map(|st| StateView {
                id: st.id(),
                x: [st.x1, st.x2, st.x3, st.x4],
            }),
            q,
            greedy_now: match (&self.table, state) {
                (Some(t), Some(st)) => Some(t.greedy(st).name()),
                _ => None,
            },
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
                    .is_none_or(|a| a > crate::mission::HEARTBEAT_LOST_TIMEOUT_S),
                ignored_foreign: s.ignored_foreign,
                lidar_rejected: s.lidar_rejected,
            },
            lidar_age_s: s.lidar_age_s.map(|a| round_to(a, 1e3)),
            stats: s.stats,
            latency: LatencyView::of(&self.latency),
            events: s.events,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use qavoid_sitl::lidar::Beam;
    use qavoid_sitl::math::Vec3;

    fn scan_with_return_ahead(range_m: f64) -> Scan {
        Scan {
            beams: (0..72)
                .map(|i| Beam {
                    angle_deg: qavoid_sitl::math::wrap_180(i as f64 * 5.0),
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
        let mut table = QTable::new(crate::agent::qtable::tests::meta());
        let scan = scan_with_return_ahead(1.0);
        let st = state_of(&scan, &table.meta.config.perception);
        table.set(st, Action::Left, 0.75);
        let mut d = Decoder::new(Some(table));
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
