//! `qavoid sweep --grid FILE --out DIR`: trains and evaluates every cell x seed of a grid on
//! both cores (progress bar), skipping tasks already finished in DIR (resumable); `--shard K/N`
//! runs one shard; `--merge DIR...` joins the results of several directories. Writes
//! `results.csv` and `leaderboard.md` into DIR.

use std::io::IsTerminal;
use std::path::PathBuf;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

use crate::commands::common::InputError;
use qavoid::offline::sweep::{collect, csv, leaderboard, Grid};

/// Arguments of `qavoid sweep`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// The grid (e.g. configs/grids/ablation.toml).
    #[arg(long, value_name = "FILE", required_unless_present = "merge")]
    pub grid: Option<PathBuf>,
    /// Output directory: DIR/<cell>/seed-N/{qtable.json,result.json}, results.csv,
    /// leaderboard.md.
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// Run only shard K of N (1-based): task i when i % N == K - 1.
    #[arg(long, value_name = "K/N")]
    pub shard: Option<String>,
    /// Parallel tasks (default: the cores).
    #[arg(long, value_name = "N")]
    pub jobs: Option<usize>,
    /// Instead of running: join the results under these directories into --out.
    #[arg(long, num_args = 1.., value_name = "DIRS")]
    pub merge: Vec<PathBuf>,
}

fn parse_shard(s: &str) -> Result<(usize, usize), InputError> {
    let bad = || {
        InputError(format!(
            "--shard {s}: expected K/N with 1 <= K <= N (e.g. 2/8)"
        ))
    };
    let (k, n) = s.split_once('/').ok_or_else(bad)?;
    let (k, n): (usize, usize) = (
        k.trim().parse().map_err(|_| bad())?,
        n.trim().parse().map_err(|_| bad())?,
    );
    if k == 0 || n == 0 || k > n {
        return Err(bad());
    }
    Ok((k, n))
}

pub fn run(args: Args) -> anyhow::Result<()> {
    qavoid_sitl::contract::config::check_output_file(&args.out.join("leaderboard.md"))?;
    if !args.merge.is_empty() {
        if args.grid.is_some() || args.shard.is_some() {
            return Err(InputError(
                "--merge joins finished results: drop --grid and --shard".into(),
            )
            .into());
        }
        return write_outputs(&args.merge, &args.out);
    }
    let grid = Grid::load(
        args.grid
            .as_ref()
            .expect("clap requires --grid without --merge"),
    )?;
    let tasks = match &args.shard {
        Some(s) => {
            let (k, n) = parse_shard(s)?;
            grid.shard(k, n)
        }
        None => grid.tasks(),
    };
    let todo: Vec<_> = tasks
        .iter()
        .filter(|t| grid.finished(&args.out, t).is_none())
        .copied()
        .collect();
    eprintln!(
        "sweep {}: {} cells x {} seeds; {} task(s) in this run, {} already finished",
        grid.path.display(),
        grid.cells.len(),
        grid.grid.seeds.len(),
        todo.len(),
        tasks.len() - todo.len()
    );
    let threads = args
        .jobs
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
        .max(1);
    let t0 = std::time::Instant::now();
    run_pool(&todo, threads, |t| {
        let r = grid.run_task(&args.out, t).map_err(|e| {
            anyhow::Error::new(e).context(format!(
                "task {} ({} seed {})",
                t.index, grid.cells[t.cell].name, t.seed
            ))
        })?;
        Ok(format!(
            "{} seed {} ({:.1} s training)",
            r.cell, r.seed, r.train_wall_s
        ))
    })?;
    eprintln!(
        "{} task(s) in {:.1} s",
        todo.len(),
        t0.elapsed().as_secs_f64()
    );
    // The grid's ensembles, once their members are finished here (a shard holds no whole
    // group: join the shards' directories and run the grid again without --shard).
    let ensembles: Vec<_> = if args.shard.is_some() {
        Vec::new()
    } else {
        grid.ensemble_tasks()
            .into_iter()
            .filter(|e| !grid.ensemble_finished(&args.out, e))
            .collect()
    };
    if !ensembles.is_empty() {
        eprintln!("{} ensemble(s) to combine and fly", ensembles.len());
        run_pool(&ensembles, threads, |e| {
            let r = grid.run_ensemble(&args.out, e).map_err(|err| {
                anyhow::Error::new(err).context(format!(
                    "the ensemble of {} seeds {:?}",
                    grid.cells[e.cell].name, e.seeds
                ))
            })?;
            Ok(match r {
                Some(r) => format!("{} seed {} (an ensemble)", r.cell, r.seed),
                None => format!(
                    "{} seeds {:?}: a member is not finished",
                    grid.cells[e.cell].name, e.seeds
                ),
            })
        })?;
    }
    write_outputs(std::slice::from_ref(&args.out), &args.out)
}

