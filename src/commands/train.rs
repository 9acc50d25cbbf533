//! `qavoid train` (also `qavoid train-design`, its old name for design configs): the offline
//! training of any config, one seed or many in parallel. The paper's config (one `world`) into
//! a run directory (table, CSV, summary, figures); a design config (`configs/long-flight.toml`,
//! `configs/goal.toml`: `[[worlds]]`, `[design]`, `[goal]`) into DIR/seed-N/. Ctrl-C stops
//! after the current episode and keeps the tables trained so far.

use std::io::IsTerminal;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicU32, Ordering};
use std::sync::{Arc, Mutex};

use super::common::{classify_env_error, FidelityArg, InputError};
use qavoid::offline::eval::paper::EvalOptions;
use qavoid::offline::record::EpisodeLog;
use qavoid::offline::train::design::DesignTrainOptions;
use qavoid::offline::train::design_seeds::train_seeds;
use qavoid::offline::train::paper::{run_seed, run_seeds, seed_dir, TrainOptions};

/// Arguments of `qavoid train`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// The training config (e.g. configs/paper.toml); it names its world.
    #[arg(long, value_name = "FILE")]
    pub config: PathBuf,
    /// Train in another world file instead of the config's.
    #[arg(long, value_name = "FILE")]
    pub world: Option<PathBuf>,
    /// Seed (with --seeds K: the first of K consecutive seeds).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Train K independent seeds in parallel, each into DIR/seed-N/.
    #[arg(long, value_name = "K")]
    pub seeds: Option<u32>,
    /// Episodes (default: the config's, 600 in the paper).
    #[arg(long, value_name = "N")]
    pub episodes: Option<u32>,
    /// Output directory (default runs/<UTC timestamp>/).
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Override the config's fidelity.
    #[arg(long, value_enum)]
    pub fidelity: Option<FidelityArg>,
    /// Turn on Section V's forbid_collided_actions.
    #[arg(long)]
    pub forbid_collided_actions: bool,
    /// Random starts of the evaluation after training (0: no evaluation).
    #[arg(long, default_value_t = 1000, value_name = "N")]
    pub eval_starts: u32,
    /// Parallel training threads for --seeds (default: the cores).
    #[arg(long, value_name = "N")]
    pub jobs: Option<usize>,
    /// A design config only (`configs/goal.toml`, `configs/long-flight.toml`): the sensor
    /// layout to train for (`design.sensor`: the lidar as the vehicle sends it): beams360 (the
    /// simulator's), obstacle_distance72 (PX4's OBSTACLE_DISTANCE), distance_sensor8
    /// (ArduPilot's 8 proximity sectors).
    #[arg(long, value_name = "LAYOUT", value_parser = qavoid::flight::sense::sensor::SensorLayout::parse)]
    pub sensor: Option<qavoid::flight::sense::sensor::SensorLayout>,
}

fn classify_run_error(e: qavoid::offline::train::paper::RunError) -> anyhow::Error {
    match e {
        qavoid::offline::train::paper::RunError::Env(e) => classify_env_error(e),
        other => other.into(),
    }
}

/// `runs/<UTC timestamp>` (YYYYmmdd-HHMMSS), from the wall clock.
pub fn default_run_dir() -> PathBuf {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs())
        .unwrap_or(0);
    PathBuf::from("runs").join(utc_stamp(secs))
}

/// `YYYYmmdd-HHMMSS` of a Unix time (civil-from-days, proleptic Gregorian).
pub fn utc_stamp(unix_s: u64) -> String {
    let days = (unix_s / 86_400) as i64;
    let rem = unix_s % 86_400;
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + (m <= 2) as i64;
    format!(
        "{y:04}{m:02}{d:02}-{:02}{:02}{:02}",
        rem / 3600,
        rem / 60 % 60,
        rem % 60
    )
}

