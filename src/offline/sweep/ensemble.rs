//! Ensembles as designs of a sweep (issue 21): a grid's `[ensemble]` combines each cell's seed
//! tables, in disjoint groups of consecutive seeds, into one table each
//! ([`crate::offline::ensemble::combine`]) and flies it on the cell's worlds like a trained
//! table. Each group is one "seed" of the ensemble design `<design>-<rule><size>` (its directory
//! `seed-N` is named by its first member's seed), so the leaderboard and the
//! leave-one-family-out table give the ensemble's spread over independent groups of training
//! seeds, not one ensemble's number.

use qavoid_sitl::contract::config::{Check, ConfigError};

use super::result::WITHOUT;
use crate::flight::policy::ensemble::EnsembleRule;

/// `[ensemble]` of a grid.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EnsembleGrid {
    /// How members combine (`mean` or `vote`).
    pub rule: EnsembleRule,
    /// Members per ensemble; each size is its own design. The grid's seeds, in order, split
    /// into groups of this many (a short last group is dropped).
    pub sizes: Vec<usize>,
}

/// One ensemble of one cell: its members' seeds.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct EnsembleTask {
    pub cell: usize,
    pub size: usize,
    pub seeds: Vec<u64>,
}

/// The refusals of [`EnsembleGrid`]: a size from 2 to the number of seeds.
pub(super) fn check(e: Option<&EnsembleGrid>, seeds: usize, c: &Check) -> Result<(), ConfigError> {
    for (i, &n) in e.iter().flat_map(|e| &e.sizes).enumerate() {
        c.int_range(&format!("ensemble.sizes[{i}]"), n as u64, 2, seeds as u64)?;
    }
    Ok(())
}

/// The ensemble design's cell name: `<design>-<rule><size>`, the left-out family kept after it
/// (`long-flight-mean5.without-rooms`), so the report pools it like any design.
pub fn ensemble_cell(cell: &str, rule: EnsembleRule, size: usize) -> String {
    let (design, rest) = match cell.split_once(WITHOUT) {
        Some((d, f)) => (d, format!("{WITHOUT}{f}")),
        None => (cell, String::new()),
    };
    format!("{design}-{}{size}{rest}", rule.name())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::flight::policy::table::DesignTable;
    use crate::offline::sweep::{lofo_table, write_result, Grid, Task, TaskResult};
    use std::path::Path;

    #[test]
    fn a_grid_ensemble_combines_disjoint_seed_groups_and_reports_them_as_a_design() {
        // GIVEN a grid leaving only rooms out, no in-family cell, mean ensembles of 2 seeds
        let d = tempfile::tempdir().unwrap();
        let repo = Path::new(env!("CARGO_MANIFEST_DIR"));
        let grid = format!(
            "base = \"{}\"\nsuite = \"{}\"\nseeds = [1, 2, 3, 4, 5]\nsuite_starts = 2\n\
             leave_one_family_out = true\nfamilies = [\"rooms\"]\nin_family = false\n\
             [ensemble]\nrule = \"mean\"\nsizes = [2]\n[[cell]]\nname = \"x\"\n",
            repo.join("configs/broad.toml").display(),
            repo.join("configs/suites/families.toml").display()
        );
        let p = d.path().join("g.toml");
        std::fs::write(&p, &grid).unwrap();
        let g = Grid::load(&p).unwrap_or_else(|e| panic!("{e}"));
        // THEN only the rooms cell is run, and its seeds make two ensembles (5 is left over)
        assert_eq!(g.cells.len(), 1);
        assert_eq!(g.cells[0].name, "x.without-rooms");
        let es = g.ensemble_tasks();
        assert_eq!(
            es.iter().map(|e| e.seeds.clone()).collect::<Vec<_>>(),
            [vec![1, 2], vec![3, 4]]
        );
        // WHEN seeds 1 and 2 are finished (untrained tables stand in for trained ones)
        let out = d.path().join("out");
        let mut results = Vec::new();
        for seed in [1, 2] {
            let t = Task {
                index: 0,
                cell: 0,
                seed,
            };
            let mut table = crate::offline::fixtures::design_table(g.configs[0].clone());
            table.meta.seed = seed;
            let dir = g.task_dir(&out, &t);
            table.save(&dir.join("qtable.json")).unwrap();
            let r = TaskResult {
                cell: g.cells[0].name.clone(),
                design: "d".into(),
                seed,
                train_wall_s: 1.5,
                agent_steps: 10,
                rows: g.fly_cell(0, &table).unwrap(),
            };
            write_result(&dir, &r).unwrap();
            results.push(r);
        }
        // THEN the second ensemble waits for its members, the first is built and flown
        assert_eq!(g.run_ensemble(&out, &es[1]).unwrap(), None);
        let r = g.run_ensemble(&out, &es[0]).unwrap().expect("both members");
        assert!(g.ensemble_finished(&out, &es[0]) && !g.ensemble_finished(&out, &es[1]));
        assert_eq!((r.cell.as_str(), r.seed), ("x-mean2.without-rooms", 1));
        assert_eq!((r.train_wall_s, r.agent_steps), (3.0, 20));
        let worlds: Vec<&str> = r.rows.iter().map(|x| x.world.as_str()).collect();
        assert!(
            !worlds.is_empty() && worlds.iter().all(|w| w.starts_with("rooms")),
            "{worlds:?}"
        );
        let t = DesignTable::load(&g.ensemble_dir(&out, &es[0]).join("qtable.json")).unwrap();
        let rec = t.meta.ensemble.expect("an ensemble record");
        assert_eq!(
            rec.members.iter().map(|m| m.seed).collect::<Vec<_>>(),
            [1, 2]
        );
        // and the report pools it as the design `x-mean2`, beside `x`
        results.push(r);
        results.sort_by(|a, b| a.cell.cmp(&b.cell));
        let lofo = lofo_table(&results);
        assert!(
            lofo.contains("| x-mean2 | rooms") && lofo.contains("| x | rooms"),
            "{lofo}"
        );
    }

    #[test]
    fn ensemble_names_keep_the_family_last_and_bad_grids_are_refused() {
        assert_eq!(
            ensemble_cell("a.without-rooms", EnsembleRule::Mean, 5),
            "a-mean5.without-rooms"
        );
        assert_eq!(ensemble_cell("a", EnsembleRule::Vote, 3), "a-vote3");
        let d = tempfile::tempdir().unwrap();
        let repo = Path::new(env!("CARGO_MANIFEST_DIR"));
        let head = format!(
            "base = \"{}\"\nsuite = \"{}\"\nseeds = [1, 2]\n",
            repo.join("configs/broad.toml").display(),
            repo.join("configs/suites/families.toml").display()
        );
        // (top-level keys, then a table after the cell)
        for (top, tail, field) in [
            (
                "",
                "[ensemble]\nrule = \"mean\"\nsizes = [3]\n",
                "ensemble.sizes[0]",
            ),
            (
                "leave_one_family_out = true\nfamilies = [\"moon\"]\n",
                "",
                "families[0]",
            ),
            ("families = [\"rooms\"]\n", "", "families[0]"),
            ("in_family = false\n", "", "in_family"),
        ] {
            let p = d.path().join("g.toml");
            std::fs::write(&p, format!("{head}{top}[[cell]]\nname = \"x\"\n{tail}")).unwrap();
            let e = Grid::load(&p).unwrap_err().to_string();
            assert!(e.contains(field), "{top}{tail}: {e}");
        }
    }
}
