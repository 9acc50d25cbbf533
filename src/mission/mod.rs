//! The flight state machine: pre-flight -> arm -> take-off -> avoid -> hold/land, with the
//! safety rules as named timeouts with units (PX4's habit: `RANGE_STREAM_TIMEOUT_US`).
//!
//! Pure: no tokio, no sockets, no clock. The driver (`link::pilot`) calls [`Mission::step`]
//! with what the link saw ([`Inputs`], with `now_s`) and sends what comes out ([`Output`]).
//! The policy is a trait ([`Policy`], in `agent::policy`) so that these rules are tested with
//! scripted telemetry and a fake clock, and flown with the Q-table.
//!
//! Safety rules (each has a test in `tests`):
//! - no fresh lidar for [`LIDAR_STALE_TIMEOUT_S`]: stop advancing, hold the current position
//!   until it returns, then decide anew;
//! - autopilot HEARTBEAT lost for [`HEARTBEAT_LOST_TIMEOUT_S`]: stop commanding; when it
//!   returns, resume only if still in OFFBOARD/GUIDED and armed, otherwise yield;
//! - someone else changed the mode away from OFFBOARD/GUIDED (or disarmed): yield at once,
//!   never fight the pilot;
//! - shield: a return nearer than `shield_distance_m` (default: the paper's collision distance)
//!   within [`crate::safety::SHIELD_CONE_HALF_DEG`] of the direction of travel: stop and hold;
//!   at the next decision, actions whose direction is blocked are skipped (all blocked: turn in
//!   place) — the one decision rule, [`crate::safety::choose`], that evaluation flies too;
//! - geofence: no setpoint outside it, ever (decisions leaving it are skipped, holds clamped);
//! - interrupt (Ctrl-C): hold, or land when asked.

pub mod config;
pub mod record;
pub mod settings;

use qavoid_sitl::contract::geometry::{wrap_pi, Vec3};
use qavoid_sitl::contract::scan::Scan;

use crate::agent::policy::Policy;
use crate::pose::Pose;
use crate::safety::{choose, SafetyRules};

pub use config::{AutopilotKind, MissionConfig};
pub use record::{DecisionRecord, ScanSummary};

/// No lidar message for this long: stop advancing and hold, seconds (PX4: 0.5 s).
pub const LIDAR_STALE_TIMEOUT_S: f64 = 0.5;
/// No autopilot HEARTBEAT for this long: the link is lost, stop commanding, seconds (MAVSDK: 3 s).
pub const HEARTBEAT_LOST_TIMEOUT_S: f64 = 3.0;
/// How long setpoints stream before arming and asking for OFFBOARD, seconds. PX4 itself only
/// needs one setpoint younger than COM_OF_LOSS_T (commander `offboardCheck.cpp`), and so does
/// the SITL; PX4's offboard docs still advise streaming for a while first (a lost first packet
/// or a slow link must not leave OFFBOARD refused), so the companion streams 1.5 s.
pub const OFFBOARD_PRESTREAM_S: f64 = 1.5;
/// Resend an unanswered mode / arm / take-off / land command after this long, seconds.
pub const COMMAND_RETRY_S: f64 = 1.0;
/// Setpoint stream period: 20 Hz, as MAVSDK (PX4 needs >= 2 Hz, the issue >= 10 Hz), seconds.
pub const SETPOINT_PERIOD_S: f64 = 0.05;
/// Give up waiting for lidar + position before take-off after this long, seconds.
pub const PREFLIGHT_TIMEOUT_S: f64 = 30.0;
/// Give up on take-off after this long (ArduPilot refuses NAV_TAKEOFF ~40 s after boot), seconds.
pub const TAKEOFF_TIMEOUT_S: f64 = 90.0;
/// Take-off is complete within this much of the target altitude, metres.
pub const TAKEOFF_ALT_TOL_M: f64 = 0.3;
/// Higher than this above the take-off point counts as airborne, metres.
pub const AIRBORNE_M: f64 = 0.3;
/// Give up waiting for the vehicle to confirm hold / land mode after this long, seconds.
pub const END_CONFIRM_TIMEOUT_S: f64 = 5.0;
/// Give up waiting for touchdown (disarm) after landing starts, seconds.
pub const LAND_TIMEOUT_S: f64 = 60.0;

