//! `qavoid sweep --grid FILE` (issue 11): every design (cell) x training seed of a grid is
//! trained and evaluated on a suite. Cells are the base config with dotted-path overrides. A
//! finished (cell, seed) leaves `result.json`, so a rerun skips it (resumable); `--shard K/N`
//! runs task i when `i % N == K - 1` (each task in exactly one shard, the same results as one
//! run: every task is seeded by its cell and seed only); the results of several directories are
//! merged into `results.csv` and `leaderboard.md`.

use std::path::{Path, PathBuf};

use qavoid_sitl::contract::config::{Check, ConfigError};

use crate::flight::policy::design_policy::DesignPolicy;
use crate::flight::policy::ensemble::EnsembleRule;
use crate::flight::policy::table::DesignTable;
use crate::offline::env::mix_seed;
use crate::offline::suite::eval::{fly_world, rows, Pilot, SuiteOptions};
use crate::offline::suite::Suite;
use crate::offline::train::design::{train, DesignTrainOptions};
use crate::offline::train::long_flight::LongFlightConfig;
use crate::offline::train::paper::RunError;

mod ensemble;
mod report;
mod result;
pub use ensemble::{ensemble_cell, EnsembleGrid, EnsembleTask};
pub use report::{collect, csv, leaderboard, lofo_table, standings, Standing};
pub use result::{ResultRow, TaskResult, WITHOUT};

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
    /// Leave one family out: besides each cell as written (trained on every family, flown on
    /// the whole suite: the in-family number), train it once per `family` of the suite's worlds
    /// with that family's training worlds left out, and fly it only on that family's worlds
    /// (`<cell>.without-<family>`): worlds of a generator it never saw.
    #[serde(default)]
    pub leave_one_family_out: bool,
    /// With `leave_one_family_out`: only these families are left out (default: every family
    /// of the suite), e.g. only the ones a headline pools.
    #[serde(default)]
    pub families: Option<Vec<String>>,
    /// `false`: run only the left-out cells, not the cells as written (trained on every
    /// family, flown on the whole suite).
    #[serde(default = "yes")]
    pub in_family: bool,
    /// Ensembles of each cell's seed tables as designs of their own ([`ensemble`]).
    #[serde(default)]
    pub ensemble: Option<EnsembleGrid>,
    #[serde(rename = "cell")]
    pub cells: Vec<Cell>,
}

fn yes() -> bool {
    true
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
    /// The cells as run: the grid's, and with `leave_one_family_out` one more per family
    /// after each; `configs[i]` is `cells[i]`'s config.
    pub cells: Vec<PlannedCell>,
    pub configs: Vec<LongFlightConfig>,
}

/// A cell as run: its directory name, and the only family of suite worlds it flies (`None`:
/// every world).
#[derive(Debug, Clone, PartialEq)]
pub struct PlannedCell {
    pub name: String,
    pub family: Option<String>,
}

/// One (cell, seed) of a grid.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Task {
    pub index: usize,
    pub cell: usize,
    pub seed: u64,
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
                crate::offline::suite::worlds::MAX_SEED,
            )?;
        }
        let base_path = crate::offline::suite::worlds::resolve_existing(path, &grid.base);
        let suite_path = crate::offline::suite::worlds::resolve_existing(path, &grid.suite);
        let suite = Suite::load(&suite_path)?.suite;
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
            // The keys the cell sets are named too: a nested spec's parser (a state design,
            // a generator) reports its own line, not the cell's dotted key.
            let sets: Vec<String> = cell.set.keys().map(|k| format!("`{k}`")).collect();
            let cell_err = |message: String| ConfigError::Parse {
                path: path.to_path_buf(),
                message: format!(
                    "cell `{}` (cell[{i}], which sets {}): {message}",
                    cell.name,
                    sets.join(", ")
                ),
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
        ensemble::check(grid.ensemble.as_ref(), grid.seeds.len(), &c)?;
        let (cells, configs) = plan(&grid, configs, &suite, path)?;
        Ok(LoadedGrid {
            grid,
            path: path.to_path_buf(),
            base_path,
            suite_path,
            cells,
            configs,
        })
    }
}

/// The families of `suite`'s worlds, in order of first appearance.
pub fn families(suite: &Suite) -> Vec<String> {
    let mut out: Vec<String> = Vec::new();
    for f in suite.worlds.iter().filter_map(|w| w.family.as_ref()) {
        if !out.contains(f) {
            out.push(f.clone());
        }
    }
    out
}

