//! Every seed of a design config trained, in parallel, each into its own directory: the
//! stop-and-go trainer ([`crate::offline::train::design::train`]) or, for a cruise design, the cruise
//! trainer ([`crate::offline::train::cruise::train`]).

use std::path::Path;

use crate::offline::record::EpisodeLog;
use crate::offline::train::design::{train, DesignTrainError, DesignTrainOptions};

/// What one seed of [`train_seeds`] did.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct SeedRun {
    pub seed: u64,
    pub episodes: u32,
    pub agent_steps: u64,
    pub wall_s: f64,
    pub visited_states: usize,
    pub interrupted: bool,
}

/// Trains `seeds` on `threads` threads, each into `dir/seed-N/` (`qtable.json`,
/// `training.csv`); `on_episode(seed, log)` sees every episode of every seed.
pub fn train_seeds(
    opts: &DesignTrainOptions,
    seeds: &[u64],
    dir: &Path,
    threads: usize,
    on_episode: &(dyn Fn(u64, &EpisodeLog) + Sync),
) -> Result<Vec<SeedRun>, DesignTrainError> {
    crate::offline::seeds::for_each_seed(seeds, threads, |seed| {
        train_one(opts, seed, dir, on_episode)
    })
}

fn train_one(
    opts: &DesignTrainOptions,
    seed: u64,
    dir: &Path,
    on_episode: &(dyn Fn(u64, &EpisodeLog) + Sync),
) -> Result<SeedRun, DesignTrainError> {
    let mut o = opts.clone();
    o.seed = seed;
    // A cruise design (issue 19) flies its own environment, by the same Q-learning.
    let r = if o.config.design.cruise.is_some() {
        crate::offline::train::cruise::train(&o, &mut |e| on_episode(seed, e))?
    } else {
        train(&o, &mut |e| on_episode(seed, e))?
    };
    let d = crate::offline::seeds::seed_dir(dir, seed);
    r.table.save(&d.join("qtable.json"))?;
    qavoid_sitl::contract::config::write_atomic(
        &d.join("training.csv"),
        crate::offline::seeds::training_csv(&r.log).as_bytes(),
    )?;
    Ok(SeedRun {
        seed,
        episodes: r.log.len() as u32,
        agent_steps: r.agent_steps,
        wall_s: r.wall_s,
        visited_states: r.table.visited_states(),
        interrupted: r.table.meta.interrupted,
    })
}
