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

use super::codec::{self, Target};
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
    /// The vehicle's lidar messages left out by `--lidar-from` (the other lidar's).
    pub lidar_unread: u64,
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
    monitor: Option<&mut Publisher>,
    shutdown: impl Future<Output = ()>,
) -> Result<FlightReport, LinkError> {
    let mut run = FlightLoop {
        target: Link::target_of(&id),
        log: open_decision_log(decision_log)?,
        mission: Mission::new(cfg),
        outputs: Vec::with_capacity(16),
        report: FlightReport::not_flown(),
        monitor,
        interrupted: false,
        last_path_s: f64::NEG_INFINITY,
        last_mode: String::new(),
        last_armed: None,
        stepped: (f64::NEG_INFINITY, f64::NEG_INFINITY),
        last_seen_rx_s: None,
        link,
        id,
    };
    let mut tick = tokio::time::interval(Duration::from_secs_f64(TICK_PERIOD_S));
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    tokio::pin!(shutdown);
    let shared = run.link.shared.clone();
    loop {
        let mut by_lidar = false;
        let mut forced = false;
        tokio::select! {
            _ = shared.lidar_notify.notified() => by_lidar = true,
            _ = shared.clock_notify.notified() => {}
            _ = tick.tick() => {}
            _ = &mut shutdown, if !run.interrupted => {
                run.interrupted = true;
                forced = true;
            }
        }
        let Some(step) = run.step_mission(by_lidar || forced, policy) else {
            continue;
        };
        // Setpoints and commands go on the wire first: logging a decision is not on the
        // sense-to-act path.
        run.send_outputs(&step).await?;
        if by_lidar && run.mission.in_control() {
            run.note_closest_return();
        }
        run.record_events(step.now);
        run.publish(&step);
        if let Some(outcome) = run.mission.outcome() {
            run.report.outcome = outcome.clone();
            break;
        }
    }
    run.report.stats = run.mission.stats.clone();
    if let Some(mut w) = run.log {
        let _ = w.flush();
    }
    run.report.tlog_records = run.link.flush_tlog();
    run.report.signing = run.link.signing_counts();
    Ok(run.report)
}

/// The decision log's file, its folder made (`None`: no log asked for).
fn open_decision_log(
    path: Option<&Path>,
) -> Result<Option<std::io::BufWriter<std::fs::File>>, LinkError> {
    let Some(p) = path else { return Ok(None) };
    if let Some(dir) = p.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|source| LinkError::DecisionLog {
            path: dir.display().to_string(),
            source,
        })?;
    }
    let file = std::fs::File::create(p).map_err(|source| LinkError::DecisionLog {
        path: p.display().to_string(),
        source,
    })?;
    Ok(Some(std::io::BufWriter::new(file)))
}

/// What one step of the mission saw: the clocks, the arming, and the scan it read.
struct Step {
    /// The wall clock (link loss, the monitor's rate), seconds.
    wall: f64,
    /// The vehicle's clock (everything else), seconds.
    now: f64,
    armed: bool,
    /// The receipt time of the newest scan, seconds of the wall clock.
    lidar_rx_s: Option<f64>,
    /// This step is the first to see that scan.
    fresh: bool,
    /// The step made a decision.
    decided: bool,
}

/// The pilot's state between the steps of one flight.
struct FlightLoop<'m> {
    link: Arc<Link>,
    id: AutopilotId,
    target: Target,
    log: Option<std::io::BufWriter<std::fs::File>>,
    mission: Mission,
    outputs: Vec<Output>,
    report: FlightReport,
    monitor: Option<&'m mut Publisher>,
    /// Ctrl-C was pressed: the mission holds or lands.
    interrupted: bool,
    last_path_s: f64,
    last_mode: String,
    last_armed: Option<bool>,
    /// When the mission was last stepped: (wall, vehicle) seconds.
    stepped: (f64, f64),
    /// The receipt time of the newest scan the previous step saw (a scan is fresh once).
    last_seen_rx_s: Option<f64>,
}

