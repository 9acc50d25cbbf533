//! A cruise table on goal evaluation's pairs (`qavoid eval --goals`): each pair flown in the
//! physics [`CruiseEnv`] from the very start the other pilots fly from (`Env::reset` of the
//! pair's seed), decision after decision through the one cruise decision rule
//! ([`choose_cruise`]), until the goal is reached (within the follower's acceptance radius),
//! a contact, no progress for the follower's window, or the time cap. The vehicle's response
//! is drawn per pair from the table's training ranges (seeded by the pair), so the numbers hold
//! over the controllers the table was trained for, not one. Offline only.

use std::sync::Arc;

use qavoid_sitl::sim::SimConfig;
use qavoid_sitl::world::World;

use crate::config::PaperConfig;
use crate::flight::goal::geo::PointNe;
use crate::flight::policy::cruise_policy::CruisePolicy;
use crate::flight::safety::choose_cruise;
use crate::offline::cruise_env::CruiseEnv;
use crate::offline::env::{mix_seed, Env, EnvError};
use crate::offline::eval::cruise_stats::{ContactNote, CruiseStats};
use crate::offline::eval::goals::{GoalEvalOptions, GoalRun};
use crate::offline::train::cruise::{cruise_rules, observe};
use crate::offline::view::SensorView;

/// The longest a cruise flight to one goal may take, seconds of vehicle time (a 40 m leg at
/// walking pace fits three times over).
pub const CRUISE_TIME_CAP_S: f64 = 120.0;

/// One flight: the run as every pilot reports it, and the speed along the path.
#[derive(Debug, Clone, PartialEq)]
pub struct CruiseRun {
    pub run: GoalRun,
    /// `(time_s, path_m, speed_mps)` at every setpoint period (truth), for the speed figure.
    pub trace: Vec<[f64; 3]>,
    /// What limited the flight, counted.
    pub stats: CruiseStats,
}

/// Flies `policy` to every pair in `world`; `ranges` from the table's training config (`None`:
/// the simulator's own cascade, no latency).
pub fn fly_goals_cruise(
    cfg: &PaperConfig,
    sim: SimConfig,
    world: Arc<World>,
    policy: &CruisePolicy,
    ranges: Option<qavoid_sitl::control::ResponseRanges>,
    pairs: &[(u64, PointNe)],
    opts: &GoalEvalOptions,
) -> Result<Vec<CruiseRun>, EnvError> {
    let mut starts = Env::new(cfg, sim.clone(), world.clone(), opts.seed)?;
    let mut out = Vec::with_capacity(pairs.len());
    for &(seed, goal) in pairs {
        starts.reset(seed)?;
        let (start, yaw) = starts.pose();
        let mut env = CruiseEnv::new(
            crate::offline::env::env_sim_config(cfg, sim.clone()),
            world.clone(),
            policy.cruise(),
            ranges.clone(),
            mix_seed(seed, 0xC2),
        )?;
        env.reset_at(start, yaw);
        let mut p = policy.clone();
        p.set_goal(Some(goal));
        out.push(fly_one(&mut env, &mut p, goal, opts));
    }
    Ok(out)
}

/// Decisions kept before a contact, for [`CruiseStats::contacts`].
const CONTACT_HISTORY: usize = 8;

/// One pair, from where `env` was reset.
fn fly_one(
    env: &mut CruiseEnv,
    policy: &mut CruisePolicy,
    goal: PointNe,
    opts: &GoalEvalOptions,
) -> CruiseRun {
    let rules = cruise_rules(policy);
    let flown = opts.sensor.unwrap_or(policy.table.design().sensor);
    let mut view = SensorView::new(flown).with_ground(opts.ground);
    let reward = PaperConfig::with_world("-").reward;
    let start = env.truth_ne_m();
    let radius_m = opts.follow.default_acceptance_m;
    let t0 = env.time_s();
    let mut run = GoalRun::start(start, goal, radius_m);
    let mut trace = vec![[0.0, 0.0, 0.0]];
    let mut stats = CruiseStats::new(policy.cruise().speeds_mps.len());
    stats.flights = 1;
    let slice_s = 1.0 / crate::offline::cruise_env::SETPOINT_HZ;
    let (mut best_m, mut best_t) = (f64::INFINITY, 0.0);
    let mut recent: Vec<ContactNote> = Vec::with_capacity(CONTACT_HISTORY);
    loop {
        let now = observe(env, policy, &mut view);
        let t = env.time_s() - t0;
        let here = now.motion.pose.pos_ned_m;
        let d_m = (goal.north_m - here.x).hypot(goal.east_m - here.y);
        if d_m < best_m - opts.follow.min_gain_m {
            (best_m, best_t) = (d_m, t);
        }
        if t - best_t > opts.follow.unreachable_after_s {
            run.gave_up = true;
            break;
        }
        if t >= CRUISE_TIME_CAP_S {
            break;
        }
        let proposal = policy.proposal(now.row, &now.motion, None);
        let rules = rules.braking_as(policy.cruise().brake);
        let d = choose_cruise(&proposal, policy.seen(&now.scan), &now.motion, &rules);
        policy.flew(d.command.heading_rad);
        let note = count_decision(&mut stats, policy, env, &now, &proposal, &d);
        if recent.len() == CONTACT_HISTORY {
            recent.remove(0);
        }
        recent.push(note);
        // Every setpoint period: the position (the path drawn) and the speed (the trace's
        // time and path are filled in from the positions at the end).
        let path_ne_m = &mut run.path_ne_m;
        let st = env.step(&d.command, Some((goal, radius_m)), &mut |p, v| {
            trace.push([0.0, 0.0, v]);
            stats.sample(v, slice_s);
            path_ne_m.push(p);
        });
        run.path_m += st.path_m;
        run.decisions += 1;
        run.eq12 |= st
            .min_range_m
            .is_some_and(|m| reward.w_t * m < reward.d_collision_m);
        if st.contact {
            run.contact = true;
            if let Some(last) = recent.last_mut() {
                last.speed_mps = env.speed_mps();
            }
            stats.contacts.push(std::mem::take(&mut recent));
            break;
        }
        if st.arrived {
            run.reached = true;
            break;
        }
    }
    run.time_s = env.time_s() - t0;
    stats.path(&run.path_ne_m, slice_s, run.straight_m);
    fill_trace(
        &mut trace,
        &run.path_ne_m,
        crate::offline::cruise_env::SETPOINT_HZ,
    );
    CruiseRun { run, trace, stats }
}