/// What the autopilot's last HEARTBEAT said.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct VehicleStatus {
    /// In the mode a companion commands: PX4 OFFBOARD, ArduPilot GUIDED.
    pub companion_mode: bool,
    pub armed: bool,
    /// The mode, readable ("OFFBOARD", "AUTO.LOITER", "GUIDED", "LAND", ...).
    pub mode_name: String,
}

/// What the link saw, at `now_s`.
#[derive(Debug, Clone, Copy)]
pub struct Inputs<'a> {
    pub now_s: f64,
    /// Seconds since the last autopilot HEARTBEAT (`None`: never).
    pub heartbeat_age_s: Option<f64>,
    pub vehicle: &'a VehicleStatus,
    /// The pose (LOCAL_POSITION_NED + ATTITUDE yaw) and its age, seconds.
    pub pose: Option<(Pose, f64)>,
    /// The merged lidar scan and the age of its newest message, seconds.
    pub scan: Option<(&'a Scan, f64)>,
    /// Ctrl-C was pressed.
    pub interrupt: bool,
}

/// A command for the autopilot; the codec encodes it per autopilot.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub enum Command {
    Arm,
    /// PX4: OFFBOARD; ArduPilot: GUIDED.
    SetCompanionMode,
    /// ArduPilot NAV_TAKEOFF to this altitude above home, metres.
    Takeoff {
        altitude_m: f64,
    },
    /// PX4: AUTO.LOITER (ArduPilot holds its last GUIDED target by itself).
    Hold,
    /// PX4: AUTO.LAND; ArduPilot: LAND.
    Land,
}

/// Something worth a log line.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
#[serde(tag = "event", rename_all = "snake_case")]
pub enum Event {
    Phase {
        phase: &'static str,
    },
    Decision(Box<DecisionRecord>),
    /// The shield stopped a move in progress.
    ShieldStop {
        nearest_m: f64,
        angle_deg: f64,
    },
    /// A setpoint would have left the geofence: the decision was skipped, or a hold clamped.
    FenceStop,
    LidarStale {
        age_s: f64,
    },
    LidarBack,
    LinkLost {
        age_s: f64,
    },
    LinkBack,
    Warning {
        message: String,
    },
    /// Goal progress from the policy (a waypoint reached, the route done, unreachable): the
    /// driver also sends it to the ground station as STATUSTEXT.
    Progress {
        message: String,
    },
}

/// What the mission asks the driver to do.
#[derive(Debug, Clone, PartialEq)]
pub enum Output {
    /// Send SET_POSITION_TARGET_LOCAL_NED (position + yaw).
    Setpoint(Pose),
    Command(Command),
    Event(Event),
}

/// How the flight ended.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub enum Outcome {
    /// Flew the asked number of decisions (or duration, or was interrupted) and held / landed.
    Completed { interrupted: bool, landed: bool },
    /// Someone else took control: the mission stopped commanding.
    Yielded { reason: String },
    /// Could not start or continue (no lidar, take-off refused, ...).
    Failed { reason: String },
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Phase {
    Preflight,
    Takeoff,
    Avoid,
    LidarWait,
    Ending { land: bool, interrupted: bool },
    Done,
}

impl Phase {
    fn name(&self) -> &'static str {
        match self {
            Phase::Preflight => "preflight",
            Phase::Takeoff => "takeoff",
            Phase::Avoid => "avoid",
            Phase::LidarWait => "lidar_wait",
            Phase::Ending { land: true, .. } => "landing",
            Phase::Ending { land: false, .. } => "holding",
            Phase::Done => "done",
        }
    }
}

/// Counters for the end-of-flight summary.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct MissionStats {
    pub decisions: u32,
    pub shield_interventions: u32,
    pub fence_interventions: u32,
    pub lidar_stale_events: u32,
    pub link_losses: u32,
    pub move_timeouts: u32,
    /// Horizontal distance flown in the avoidance loop, metres.
    pub distance_m: f64,
}