/// Sets `stop` on Ctrl-C (a second Ctrl-C exits at once with 130). A small tokio runtime on its
/// own thread waits for the signal, so the training loop itself stays free of tokio. Returns
/// once the handler is registered (or after a second if it could not be), so a Ctrl-C right
/// after start is never lost.
pub fn stop_on_ctrl_c() -> Arc<AtomicBool> {
    let stop = Arc::new(AtomicBool::new(false));
    let s = stop.clone();
    let (ready_tx, ready_rx) = std::sync::mpsc::channel::<()>();
    std::thread::spawn(move || {
        let Ok(rt) = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()
        else {
            return;
        };
        rt.block_on(async move {
            #[cfg(unix)]
            let mut sig =
                match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::interrupt()) {
                    Ok(sig) => sig,
                    Err(_) => return,
                };
            let _ = ready_tx.send(());
            loop {
                #[cfg(unix)]
                let got = sig.recv().await.is_some();
                #[cfg(not(unix))]
                let got = tokio::signal::ctrl_c().await.is_ok();
                if !got {
                    return;
                }
                if s.swap(true, Ordering::SeqCst) {
                    eprintln!("second Ctrl-C: exiting now");
                    std::process::exit(130);
                }
                eprintln!("Ctrl-C: stopping after the current episode (again to exit now)");
            }
        });
    });
    let _ = ready_rx.recv_timeout(std::time::Duration::from_secs(1));
    stop
}

