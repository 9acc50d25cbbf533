//! `qavoid sweep --grid FILE` (issue 11): every design (cell) x training seed of a grid is
//! trained and evaluated on a suite. Cells are the base config with dotted-path overrides. A
//! finished (cell, seed) leaves `result.json`, so a rerun skips it (resumable); `--shard K/N`
//! runs task i when `i % N == K - 1` (each task in exactly one shard, the same results as one
//! run: every task is seeded by its cell and seed only); the results of several directories are
//! merged into `results.csv` and `leaderboard.md`.

use std::path::{Path, PathBuf};

use qavoid_sitl::contract::config::{Check, ConfigError};

use crate::design::train::{train, DesignTrainOptions};
use crate::design::{DesignPolicy, LongFlightConfig};
use crate::env::mix_seed;
use crate::suite::eval::{fly_world, rows, Pilot, SuiteOptions, SuiteRow};
use crate::suite::Suite;
use crate::train::Stats;

/// A grid file.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Grid {
    /// The long-flight config every cell starts from (beside the grid file, else from the
    /// working directory: `suite::worlds::resolve_existing`).
    pub base: PathBuf,
    /// The suite every cell is evaluated on (beside the grid file, else from the working
    /// directory: `suite::worlds::resolve_existing`).
    pub suite: PathBuf,
    /// Training seeds of every cell.
    pub seeds: Vec<u64>,
    /// Starts per suite world (default: the suite's).
    #[serde(default)]
    pub suite_starts: Option<u32>,
    #[serde(rename = "cell")]
    pub cells: Vec<Cell>,
}

/// One design: a name and the values it changes, by dotted path into the base config
/// (`"design.state.zones" = 8`).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Cell {
    pub name: String,
    #[serde(default)]
    pub set: toml::Table,
}

/// A grid with its configs resolved and every cell's config built and validated.
#[derive(Debug, Clone)]
pub struct LoadedGrid {
    pub grid: Grid,
    pub path: PathBuf,
    pub base_path: PathBuf,
    pub suite_path: PathBuf,
    pub configs: Vec<LongFlightConfig>,
}

/// One (cell, seed) of a grid.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Task {
    pub index: usize,
    pub cell: usize,
    pub seed: u64,
}

/// What a task left behind (`result.json`).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct TaskResult {
    pub cell: String,
    pub design: String,
    pub seed: u64,
    pub train_wall_s: f64,
    pub agent_steps: u64,
    pub rows: Vec<ResultRow>,
}

/// One suite row of a task.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ResultRow {
    pub world: String,
    pub min_gap_m: f64,
    pub budget: u32,
    pub success_rate: f64,
    pub eq12_events: u32,
    pub contacts: u32,
    pub path_per_decision_m: f64,
}

impl From<&SuiteRow> for ResultRow {
    fn from(r: &SuiteRow) -> Self {
        Self {
            world: r.world.clone(),
            min_gap_m: r.min_gap_m,
            budget: r.budget,
            success_rate: r.success_rate,
            eq12_events: r.eq12_events,
            contacts: r.contacts,
            path_per_decision_m: r.path_per_decision_m,
        }
    }
}

/// Sets `path` (dotted) in `root` to `v`, creating tables on the way.
fn set_path(root: &mut toml::Table, path: &str, v: toml::Value) -> Result<(), String> {
    let mut parts: Vec<&str> = path.split('.').collect();
    let last = parts
        .pop()
        .filter(|s| !s.is_empty())
        .ok_or("an empty key")?;
    let mut t = root;
    for p in parts {
        let e = t
            .entry(p.to_string())
            .or_insert_with(|| toml::Value::Table(Default::default()));
        t = e
            .as_table_mut()
            .ok_or_else(|| format!("`{p}` in `{path}` is not a table"))?;
    }
    t.insert(last.to_string(), v);
    Ok(())
}

