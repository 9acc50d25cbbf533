//! What a sweep reports: every task's `result.json` collected, `results.csv`, and
//! `leaderboard.md` (cells best first; with families left out, the leave-one-family-out table
//! per design beside the in-family number on the same worlds).

use std::path::PathBuf;

use qavoid_sitl::contract::config::ConfigError;

use super::result::{ResultRow, TaskResult, WITHOUT};
use crate::offline::suite::why::TARGET_GAP_M;
use crate::offline::train::paper::Stats;

/// Every `result.json` under `dirs` (cell/seed-N/result.json), sorted by cell and seed. A
/// damaged file is an error naming it.
pub fn collect(dirs: &[PathBuf]) -> Result<Vec<TaskResult>, ConfigError> {
    let mut out = Vec::new();
    for d in dirs {
        let cells = std::fs::read_dir(d).map_err(|source| ConfigError::Read {
            path: d.clone(),
            source,
        })?;
        for cell in cells.flatten() {
            let Ok(seeds) = std::fs::read_dir(cell.path()) else {
                continue;
            };
            for s in seeds.flatten() {
                let p = s.path().join("result.json");
                if !p.is_file() {
                    continue;
                }
                let text = qavoid_sitl::contract::config::read_text(&p)?;
                let r: TaskResult =
                    serde_json::from_str(&text).map_err(|e| ConfigError::Parse {
                        path: p.clone(),
                        message: format!(
                            "not a sweep result ({e}): delete it to run the task again"
                        ),
                    })?;
                out.push(r);
            }
        }
    }
    out.sort_by(|a, b| a.cell.cmp(&b.cell).then(a.seed.cmp(&b.seed)));
    out.dedup_by(|a, b| a.cell == b.cell && a.seed == b.seed);
    Ok(out)
}

/// `results.csv`: one line per cell x seed x world x budget.
pub fn csv(results: &[TaskResult]) -> String {
    let mut s = String::from(
        "cell,seed,world,min_gap_m,budget,success_rate,eq12_events,contacts,path_per_decision_m,train_wall_s\n",
    );
    for r in results {
        for x in &r.rows {
            s.push_str(&format!(
                "{},{},{},{},{},{:.4},{},{},{:.4},{:.3}\n",
                r.cell,
                r.seed,
                x.world,
                x.min_gap_m,
                x.budget,
                x.success_rate,
                x.eq12_events,
                x.contacts,
                x.path_per_decision_m,
                r.train_wall_s
            ));
        }
    }
    s
}

/// One line of the leaderboard: a cell's success on the worlds with gaps >= 4 m, per budget,
/// mean ± std and min over its seeds (each seed's value: the mean over those worlds), and its
/// worst world.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Standing {
    pub cell: String,
    pub design: String,
    pub seeds: usize,
    /// Per budget: (budget, stats over seeds of the mean over worlds, worst world's mean).
    pub budgets: Vec<(u32, Stats, String, f64)>,
    pub contacts: u32,
}

