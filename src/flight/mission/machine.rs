//! The mission state machine itself ([`Mission`]): the step every message calls, the setpoint
//! stream, and the stop-and-go avoidance loop (decide, fly to the next pose, decide again);
//! pre-flight and take-off are in `takeoff`, holding and landing in `ending`, the cruise loop
//! in `cruising`.

use qavoid_sitl::contract::geometry::{wrap_pi, Vec3};
use qavoid_sitl::contract::scan::Scan;

use super::config::MissionConfig;
use super::record::{DecisionRecord, ScanSummary};
use super::rules::*;
use super::target::CruiseTarget;
use super::types::{Command, Event, Inputs, MissionStats, Outcome, Output};
use crate::flight::policy::proposal::Policy;
use crate::flight::pose::Pose;
use crate::flight::safety::{choose, SafetyRules};

#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum Phase {
    Preflight,
    Takeoff,
    Avoid,
    LidarWait,
    Ending { land: bool, interrupted: bool },
    Done,
}

impl Phase {
    pub(super) fn name(&self) -> &'static str {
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
        speed_mps: None,
    }
}

/// The state machine.
#[derive(Debug, Clone)]
pub struct Mission {
    pub(super) cfg: MissionConfig,
    pub(super) phase: Phase,
    pub(super) phase_since_s: f64,
    /// We saw the vehicle in OFFBOARD/GUIDED and armed after we asked: from then on a mode
    /// change away from it is the pilot's.
    pub(super) in_control: bool,
    pub(super) link_lost: bool,
    pub(super) outcome: Option<Outcome>,
    /// Where the setpoint stream points (take-off, move target or hold).
    pub(super) target: Option<Pose>,
    pub(super) target_since_s: f64,
    /// The take-off point (altitude reference for "airborne").
    pub(super) origin: Option<Pose>,
    /// When the next setpoint of the stream is due (vehicle clock; a schedule, so the stream
    /// averages [`SETPOINT_PERIOD_S`] whatever the clock's step).
    pub(super) next_setpoint_s: f64,
    pub(super) last_command_s: [f64; 5],
    pub(super) avoid_since_s: f64,
    pub(super) last_pos: Option<Vec3>,
    /// Cruise flight's moving target (`None` until the first cruise decision).
    pub(super) carrot: Option<CruiseTarget>,
    /// When the next cruise decision is due, seconds of the vehicle's clock.
    pub(super) next_decision_s: f64,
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
            next_setpoint_s: f64::NEG_INFINITY,
            last_command_s: [f64::NEG_INFINITY; 5],
            avoid_since_s: 0.0,
            last_pos: None,
            carrot: None,
            next_decision_s: f64::NEG_INFINITY,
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
        // Link loss: stop commanding entirely; a vehicle taken over: yield.
        if !self.link_holds(inp, out) {
            return;
        }
        if let Some((pose, _)) = inp.pose {
            if matches!(self.phase, Phase::Avoid | Phase::LidarWait) {
                if let Some(last) = self.last_pos {
                    self.stats.distance_m += (pose.pos_ned_m - last).xy().norm();
                }
                self.stats.avoid_time_s = now - self.avoid_since_s;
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
            Phase::Avoid if self.cfg.cruise.is_some() => self.cruise(inp, policy, out),
            Phase::Avoid => self.avoid(inp, policy, out),
            Phase::LidarWait => self.lidar_wait(inp, out),
            Phase::Ending { land, interrupted } => self.ending(land, interrupted, inp, out),
            Phase::Done => {}
        }
    }

    /// The link and control checks of a step: `false` when the step ends here (the link is
    /// lost, with the pre-flight timeout; the link came back or stands with someone else in
    /// control, and the mission yields). A link that came back to a vehicle still in the
    /// companion's hands resumes from where the vehicle is.
    fn link_holds(&mut self, inp: &Inputs, out: &mut Vec<Output>) -> bool {
        let now = inp.now_s;
        let hb_age = inp.heartbeat_age_s.unwrap_or(f64::INFINITY);
        if hb_age > HEARTBEAT_LOST_TIMEOUT_S {
            if !self.link_lost && inp.heartbeat_age_s.is_some() {
                self.link_lost = true;
                self.stats.link_losses += 1;
                out.push(Output::Event(Event::LinkLost { age_s: hb_age }));
            }
            // The vehicle's clock stops with the vehicle: the HEARTBEAT's own (wall) age counts.
            if self.phase == Phase::Preflight
                && (now - self.phase_since_s > PREFLIGHT_TIMEOUT_S
                    || inp.heartbeat_age_s.is_some_and(|a| a > PREFLIGHT_TIMEOUT_S))
            {
                self.finish(
                    Outcome::Failed {
                        reason: format!(
                            "no autopilot HEARTBEAT for {PREFLIGHT_TIMEOUT_S} s before take-off"
                        ),
                    },
                    out,
                );
            }
            return false;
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
                return false;
            }
            if self.in_control {
                // Resume from where the vehicle is now: hold there, then decide anew (a
                // cruise's moving target starts again at the vehicle).
                if let Some((pose, _)) = inp.pose {
                    self.set_target(pose, now);
                }
                self.carrot = None;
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
            return false;
        }
        true
    }