/// One decision: the policy's proposal for `scan` at `pose`, handed to the ONE decision rule
/// ([`choose`]) under `rules`; counts it (and what the rules overrode) in `stats` and returns
/// the decision log's record. The mission flies it; `qavoid replay --qtable` shows it.
pub fn decide_once(
    policy: &mut dyn Policy,
    scan: &Scan,
    pose: &Pose,
    rules: &SafetyRules,
    now_s: f64,
    stats: &mut MissionStats,
) -> DecisionRecord {
    let proposal = policy.propose(scan, pose);
    let d = choose(&proposal, scan, pose, rules);
    if d.shield_override() {
        stats.shield_interventions += 1;
    }
    if d.fence_override() {
        stats.fence_interventions += 1;
    }
    stats.decisions += 1;
    DecisionRecord {
        decision: stats.decisions,
        t_s: now_s,
        pose: *pose,
        scan: ScanSummary::of(scan),
        state_id: proposal.state_id,
        greedy_action: d.greedy_name(),
        action: d.action_name(),
        next: d.next,
        shield_override: d.shield_override(),
        fence_override: d.fence_override(),
        shield_interventions: stats.shield_interventions,
    }
}

/// The state machine.
#[derive(Debug, Clone)]
pub struct Mission {
    cfg: MissionConfig,
    phase: Phase,
    phase_since_s: f64,
    /// We saw the vehicle in OFFBOARD/GUIDED and armed after we asked: from then on a mode
    /// change away from it is the pilot's.
    in_control: bool,
    link_lost: bool,
    outcome: Option<Outcome>,
    /// Where the setpoint stream points (take-off, move target or hold).
    target: Option<Pose>,
    target_since_s: f64,
    /// The take-off point (altitude reference for "airborne").
    origin: Option<Pose>,
    last_setpoint_s: f64,
    last_command_s: [f64; 5],
    avoid_since_s: f64,
    last_pos: Option<Vec3>,
    pub stats: MissionStats,
}

fn command_slot(c: &Command) -> usize {
    match c {
        Command::Arm => 0,
        Command::SetCompanionMode => 1,
        Command::Takeoff { .. } => 2,
        Command::Hold => 3,
        Command::Land => 4,
    }
}

impl Mission {
    pub fn new(cfg: MissionConfig) -> Self {
        Self {
            cfg,
            phase: Phase::Preflight,
            phase_since_s: 0.0,
            in_control: false,
            link_lost: false,
            outcome: None,
            target: None,
            target_since_s: 0.0,
            origin: None,
            last_setpoint_s: f64::NEG_INFINITY,
            last_command_s: [f64::NEG_INFINITY; 5],
            avoid_since_s: 0.0,
            last_pos: None,
            stats: MissionStats::default(),
        }
    }

    pub fn config(&self) -> &MissionConfig {
        &self.cfg
    }

    /// `Some` once the mission is over (no more outputs will come).
    pub fn outcome(&self) -> Option<&Outcome> {
        self.outcome.as_ref()
    }