/// The leaderboard, best first by the largest budget's mean.
pub fn standings(results: &[TaskResult]) -> Vec<Standing> {
    let mut cells: Vec<&str> = results.iter().map(|r| r.cell.as_str()).collect();
    cells.dedup();
    let mut out: Vec<Standing> = cells
        .into_iter()
        .map(|c| {
            let rs: Vec<&TaskResult> = results.iter().filter(|r| r.cell == c).collect();
            let mut budgets: Vec<u32> = rs[0].rows.iter().map(|x| x.budget).collect();
            budgets.sort();
            budgets.dedup();
            let per = budgets
                .iter()
                .map(|&b| {
                    let means: Vec<f64> = rs
                        .iter()
                        .map(|r| {
                            let v: Vec<f64> = r
                                .rows
                                .iter()
                                .filter(|x| x.budget == b && x.min_gap_m >= TARGET_GAP_M)
                                .map(|x| x.success_rate)
                                .collect();
                            v.iter().sum::<f64>() / v.len().max(1) as f64
                        })
                        .collect();
                    let mut worlds: Vec<&str> = rs[0]
                        .rows
                        .iter()
                        .filter(|x| x.budget == b && x.min_gap_m >= TARGET_GAP_M)
                        .map(|x| x.world.as_str())
                        .collect();
                    worlds.dedup();
                    let (worst, wv) = worlds
                        .iter()
                        .map(|w| {
                            let v: Vec<f64> = rs
                                .iter()
                                .flat_map(|r| {
                                    r.rows.iter().filter(|x| x.budget == b && x.world == *w)
                                })
                                .map(|x| x.success_rate)
                                .collect();
                            (w.to_string(), v.iter().sum::<f64>() / v.len().max(1) as f64)
                        })
                        .min_by(|a, b| a.1.total_cmp(&b.1))
                        .unwrap_or_default();
                    (b, Stats::of(&means), worst, wv)
                })
                .collect();
            Standing {
                cell: c.to_string(),
                design: rs[0].design.clone(),
                seeds: rs.len(),
                budgets: per,
                contacts: rs.iter().flat_map(|r| &r.rows).map(|x| x.contacts).sum(),
            }
        })
        .collect();
    out.sort_by(|a, b| {
        let key = |s: &Standing| s.budgets.last().map_or(0.0, |x| x.1.mean);
        key(b).total_cmp(&key(a))
    });
    out
}

/// `leaderboard.md`.
pub fn leaderboard(results: &[TaskResult]) -> String {
    let st = standings(results);
    let budgets: Vec<u32> = st
        .first()
        .map_or(vec![], |s| s.budgets.iter().map(|b| b.0).collect());
    let mut s = String::from("| rank | cell | seeds |");
    for b in &budgets {
        s.push_str(&format!(
            " {b} decisions: mean ± std (min) | worst world at {b} |"
        ));
    }
    s.push_str(" contacts | design |\n|---|---|---|");
    for _ in &budgets {
        s.push_str("---|---|");
    }
    s.push_str("---|---|\n");
    for (i, x) in st.iter().enumerate() {
        s.push_str(&format!("| {} | {} | {} |", i + 1, x.cell, x.seeds));
        for (_, stats, worst, wv) in &x.budgets {
            s.push_str(&format!(
                " {:.1}% ± {:.1} ({:.1}%) | {worst} {:.0}% |",
                100.0 * stats.mean,
                100.0 * stats.std,
                100.0 * stats.min,
                100.0 * wv
            ));
        }
        s.push_str(&format!(" {} | {} |\n", x.contacts, x.design));
    }
    let lofo = lofo_table(results);
    if !lofo.is_empty() {
        s.push_str("\n## Leave one family out\n\n");
        s.push_str(&lofo);
    }
    s
}

/// `mean ± std (min)` of shares, in percent.
fn pct(s: &Stats) -> String {
    format!(
        "{:.1}% ± {:.1} ({:.0}%)",
        100.0 * s.mean,
        100.0 * s.std,
        100.0 * s.min
    )
}

