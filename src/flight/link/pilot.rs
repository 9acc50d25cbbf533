//! The pilot: drives the pure [`Mission`] over a [`Link`]. Event-based: it steps the mission
//! the moment a lidar message arrives (a decision may be due: that is the sense-to-act path),
//! and at 40 Hz of whichever clock runs faster: the vehicle's (`super::clock`: the setpoint
//! stream and the timers keep the vehicle's time at any SITL speed-up) or the wall's (so link
//! loss is noticed when the vehicle falls silent).
//!
//! It also records what a user wants after a flight: the decision log (JSON lines, streamed:
//! every decision goes to the file, none stays in memory), the path flown and the lidar
//! returns seen (thinned, for the picture), the sense-to-act histogram and the summary. Its
//! memory is the same after an hour as after a minute. With a monitor attached it hands a
//! sample (`crate::flight::feed::sample`) to the monitor's [`Publisher`] after the setpoints are on
//! the wire (never on the sense-to-act path; the publisher never blocks).

use std::future::Future;
use std::io::Write;
use std::path::Path;
use std::sync::Arc;
use std::time::Duration;

use qavoid_sitl::contract::geometry::{Vec2, Vec3};

use crate::flight::feed::publish::Publisher;
use crate::flight::feed::sample::{sample_of, EventView};
use crate::flight::summary::{LatencyHistogram, Thinned};

use super::codec;
use super::connection::{Link, LinkError};
use super::telemetry::AutopilotId;
use crate::flight::mission::{
    DecisionRecord, Event, Mission, MissionConfig, MissionStats, Outcome, Output,
};
use crate::flight::policy::proposal::Policy;
use crate::flight::pose::Pose;

/// How often the pilot steps the mission without lidar, seconds.
pub const TICK_PERIOD_S: f64 = 0.025;
/// How often the path is sampled for the picture, seconds.
const PATH_SAMPLE_S: f64 = 0.1;
/// Path points kept for the picture (thinned over the whole flight).
pub const PATH_POINTS: usize = 4096;
/// Lidar returns kept for the picture (thinned over the whole flight).
pub const RETURN_POINTS: usize = 16384;
/// Places where the shield overrode the table, kept for the picture.
pub const SHIELD_MARKS: usize = 512;
/// The newest decisions kept in the report (all of them are in the decision log).
pub const RECENT_DECISIONS: usize = 100;

/// What a flight produced.
#[derive(Debug, Clone, serde::Serialize)]
pub struct FlightReport {
    pub outcome: Outcome,
    pub stats: MissionStats,
    /// The newest [`RECENT_DECISIONS`] decisions, oldest first (all of them are in the
    /// decision log).
    pub recent_decisions: std::collections::VecDeque<DecisionRecord>,
    /// The first decision of the flight (where and when the avoidance loop began: a goal
    /// flight's summary measures its time and straight line from it).
    pub first_decision: Option<DecisionRecord>,
    /// Where the shield overrode the table's choice (north, east), metres, thinned.
    pub shield_overrides_ne_m: Thinned<Vec2>,
    /// The path flown (local NED), sampled every 0.1 s, thinned to [`PATH_POINTS`].
    pub path_ned_m: Thinned<Vec3>,
    /// Lidar returns seen at the decisions, in the world (north, east), metres, thinned to
    /// [`RETURN_POINTS`].
    pub returns_ne_m: Thinned<Vec2>,
    /// Lidar messages refused (invalid fields).
    pub lidar_rejected: u64,
    /// Returns left out as ground returns (`crate::flight::ground`; 0 when the rule is off).
    pub ground_dropped: u64,
    /// tlog records written (in and out).
    pub tlog_records: Option<u64>,
    /// Signed link: frames the signature check accepted and rejected, by reason (rejected
    /// telemetry was ignored). `None`: unsigned link.
    pub signing: Option<qavoid_sitl::contract::signing::VerifyCounts>,
    /// Messages ignored because they did not come from the autopilot (another system or
    /// component).
    pub ignored_foreign: u64,
    /// Sense-to-act times of the decisions a lidar message triggered, microseconds: from the
    /// lidar frame read off the link to the setpoint it caused handed to the socket.
    pub sense_to_act_us: LatencyHistogram,
    /// The nearest lidar return of the whole flight in the companion's control (every scan,
    /// not only the decisions'), metres; `None`: nothing within range.
    pub closest_return_m: Option<f64>,
}