impl Grid {
    pub fn load(path: &Path) -> Result<LoadedGrid, ConfigError> {
        let grid: Grid = qavoid_sitl::contract::config::load_toml(path)?;
        let c = Check::new(path);
        c.int_range("seeds", grid.seeds.len() as u64, 1, 1000)?;
        c.int_range("cell", grid.cells.len() as u64, 1, 10_000)?;
        for (i, a) in grid.cells.iter().enumerate() {
            c.require(
                !a.name.is_empty()
                    && a.name
                        .chars()
                        .all(|ch| ch.is_ascii_alphanumeric() || "-_.".contains(ch))
                    && !grid.cells[..i].iter().any(|b| b.name == a.name),
                &format!("cell[{i}].name"),
                i as f64,
                "a unique name of letters, digits, `-`, `_`, `.` (it names a directory)",
            )?;
        }
        for (i, &seed) in grid.seeds.iter().enumerate() {
            c.int_range(
                &format!("seeds[{i}]"),
                seed,
                0,
                crate::suite::worlds::MAX_SEED,
            )?;
        }
        let base_path = crate::suite::worlds::resolve_existing(path, &grid.base);
        let suite_path = crate::suite::worlds::resolve_existing(path, &grid.suite);
        Suite::load(&suite_path)?;
        let base_text = qavoid_sitl::contract::config::read_text(&base_path)?;
        let base: toml::Table = toml::from_str(&base_text).map_err(|e| ConfigError::Parse {
            path: base_path.clone(),
            message: e.to_string(),
        })?;
        let mut configs = Vec::new();
        for (i, cell) in grid.cells.iter().enumerate() {
            let mut t = base.clone();
            for (k, v) in &cell.set {
                set_path(&mut t, k, v.clone()).map_err(|m| ConfigError::Invalid {
                    path: path.to_path_buf(),
                    field: format!("cell[{i}].set.{k}"),
                    value: v.to_string(),
                    allowed: m,
                })?;
            }
            // Read as TOML text (not from the value), so an error shows the offending line and
            // with it the field's name.
            let cell_err = |message: String| ConfigError::Parse {
                path: path.to_path_buf(),
                message: format!("cell `{}` (cell[{i}]): {message}", cell.name),
            };
            let text = toml::to_string(&t).map_err(|e| cell_err(e.to_string()))?;
            let cfg: LongFlightConfig = toml::from_str(&text)
                .map_err(|e: toml::de::Error| cell_err(e.to_string().trim_end().to_string()))?;
            // Relative paths in the cell are the base's: validate against the base file.
            cfg.validate(&base_path).map_err(|e| match e {
                ConfigError::Invalid {
                    field,
                    value,
                    allowed,
                    ..
                } => ConfigError::Invalid {
                    path: path.to_path_buf(),
                    field: format!("cell[{i}] ({}): {field}", cell.name),
                    value,
                    allowed,
                },
                other => other,
            })?;
            configs.push(cfg);
        }
        Ok(LoadedGrid {
            grid,
            path: path.to_path_buf(),
            base_path,
            suite_path,
            configs,
        })
    }
}

impl LoadedGrid {
    /// Every task, in order (cell-major).
    pub fn tasks(&self) -> Vec<Task> {
        let mut v = Vec::new();
        for cell in 0..self.grid.cells.len() {
            for &seed in &self.grid.seeds {
                v.push(Task {
                    index: v.len(),
                    cell,
                    seed,
                });
            }
        }
        v
    }

    /// The tasks of shard `k` of `n` (1-based): `index % n == k - 1`.
    pub fn shard(&self, k: usize, n: usize) -> Vec<Task> {
        self.tasks()
            .into_iter()
            .filter(|t| t.index % n == k - 1)
            .collect()
    }

    /// Every training seed range of every cell (for the suite-overlap check).
    pub fn training_seeds(&self) -> Vec<[u64; 2]> {
        self.configs
            .iter()
            .flat_map(|c| c.training_seeds())
            .collect()
    }

    /// Where a task's files go under `dir`.
    pub fn task_dir(&self, dir: &Path, t: &Task) -> PathBuf {
        dir.join(&self.grid.cells[t.cell].name)
            .join(format!("seed-{}", t.seed))
    }

