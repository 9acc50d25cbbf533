//! `qavoid eval --fault-sweep`: every sensor fault at a few levels, shield off and on, over one
//! or more tables; one Markdown row per fault level (or JSON).

use std::path::PathBuf;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Instant;

use qavoid_sitl::world::World;

use crate::commands::common::classify_env_error;
use qavoid::flight::policy::table::DesignTable;
use qavoid::offline::eval::paper::{evaluate_faulted, EvalOptions, EvalReport};
use qavoid::offline::faults::SensorFaults;

/// One fault level of the sweep.
#[derive(Debug, Clone)]
pub struct Level {
    /// "none", "noise", "dropout", "stale", "frozen", "drift".
    pub fault: &'static str,
    /// As the table shows it ("0.3 m", "30%", ...).
    pub level: String,
    pub faults: SensorFaults,
}

/// The sweep's levels: the fault-free baseline, then each fault alone.
pub fn levels() -> Vec<Level> {
    let mut v = vec![Level {
        fault: "none",
        level: "-".into(),
        faults: SensorFaults::default(),
    }];
    let mut add = |fault, level: String, faults| {
        v.push(Level {
            fault,
            level,
            faults,
        })
    };
    for s in [0.1, 0.3, 1.0] {
        add(
            "noise",
            format!("σ {s} m"),
            SensorFaults {
                lidar_noise_std_m: s,
                ..SensorFaults::default()
            },
        );
    }
    for p in [0.1, 0.3, 0.5, 0.9] {
        add(
            "dropout",
            format!("{:.0}%", 100.0 * p),
            SensorFaults {
                lidar_dropout_prob: p,
                ..SensorFaults::default()
            },
        );
    }
    for n in [1, 3] {
        add(
            "stale",
            format!("{n} decision{}", if n > 1 { "s" } else { "" }),
            SensorFaults {
                stale_decisions: n,
                ..SensorFaults::default()
            },
        );
    }
    for s in [0.5, 2.0] {
        add(
            "stale",
            format!("{s} s"),
            SensorFaults {
                stale_s: s,
                ..SensorFaults::default()
            },
        );
    }
    for n in [5, 2, 0] {
        add(
            "frozen",
            format!("after decision {n}"),
            SensorFaults {
                frozen_after: Some(n),
                ..SensorFaults::default()
            },
        );
    }
    for d in [0.05, 0.2, 0.5] {
        add(
            "drift",
            format!("{d} m/s"),
            SensorFaults {
                drift_mps: d,
                ..SensorFaults::default()
            },
        );
    }
    v
}

/// One shield setting of one level, over all tables.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Cell {
    pub shield: bool,
    /// Mean success rate over the tables, percent, and its min and max.
    pub success_pct: f64,
    pub success_min_pct: f64,
    pub success_max_pct: f64,
    /// Starts with physical contact (truth), per 1000 starts.
    pub contacts_per_1000: f64,
    /// Starts ended by eq. 12 on the true scan, per 1000 starts.
    pub collisions_per_1000: f64,
    /// Shield interventions per start.
    pub interventions_per_start: f64,
    /// Moves that ended by the move timeout instead of reaching their pose, per start.
    pub move_timeouts_per_start: f64,
}

/// One row of the sweep.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Row {
    pub fault: &'static str,
    pub level: String,
    pub faults: SensorFaults,
    pub off: Cell,
    pub on: Cell,
}

fn cell(reports: &[&EvalReport], shield: bool) -> Cell {
    let n = reports.len().max(1) as f64;
    let starts: f64 = reports
        .iter()
        .map(|r| r.starts as f64)
        .sum::<f64>()
        .max(1.0);
    let pct: Vec<f64> = reports.iter().map(|r| 100.0 * r.success_rate).collect();
    Cell {
        shield,
        success_pct: pct.iter().sum::<f64>() / n,
        success_min_pct: pct.iter().copied().fold(f64::INFINITY, f64::min),
        success_max_pct: pct.iter().copied().fold(f64::NEG_INFINITY, f64::max),
        contacts_per_1000: 1000.0 * reports.iter().map(|r| r.contacts as f64).sum::<f64>() / starts,
        collisions_per_1000: 1000.0 * reports.iter().map(|r| r.collisions as f64).sum::<f64>()
            / starts,
        interventions_per_start: reports
            .iter()
            .map(|r| r.shield_interventions as f64)
            .sum::<f64>()
            / starts,
        move_timeouts_per_start: reports.iter().map(|r| r.move_timeouts as f64).sum::<f64>()
            / starts,
    }
}