/// Flies `mission` over `link` with `policy` until it ends; `shutdown` resolving is Ctrl-C
/// (the mission then holds or lands, and the logs are flushed).
pub async fn fly(
    link: Arc<Link>,
    id: AutopilotId,
    cfg: MissionConfig,
    policy: &mut (dyn Policy + Send),
    decision_log: Option<&Path>,
    shutdown: impl Future<Output = ()>,
) -> Result<FlightReport, LinkError> {
    fly_monitored(link, id, cfg, policy, decision_log, None, shutdown).await
}

/// [`fly`], publishing to a monitor.
pub async fn fly_monitored(
    link: Arc<Link>,
    id: AutopilotId,
    cfg: MissionConfig,
    policy: &mut (dyn Policy + Send),
    decision_log: Option<&Path>,
    mut monitor: Option<&mut Publisher>,
    shutdown: impl Future<Output = ()>,
) -> Result<FlightReport, LinkError> {
    let target = Link::target_of(&id);
    let mut log = match decision_log {
        Some(p) => {
            if let Some(dir) = p.parent().filter(|d| !d.as_os_str().is_empty()) {
                std::fs::create_dir_all(dir).map_err(|source| LinkError::DecisionLog {
                    path: dir.display().to_string(),
                    source,
                })?;
            }
            Some(std::io::BufWriter::new(std::fs::File::create(p).map_err(
                |source| LinkError::DecisionLog {
                    path: p.display().to_string(),
                    source,
                },
            )?))
        }
        None => None,
    };
    let mut mission = Mission::new(cfg);
    let mut outputs = Vec::with_capacity(16);
    let mut report = FlightReport {
        outcome: Outcome::Failed {
            reason: "not flown".into(),
        },
        stats: MissionStats::default(),
        recent_decisions: std::collections::VecDeque::with_capacity(RECENT_DECISIONS),
        first_decision: None,
        shield_overrides_ne_m: Thinned::new(SHIELD_MARKS),
        path_ned_m: Thinned::new(PATH_POINTS),
        returns_ne_m: Thinned::new(RETURN_POINTS),
        lidar_rejected: 0,
        ground_dropped: 0,
        tlog_records: None,
        signing: None,
        ignored_foreign: 0,
        sense_to_act_us: LatencyHistogram::default(),
        closest_return_m: None,
    };
    let mut tick = tokio::time::interval(Duration::from_secs_f64(TICK_PERIOD_S));
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    tokio::pin!(shutdown);
    let mut interrupted = false;
    let mut last_path_s = f64::NEG_INFINITY;
    let mut last_mode = String::new();
    let mut last_armed = None;
    let shared = link.shared.clone();
    // When the mission was last stepped: (wall, vehicle) seconds.
    let mut stepped = (f64::NEG_INFINITY, f64::NEG_INFINITY);
    // The receipt time of the newest scan the previous step saw (a scan is fresh once).
    let mut last_seen_rx_s: Option<f64> = None;
    loop {
        let mut by_lidar = false;
        let mut forced = false;
        tokio::select! {
            _ = shared.lidar_notify.notified() => by_lidar = true,
            _ = shared.clock_notify.notified() => {}
            _ = tick.tick() => {}
            _ = &mut shutdown, if !interrupted => {
                interrupted = true;
                forced = true;
            }
        }
        // The wall clock (link loss, the monitor's rate) and the vehicle's (everything else).
        let wall = shared.now_s();
        let now;
        outputs.clear();
        let armed;
        let lidar_rx_s;
        let fresh;
        {
            let mut t = shared.telemetry();
            now = t.vehicle_now_s(wall);
            // Besides every lidar message, a step per tick of either clock: 40 Hz of the
            // vehicle's time at any speed-up, and of the wall's when the vehicle falls silent.
            let due = |last: f64, at: f64| at - last >= TICK_PERIOD_S - 1e-9;
            if !(by_lidar || forced || due(stepped.0, wall) || due(stepped.1, now)) {
                continue;
            }
            stepped = (wall, now);
            lidar_rx_s = t.lidar_rx_s;
            fresh = lidar_rx_s.is_some() && lidar_rx_s != last_seen_rx_s;
            last_seen_rx_s = lidar_rx_s;
            t.refresh_scan(wall);
            let inp = t.inputs(wall, interrupted);
            mission.step(&inp, policy, &mut outputs);
            armed = t.status.armed;
            if t.status.mode_name != last_mode || last_armed != Some(armed) {
                if t.heartbeat_s.is_some() {
                    tracing::info!(
                        "vehicle: mode {}, {}",
                        t.status.mode_name,
                        if armed { "armed" } else { "disarmed" }
                    );
                }
                last_mode = t.status.mode_name.clone();
                last_armed = Some(armed);
            }
            if let Some((pose, _)) = t.pose(wall) {
                if now - last_path_s >= PATH_SAMPLE_S && mission.in_control() {
                    report.path_ned_m.push(pose.pos_ned_m);
                    last_path_s = now;
                }
            }
            report.lidar_rejected = t.lidar.rejected;
            report.ground_dropped = t.ground_dropped;
            report.ignored_foreign = t.ignored_foreign;
            // The returns seen at each decision, placed in the world.
            if outputs
                .iter()
                .any(|o| matches!(o, Output::Event(Event::Decision(_))))
            {
                if let Some((pose, _)) = t.pose(wall) {
                    push_returns(&t.scan, &pose, &mut report.returns_ne_m);
                }
            }
        }
        // Setpoints and commands go on the wire first: logging a decision is not on the
        // sense-to-act path.
        let decided = outputs
            .iter()
            .any(|o| matches!(o, Output::Event(Event::Decision(_))));
        let mut timed = false;
        let ms = (now * 1000.0) as u32;
        for o in &outputs {
            let setpoint = match o {
                Output::Setpoint(p) => Some(codec::position_target(p, ms, target)),
                Output::Cruise(sp) => Some(codec::position_velocity_target(sp, ms, target)),
                _ => None,
            };
            match o {
                Output::Setpoint(_) | Output::Cruise(_) => {
                    if let Some(msg) = &setpoint {
                        link.send(msg).await?;
                    }
                    // Timed when the decision read a scan this very step is the first to see
                    // (the lidar's own step, or a clock tick that came just before it): the
                    // path from the lidar message to the setpoint, not a wait for a pose.
                    if let (true, true, false, Some(rx_s)) = (decided, fresh, timed, lidar_rx_s) {
                        let us = (shared.now_s() - rx_s) * 1e6;
                        report.sense_to_act_us.record(us);
                        if let Some(p) = monitor.as_deref_mut() {
                            p.latency(us);
                        }
                        timed = true;
                    }
                }
                Output::Command(c) => {
                    tracing::debug!("command: {c:?}");
                    link.send(&codec::encode_command(c, id.kind, armed, target))
                        .await?;
                }
                Output::Event(Event::Progress { message }) => {
                    link.send(&codec::status_text(message)).await?;
                }
                Output::Event(_) => {}
            }
        }
        if by_lidar && mission.in_control() {
            let nearest = crate::flight::sense::perception::min_range(&shared.telemetry().scan);
            report.closest_return_m = match (report.closest_return_m, nearest) {
                (Some(a), Some(b)) => Some(a.min(b)),
                (a, b) => a.or(b),
            };
        }
        for o in &outputs {
            let Output::Event(e) = o else { continue };
            if let Event::Decision(d) = e {
                tracing::debug!(
                    "decision {:>3}: pos ({:6.2}, {:6.2}) yaw {:6.1}° state {:04} {:>7} -> {:<13} nearest {}",
                    d.decision,
                    d.pose.pos_ned_m.x,
                    d.pose.pos_ned_m.y,
                    d.pose.yaw_rad.to_degrees(),
                    d.state_id,
                    d.greedy_action,
                    d.action,
                    d.scan
                        .nearest_m
                        .map_or("-".to_string(), |r| format!("{r:.2} m"))
                );
                if d.shield_override {
                    report
                        .shield_overrides_ne_m
                        .push(Vec2::new(d.pose.pos_ned_m.x, d.pose.pos_ned_m.y));
                    if let Some(p) = monitor.as_deref_mut() {
                        p.event(EventView {
                            t_s: now,
                            kind: "shield",
                            text: format!(
                                "shield: decision {} flew {} instead of the table's {}",
                                d.decision, d.action, d.greedy_action
                            ),
                        });
                    }
                }
                if report.first_decision.is_none() {
                    report.first_decision = Some((**d).clone());
                }
                if report.recent_decisions.len() >= RECENT_DECISIONS {
                    report.recent_decisions.pop_front();
                }
                report.recent_decisions.push_back((**d).clone());
            } else {
                say(e);
                if let (Some(p), Some((kind, text, _))) = (monitor.as_deref_mut(), describe(e)) {
                    p.event(EventView {
                        t_s: now,
                        kind,
                        text,
                    });
                }
            }
            if let Some(w) = log.as_mut() {
                write_event(w, now, e);
            }
        }
        if let Some(p) = monitor.as_deref_mut() {
            if p.due(now) || decided {
                p.publish(sample_of(
                    &shared.telemetry(),
                    wall,
                    mission.phase_name(),
                    report.recent_decisions.back().cloned(),
                    Some(mission.stats.clone()),
                ));
            }
        }
        if let Some(outcome) = mission.outcome() {
            report.outcome = outcome.clone();
            break;
        }
    }
    report.stats = mission.stats.clone();
    if let Some(mut w) = log {
        let _ = w.flush();
    }
    report.tlog_records = link.flush_tlog();
    report.signing = link.signing_counts();
    Ok(report)
}

