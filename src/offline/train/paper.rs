//! Offline training (the paper's protocol): the paper's config as the preset design it is,
//! trained in its one world by the one training loop ([`crate::offline::train::episode::run`] over
//! [`DecisionEpisodes`]), one seed or many in parallel ([`for_each_seed`], also the long
//! flights'), and the run directory it leaves behind (`qtable.json`, `training.csv`,
//! `summary.json`, Figs. 8-10).
//!
//! Reproducible: every random stream derives from the seed (start poses per episode, the agent's
//! exploration and tie-breaking, the simulator's noise), so the same seed gives the same table,
//! bit for bit, whatever the thread count.

use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;
use std::sync::Arc;
use std::time::Instant;

use qavoid_sitl::contract::config::{write_atomic, ConfigError};
use qavoid_sitl::sim::SimConfig;
use qavoid_sitl::world::World;

use crate::config::PaperConfig;
use crate::flight::policy::qtable::QTableError;
use crate::flight::policy::table::{DesignMeta, DesignTable};
use crate::offline::env::{env_sim_config, mix_seed, Env, EnvError};
use crate::offline::eval::paper::{evaluate, EvalOptions, EvalReport};
use crate::offline::figures::{self, FigureError};
use crate::offline::record::EpisodeLog;
pub use crate::offline::seeds::{for_each_seed, seed_dir, training_csv, Stats};
use crate::offline::train::design::{train_source, DecisionEpisodes, DesignTrainError, Worlds};
use crate::offline::train::long_flight::LongFlightConfig;

/// What to train.
#[derive(Debug, Clone)]
pub struct TrainOptions {
    /// The validated config.
    pub config: PaperConfig,
    /// The vehicle / simulator config (its physics step and lidar noise are replaced by the
    /// config's `[sim]` values).
    pub sim: SimConfig,
    pub world: Arc<World>,
    /// The world file as given (recorded in the table).
    pub world_path: String,
    pub seed: u64,
    /// Override the config's episode count.
    pub episodes: Option<u32>,
    /// Set to stop after the current episode (Ctrl-C); the table so far is kept.
    pub stop: Option<Arc<AtomicBool>>,
}

impl TrainOptions {
    /// Options from a config file (and optionally another world file), as `qavoid train` and
    /// `qavoid demo` build them: the config's world is resolved against the config file's
    /// directory, its vehicle file likewise (or the simulator's defaults).
    pub fn from_files(
        config_path: &Path,
        world_path: Option<&Path>,
        seed: u64,
    ) -> Result<TrainOptions, ConfigError> {
        let config = PaperConfig::load(config_path)?;
        let wp = match world_path {
            Some(w) => w.to_path_buf(),
            None => config.world_path(config_path),
        };
        let world = World::load(&wp).map_err(|e| match e {
            ConfigError::Read { path, source } => ConfigError::Read {
                path: PathBuf::from(format!(
                    "{} (the world named by `world` in {}, relative to its directory)",
                    path.display(),
                    config_path.display()
                )),
                source,
            },
            other => other,
        })?;
        let sim = match config.vehicle_path(config_path) {
            Some(v) => SimConfig::load(&v).map_err(|e| match e {
                ConfigError::Read { path, source } => ConfigError::Read {
                    path: PathBuf::from(format!(
                        "{} (the vehicle file named by `vehicle` in {}, relative to its \
                         directory)",
                        path.display(),
                        config_path.display()
                    )),
                    source,
                },
                other => other,
            })?,
            None => SimConfig::default(),
        };
        Ok(TrainOptions {
            config,
            sim,
            world: Arc::new(world),
            world_path: wp.display().to_string(),
            seed,
            episodes: None,
            stop: None,
        })
    }
}

/// The result of [`train`].
#[derive(Debug, Clone)]
pub struct TrainReport {
    pub table: DesignTable,
    pub log: Vec<EpisodeLog>,
    pub interrupted: bool,
    /// Agent decisions taken.
    pub agent_steps: u64,
    /// Simulated time flown, seconds.
    pub sim_time_s: f64,
    /// Wall-clock time of the episode loop, seconds (measured, for reports only).
    pub wall_s: f64,
    /// (state, action) pairs that crashed at least once.
    pub collided_pairs: usize,
}

