//! `qavoid eval --suite FILE --goals N`: N random start/goal pairs per suite world (goals
//! 10-40 m away), flown by every goal pilot (`qavoid::goal::eval::GoalPilot`) on the same
//! pairs, in the environment of the table given (its config and simulator); one Markdown row
//! (or JSON) per world x pilot: reach rate, eq. 12 events, contacts, give-ups, time and path
//! against the straight line. `--seed` draws the pairs (the same seed, the same pairs).

use std::path::Path;
use std::sync::Arc;

use qavoid_sitl::world::World;

use super::super::common::InputError;
use qavoid::env::Env;
use qavoid::goal::eval::{fly_goals, goal_pairs, GoalEvalOptions, GoalPilot, GoalRow};
use qavoid::suite::Suite;

/// A goal's clearance from every obstacle surface, metres.
pub const GOAL_CLEARANCE_M: f64 = 2.0;

pub fn run(
    suite_path: &Path,
    table: &Path,
    pairs: u32,
    seed: u64,
    json: bool,
) -> anyhow::Result<()> {
    if pairs == 0 {
        return Err(InputError("--goals 0: give at least 1 pair per world".into()).into());
    }
    let sf = Suite::load(suite_path)?;
    let t = qavoid::provenance::load_design_table(table)?;
    let cfg = qavoid::provenance::design_config(&t.meta)?.paper_config();
    let sim = qavoid::provenance::design_sim(&t.meta)?;
    let opts = GoalEvalOptions {
        pairs,
        seed,
        shield_m: cfg.reward.d_collision_m,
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
        for pilot in GoalPilot::ALL {
            let runs = fly_goals(&cfg, sim.clone(), world.clone(), pilot, &pairs, &opts)?;
            rows.push(GoalRow::of(&w.name, pilot, &runs));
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
            "| {} | {} | {} | {:.0}% | {} | {} | {} | {:.1} | {:.2} |",
            r.world,
            r.pilot.name(),
            r.pairs,
            100.0 * r.reach_rate,
            r.eq12_events,
            r.contacts,
            r.gave_up,
            r.mean_time_s,
            r.mean_path_ratio
        );
    }
    Ok(())
}