impl FlightReport {
    /// The `q` quantile (0..=1) of the sense-to-act times, microseconds, good to 12 %
    /// (exact at 0 and 1); `None`: no lidar-triggered decision was made.
    pub fn sense_to_act_quantile_us(&self, q: f64) -> Option<f64> {
        self.sense_to_act_us.quantile_us(q)
    }
}

fn push_returns(scan: &qavoid_sitl::contract::scan::Scan, pose: &Pose, out: &mut Thinned<Vec2>) {
    for b in &scan.beams {
        if let Some(r) = b.range_m {
            // Left-positive body angle -> NED bearing (clockwise from north).
            let bearing = pose.yaw_rad - b.angle_deg.to_radians();
            out.push(Vec2::new(
                pose.pos_ned_m.x + r * bearing.cos(),
                pose.pos_ned_m.y + r * bearing.sin(),
            ));
        }
    }
}

/// An event in words: its kind for the monitor ("shield", "fence", "lidar", "link",
/// "phase", "warning"), the text, and whether it is a warning. `None` for a decision (it has
/// its own line).
pub fn describe(e: &Event) -> Option<(&'static str, String, bool)> {
    Some(match e {
        Event::Phase { phase } => ("phase", format!("phase: {phase}"), false),
        Event::ShieldStop {
            nearest_m,
            angle_deg,
        } => (
            "shield",
            format!(
                "shield: return at {nearest_m:.2} m, {}: stop and hold",
                relative_to_travel(*angle_deg)
            ),
            true,
        ),
        Event::FenceStop => (
            "fence",
            "geofence: a setpoint would have left the fence".into(),
            true,
        ),
        Event::LidarStale { age_s } => (
            "lidar",
            format!("no fresh lidar for {age_s:.2} s: holding position until it returns"),
            true,
        ),
        Event::LidarBack => ("lidar", "lidar is back: deciding again".into(), false),
        Event::LinkLost { age_s } => (
            "link",
            format!("no autopilot HEARTBEAT for {age_s:.1} s: link lost, not commanding"),
            true,
        ),
        Event::LinkBack => ("link", "autopilot HEARTBEAT is back".into(), false),
        Event::Warning { message } => ("warning", message.clone(), true),
        Event::Progress { message } => ("goal", format!("goal: {message}"), false),
        Event::Decision(_) => return None,
    })
}