impl FlightLoop<'_> {
    /// Steps the mission if it is due (`woken`: a lidar message or Ctrl-C, always due) and
    /// records what the telemetry showed; `None`: not due yet.
    fn step_mission(&mut self, woken: bool, policy: &mut (dyn Policy + Send)) -> Option<Step> {
        let wall = self.link.shared.now_s();
        self.outputs.clear();
        let mut t = self.link.shared.telemetry();
        let now = t.vehicle_now_s(wall);
        // Besides every lidar message, a step per tick of either clock: 40 Hz of the
        // vehicle's time at any speed-up, and of the wall's when the vehicle falls silent.
        let due = |last: f64, at: f64| at - last >= TICK_PERIOD_S - 1e-9;
        if !(woken || due(self.stepped.0, wall) || due(self.stepped.1, now)) {
            return None;
        }
        self.stepped = (wall, now);
        let lidar_rx_s = t.lidar_rx_s;
        let fresh = lidar_rx_s.is_some() && lidar_rx_s != self.last_seen_rx_s;
        self.last_seen_rx_s = lidar_rx_s;
        t.refresh_scan(wall);
        let inp = t.inputs(wall, self.interrupted);
        self.mission.step(&inp, policy, &mut self.outputs);
        let armed = t.status.armed;
        if t.status.mode_name != self.last_mode || self.last_armed != Some(armed) {
            if t.heartbeat_s.is_some() {
                tracing::info!(
                    "vehicle: mode {}, {}",
                    t.status.mode_name,
                    if armed { "armed" } else { "disarmed" }
                );
            }
            self.last_mode = t.status.mode_name.clone();
            self.last_armed = Some(armed);
        }
        if let Some((pose, _)) = t.pose(wall) {
            if now - self.last_path_s >= PATH_SAMPLE_S && self.mission.in_control() {
                self.report.path_ned_m.push(pose.pos_ned_m);
                self.last_path_s = now;
            }
        }
        self.report.lidar_rejected = t.lidar.rejected;
        self.report.ground_dropped = t.ground_dropped;
        self.report.ignored_foreign = t.ignored_foreign;
        self.report.lidar_unread = t.lidar_unread;
        let decided = self
            .outputs
            .iter()
            .any(|o| matches!(o, Output::Event(Event::Decision(_))));
        // The returns seen at each decision, placed in the world.
        if decided {
            if let Some((pose, _)) = t.pose(wall) {
                push_returns(&t.scan, &pose, &mut self.report.returns_ne_m);
            }
        }
        Some(Step {
            wall,
            now,
            armed,
            lidar_rx_s,
            fresh,
            decided,
        })
    }

    /// Puts the step's setpoints and commands on the wire, timing sense-to-act.
    async fn send_outputs(&mut self, step: &Step) -> Result<(), LinkError> {
        let mut timed = false;
        let ms = (step.now * 1000.0) as u32;
        let target = self.target;
        for o in &self.outputs {
            match o {
                Output::Setpoint(_) | Output::Cruise(_) => {
                    let msg = match o {
                        Output::Setpoint(p) => codec::position_target(p, ms, target),
                        Output::Cruise(sp) => codec::position_velocity_target(sp, ms, target),
                        _ => unreachable!("matched as a setpoint"),
                    };
                    self.link.send(&msg).await?;
                    // Timed when the decision read a scan this very step is the first to see
                    // (the lidar's own step, or a clock tick that came just before it): the
                    // path from the lidar message to the setpoint, not a wait for a pose.
                    if let (true, true, false, Some(rx_s)) =
                        (step.decided, step.fresh, timed, step.lidar_rx_s)
                    {
                        let us = (self.link.shared.now_s() - rx_s) * 1e6;
                        self.report.sense_to_act_us.record(us);
                        if let Some(p) = self.monitor.as_deref_mut() {
                            p.latency(us);
                        }
                        timed = true;
                    }
                }
                Output::Command(c) => {
                    tracing::debug!("command: {c:?}");
                    let msg = codec::encode_command(c, self.id.kind, step.armed, target);
                    self.link.send(&msg).await?;
                }
                Output::Event(Event::Progress { message }) => {
                    self.link.send(&codec::status_text(message)).await?;
                }
                Output::Event(_) => {}
            }
        }
        Ok(())
    }

    /// The nearest return of the flight so far, from the scan a lidar message just made.
    fn note_closest_return(&mut self) {
        let nearest =
            crate::flight::sense::perception::min_range(&self.link.shared.telemetry().scan);
        self.report.closest_return_m = match (self.report.closest_return_m, nearest) {
            (Some(a), Some(b)) => Some(a.min(b)),
            (a, b) => a.or(b),
        };
    }

    /// The step's events: said, kept in the report, shown on the monitor, logged.
    fn record_events(&mut self, now: f64) {
        for o in &self.outputs {
            let Output::Event(e) = o else { continue };
            if let Event::Decision(d) = e {
                record_decision(&mut self.report, self.monitor.as_deref_mut(), now, d);
            } else {
                say(e);
                if let (Some(p), Some((kind, text, _))) = (self.monitor.as_deref_mut(), describe(e))
                {
                    p.event(EventView {
                        t_s: now,
                        kind,
                        text,
                    });
                }
            }
            if let Some(w) = self.log.as_mut() {
                write_event(w, now, e);
                // Each line reaches the file as it is written: a companion killed (kill -9, a
                // power cut) keeps every decision up to its last (one write per event, a few
                // per second).
                let _ = w.flush();
            }
        }
    }

    /// A sample for the monitor when one is due (and at every decision).
    fn publish(&mut self, step: &Step) {
        if let Some(p) = self.monitor.as_deref_mut() {
            if p.due(step.now) || step.decided {
                p.publish(sample_of(
                    &self.link.shared.telemetry(),
                    step.wall,
                    self.mission.phase_name(),
                    self.report.recent_decisions.back().cloned(),
                    Some(self.mission.stats.clone()),
                ));
            }
        }
    }
}

/// One decision: its debug line, a shield mark (and a monitor event) where the shield
/// overrode the table, the first and the recent decisions of the report.
fn record_decision(
    report: &mut FlightReport,
    monitor: Option<&mut Publisher>,
    now: f64,
    d: &DecisionRecord,
) {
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
        if let Some(p) = monitor {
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
        report.first_decision = Some(d.clone());
    }
    if report.recent_decisions.len() >= RECENT_DECISIONS {
        report.recent_decisions.pop_front();
    }
    report.recent_decisions.push_back(d.clone());
}

impl FlightReport {
    /// The report before the flight: nothing flown, nothing seen.
    fn not_flown() -> Self {
        FlightReport {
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
            lidar_unread: 0,
            sense_to_act_us: LatencyHistogram::default(),
            closest_return_m: None,
        }
    }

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