/// Runs `work` on every item on `threads` threads (a progress bar on a terminal, else a line
/// per item); the first failure stops the rest, and is returned.
fn run_pool<T: Sync>(
    items: &[T],
    threads: usize,
    work: impl Fn(&T) -> anyhow::Result<String> + Sync,
) -> anyhow::Result<()> {
    let bar = std::io::stderr().is_terminal().then(|| {
        let b = indicatif::ProgressBar::new(items.len() as u64);
        b.set_style(
            indicatif::ProgressStyle::with_template(
                "{bar:40} {pos}/{len} tasks {msg} [{elapsed} / eta {eta}]",
            )
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
        );
        b
    });
    let next = AtomicUsize::new(0);
    let failure = Mutex::new(None::<anyhow::Error>);
    std::thread::scope(|sc| {
        for _ in 0..threads.min(items.len().max(1)) {
            sc.spawn(|| loop {
                let i = next.fetch_add(1, Ordering::Relaxed);
                let Some(t) = items.get(i) else { break };
                match work(t) {
                    Ok(msg) => match &bar {
                        Some(b) => {
                            b.set_message(msg);
                            b.inc(1);
                        }
                        None => eprintln!("done: {msg}"),
                    },
                    Err(e) => {
                        *failure.lock().unwrap_or_else(|p| p.into_inner()) = Some(e);
                        next.store(items.len(), Ordering::Relaxed);
                    }
                }
            });
        }
    });
    if let Some(b) = &bar {
        b.finish_and_clear();
    }
    match failure.into_inner().unwrap_or_else(|p| p.into_inner()) {
        Some(e) => {
            Err(e.context("the finished tasks are kept: run the same command again to resume"))
        }
        None => Ok(()),
    }
}

fn write_outputs(dirs: &[PathBuf], out: &std::path::Path) -> anyhow::Result<()> {
    let results = collect(dirs)?;
    if results.is_empty() {
        return Err(InputError(format!(
            "no finished sweep results (<cell>/seed-N/result.json) under {}",
            dirs.iter()
                .map(|d| d.display().to_string())
                .collect::<Vec<_>>()
                .join(", ")
        ))
        .into());
    }
    qavoid_sitl::contract::config::write_atomic(
        &out.join("results.csv"),
        csv(&results).as_bytes(),
    )?;
    let lb = leaderboard(&results);
    qavoid_sitl::contract::config::write_atomic(&out.join("leaderboard.md"), lb.as_bytes())?;
    print!("{lb}");
    println!(
        "wrote {} and {}",
        out.join("results.csv").display(),
        out.join("leaderboard.md").display()
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shard_argument_is_k_of_n() {
        assert_eq!(parse_shard("2/8").unwrap(), (2, 8));
        for bad in ["0/3", "4/3", "x", "1/0", "2-3"] {
            assert!(parse_shard(bad).unwrap_err().0.contains("K/N"), "{bad}");
        }
    }
}