/// An angle from the direction of travel (left positive, degrees) in words: "ahead",
/// "40° left of the direction of travel", "108° right of the direction of travel".
pub fn relative_to_travel(angle_deg: f64) -> String {
    let a = (angle_deg + 180.0).rem_euclid(360.0) - 180.0;
    if a.abs() < 0.5 {
        "straight ahead".into()
    } else {
        format!(
            "{:.0}° {} of the direction of travel",
            a.abs(),
            if a > 0.0 { "left" } else { "right" }
        )
    }
}

fn say(e: &Event) {
    match describe(e) {
        Some((_, text, true)) => tracing::warn!("{text}"),
        Some((_, text, false)) => tracing::info!("{text}"),
        None => {}
    }
}

/// One line of the decision log: the event as JSON with its time (`t_s`) when it has none
/// (`qavoid replay --log` writes the same lines).
pub fn write_event(w: &mut dyn Write, now_s: f64, e: &Event) {
    let mut v = serde_json::to_value(e).unwrap_or_default();
    if let Some(obj) = v.as_object_mut() {
        obj.entry("t_s").or_insert(serde_json::json!(now_s));
    }
    let _ = writeln!(w, "{v}");
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_shield_stop_says_its_angle_relative_to_the_travel_in_words() {
        // GIVEN returns behind-right, ahead-left and dead ahead of the direction of travel
        let text = |angle_deg: f64| {
            describe(&Event::ShieldStop {
                nearest_m: 0.91,
                angle_deg,
            })
            .unwrap()
            .1
        };
        // THEN each is said as left or right of the travel, never a bare signed angle
        assert_eq!(
            text(-108.0),
            "shield: return at 0.91 m, 108° right of the direction of travel: stop and hold"
        );
        assert!(text(20.0).contains("20° left of the direction of travel"));
        assert!(text(0.0).contains("straight ahead"));
        assert!(text(350.0).contains("10° right of"));
    }
}