/// The cells as run (see [`Grid::leave_one_family_out`]): each grid cell, then, when leaving
/// families out, one per family of the suite, its config without that family's worlds. Every
/// family must be trained on by every cell (else nothing is left out) and never be all of it.
fn plan(
    grid: &Grid,
    configs: Vec<LongFlightConfig>,
    suite: &Suite,
    path: &Path,
) -> Result<(Vec<PlannedCell>, Vec<LongFlightConfig>), ConfigError> {
    let c = Check::new(path);
    let all = families(suite);
    let fams = match (&grid.families, grid.leave_one_family_out) {
        (_, false) => Vec::new(),
        (None, true) => all.clone(),
        (Some(only), true) => only.clone(),
    };
    c.require(
        !grid.leave_one_family_out || !fams.is_empty(),
        "leave_one_family_out",
        1.0,
        "the suite's worlds name no `family`: tag them (and the training worlds) to leave one out",
    )?;
    for (i, f) in grid.families.iter().flatten().enumerate() {
        c.require(
            grid.leave_one_family_out && all.contains(f),
            &format!("families[{i}]"),
            i as f64,
            &format!(
                "a family of the suite's worlds ({}), with leave_one_family_out = true",
                all.join(", ")
            ),
        )?;
    }
    c.require(
        grid.in_family || grid.leave_one_family_out,
        "in_family",
        0.0,
        "true, unless leave_one_family_out = true (else no cell is left to run)",
    )?;
    let mut cells = Vec::new();
    let mut out = Vec::new();
    for (i, (cell, cfg)) in grid.cells.iter().zip(configs).enumerate() {
        if grid.in_family {
            cells.push(PlannedCell {
                name: cell.name.clone(),
                family: None,
            });
            out.push(cfg.clone());
        }
        for f in &fams {
            c.require(
                f.chars()
                    .all(|ch| ch.is_ascii_alphanumeric() || "-_".contains(ch)),
                "leave_one_family_out",
                1.0,
                &format!(
                    "family `{f}` of the suite: letters, digits, `-`, `_` (it names a directory)"
                ),
            )?;
            let mut without = cfg.clone();
            without.worlds.retain(|w| w.family.as_ref() != Some(f));
            let dropped = cfg.worlds.len() - without.worlds.len();
            c.require(
                dropped > 0 && !without.worlds.is_empty(),
                &format!("cell[{i}] ({})", cell.name),
                dropped as f64,
                &format!(
                    "leaving family `{f}` out must drop some but not all training worlds: tag                      the training worlds with `family`"
                ),
            )?;
            cells.push(PlannedCell {
                name: format!("{}{WITHOUT}{f}", cell.name),
                family: Some(f.clone()),
            });
            out.push(without);
        }
    }
    Ok((cells, out))
}

