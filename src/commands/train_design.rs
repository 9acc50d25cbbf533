//! `qavoid train-design`: trains a design (`configs/long-flight.toml`: state, actions, sensor,
//! long-flight training over generated worlds) for one or more seeds, in parallel, into
//! DIR/seed-N/ (`qtable.json` version 2, `training.csv`). Ctrl-C keeps the tables so far.

use std::path::PathBuf;

use crate::commands::common::FidelityArg;
use crate::commands::common::InputError;
use crate::commands::train::{default_run_dir, stop_on_ctrl_c};
use qavoid::design::train::{train_seeds_with, DesignTrainOptions, Trainer};

/// Arguments of `qavoid train-design`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// The design config (e.g. configs/long-flight.toml).
    #[arg(long, value_name = "FILE")]
    pub config: PathBuf,
    /// The first seed.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Seeds to train (seed, seed + 1, ...).
    #[arg(long, default_value_t = 1, value_name = "K")]
    pub seeds: u32,
    /// Episodes (default: the config's).
    #[arg(long, value_name = "N")]
    pub episodes: Option<u32>,
    /// Override the config's fidelity.
    #[arg(long, value_enum)]
    pub fidelity: Option<FidelityArg>,
    /// Override the config's sensor layout (`design.sensor`): the lidar as the vehicle sends
    /// it. beams360 (the simulator's), obstacle_distance72 (PX4's OBSTACLE_DISTANCE),
    /// distance_sensor8 (ArduPilot's 8 proximity sectors).
    #[arg(long, value_name = "LAYOUT", value_parser = qavoid::design::SensorLayout::parse)]
    pub sensor: Option<qavoid::design::SensorLayout>,
    /// Output directory (default runs/<UTC timestamp>/); seeds go to DIR/seed-N/.
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Parallel threads (default: the cores).
    #[arg(long, value_name = "N")]
    pub jobs: Option<usize>,
}

/// `qavoid train`: a design config (`configs/goal.toml`, `configs/long-flight.toml`) is
/// trained here, with the options that mean the same; the paper's config by
/// [`crate::commands::train::run`]. The paper-only options are refused by name for a design.
pub fn run_train(a: crate::commands::train::Args) -> anyhow::Result<()> {
    if !is_design_config(&a.config) {
        return crate::commands::train::run(a);
    }
    let paper_only = [
        (a.world.is_some(), "--world"),
        (a.forbid_collided_actions, "--forbid-collided-actions"),
    ];
    if let Some((_, flag)) = paper_only.iter().find(|(set, _)| *set) {
        return Err(InputError(format!(
            "{flag} is for the paper's config (configs/paper.toml); {} is a design config that \
             draws its own training worlds ([[worlds]])",
            a.config.display()
        ))
        .into());
    }
    run(Args {
        config: a.config,
        seed: a.seed,
        seeds: a.seeds.unwrap_or(1),
        episodes: a.episodes,
        fidelity: a.fidelity,
        sensor: a.sensor,
        out: a.out,
        jobs: a.jobs,
    })
}

/// A design config (its `[[worlds]]`, `[design]` or `[goal]`) rather than the paper's (which
/// names one `world`): read as TOML only to tell them apart; the trainer reads it properly
/// (and a file that cannot be read goes to the paper's loader, whose error names it).
fn is_design_config(path: &std::path::Path) -> bool {
    std::fs::read_to_string(path)
        .ok()
        .and_then(|t| t.parse::<toml::Table>().ok())
        .is_some_and(|t| {
            ["worlds", "design", "goal"]
                .iter()
                .any(|k| t.contains_key(*k))
        })
}

pub fn run(args: Args) -> anyhow::Result<()> {
    if args.seeds == 0 || args.episodes == Some(0) {
        return Err(InputError("--seeds and --episodes must be at least 1".into()).into());
    }
    let mut opts = DesignTrainOptions::from_file(&args.config, args.seed)?;
    if let Some(f) = args.fidelity {
        opts.config.sim.fidelity = f.into();
    }
    if let Some(l) = args.sensor {
        opts.config.design.sensor = l;
    }
    opts.episodes = args.episodes;
    let stop = stop_on_ctrl_c();
    opts.stop = Some(stop.clone());
    let dir = args.out.clone().unwrap_or_else(default_run_dir);
    let seeds: Vec<u64> = (0..args.seeds as u64).map(|i| args.seed + i).collect();
    for s in &seeds {
        qavoid_sitl::contract::config::check_output_file(
            &qavoid::train::seed_dir(&dir, *s).join("qtable.json"),
        )?;
    }
    let threads = args
        .jobs
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    eprintln!(
        "training design `{}` ({} states x {} actions), {} seed(s) from {}, {:?} fidelity, into {}",
        opts.config.design.summary(),
        opts.config.design.rows(),
        opts.config.design.columns(),
        seeds.len(),
        args.seed,
        opts.config.sim.fidelity,
        dir.display()
    );
    // A cruise design (issue 19) flies its own environment, by the same Q-learning.
    let trainer: Trainer = if opts.config.design.cruise.is_some() {
        qavoid::design::cruise_train::train
    } else {
        qavoid::design::train::train
    };
    let runs = train_seeds_with(trainer, &opts, &seeds, &dir, threads, &|seed, e| {
        if (e.episode + 1).is_multiple_of(1000) {
            eprintln!(
                "seed {seed} episode {}: ε {:.3}, {} decisions",
                e.episode + 1,
                e.epsilon,
                e.steps
            );
        }
    })
    .map_err(|e| match e {
        qavoid::train::RunError::Env(e) => crate::commands::common::classify_env_error(e),
        other => other.into(),
    })?;
    for r in &runs {
        println!(
            "seed {:>3}: {} episodes, {} decisions in {:.2} s ({:.0} agent steps/s), {} states \
             visited{}",
            r.seed,
            r.episodes,
            r.agent_steps,
            r.wall_s,
            r.agent_steps as f64 / r.wall_s.max(1e-9),
            r.visited_states,
            if r.interrupted { " (interrupted)" } else { "" }
        );
    }
    println!("wrote {}", dir.display());
    Ok(())
}