/// Runs every (table, level, shield) evaluation on up to two threads (the machines this runs
/// on are small and shared), then prints the table.
pub fn run(
    tables: &[(PathBuf, DesignTable)],
    world: Option<Arc<World>>,
    opts: &EvalOptions,
    json: bool,
) -> anyhow::Result<()> {
    let levels = levels();
    let opts = EvalOptions {
        keep_trajectories: 0,
        ..opts.clone()
    };
    let fidelity = match opts.fidelity {
        Some(f) => f,
        None => {
            qavoid::offline::provenance::paper_config(&tables[0].1.meta)?
                .sim
                .fidelity
        }
    };
    // Kinematic moves take no time: the levels in seconds or m/s cannot be flown there.
    let (levels, skipped): (Vec<Level>, Vec<Level>) = levels
        .into_iter()
        .partition(|l| l.faults.validate(fidelity).is_ok());
    for l in &skipped {
        eprintln!(
            "--fault-sweep: skipping {} {} ({:?} fidelity cannot model it)",
            l.fault, l.level, fidelity
        );
    }
    let jobs: Vec<(usize, usize, bool)> = (0..tables.len())
        .flat_map(|t| (0..levels.len()).flat_map(move |l| [(t, l, false), (t, l, true)]))
        .collect();
    let results: Mutex<Vec<Option<EvalReport>>> = Mutex::new(vec![None; jobs.len()]);
    let first_error: Mutex<Option<anyhow::Error>> = Mutex::new(None);
    let next = AtomicUsize::new(0);
    let threads = std::thread::available_parallelism()
        .map_or(1, |n| n.get())
        .clamp(1, 2)
        .min(jobs.len());
    let t0 = Instant::now();
    std::thread::scope(|sc| {
        for _ in 0..threads {
            sc.spawn(|| loop {
                let j = next.fetch_add(1, Ordering::Relaxed);
                let Some(&(t, l, shield)) = jobs.get(j) else {
                    return;
                };
                let r = evaluate_faulted(
                    &tables[t].1,
                    world.clone(),
                    &opts,
                    &levels[l].faults,
                    shield,
                );
                match r {
                    // A poisoned lock means another worker panicked: its panic is re-raised
                    // when the scope joins, so carrying on with the data is safe.
                    Ok(rep) => results.lock().unwrap_or_else(|e| e.into_inner())[j] = Some(rep),
                    Err(e) => {
                        first_error
                            .lock()
                            .unwrap_or_else(|e| e.into_inner())
                            .get_or_insert(classify_env_error(e));
                        return;
                    }
                }
            });
        }
    });
    if let Some(e) = first_error.into_inner().unwrap_or_else(|e| e.into_inner()) {
        return Err(e);
    }
    let elapsed_s = t0.elapsed().as_secs_f64();
    let results = results.into_inner().unwrap_or_else(|e| e.into_inner());
    let mut rows = Vec::new();
    for (li, l) in levels.iter().enumerate() {
        let pick = |shield: bool| -> Vec<&EvalReport> {
            jobs.iter()
                .zip(&results)
                .filter(|((_, lj, s), _)| *lj == li && *s == shield)
                .filter_map(|(_, r)| r.as_ref())
                .collect()
        };
        rows.push(Row {
            fault: l.fault,
            level: l.level.clone(),
            faults: l.faults.clone(),
            off: cell(&pick(false), false),
            on: cell(&pick(true), true),
        });
    }
    if json {
        println!(
            "{}",
            serde_json::json!({
                "tables": tables.iter().map(|(p, _)| p.display().to_string()).collect::<Vec<_>>(),
                "starts": opts.starts,
                "steps": opts.steps,
                "seed": opts.seed,
                "fidelity": fidelity,
                "evaluations": jobs.len(),
                "threads": threads,
                "elapsed_s": elapsed_s,
                "rows": rows,
            })
        );
        return Ok(());
    }
    println!(
        "{} table(s) x {} starts x {} decisions (seed {}, {:?}); success mean over the tables \
         (min-max)\n",
        tables.len(),
        opts.starts,
        opts.steps,
        opts.seed,
        fidelity
    );
    println!(
        "| fault | level | success, shield off | success, shield on | contacts / 1000 starts, \
         off | on | eq. 12 (true scan) / 1000, off | on | shield interventions / start | \
         move timeouts / start, off |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|");
    let pct = |c: &Cell| {
        if tables.len() > 1 {
            format!(
                "{:.1}% ({:.1}-{:.1})",
                c.success_pct, c.success_min_pct, c.success_max_pct
            )
        } else {
            format!("{:.1}%", c.success_pct)
        }
    };
    for r in &rows {
        println!(
            "| {} | {} | {} | {} | {:.1} | {:.1} | {:.1} | {:.1} | {:.2} | {:.2} |",
            r.fault,
            r.level,
            pct(&r.off),
            pct(&r.on),
            r.off.contacts_per_1000,
            r.on.contacts_per_1000,
            r.off.collisions_per_1000,
            r.on.collisions_per_1000,
            r.on.interventions_per_start,
            r.off.move_timeouts_per_start
        );
    }
    println!(
        "\n{} evaluations on {} thread(s) in {:.1} s",
        jobs.len(),
        threads,
        elapsed_s
    );
    Ok(())
}