/// Trains one seed. `on_episode` sees every finished episode (progress display).
pub fn train(
    opts: &TrainOptions,
    on_episode: &mut dyn FnMut(&EpisodeLog),
) -> Result<TrainReport, EnvError> {
    let cfg = &opts.config;
    let episodes = opts.episodes.unwrap_or(cfg.training.episodes);
    let sim = env_sim_config(cfg, opts.sim.clone());
    let env = Env::new(
        cfg,
        sim.clone(),
        opts.world.clone(),
        mix_seed(opts.seed, u64::MAX),
    )?;
    let sim_t0 = env.time_s();
    // The paper is a preset design: its table is the paper design's, trained in one world.
    let preset = LongFlightConfig::of_paper(cfg, opts.world_path.as_str());
    let table = DesignTable::new(DesignMeta {
        design: preset.design.clone(),
        config: crate::offline::provenance::record_training(&preset),
        sim: crate::offline::provenance::record(&sim),
        seed: opts.seed,
        episodes: 0,
        interrupted: false,
        worlds: vec![opts.world.name.clone()],
        world: Some(crate::offline::provenance::record(&*opts.world)),
        ensemble: None,
    });
    let source = DecisionEpisodes::new(Worlds::One(Box::new(env)), table, &preset, opts.seed);
    let stop = opts.stop.as_deref();
    let (source, r, learner, wall_s) =
        train_source(source, &cfg.training, opts.seed, episodes, stop, on_episode).map_err(
            |e| match e {
                DesignTrainError::Env(e) => e,
                DesignTrainError::Config(c) => EnvError::Config(c),
                // One world file, no goals: nothing else can fail.
                other => unreachable!("the paper's training draws no goals: {other}"),
            },
        )?;
    Ok(TrainReport {
        sim_time_s: source.sim_time_s() - sim_t0,
        table: source.into_table(),
        log: r.log,
        interrupted: r.interrupted,
        agent_steps: r.agent_steps,
        wall_s,
        collided_pairs: learner.collided_pairs(),
    })
}

