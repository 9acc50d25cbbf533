//! What a flying (or replaying, or simulating) loop hands the monitor: a [`Sample`] of what it
//! already holds (the telemetry's scan and pose, mode, link ages, the last decision), built by
//! [`sample_of`], and the [`EventView`] lines of the page's event list.
//!
//! The flight side of the monitor (`link::pilot` reaches it): plain data, no I/O, no clock, no
//! tokio, and nothing of the simulator beyond its contract.

use qavoid_sitl::contract::scan::Scan;

use crate::flight::link::telemetry::Telemetry;
use crate::flight::mission::{DecisionRecord, MissionStats};
use crate::flight::pose::Pose;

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

/// The monitor's view of the telemetry at `wall_s` (after its scan was refreshed): what the
/// pilot publishes in flight and the tap in a replay. Times on the vehicle's clock (as the
/// decision log's), the HEARTBEAT's age on the wall clock (`link::telemetry`).
pub fn sample_of(
    t: &Telemetry,
    wall_s: f64,
    phase: &str,
    decision: Option<DecisionRecord>,
    stats: Option<MissionStats>,
) -> Sample {
    let now_s = t.vehicle_now_s(wall_s);
    Sample {
        t_s: now_s,
        pose: t.pose(wall_s).map(|(p, _)| p),
        scan: t.scan.clone(),
        lidar_age_s: t.lidar.age_s(now_s),
        heartbeat_age_s: t.heartbeat_s.map(|h| wall_s - h),
        mode: t.status.mode_name.clone(),
        armed: t.status.armed,
        phase: phase.to_string(),
        decision,
        stats,
        ignored_foreign: t.ignored_foreign,
        lidar_rejected: t.lidar.rejected,
        sense_to_act_us: Vec::new(),
        events: Vec::new(),
    }
}