    pub(super) fn enter(&mut self, phase: Phase, now: f64, out: &mut Vec<Output>) {
        self.phase = phase;
        self.phase_since_s = now;
        out.push(Output::Event(Event::Phase {
            phase: phase.name(),
        }));
    }

    pub(super) fn finish(&mut self, outcome: Outcome, out: &mut Vec<Output>) {
        self.outcome = Some(outcome);
        self.phase = Phase::Done;
        out.push(Output::Event(Event::Phase { phase: "done" }));
    }

    /// `pose` at the asked altitude once airborne (avoiding, waiting for the lidar, ending
    /// from there): every move and every hold is flown at `altitude_m`, not at the height the
    /// vehicle had when take-off was judged complete (within [`TAKEOFF_ALT_TOL_M`]) or when a
    /// hold began, which would keep a whole flight up to that much low. During take-off (an
    /// interrupt then stops where the vehicle is) the pose is kept as it is.
    pub(super) fn at_altitude(&self, mut pose: Pose) -> Pose {
        if matches!(
            self.phase,
            Phase::Avoid | Phase::LidarWait | Phase::Ending { .. }
        ) {
            pose.pos_ned_m.z = -self.cfg.altitude_m;
        }
        pose
    }

    pub(super) fn set_target(&mut self, pose: Pose, now: f64) {
        self.target = Some(self.at_altitude(pose));
        self.target_since_s = now;
        self.next_setpoint_s = f64::NEG_INFINITY; // send the new one at once
    }

    /// Sends a command unless the same one was sent less than [`COMMAND_RETRY_S`] ago.
    pub(super) fn command(&mut self, c: Command, now: f64, out: &mut Vec<Output>) {
        let slot = command_slot(&c);
        if now - self.last_command_s[slot] >= COMMAND_RETRY_S {
            self.last_command_s[slot] = now;
            out.push(Output::Command(c));
        }
    }

    /// Streams the target at [`SETPOINT_PERIOD_S`]; never outside the fence.
    pub(super) fn stream(&mut self, now: f64, out: &mut Vec<Output>) {
        let Some(mut t) = self.target else { return };
        if !self.setpoint_due(now) {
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
        out.push(Output::Setpoint(t));
    }

    /// Whether a setpoint of the stream is due at `now` (then the next one is booked a
    /// period later; after a pause, a period from now).
    pub(super) fn setpoint_due(&mut self, now: f64) -> bool {
        if now + 1e-9 < self.next_setpoint_s {
            return false;
        }
        self.next_setpoint_s = if now - self.next_setpoint_s < SETPOINT_PERIOD_S {
            self.next_setpoint_s + SETPOINT_PERIOD_S
        } else {
            now + SETPOINT_PERIOD_S
        };
        true
    }

    pub(super) fn lidar_fresh(inp: &Inputs) -> bool {
        matches!(inp.scan, Some((_, age)) if age <= LIDAR_STALE_TIMEOUT_S)
    }

    pub(super) fn reached(&self, pose: &Pose, t: &Pose) -> bool {
        (pose.pos_ned_m - t.pos_ned_m).norm() < self.cfg.reach_pos_m
            && wrap_pi(pose.yaw_rad - t.yaw_rad).abs().to_degrees() < self.cfg.reach_yaw_deg
    }

    pub(super) fn avoid(&mut self, inp: &Inputs, policy: &mut dyn Policy, out: &mut Vec<Output>) {
        let now = inp.now_s;
        let Some((pose, _)) = inp.pose else {
            self.stream(now, out);
            return;
        };
        if !Self::lidar_fresh(inp) {
            self.hold_for_lidar(inp, pose, out);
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
            if self.ends_before_deciding(inp, &pose, policy, out) {
                return;
            }
            self.decide(scan, &pose, now, policy, out);
        }
        self.stream(now, out);
    }

    /// At a decision point: ends the flight (and returns true) when the asked decisions or
    /// duration are flown, or when a policy with a goal says the route is over; otherwise
    /// passes on its progress.
    pub(super) fn ends_before_deciding(
        &mut self,
        inp: &Inputs,
        pose: &Pose,
        policy: &mut dyn Policy,
        out: &mut Vec<Output>,
    ) -> bool {
        let now = inp.now_s;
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
            return true;
        }
        // A policy with a goal: its progress, and the end of the route (or a give-up).
        let report = policy.report(pose, now);
        for message in report.messages {
            out.push(Output::Event(Event::Progress { message }));
        }
        if let Some(end) = report.end {
            out.push(Output::Event(Event::Progress {
                message: end.reason,
            }));
            self.begin_end(false, end.land, inp, out);
            return true;
        }
        false
    }

    /// The lidar went stale in the avoidance loop: hold where the vehicle is until it returns.
    pub(super) fn hold_for_lidar(&mut self, inp: &Inputs, pose: Pose, out: &mut Vec<Output>) {
        let now = inp.now_s;
        let age_s = inp.scan.map_or(f64::INFINITY, |(_, a)| a);
        self.stats.lidar_stale_events += 1;
        out.push(Output::Event(Event::LidarStale { age_s }));
        self.carrot = None;
        self.set_target(pose, now);
        self.enter(Phase::LidarWait, now, out);
        self.stream(now, out);
    }

    pub(super) fn decide(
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

    pub(super) fn lidar_wait(&mut self, inp: &Inputs, out: &mut Vec<Output>) {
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
}
