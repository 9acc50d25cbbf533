//! `qavoid eval --suite FILE --goals N`: N random start/goal pairs per suite world (goals
//! 10-40 m away), flown by every goal pilot (`qavoid::goal::eval::GoalPilot`) on the same
//! pairs, in the environment of the table given (its config and simulator); one Markdown row
//! (or JSON) per world x pilot: reach rate, eq. 12 events, contacts, give-ups, time and path
//! against the straight line. `--seed` draws the pairs (the same seed, the same pairs).

use std::path::Path;
use std::sync::Arc;

use qavoid_sitl::world::World;

use super::super::common::InputError;
use qavoid::design::policy::DesignPolicy;
use qavoid::env::Env;
use qavoid::goal::eval::{fly_goals, goal_pairs, GoalEvalOptions, GoalRow, GoalRun, Pilot};
use qavoid::record::Trajectory;
use qavoid::suite::Suite;

/// A goal's clearance from every obstacle surface, metres.
pub const GOAL_CLEARANCE_M: f64 = 2.0;

pub fn run(
    suite_path: &Path,
    table: &Path,
    pairs: u32,
    seed: u64,
    json: bool,
    pictures: Option<&Path>,
    ground_clearance_m: f64,
) -> anyhow::Result<()> {
    if pairs == 0 {
        return Err(InputError("--goals 0: give at least 1 pair per world".into()).into());
    }
    if let Some(d) = pictures {
        qavoid_sitl::contract::config::check_output_dir(d)?;
        std::fs::create_dir_all(d)
            .map_err(|e| InputError(format!("cannot create {}: {e}", d.display())))?;
    }
    let sf = Suite::load(suite_path)?;
    let t = qavoid::provenance::load_table(table)?;
    let mut cfg = qavoid::provenance::design_config(&t.meta)?.paper_config();
    // Goals are flown in physics, as flight flies them, whatever the table trained in.
    cfg.sim.fidelity = qavoid::config::Fidelity::Physics;
    let sim = qavoid::provenance::sim(&t.meta)?;
    // A goal-conditioned table flies too, on the same pairs; a goal-free one only lends its
    // environment (the baselines are not trained).
    let learned = t.design().goal.is_some().then(|| DesignPolicy::new(t));
    let pilots: Vec<Pilot> = Pilot::BASELINES
        .into_iter()
        .chain(learned.as_ref().map(Pilot::Learned))
        .collect();
    // (A world flown below the clearance keeps every return: the rule is off below it.)
    let ground =
        qavoid::ground::GroundFilter::from_flag("--ground-clearance-m", ground_clearance_m, None)
            .map_err(InputError)?;
    let opts = GoalEvalOptions {
        pairs,
        seed,
        shield_m: cfg.reward.d_collision_m,
        ground,
        ..GoalEvalOptions::default()
    };
    let mut rows = Vec::new();
    for w in &sf.suite.worlds {
        let world: Arc<World> = Arc::new(w.build(&sf.path)?);
        let mut env = Env::new(&cfg, sim.clone(), world.clone(), opts.seed)?;
        // Goals keep the planners' margin (shield + 0.3 m) and a little more from every
        // obstacle surface: a goal 1.3 m from a post can only be reached by grazing it.
        let clearance_m = GOAL_CLEARANCE_M.max(cfg.training.start_clearance_m);
        let pairs = goal_pairs(&mut env, &world, clearance_m, &opts)?;
        let drawn = pilots.last().map(Pilot::kind);
        for pilot in &pilots {
            let runs = fly_goals(&cfg, sim.clone(), world.clone(), *pilot, &pairs, &opts)?;
            rows.push(GoalRow::of(&w.name, pilot.kind(), &runs));
            if let (Some(dir), true) = (pictures, Some(pilot.kind()) == drawn) {
                let png = dir.join(format!("goals-{}.png", w.name));
                draw(&png, &w.name, &world, &runs, pilot.kind().name())?;
                eprintln!("picture: {}", png.display());
            }
        }
    }
    if json {
        println!("{}", serde_json::to_string_pretty(&rows)?);
        return Ok(());
    }
    println!(
        "goals: suite `{}`, {pairs} pairs per world (seed {:#x}), goals {}-{} m away and {GOAL_CLEARANCE_M} m clear, shield {} m",
        sf.suite.name, opts.seed, opts.min_distance_m, opts.max_distance_m, opts.shield_m
    );
    println!("| world | pilot | pairs | reached | eq. 12 | contacts | gave up | time (s) | path / straight |");
    println!("|---|---|---|---|---|---|---|---|---|");
    for r in &rows {
        println!(
            "| {} | {} | {} | {:.0}% | {} | {} | {} | {} | {} |",
            r.world,
            r.pilot.name(),
            r.pairs,
            100.0 * r.reach_rate,
            r.eq12_events,
            r.contacts,
            r.gave_up,
            or_dash(r.mean_time_s, 1),
            or_dash(r.mean_path_ratio, 2)
        );
    }
    Ok(())
}

/// A mean with `decimals`, or "-" when there is nothing to average (a pilot that reached no
/// goal has no time or path ratio).
fn or_dash(v: f64, decimals: usize) -> String {
    if v.is_finite() {
        format!("{v:.decimals$}")
    } else {
        "-".into()
    }
}

/// The first flights of a pilot over the world, each with its goal.
fn draw(
    png: &Path,
    name: &str,
    world: &World,
    runs: &[GoalRun],
    pilot: &str,
) -> anyhow::Result<()> {
    let trajectories: Vec<Trajectory> = runs
        .iter()
        .take(PICTURE_FLIGHTS)
        .enumerate()
        .map(|(i, r)| Trajectory {
            points_ne_m: r.path_ne_m.clone(),
            collision: false,
            contact: r.contact,
            label: format!(
                "pair {}: {}",
                i + 1,
                if r.reached {
                    format!("reached, {:.2} x", r.path_m / r.straight_m.max(1e-9))
                } else if r.gave_up {
                    "gave up".into()
                } else {
                    "not reached".into()
                }
            ),
            goal_ne_m: Some(r.goal_ne_m),
        })
        .collect();
    // The suite's name for the world (its generated world's own name is a seed's).
    let title = if name == world.name {
        format!("goals in {name} ({pilot}, physics, shield on)")
    } else {
        format!(
            "goals in {name} (world {}, {pilot}, physics, shield on)",
            world.name
        )
    };
    qavoid::figures::world_map(png, world, &trajectories, &[], &title)?;
    Ok(())
}

/// Flights drawn per world picture (more hide each other).
const PICTURE_FLIGHTS: usize = 8;
