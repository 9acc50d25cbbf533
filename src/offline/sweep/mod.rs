//! `qavoid sweep --grid FILE` (issue 11): every design (cell) x training seed of a grid is
//! trained and evaluated on a suite. Cells are the base config with dotted-path overrides. A
//! finished (cell, seed) leaves `result.json`, so a rerun skips it (resumable); `--shard K/N`
//! runs task i when `i % N == K - 1` (each task in exactly one shard, the same results as one
//! run: every task is seeded by its cell and seed only); the results of several directories are
//! merged into `results.csv` and `leaderboard.md`.

use std::path::{Path, PathBuf};

use qavoid_sitl::contract::config::{Check, ConfigError};

use crate::flight::policy::design_policy::DesignPolicy;
use crate::offline::env::mix_seed;
use crate::offline::suite::eval::{fly_world, rows, Pilot, SuiteOptions};
use crate::offline::suite::Suite;
use crate::offline::train::design::{train, DesignTrainOptions};
use crate::offline::train::long_flight::LongFlightConfig;

mod report;
mod result;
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
    let fams = if grid.leave_one_family_out {
        families(suite)
    } else {
        Vec::new()
    };
    c.require(
        !grid.leave_one_family_out || !fams.is_empty(),
        "leave_one_family_out",
        1.0,
        "the suite's worlds name no `family`: tag them (and the training worlds) to leave one out",
    )?;
    let mut cells = Vec::new();
    let mut out = Vec::new();
    for (i, (cell, cfg)) in grid.cells.iter().zip(configs).enumerate() {
        cells.push(PlannedCell {
            name: cell.name.clone(),
            family: None,
        });
        out.push(cfg.clone());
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
        let sf = Suite::load(&self.suite_path)?;
        let suite = &sf.suite;
        let min_m = suite.min_step_share * cfg.design.actions.step_m;
        let mut out = Vec::new();
        let only = self.cells[t.cell].family.as_ref();
        for (w, sw) in suite.worlds.iter().enumerate() {
            if only.is_some_and(|f| sw.family.as_ref() != Some(f)) {
                continue;
            }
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
            cell: self.cells[t.cell].name.clone(),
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
        assert_eq!(all.len(), g.cells.len() * g.grid.seeds.len());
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
        assert_eq!(
            g.configs[paper].design,
            crate::flight::policy::spec::Design::default()
        );
        assert_eq!(
            g.configs[paper].training,
            crate::config::TrainingConfig::default()
        );
    }

    #[test]
    fn leaving_one_family_out_trains_without_it_and_flies_only_it() {
        // GIVEN the shipped leave-one-family-out grid over the eight families
        let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/grids/lofo.toml");
        let g = Grid::load(&p).unwrap_or_else(|e| panic!("{e}"));
        let suite = Suite::load(&g.suite_path).unwrap().suite;
        let fams = families(&suite);
        assert_eq!(fams.len(), 8);
        // THEN each cell comes with one cell per family, trained on every other family only
        assert_eq!(g.cells.len(), g.grid.cells.len() * (fams.len() + 1));
        assert_eq!(g.cells[0].family, None);
        let all = &g.configs[0];
        for (k, f) in fams.iter().enumerate() {
            let (cell, cfg) = (&g.cells[k + 1], &g.configs[k + 1]);
            assert_eq!(cell.name, format!("long-flight{WITHOUT}{f}"));
            assert_eq!(cell.family.as_ref(), Some(f));
            assert!(cfg.worlds.iter().all(|w| w.family.as_ref() != Some(f)));
            assert_eq!(cfg.worlds.len(), all.worlds.len() - 1);
            assert_eq!(cfg.design, all.design);
        }
        // and the tasks still split into shards that cover each exactly once
        let mut seen = vec![0; g.tasks().len()];
        for k in 1..=4 {
            for t in g.shard(k, 4) {
                seen[t.index] += 1;
            }
        }
        assert!(seen.iter().all(|&c| c == 1));
        // a grid that leaves families out of a suite without families is refused
        let d = tempfile::tempdir().unwrap();
        let repo = Path::new(env!("CARGO_MANIFEST_DIR"));
        let bad = d.path().join("g.toml");
        std::fs::write(
            &bad,
            format!(
                "base = \"{}\"\nsuite = \"{}\"\nseeds = [1]\nleave_one_family_out = true\n[[cell]]\nname = \"x\"\n",
                repo.join("configs/broad.toml").display(),
                repo.join("configs/suites/unseen.toml").display()
            ),
        )
        .unwrap();
        let e = Grid::load(&bad).unwrap_err().to_string();
        assert!(e.contains("leave_one_family_out"), "{e}");
    }

    #[test]
    fn the_lofo_table_pools_left_out_families_per_seed() {
        let row = |world: &str, gap: f64, budget: u32, s: f64| ResultRow {
            world: world.into(),
            min_gap_m: gap,
            budget,
            success_rate: s,
            eq12_events: 0,
            contacts: 0,
            path_per_decision_m: 1.0,
            why: Default::default(),
        };
        let task = |cell: &str, seed: u64, rows: Vec<ResultRow>| TaskResult {
            cell: cell.into(),
            design: "d".into(),
            seed,
            train_wall_s: 1.0,
            agent_steps: 1,
            rows,
        };
        let rs = vec![
            task(
                "a",
                1,
                vec![row("f-1", 4.0, 100, 1.0), row("g-1", 4.0, 100, 1.0)],
            ),
            task("a.without-f", 1, vec![row("f-1", 4.0, 100, 0.5)]),
            task("a.without-g", 1, vec![row("g-1", 4.0, 100, 0.7)]),
            task("a.without-n", 1, vec![row("n-1", 2.5, 100, 0.1)]),
        ];
        let t = lofo_table(&rs);
        assert!(
            t.contains("| a | f (gaps >= 4 m) | 100 | 50.0% ± 0.0 (50%) | 100.0%"),
            "{t}"
        );
        // the headline pools f and g (0.6), not the 2.5 m family n
        assert!(
            t.contains("every family, gaps >= 4 m** | 100 | **60.0% ± 0.0 (60%)**"),
            "{t}"
        );
        assert!(lofo_table(&rs[..1]).is_empty());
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