/// Counts one decision into `stats`; what a contact after it would be noted with.
fn count_decision(
    stats: &mut CruiseStats,
    policy: &CruisePolicy,
    env: &CruiseEnv,
    now: &crate::offline::train::cruise::Observed,
    proposal: &crate::flight::policy::cruise::CruiseProposal,
    d: &crate::flight::safety::CruiseDecision,
) -> ContactNote {
    let level = |v: f64| policy.cruise().speeds_mps.iter().position(|&s| s == v);
    stats.decisions += 1;
    stats.braking += u32::from(d.braking);
    stats.all_refused += u32::from(d.action.is_none() && !d.braking);
    stats.overridden += u32::from(d.overridden());
    if d.action.is_some() {
        if let Some(n) = level(d.command.speed_mps).and_then(|i| stats.level_flown.get_mut(i)) {
            *n += 1;
        }
    }
    if let Some(c) = proposal.candidates.first() {
        let b = policy.cruise().brake;
        let rel = qavoid_sitl::contract::geometry::wrap_180(
            -(c.command.heading_rad - now.motion.pose.yaw_rad).to_degrees(),
        );
        let need_m = b.need_m(
            policy.cruise().top_speed_mps(),
            now.motion.ground_speed_mps(),
        );
        if b.unseen_at(policy.seen(&now.scan), &now.motion, rel, need_m)
            .is_some()
        {
            stats.top_refused_sight += 1;
        } else if b.blocking_within(&now.scan, rel, need_m).is_some() {
            stats.top_refused_return += 1;
        }
    }
    let picked = proposal.candidates.first().map(|c| c.command.speed_mps);
    if let Some(n) = picked
        .and_then(level)
        .and_then(|i| stats.level_picked.get_mut(i))
    {
        *n += 1;
    }
    let travel = now.motion.travel_left_deg().unwrap_or(0.0);
    let heading_left_deg = -(d.command.heading_rad - now.motion.pose.yaw_rad).to_degrees();
    let turn_deg = qavoid_sitl::contract::geometry::wrap_180(heading_left_deg - travel);
    stats.turned_deg += turn_deg.abs();
    let [n, e] = env.truth_ne_m();
    let at = qavoid_sitl::contract::geometry::Vec3::new(n, e, -env.world().altitude_m);
    let tilt = env.tilt();
    ContactNote {
        speed_mps: 0.0,
        decision_speed_mps: now.motion.ground_speed_mps(),
        travel_deg: now.motion.travel_left_deg(),
        tilt_deg: tilt.roll_rad.hypot(tilt.pitch_rad).to_degrees(),
        returns: now
            .scan
            .beams
            .iter()
            .filter(|b| b.range_m.is_some())
            .count() as u32,
        braking: d.braking,
        turn_deg,
        command_mps: d.command.speed_mps,
        nearest: now
            .scan
            .beams
            .iter()
            .filter_map(|b| b.range_m.map(|r| (r, b.angle_deg)))
            .min_by(|a, b| a.0.total_cmp(&b.0)),
        clearance_m: env.world().distance_to_obstacles(&at),
    }
}

/// Time and path of every trace sample from the positions flown (one per setpoint period).
fn fill_trace(trace: &mut [[f64; 3]], path_ne_m: &[[f64; 2]], hz: f64) {
    let mut s = 0.0;
    for (i, t) in trace.iter_mut().enumerate().skip(1) {
        if let (Some(a), Some(b)) = (path_ne_m.get(i - 1), path_ne_m.get(i)) {
            s += (b[0] - a[0]).hypot(b[1] - a[1]);
        }
        t[0] = i as f64 / hz;
        t[1] = s;
    }
}