    /// Trains and evaluates one task (one thread), writing `qtable.json` and `result.json`.
    pub fn run_task(&self, dir: &Path, t: &Task) -> Result<TaskResult, crate::train::RunError> {
        let cfg = &self.configs[t.cell];
        let sim = match cfg.vehicle_path(&self.base_path) {
            Some(v) => qavoid_sitl::sim::SimConfig::load(&v)?,
            None => qavoid_sitl::sim::SimConfig::default(),
        };
        let opts = DesignTrainOptions {
            config: cfg.clone(),
            config_path: self.base_path.clone(),
            sim,
            seed: t.seed,
            episodes: None,
            stop: None,
        };
        let rep = train(&opts, &mut |_| {})?;
        let d = self.task_dir(dir, t);
        rep.table.save(&d.join("qtable.json"))?;
        let sf = Suite::load(&self.suite_path)?;
        let suite = &sf.suite;
        let min_m = suite.min_step_share * cfg.design.actions.step_m;
        let mut out = Vec::new();
        for (w, sw) in suite.worlds.iter().enumerate() {
            let world = std::sync::Arc::new(sw.build(&sf.path)?);
            let mut pilot = Pilot::Table(Box::new(DesignPolicy::new(rep.table.clone())));
            let o = SuiteOptions {
                starts: self.grid.suite_starts.unwrap_or(suite.starts),
                max_budget: suite.max_budget(),
                seed: mix_seed(suite.seed, w as u64),
                shield_m: None,
                fidelity: None,
                keep: 0,
            };
            let f = fly_world(&rep.table, world, &mut pilot, &o)?;
            out.extend(
                rows(
                    &sw.name,
                    sw.min_gap_m,
                    "table",
                    &f.flights,
                    &suite.budgets,
                    min_m,
                )
                .iter()
                .map(ResultRow::from),
            );
        }
        let r = TaskResult {
            cell: self.grid.cells[t.cell].name.clone(),
            design: cfg.design.summary(),
            seed: t.seed,
            train_wall_s: rep.wall_s,
            agent_steps: rep.agent_steps,
            rows: out,
        };
        qavoid_sitl::contract::config::write_atomic(
            &d.join("result.json"),
            (serde_json::to_string_pretty(&r).expect("plain numbers and strings") + "\n")
                .as_bytes(),
        )?;
        Ok(r)
    }

    /// The finished result of a task, if `dir` has one.
    pub fn finished(&self, dir: &Path, t: &Task) -> Option<TaskResult> {
        let text = std::fs::read_to_string(self.task_dir(dir, t).join("result.json")).ok()?;
        serde_json::from_str(&text).ok()
    }
}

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
                                .filter(|x| x.budget == b && x.min_gap_m >= 4.0)
                                .map(|x| x.success_rate)
                                .collect();
                            v.iter().sum::<f64>() / v.len().max(1) as f64
                        })
                        .collect();
                    let mut worlds: Vec<&str> = rs[0]
                        .rows
                        .iter()
                        .filter(|x| x.budget == b && x.min_gap_m >= 4.0)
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
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dotted_paths_set_nested_values() {
        let mut t: toml::Table = toml::from_str("[design.state]\nzones = 6\n").unwrap();
        set_path(&mut t, "design.state.zones", 8.into()).unwrap();
        set_path(&mut t, "training.episodes", 5.into()).unwrap();
        assert_eq!(t["design"]["state"]["zones"].as_integer(), Some(8));
        assert_eq!(t["training"]["episodes"].as_integer(), Some(5));
        assert!(set_path(&mut t, "design.state.zones.x", 1.into()).is_err());
    }

    #[test]
    fn the_shipped_grid_loads_and_its_shards_cover_every_task_exactly_once() {
        let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/grids/ablation.toml");
        let g = Grid::load(&p).unwrap_or_else(|e| panic!("{e}"));
        let all = g.tasks();
        assert_eq!(all.len(), g.grid.cells.len() * g.grid.seeds.len());
        for n in [1, 2, 5, 8] {
            let mut seen = vec![0; all.len()];
            for k in 1..=n {
                for t in g.shard(k, n) {
                    seen[t.index] += 1;
                }
            }
            assert!(seen.iter().all(|&c| c == 1), "n = {n}");
        }
        // each cell is its own design: the paper cells really are the paper's
        let paper = g
            .grid
            .cells
            .iter()
            .position(|c| c.name == "paper-original")
            .unwrap();
        assert_eq!(g.configs[paper].design, crate::design::Design::default());
        assert_eq!(
            g.configs[paper].training,
            crate::config::TrainingConfig::default()
        );
    }

    #[test]
    fn a_cell_with_a_bad_override_names_the_cell_and_field() {
        let d = tempfile::tempdir().unwrap();
        let repo = Path::new(env!("CARGO_MANIFEST_DIR"));
        let grid = format!(
            "base = \"{}\"\nsuite = \"{}\"\nseeds = [1]\n[[cell]]\nname = \"bad\"\n[cell.set]\n\"design.state.zones\" = 0\n",
            repo.join("configs/long-flight.toml").display(),
            repo.join("configs/suites/unseen.toml").display()
        );
        let p = d.path().join("g.toml");
        std::fs::write(&p, grid).unwrap();
        let e = Grid::load(&p).unwrap_err().to_string();
        assert!(
            e.contains("cell[0] (bad)") && e.contains("design.state.zones"),
            "{e}"
        );
    }
}