pub fn run(args: Args) -> anyhow::Result<()> {
    if is_design_config(&args.config) {
        return run_design(args);
    }
    if args.sensor.is_some() {
        return Err(InputError(
            "--sensor is for design configs (configs/goal.toml, configs/long-flight.toml): the \
             paper's table reads the simulator's 360 beams"
                .into(),
        )
        .into());
    }
    let mut opts = TrainOptions::from_files(&args.config, args.world.as_deref(), args.seed)?;
    if let Some(f) = args.fidelity {
        opts.config.sim.fidelity = f.into();
    }
    if args.forbid_collided_actions {
        opts.config.training.forbid_collided_actions = true;
    }
    if args.episodes == Some(0) {
        return Err(InputError("--episodes must be at least 1".into()).into());
    }
    if args.seeds == Some(0) {
        return Err(InputError("--seeds must be at least 1".into()).into());
    }
    let episodes = args.episodes.unwrap_or(opts.config.training.episodes);
    let dir = args.out.clone().unwrap_or_else(default_run_dir);
    let k = args.seeds.unwrap_or(1);
    let seeds: Vec<u64> = (0..k as u64).map(|i| args.seed + i).collect();
    qavoid::offline::train::paper::check_run_dir(&dir, &seeds)?;
    let stop = stop_on_ctrl_c();
    opts.episodes = Some(episodes);
    opts.stop = Some(stop.clone());
    let eval = (args.eval_starts > 0).then(|| EvalOptions {
        starts: args.eval_starts,
        ..EvalOptions::default()
    });
    let total = episodes as u64 * k as u64;
    let progress = Progress::new(total, k > 1);
    eprintln!(
        "training {} seed(s) from {} for {episodes} episodes in `{}` ({:?} fidelity) into {}",
        k,
        args.seed,
        opts.world.name,
        opts.config.sim.fidelity,
        dir.display()
    );
    if k == 1 {
        let s = run_seed(&opts, &dir, eval.as_ref(), &mut |e| {
            progress.episode(args.seed, e)
        })
        .map_err(classify_run_error)?;
        progress.finish();
        println!(
            "seed {}: {} episodes in {:.2} s ({:.0} agent steps/s), {} training collisions{}",
            s.seed,
            s.episodes,
            s.wall_s,
            s.agent_steps_per_s,
            s.training_collisions,
            if s.interrupted { " (interrupted)" } else { "" }
        );
        if let Some(e) = &s.eval {
            print!("{}", e.text());
        }
    } else {
        let threads = args
            .jobs
            .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
        let s = run_seeds(&opts, &seeds, &dir, eval.as_ref(), threads, &|seed, e| {
            progress.episode(seed, e)
        })
        .map_err(classify_run_error)?;
        progress.finish();
        for r in &s.runs {
            println!(
                "seed {:>3}: {:.2} s, success {}{}",
                r.seed,
                r.wall_s,
                r.eval
                    .as_ref()
                    .map_or("-".into(), |e| format!("{:.1}%", 100.0 * e.success_rate)),
                if r.interrupted { " (interrupted)" } else { "" }
            );
            let _ = seed_dir(&dir, r.seed);
        }
        if let Some(st) = s.success_rate {
            println!(
                "success over {} seeds ({} starts x {} decisions): mean {:.1}%, std {:.1}, min \
                 {:.1}%, max {:.1}%",
                s.runs.len(),
                s.eval_starts,
                s.eval_steps,
                100.0 * st.mean,
                100.0 * st.std,
                100.0 * st.min,
                100.0 * st.max
            );
        }
    }
    if stop.load(Ordering::SeqCst) {
        eprintln!("interrupted: the tables trained so far are saved");
    }
    if k == 1 {
        println!(
            "wrote {}; table: {}",
            dir.display(),
            dir.join("qtable.json").display()
        );
    } else {
        println!(
            "wrote {}; tables: {} (one per seed)",
            dir.display(),
            seed_dir(&dir, args.seed).join("qtable.json").display()
        );
    }
    Ok(())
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

/// `qavoid train` of a design config: one or more seeds, in parallel, into DIR/seed-N/
/// (`qtable.json`, `training.csv`), by the same training loop as the paper's. The paper-only
/// options are refused by name.
fn run_design(args: Args) -> anyhow::Result<()> {
    let paper_only = [
        (args.world.is_some(), "--world"),
        (args.forbid_collided_actions, "--forbid-collided-actions"),
    ];
    if let Some((_, flag)) = paper_only.iter().find(|(set, _)| *set) {
        return Err(InputError(format!(
            "{flag} is for the paper's config (configs/paper.toml); {} is a design config that \
             draws its own training worlds ([[worlds]])",
            args.config.display()
        ))
        .into());
    }
    let k = args.seeds.unwrap_or(1);
    if k == 0 || args.episodes == Some(0) {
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
    let seeds: Vec<u64> = (0..k as u64).map(|i| args.seed + i).collect();
    for s in &seeds {
        qavoid_sitl::contract::config::check_output_file(
            &qavoid::offline::train::paper::seed_dir(&dir, *s).join("qtable.json"),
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
        qavoid::offline::train::design::DesignTrainError::Env(e) => classify_env_error(e),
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

/// Progress: a bar on a terminal, plain lines every 100 episodes otherwise.
struct Progress {
    bar: Option<indicatif::ProgressBar>,
    collisions: AtomicU32,
    recent: Mutex<std::collections::VecDeque<f64>>,
}

impl Progress {
    fn new(total: u64, multi: bool) -> Self {
        let bar = std::io::stderr().is_terminal().then(|| {
            let b = indicatif::ProgressBar::new(total);
            let style = indicatif::ProgressStyle::with_template(if multi {
                "{bar:40} {pos}/{len} episodes (all seeds) {msg} [{elapsed}]"
            } else {
                "{bar:40} episode {pos}/{len} {msg} [{elapsed}]"
            })
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar());
            b.set_style(style);
            b
        });
        Self {
            bar,
            collisions: AtomicU32::new(0),
            recent: Mutex::new(Default::default()),
        }
    }

    fn episode(&self, seed: u64, e: &EpisodeLog) {
        let c = self
            .collisions
            .fetch_add((e.collided || e.contact) as u32, Ordering::Relaxed)
            + (e.collided || e.contact) as u32;
        let ma = {
            let mut r = self.recent.lock().unwrap_or_else(|p| p.into_inner());
            r.push_back(e.reward);
            if r.len() > 20 {
                r.pop_front();
            }
            r.iter().sum::<f64>() / r.len() as f64
        };
        let msg = format!("ε {:.3} reward(avg 20) {ma:+.2} collisions {c}", e.epsilon);
        match &self.bar {
            Some(b) => {
                b.inc(1);
                if e.episode.is_multiple_of(10) {
                    b.set_message(msg);
                }
            }
            None => {
                if (e.episode + 1).is_multiple_of(100) {
                    eprintln!("seed {seed} episode {}: {msg}", e.episode + 1);
                }
            }
        }
    }

    fn finish(&self) {
        if let Some(b) = &self.bar {
            b.finish_and_clear();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn utc_stamp_of_known_times() {
        assert_eq!(utc_stamp(0), "19700101-000000");
        assert_eq!(utc_stamp(951_782_400), "20000229-000000");
        assert_eq!(utc_stamp(1_797_163_199), "20261213-115959");
    }
}