    /// The phase's name, for the terminal.
    pub fn phase_name(&self) -> &'static str {
        self.phase.name()
    }

    /// Are we commanding the vehicle right now (it is ours: OFFBOARD/GUIDED, armed)?
    pub fn in_control(&self) -> bool {
        self.in_control
    }

    /// One step: call on every new message and at least every [`SETPOINT_PERIOD_S`].
    pub fn step(&mut self, inp: &Inputs, policy: &mut dyn Policy, out: &mut Vec<Output>) {
        if self.phase == Phase::Done {
            return;
        }
        let now = inp.now_s;
        if self.phase == Phase::Preflight && self.phase_since_s == 0.0 {
            self.phase_since_s = now;
        }
        // Link loss: stop commanding entirely.
        let hb_age = inp.heartbeat_age_s.unwrap_or(f64::INFINITY);
        if hb_age > HEARTBEAT_LOST_TIMEOUT_S {
            if !self.link_lost && inp.heartbeat_age_s.is_some() {
                self.link_lost = true;
                self.stats.link_losses += 1;
                out.push(Output::Event(Event::LinkLost { age_s: hb_age }));
            }
            if self.phase == Phase::Preflight && now - self.phase_since_s > PREFLIGHT_TIMEOUT_S {
                self.finish(
                    Outcome::Failed {
                        reason: format!(
                            "no autopilot HEARTBEAT for {PREFLIGHT_TIMEOUT_S} s before take-off"
                        ),
                    },
                    out,
                );
            }
            return;
        }
        if self.link_lost {
            self.link_lost = false;
            out.push(Output::Event(Event::LinkBack));
            if self.in_control && !(inp.vehicle.companion_mode && inp.vehicle.armed) {
                self.in_control = false;
                self.finish(
                    Outcome::Yielded {
                        reason: format!(
                            "the link came back with the vehicle in {} ({}): not resuming",
                            inp.vehicle.mode_name,
                            if inp.vehicle.armed {
                                "armed"
                            } else {
                                "disarmed"
                            }
                        ),
                    },
                    out,
                );
                return;
            }
            if self.in_control {
                // Resume from where the vehicle is now: hold there, then decide anew.
                if let Some((pose, _)) = inp.pose {
                    self.set_target(pose, now);
                }
            }
        }
        // Someone else took control.
        if self.in_control && !(inp.vehicle.companion_mode && inp.vehicle.armed) {
            self.in_control = false;
            self.finish(
                Outcome::Yielded {
                    reason: format!(
                        "someone else took control: the vehicle is in {} ({}); not commanding any more",
                        inp.vehicle.mode_name,
                        if inp.vehicle.armed { "armed" } else { "disarmed" }
                    ),
                },
                out,
            );
            return;
        }
        if let Some((pose, _)) = inp.pose {
            if matches!(self.phase, Phase::Avoid | Phase::LidarWait) {
                if let Some(last) = self.last_pos {
                    self.stats.distance_m += (pose.pos_ned_m - last).xy().norm();
                }
                self.last_pos = Some(pose.pos_ned_m);
            }
        }
        if inp.interrupt && !matches!(self.phase, Phase::Ending { .. }) {
            out.push(Output::Event(Event::Warning {
                message: "interrupted: ending the flight".into(),
            }));
            if self.in_control || self.phase == Phase::Takeoff {
                self.begin_end(true, self.cfg.land_at_end, inp, out);
            } else {
                self.finish(
                    Outcome::Completed {
                        interrupted: true,
                        landed: false,
                    },
                    out,
                );
                return;
            }
        }
        match self.phase {
            Phase::Preflight => self.preflight(inp, policy, out),
            Phase::Takeoff => self.takeoff(inp, out),
            Phase::Avoid => self.avoid(inp, policy, out),
            Phase::LidarWait => self.lidar_wait(inp, out),
            Phase::Ending { land, interrupted } => self.ending(land, interrupted, inp, out),
            Phase::Done => {}
        }
    }

    fn enter(&mut self, phase: Phase, now: f64, out: &mut Vec<Output>) {
        self.phase = phase;
        self.phase_since_s = now;
        out.push(Output::Event(Event::Phase {
            phase: phase.name(),
        }));
    }

    fn finish(&mut self, outcome: Outcome, out: &mut Vec<Output>) {
        self.outcome = Some(outcome);
        self.phase = Phase::Done;
        out.push(Output::Event(Event::Phase { phase: "done" }));
    }

    /// `pose` at the asked altitude once airborne (avoiding, waiting for the lidar, ending
    /// from there): every move and every hold is flown at `altitude_m`, not at the height the
    /// vehicle had when take-off was judged complete (within [`TAKEOFF_ALT_TOL_M`]) or when a
    /// hold began, which would keep a whole flight up to that much low. During take-off (an
    /// interrupt then stops where the vehicle is) the pose is kept as it is.
    fn at_altitude(&self, mut pose: Pose) -> Pose {
        if matches!(
            self.phase,
            Phase::Avoid | Phase::LidarWait | Phase::Ending { .. }
        ) {
            pose.pos_ned_m.z = -self.cfg.altitude_m;
        }
        pose
    }

    fn set_target(&mut self, pose: Pose, now: f64) {
        self.target = Some(self.at_altitude(pose));
        self.target_since_s = now;
        self.last_setpoint_s = f64::NEG_INFINITY; // send the new one at once
    }

    /// Sends a command unless the same one was sent less than [`COMMAND_RETRY_S`] ago.
    fn command(&mut self, c: Command, now: f64, out: &mut Vec<Output>) {
        let slot = command_slot(&c);
        if now - self.last_command_s[slot] >= COMMAND_RETRY_S {
            self.last_command_s[slot] = now;
            out.push(Output::Command(c));
        }
    }

    /// Streams the target at [`SETPOINT_PERIOD_S`]; never outside the fence.
    fn stream(&mut self, now: f64, out: &mut Vec<Output>) {
        let Some(mut t) = self.target else { return };
        if now - self.last_setpoint_s < SETPOINT_PERIOD_S - 1e-9 {
            return;
        }
        if let Some(f) = self.cfg.fence {
            if !f.contains(&t.pos_ned_m) {
                t.pos_ned_m = f.clamp(&t.pos_ned_m);
                self.target = Some(t);
                self.stats.fence_interventions += 1;
                out.push(Output::Event(Event::FenceStop));
            }
        }
        self.last_setpoint_s = now;
        out.push(Output::Setpoint(t));
    }

    fn lidar_fresh(inp: &Inputs) -> bool {
        matches!(inp.scan, Some((_, age)) if age <= LIDAR_STALE_TIMEOUT_S)
    }

    fn preflight(&mut self, inp: &Inputs, policy: &mut dyn Policy, out: &mut Vec<Output>) {
        let now = inp.now_s;
        let pose_ok = matches!(inp.pose, Some((_, age)) if age <= LIDAR_STALE_TIMEOUT_S * 2.0);
        if pose_ok && Self::lidar_fresh(inp) {
            // The sensor the vehicle sends must be one the table can read: refused on the
            // ground, before arming (a table trained on finer sectors than these).
            let (scan, _) = inp.scan.expect("lidar_fresh checked it is Some");
            if let Err(why) = policy.check_scan(scan) {
                self.finish(
                    Outcome::Failed {
                        reason: format!("pre-flight: {why}"),
                    },
                    out,
                );
                return;
            }
            if let Some(message) = policy.scan_warning(scan) {
                out.push(Output::Event(Event::Warning {
                    message: format!("pre-flight: {message}"),
                }));
            }
            let (pose, _) = inp.pose.expect("pose_ok checked it is Some");
            self.origin = Some(pose);
            let alt_target = Pose {
                pos_ned_m: Vec3::new(pose.pos_ned_m.x, pose.pos_ned_m.y, -self.cfg.altitude_m),
                yaw_rad: pose.yaw_rad,
            };
            if self.cfg.autopilot == AutopilotKind::Px4 {
                self.set_target(alt_target, now);
            } else {
                self.target = Some(alt_target);
            }
            self.enter(Phase::Takeoff, now, out);
            self.takeoff(inp, out);
        } else if now - self.phase_since_s > PREFLIGHT_TIMEOUT_S {
            let what = match (pose_ok, Self::lidar_fresh(inp)) {
                (false, false) => "no position (LOCAL_POSITION_NED + ATTITUDE) and no lidar (OBSTACLE_DISTANCE / DISTANCE_SENSOR)",
                (false, true) => "no position (LOCAL_POSITION_NED + ATTITUDE)",
                _ => "no lidar (OBSTACLE_DISTANCE / DISTANCE_SENSOR)",
            };
            self.finish(
                Outcome::Failed {
                    reason: format!("pre-flight: {what} within {PREFLIGHT_TIMEOUT_S} s"),
                },
                out,
            );
        }
    }

    fn takeoff(&mut self, inp: &Inputs, out: &mut Vec<Output>) {
        let now = inp.now_s;
        let v = inp.vehicle;
        let Some((pose, _)) = inp.pose else { return };
        let origin = self.origin.unwrap_or(pose);
        let climbed_m = origin.pos_ned_m.z - pose.pos_ned_m.z;
        let alt_err_m = (-pose.pos_ned_m.z - self.cfg.altitude_m).abs();
        if now - self.phase_since_s > TAKEOFF_TIMEOUT_S {
            let reason = format!(
                "take-off did not complete within {TAKEOFF_TIMEOUT_S} s (mode {}, {}, altitude {:.1} m of {:.1} m)",
                v.mode_name,
                if v.armed { "armed" } else { "disarmed" },
                -pose.pos_ned_m.z,
                self.cfg.altitude_m
            );
            if self.in_control {
                self.command(Command::Hold, now, out);
            }
            self.finish(Outcome::Failed { reason }, out);
            return;
        }
        match self.cfg.autopilot {
            AutopilotKind::Px4 => {
                // Stream first (PX4 refuses OFFBOARD without a fresh setpoint), then arm,
                // then OFFBOARD.
                self.stream(now, out);
                if now - self.phase_since_s >= OFFBOARD_PRESTREAM_S {
                    if !v.armed && self.cfg.arm && !self.in_control {
                        self.command(Command::Arm, now, out);
                    }
                    if v.armed && !v.companion_mode {
                        self.command(Command::SetCompanionMode, now, out);
                    }
                }
                if v.companion_mode && v.armed {
                    self.in_control = true;
                }
            }
            AutopilotKind::ArduPilot => {
                // GUIDED first (and again if the RC mode switch overrode it), arm, then
                // NAV_TAKEOFF until the vehicle climbs: it is refused until the EKF is ready,
                // and ArduPilot disarms itself ~10 s after arming on the ground.
                let airborne = climbed_m > AIRBORNE_M;
                if !v.companion_mode && !self.in_control {
                    self.command(Command::SetCompanionMode, now, out);
                } else if !v.armed && !airborne && self.cfg.arm && !self.in_control {
                    self.command(Command::Arm, now, out);
                } else if v.companion_mode && v.armed && !airborne {
                    self.command(
                        Command::Takeoff {
                            altitude_m: self.cfg.altitude_m,
                        },
                        now,
                        out,
                    );
                }
                if v.companion_mode && v.armed && airborne {
                    self.in_control = true;
                }
            }
        }
        if self.in_control && alt_err_m < TAKEOFF_ALT_TOL_M {
            self.target = None;
            self.avoid_since_s = now;
            self.last_pos = Some(pose.pos_ned_m);
            self.enter(Phase::Avoid, now, out);
            // Hold here first, so the stream never pauses between take-off and the first move.
            self.set_target(pose, now);
            self.target_since_s = f64::NEG_INFINITY;
        }
    }

    fn reached(&self, pose: &Pose, t: &Pose) -> bool {
        (pose.pos_ned_m - t.pos_ned_m).norm() < self.cfg.reach_pos_m
            && wrap_pi(pose.yaw_rad - t.yaw_rad).abs().to_degrees() < self.cfg.reach_yaw_deg
    }

    fn avoid(&mut self, inp: &Inputs, policy: &mut dyn Policy, out: &mut Vec<Output>) {
        let now = inp.now_s;
        let Some((pose, _)) = inp.pose else {
            self.stream(now, out);
            return;
        };
        if !Self::lidar_fresh(inp) {
            let age_s = inp.scan.map_or(f64::INFINITY, |(_, a)| a);
            self.stats.lidar_stale_events += 1;
            out.push(Output::Event(Event::LidarStale { age_s }));
            self.set_target(pose, now);
            self.enter(Phase::LidarWait, now, out);
            self.stream(now, out);
            return;
        }
        let (scan, _) = inp.scan.expect("lidar_fresh checked it is Some");
        let target = self.target.unwrap_or(pose);
        // The shield, during a move.
        if let Some((nearest_m, angle_deg)) = self
            .cfg
            .safety_rules()
            .stop_during_move(scan, &pose, &target)
        {
            self.stats.shield_interventions += 1;
            out.push(Output::Event(Event::ShieldStop {
                nearest_m,
                angle_deg,
            }));
            let hold = Pose {
                pos_ned_m: pose.pos_ned_m,
                yaw_rad: target.yaw_rad,
            };
            self.set_target(hold, now);
            // Decide again once stopped: the hold counts as a reached pose.
            self.stream(now, out);
            return;
        }
        let reached = self.reached(&pose, &target);
        let timed_out = now - self.target_since_s > self.cfg.move_timeout_s;
        if reached || timed_out {
            if timed_out && self.target_since_s.is_finite() && !reached {
                self.stats.move_timeouts += 1;
            }
            let done_steps = self
                .cfg
                .max_decisions
                .is_some_and(|n| self.stats.decisions >= n);
            let done_time = self
                .cfg
                .max_duration_s
                .is_some_and(|d| now - self.avoid_since_s >= d);
            if done_steps || done_time {
                self.begin_end(false, self.cfg.land_at_end, inp, out);
                return;
            }
            // A policy with a goal: its progress, and the end of the route (or a give-up).
            let report = policy.report(&pose, now);
            for message in report.messages {
                out.push(Output::Event(Event::Progress { message }));
            }
            if let Some(end) = report.end {
                out.push(Output::Event(Event::Progress {
                    message: end.reason,
                }));
                self.begin_end(false, end.land, inp, out);
                return;
            }
            self.decide(scan, &pose, now, policy, out);
        }
        self.stream(now, out);
    }

    fn decide(
        &mut self,
        scan: &Scan,
        pose: &Pose,
        now: f64,
        policy: &mut dyn Policy,
        out: &mut Vec<Output>,
    ) {
        let mut rec = decide_once(
            policy,
            scan,
            pose,
            &self.cfg.safety_rules(),
            now,
            &mut self.stats,
        );
        // The decision log says the setpoint that is flown.
        rec.next = self.at_altitude(rec.next);
        let next = rec.next;
        out.push(Output::Event(Event::Decision(Box::new(rec))));
        self.set_target(next, now);
    }

    fn lidar_wait(&mut self, inp: &Inputs, out: &mut Vec<Output>) {
        let now = inp.now_s;
        if Self::lidar_fresh(inp) {
            out.push(Output::Event(Event::LidarBack));
            self.enter(Phase::Avoid, now, out);
            // Decide anew from here: the held pose counts as reached.
            if let Some((pose, _)) = inp.pose {
                self.set_target(pose, now);
                self.target_since_s = f64::NEG_INFINITY;
            }
        }
        self.stream(now, out);
    }

    fn begin_end(&mut self, interrupted: bool, land: bool, inp: &Inputs, out: &mut Vec<Output>) {
        let now = inp.now_s;
        if let Some((pose, _)) = inp.pose {
            if self.in_control {
                // Stop where we are before handing over.
                self.set_target(pose, now);
                self.stream(now, out);
            }
        }
        self.enter(Phase::Ending { land, interrupted }, now, out);
        self.ending(land, interrupted, inp, out);
    }

    fn ending(&mut self, land: bool, interrupted: bool, inp: &Inputs, out: &mut Vec<Output>) {
        let now = inp.now_s;
        let v = inp.vehicle;
        let waited = now - self.phase_since_s;
        if !land {
            match self.cfg.autopilot {
                AutopilotKind::ArduPilot => {
                    // GUIDED holds the last position target without a stream.
                    self.in_control = false;
                    self.finish(
                        Outcome::Completed {
                            interrupted,
                            landed: false,
                        },
                        out,
                    );
                }
                AutopilotKind::Px4 => {
                    // OFFBOARD would fail over 1 s after our stream stops: hand over to Hold.
                    if v.companion_mode && waited < END_CONFIRM_TIMEOUT_S {
                        self.in_control = false;
                        self.stream(now, out);
                        self.command(Command::Hold, now, out);
                    } else {
                        if v.companion_mode {
                            out.push(Output::Event(Event::Warning {
                                message: format!(
                                    "the vehicle did not leave OFFBOARD for Hold within {END_CONFIRM_TIMEOUT_S} s; its offboard-loss failsafe will take over"
                                ),
                            }));
                        }
                        self.finish(
                            Outcome::Completed {
                                interrupted,
                                landed: false,
                            },
                            out,
                        );
                    }
                }
            }
            return;
        }
        self.in_control = false;
        if v.companion_mode && v.armed {
            if waited > END_CONFIRM_TIMEOUT_S {
                self.finish(
                    Outcome::Failed {
                        reason: format!(
                            "the vehicle did not switch to land within {END_CONFIRM_TIMEOUT_S} s (still {})",
                            v.mode_name
                        ),
                    },
                    out,
                );
                return;
            }
            if self.cfg.autopilot == AutopilotKind::Px4 {
                self.stream(now, out);
            }
            self.command(Command::Land, now, out);
        } else if !v.armed {
            self.finish(
                Outcome::Completed {
                    interrupted,
                    landed: true,
                },
                out,
            );
        } else if waited > LAND_TIMEOUT_S {
            self.finish(
                Outcome::Failed {
                    reason: format!("no touchdown (disarm) within {LAND_TIMEOUT_S} s of landing"),
                },
                out,
            );
        }
    }
}

#[cfg(test)]
mod tests;