/// A training run could not be completed or written.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    #[error(transparent)]
    Env(#[from] EnvError),
    #[error(transparent)]
    Write(#[from] ConfigError),
    #[error(transparent)]
    Table(#[from] QTableError),
    #[error(transparent)]
    Figure(#[from] FigureError),
    /// The config cannot be trained as it is (what and what to do, in words).
    #[error("{0}")]
    Input(String),
}

impl From<DesignTrainError> for RunError {
    fn from(e: DesignTrainError) -> Self {
        match e {
            DesignTrainError::Config(c) => RunError::Write(c),
            DesignTrainError::Env(e) => RunError::Env(e),
            DesignTrainError::Table(t) => RunError::Table(t),
            other @ DesignTrainError::NoGoal { .. } => RunError::Input(other.to_string()),
        }
    }
}

/// `summary.json` of one seed.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct RunSummary {
    pub seed: u64,
    pub world: String,
    pub episodes: u32,
    pub interrupted: bool,
    pub agent_steps: u64,
    pub wall_s: f64,
    pub agent_steps_per_s: f64,
    pub sim_time_s: f64,
    /// Episodes ended by the paper's collision rule while training.
    pub training_collisions: u32,
    pub training_contacts: u32,
    /// Mean episode reward and steps over the last 50 episodes (convergence, Fig. 8).
    pub last50_mean_reward: f64,
    pub last50_mean_steps: f64,
    /// States with at least one visited action, and visited (state, action) pairs.
    pub visited_states: usize,
    pub visited_pairs: usize,
    pub collided_pairs: usize,
    /// The greedy policy's evaluation after training (if asked).
    pub eval: Option<EvalReport>,
}

impl RunSummary {
    fn of(r: &TrainReport, eval: Option<EvalReport>) -> Self {
        let n = r.log.len();
        let tail = &r.log[n.saturating_sub(50)..];
        let m = tail.len().max(1) as f64;
        RunSummary {
            seed: r.table.meta.seed,
            world: r.table.meta.worlds.join(", "),
            episodes: n as u32,
            interrupted: r.interrupted,
            agent_steps: r.agent_steps,
            wall_s: r.wall_s,
            agent_steps_per_s: r.agent_steps as f64 / r.wall_s.max(1e-9),
            sim_time_s: r.sim_time_s,
            training_collisions: r.log.iter().filter(|e| e.collided).count() as u32,
            training_contacts: r.log.iter().filter(|e| e.contact).count() as u32,
            last50_mean_reward: tail.iter().map(|e| e.reward).sum::<f64>() / m,
            last50_mean_steps: tail.iter().map(|e| e.steps as f64).sum::<f64>() / m,
            visited_states: r.table.visited_states(),
            visited_pairs: r.table.visited_pairs(),
            collided_pairs: r.collided_pairs,
            eval,
        }
    }
}

fn write_json<T: serde::Serialize>(path: &Path, v: &T) -> Result<(), ConfigError> {
    let text = serde_json::to_string_pretty(v).expect("summaries serialise: numbers and strings");
    write_atomic(path, (text + "\n").as_bytes())
}

/// Trains one seed and writes its run directory: `qtable.json`, `training.csv`,
/// `summary.json`, `training.{png,svg}` (Fig. 8), `qtable.{png,svg}` (Fig. 9) and, when `eval`
/// is given, evaluates and writes `trajectories.{png,svg}` (Fig. 10). The table is written even
/// if training was interrupted.
pub fn run_seed(
    opts: &TrainOptions,
    dir: &Path,
    eval: Option<&EvalOptions>,
    on_episode: &mut dyn FnMut(&EpisodeLog),
) -> Result<RunSummary, RunError> {
    run_seed_with_log(opts, dir, eval, on_episode).map(|(s, _)| s)
}

/// [`run_seed`], also returning the episode log.
fn run_seed_with_log(
    opts: &TrainOptions,
    dir: &Path,
    eval: Option<&EvalOptions>,
    on_episode: &mut dyn FnMut(&EpisodeLog),
) -> Result<(RunSummary, Vec<EpisodeLog>), RunError> {
    let report = train(opts, on_episode)?;
    report.table.save(&dir.join("qtable.json"))?;
    write_atomic(
        &dir.join("training.csv"),
        training_csv(&report.log).as_bytes(),
    )?;
    let title = format!(
        "seed {}, {} episodes, {}",
        opts.seed,
        report.log.len(),
        opts.world.name
    );
    figures::training_curves(&dir.join("training.png"), &report.log, &title)?;
    figures::qtable_heatmap(&dir.join("qtable.png"), &report.table, &title)?;
    let ev = match eval {
        Some(e) if !report.interrupted => {
            let r = evaluate(&report.table, Some(opts.world.clone()), e)?;
            figures::world_map(
                &dir.join("trajectories.png"),
                &opts.world,
                &r.trajectories,
                &[],
                &format!(
                    "greedy policy, seed {}: {:.1}% of {} starts survive {} decisions",
                    opts.seed,
                    100.0 * r.success_rate,
                    r.starts,
                    r.steps
                ),
            )?;
            Some(r)
        }
        _ => None,
    };
    let summary = RunSummary::of(&report, ev);
    write_json(&dir.join("summary.json"), &summary)?;
    Ok((summary, report.log))
}

/// `summary.json` of a multi-seed run.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct SeedsSummary {
    pub seeds: Vec<u64>,
    /// Evaluation starts and decisions per start (0 when not evaluated).
    pub eval_starts: u32,
    pub eval_steps: u32,
    /// Evaluated greedy success rate over the seeds (interrupted seeds left out).
    pub success_rate: Option<Stats>,
    pub wall_s: f64,
    pub runs: Vec<RunSummary>,
}

/// Trains `seeds` in parallel on `threads` threads, each into `dir/seed-N/`, then writes
/// `dir/summary.json` with the spread of the evaluated success rate (when `eval` is given) and
/// `dir/training-seeds.{png,svg}` (Fig. 8 for every seed at once).
pub fn run_seeds(
    opts: &TrainOptions,
    seeds: &[u64],
    dir: &Path,
    eval: Option<&EvalOptions>,
    threads: usize,
    on_episode: &(dyn Fn(u64, &EpisodeLog) + Sync),
) -> Result<SeedsSummary, RunError> {
    let t0 = Instant::now();
    let results = for_each_seed(seeds, threads, |seed| {
        let o = TrainOptions {
            seed,
            ..opts.clone()
        };
        run_seed_with_log(&o, &seed_dir(dir, seed), eval, &mut |e| on_episode(seed, e))
    })?;
    let mut runs = Vec::new();
    let mut logs = Vec::new();
    for (s, log) in results {
        logs.push((s.seed, log));
        runs.push(s);
    }
    figures::seeds_curves(
        &dir.join("training-seeds.png"),
        &logs,
        &format!("{} seeds, {}", logs.len(), opts.world.name),
    )?;
    let rates: Vec<f64> = runs
        .iter()
        .filter_map(|r| r.eval.as_ref().map(|e| e.success_rate))
        .collect();
    let s = SeedsSummary {
        seeds: runs.iter().map(|r| r.seed).collect(),
        eval_starts: eval.map_or(0, |e| e.starts),
        eval_steps: eval.map_or(0, |e| e.steps),
        success_rate: (!rates.is_empty()).then(|| Stats::of(&rates)),
        wall_s: t0.elapsed().as_secs_f64(),
        runs,
    };
    write_json(&dir.join("summary.json"), &s)?;
    Ok(s)
}

/// The files [`run_seed`] writes into its directory.
pub const RUN_FILES: &[&str] = &[
    "qtable.json",
    "training.csv",
    "summary.json",
    "training.png",
    "training.svg",
    "qtable.png",
    "qtable.svg",
    "trajectories.png",
    "trajectories.svg",
];

/// Checks, before any training, that every file a run will write can be written: `dir` (and
/// with several `seeds`, each `dir/seed-N/`) is or can become a writable directory, and no
/// output name is taken by a directory. A bad `--out` is refused in milliseconds instead of
/// after the training it would have thrown away.
pub fn check_run_dir(dir: &Path, seeds: &[u64]) -> Result<(), ConfigError> {
    use qavoid_sitl::contract::config::{check_output_dir, check_output_file};
    check_output_dir(dir)?;
    let seed_dirs: Vec<PathBuf> = if seeds.len() > 1 {
        for f in ["summary.json", "training-seeds.png", "training-seeds.svg"] {
            check_output_file(&dir.join(f))?;
        }
        seeds.iter().map(|s| seed_dir(dir, *s)).collect()
    } else {
        vec![dir.to_path_buf()]
    };
    for d in seed_dirs {
        check_output_dir(&d)?;
        for f in RUN_FILES {
            check_output_file(&d.join(f))?;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_run_directory_is_checked_file_by_file_and_seed_by_seed_creating_nothing() {
        let d = tempfile::tempdir().unwrap();
        // GIVEN a fresh directory THEN one seed or several may be written there, and checking
        // creates nothing
        let out = d.path().join("run");
        check_run_dir(&out, &[1]).unwrap();
        check_run_dir(&out, &[1, 2, 3]).unwrap();
        assert!(!out.exists());
        // GIVEN seed 2's directory taken by a file THEN refused naming it
        std::fs::create_dir(&out).unwrap();
        std::fs::write(out.join("seed-2"), b"x").unwrap();
        let e = check_run_dir(&out, &[1, 2]).unwrap_err().to_string();
        assert!(e.contains("seed-2") && e.contains("not a directory"), "{e}");
        // GIVEN one output of a single-seed run taken by a directory THEN refused naming it
        std::fs::create_dir(out.join("qtable.png")).unwrap();
        let e = check_run_dir(&out, &[1]).unwrap_err().to_string();
        assert!(
            e.contains("qtable.png") && e.contains("is a directory"),
            "{e}"
        );
        // AND nothing was created or removed on the way
        let mut names: Vec<String> = std::fs::read_dir(&out)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        names.sort();
        assert_eq!(names, ["qtable.png", "seed-2"]);
    }
}