impl LoadedGrid {
    /// Every task, in order (cell-major).
    pub fn tasks(&self) -> Vec<Task> {
        let mut v = Vec::new();
        for cell in 0..self.cells.len() {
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
        dir.join(&self.cells[t.cell].name)
            .join(format!("seed-{}", t.seed))
    }

    /// Trains and evaluates one task (one thread), writing `qtable.json` and `result.json`.
    pub fn run_task(
        &self,
        dir: &Path,
        t: &Task,
    ) -> Result<TaskResult, crate::offline::train::paper::RunError> {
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
        let r = TaskResult {
            cell: self.cells[t.cell].name.clone(),
            design: cfg.design.summary(),
            seed: t.seed,
            train_wall_s: rep.wall_s,
            agent_steps: rep.agent_steps,
            rows: self.fly_cell(t.cell, &rep.table)?,
        };
        write_result(&d, &r)?;
        Ok(r)
    }

    /// `table` flown on the suite worlds of cell `cell` (its family's, or all), one thread.
    pub fn fly_cell(
        &self,
        cell: usize,
        table: &crate::flight::policy::table::DesignTable,
    ) -> Result<Vec<ResultRow>, crate::offline::train::paper::RunError> {
        let cfg = &self.configs[cell];
        let sf = Suite::load(&self.suite_path)?;
        let suite = &sf.suite;
        let min_m = suite.min_step_share * cfg.design.actions.step_m;
        let mut out = Vec::new();
        let only = self.cells[cell].family.as_ref();
        for (w, sw) in suite.worlds.iter().enumerate() {
            if only.is_some_and(|f| sw.family.as_ref() != Some(f)) {
                continue;
            }
            let world = std::sync::Arc::new(sw.build(&sf.path)?);
            let mut pilot = Pilot::Table(Box::new(DesignPolicy::new(table.clone())));
            let o = SuiteOptions {
                starts: self.grid.suite_starts.unwrap_or(suite.starts),
                max_budget: suite.max_budget(),
                seed: mix_seed(suite.seed, w as u64),
                shield_m: None,
                side_m: None,
                fidelity: None,
                keep: 0,
            };
            let f = fly_world(table, world, &mut pilot, &o)?;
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
        Ok(out)
    }

    /// The finished result of a task, if `dir` has one.
    pub fn finished(&self, dir: &Path, t: &Task) -> Option<TaskResult> {
        let text = std::fs::read_to_string(self.task_dir(dir, t).join("result.json")).ok()?;
        serde_json::from_str(&text).ok()
    }
}

/// Writes `r` as `dir/result.json` (what marks a task finished).
fn write_result(dir: &Path, r: &TaskResult) -> Result<(), ConfigError> {
    qavoid_sitl::contract::config::write_atomic(
        &dir.join("result.json"),
        (serde_json::to_string_pretty(r).expect("plain numbers and strings") + "\n").as_bytes(),
    )
}

/// The grid's ensembles ([`ensemble`]).
impl LoadedGrid {
    /// Every ensemble of every cell (none without `[ensemble]`), in cell order.
    pub fn ensemble_tasks(&self) -> Vec<EnsembleTask> {
        let Some(e) = &self.grid.ensemble else {
            return Vec::new();
        };
        let mut v = Vec::new();
        for cell in 0..self.cells.len() {
            for &size in &e.sizes {
                for seeds in self.grid.seeds.chunks_exact(size) {
                    v.push(EnsembleTask {
                        cell,
                        size,
                        seeds: seeds.to_vec(),
                    });
                }
            }
        }
        v
    }

    /// Where an ensemble's files go: `<ensemble cell>/seed-<first member>`.
    pub fn ensemble_dir(&self, dir: &Path, e: &EnsembleTask) -> PathBuf {
        let rule = self
            .grid
            .ensemble
            .as_ref()
            .map_or(EnsembleRule::Mean, |g| g.rule);
        dir.join(ensemble_cell(&self.cells[e.cell].name, rule, e.size))
            .join(format!("seed-{}", e.seeds[0]))
    }

    /// Whether the ensemble has its `result.json`.
    pub fn ensemble_finished(&self, dir: &Path, e: &EnsembleTask) -> bool {
        self.ensemble_dir(dir, e).join("result.json").is_file()
    }

    /// Combines the members' tables (finished tasks under `dir`) and flies the ensemble on the
    /// cell's worlds, writing `qtable.json` and `result.json`; `None` while a member is not
    /// finished (e.g. in another shard's directory).
    pub fn run_ensemble(
        &self,
        dir: &Path,
        e: &EnsembleTask,
    ) -> Result<Option<TaskResult>, RunError> {
        let rule = self
            .grid
            .ensemble
            .as_ref()
            .map_or(EnsembleRule::Mean, |g| g.rule);
        let mut members = Vec::new();
        let (mut wall_s, mut steps) = (0.0, 0);
        for &seed in &e.seeds {
            let t = Task {
                index: 0,
                cell: e.cell,
                seed,
            };
            let Some(r) = self.finished(dir, &t) else {
                return Ok(None);
            };
            wall_s += r.train_wall_s;
            steps += r.agent_steps;
            let p = self.task_dir(dir, &t).join("qtable.json");
            members.push((DesignTable::load(&p)?, p.display().to_string()));
        }
        let table = crate::offline::ensemble::combine(&members, rule).map_err(RunError::Input)?;
        let d = self.ensemble_dir(dir, e);
        table.save(&d.join("qtable.json"))?;
        let cfg = &self.configs[e.cell];
        let r = TaskResult {
            cell: ensemble_cell(&self.cells[e.cell].name, rule, e.size),
            // The design's, not the group's (the members are in the table's record): the
            // leaderboard shows one group's label for all of them.
            design: format!(
                "{}, the {} of {} seeds",
                cfg.design.summary(),
                rule.name(),
                e.size
            ),
            seed: e.seeds[0],
            train_wall_s: wall_s,
            agent_steps: steps,
            rows: self.fly_cell(e.cell, &table)?,
        };
        write_result(&d, &r)?;
        Ok(Some(r))
    }
}

#[cfg(test)]
mod tests;