/// Per seed of `rs`, the mean success at `budget` over the rows `keep` accepts (seeds with
/// no such row are left out).
fn per_seed(rs: &[&TaskResult], budget: u32, keep: &dyn Fn(&ResultRow) -> bool) -> Vec<f64> {
    rs.iter()
        .filter_map(|r| {
            let v: Vec<f64> = r
                .rows
                .iter()
                .filter(|x| x.budget == budget && keep(x))
                .map(|x| x.success_rate)
                .collect();
            (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
        })
        .collect()
}

/// The leave-one-family-out table (empty without `.without-` cells): per design, per family
/// left out and budget, success over seeds on that family's worlds, trained without them
/// ("left out") and with them (the design's own cell: "in family"), and contacts; then the
/// mean over every family whose worlds have gaps >= 4 m (a seed's number: its mean over those
/// worlds), the headline number.
pub fn lofo_table(results: &[TaskResult]) -> String {
    let mut designs: Vec<&str> = results
        .iter()
        .filter_map(|r| r.cell.split_once(WITHOUT).map(|(d, _)| d))
        .collect();
    designs.dedup();
    if designs.is_empty() {
        return String::new();
    }
    let mut s = String::from(
        "| design | family left out | budget | left out: mean ± std (min) | in family, same worlds | contacts left out |\n|---|---|---|---|---|---|\n",
    );
    for d in designs {
        let base: Vec<&TaskResult> = results.iter().filter(|r| r.cell == d).collect();
        let mut fams: Vec<&str> = results
            .iter()
            .filter_map(|r| r.cell.strip_prefix(d)?.strip_prefix(WITHOUT))
            .collect();
        fams.dedup();
        let mut budgets: Vec<u32> = results
            .iter()
            .filter(|r| r.cell.starts_with(d))
            .flat_map(|r| r.rows.iter().map(|x| x.budget))
            .collect();
        budgets.sort();
        budgets.dedup();
        let out_cells: Vec<&TaskResult> = results
            .iter()
            .filter(|r| {
                r.cell
                    .strip_prefix(d)
                    .is_some_and(|x| x.starts_with(WITHOUT))
            })
            .collect();
        for &b in &budgets {
            for f in &fams {
                let cell = format!("{d}{WITHOUT}{f}");
                let rs: Vec<&TaskResult> = results.iter().filter(|r| r.cell == cell).collect();
                let worlds: Vec<&str> = rs
                    .iter()
                    .flat_map(|r| r.rows.iter().map(|x| x.world.as_str()))
                    .collect();
                let gap = rs
                    .iter()
                    .flat_map(|r| r.rows.iter().map(|x| x.min_gap_m))
                    .fold(f64::INFINITY, f64::min);
                let left = Stats::of(&per_seed(&rs, b, &|_| true));
                let within = per_seed(&base, b, &|x| worlds.contains(&x.world.as_str()));
                let contacts: u32 = rs
                    .iter()
                    .flat_map(|r| &r.rows)
                    .filter(|x| x.budget == b)
                    .map(|x| x.contacts)
                    .sum();
                s.push_str(&format!(
                    "| {d} | {f} (gaps >= {gap} m) | {b} | {} | {} | {contacts} |\n",
                    pct(&left),
                    if within.is_empty() {
                        "-".into()
                    } else {
                        pct(&Stats::of(&within))
                    },
                ));
            }
            // The headline: every left-out world with gaps >= 4 m, pooled per seed.
            let mut seeds: Vec<u64> = out_cells.iter().map(|r| r.seed).collect();
            seeds.sort();
            seeds.dedup();
            let pooled: Vec<f64> = seeds
                .iter()
                .filter_map(|&seed| {
                    let rs: Vec<&TaskResult> = out_cells
                        .iter()
                        .copied()
                        .filter(|r| r.seed == seed)
                        .collect();
                    let v = per_seed(&[merged(&rs)].iter().collect::<Vec<_>>(), b, &|x| {
                        x.min_gap_m >= TARGET_GAP_M
                    });
                    v.first().copied()
                })
                .collect();
            let within = per_seed(&base, b, &|x| x.min_gap_m >= TARGET_GAP_M);
            s.push_str(&format!(
                "| **{d}** | **every family, gaps >= {TARGET_GAP_M} m** | {b} | **{}** | {} | |\n",
                pct(&Stats::of(&pooled)),
                if within.is_empty() {
                    "-".into()
                } else {
                    pct(&Stats::of(&within))
                },
            ));
        }
    }
    s
}

/// One seed's left-out cells as one result (every row of each).
fn merged(rs: &[&TaskResult]) -> TaskResult {
    let mut m = rs[0].clone();
    m.rows = rs.iter().flat_map(|r| r.rows.iter().cloned()).collect();
    m
}
