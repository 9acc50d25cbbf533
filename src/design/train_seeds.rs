//! Every seed of a design config trained, in parallel, each into its own directory: the
//! stop-and-go trainer ([`crate::design::train::train`]) or, for a cruise design, the cruise
//! trainer ([`crate::design::cruise_train::train`]).

use std::path::Path;

use crate::design::train::{train, DesignTrainError, DesignTrainOptions};
use crate::record::EpisodeLog;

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
    crate::seeds::for_each_seed(seeds, threads, |seed| {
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
        crate::design::cruise_train::train(&o, &mut |e| on_episode(seed, e))?
    } else {
        train(&o, &mut |e| on_episode(seed, e))?
    };
    let d = crate::seeds::seed_dir(dir, seed);
    r.table.save(&d.join("qtable.json"))?;
    qavoid_sitl::contract::config::write_atomic(
        &d.join("training.csv"),
        crate::seeds::training_csv(&r.log).as_bytes(),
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
