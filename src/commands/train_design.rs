//! `qavoid train-design`: trains a design (`configs/long-flight.toml`: state, actions, sensor,
//! long-flight training over generated worlds) for one or more seeds, in parallel, into
//! DIR/seed-N/ (`qtable.json` version 2, `training.csv`). Ctrl-C keeps the tables so far.

use std::path::PathBuf;

use crate::commands::common::FidelityArg;
use crate::commands::common::InputError;
use crate::commands::train::{default_run_dir, stop_on_ctrl_c};
use qavoid::design::train::{train_seeds, DesignTrainOptions};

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
    #[arg(long, value_name = "LAYOUT", value_parser = parse_sensor)]
    pub sensor: Option<qavoid::design::SensorLayout>,
    /// Output directory (default runs/<UTC timestamp>/); seeds go to DIR/seed-N/.
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Parallel threads (default: the cores).
    #[arg(long, value_name = "N")]
    pub jobs: Option<usize>,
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
        opts.config.design.state.count(),
        opts.config.design.actions.count(),
        seeds.len(),
        args.seed,
        opts.config.sim.fidelity,
        dir.display()
    );
    let runs = train_seeds(&opts, &seeds, &dir, threads, &|seed, e| {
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

/// A sensor layout by its file name (`beams360`, `obstacle_distance72`, `distance_sensor8`).
fn parse_sensor(s: &str) -> Result<qavoid::design::SensorLayout, String> {
    use qavoid::design::SensorLayout::*;
    [Beams360, ObstacleDistance72, DistanceSensor8]
        .into_iter()
        .find(|l| l.name() == s)
        .ok_or_else(|| format!("`{s}`: expected beams360, obstacle_distance72 or distance_sensor8"))
}
