//! The sweep's grids: dotted paths, shards, leaving families out, the leave-one-family-out
//! table.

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
