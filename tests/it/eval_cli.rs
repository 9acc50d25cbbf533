//! `qavoid eval` beyond the paper's starts, run as the built binary: goal pairs and their
//! pictures, suites (one family, the lookahead bound, the pockets), the side rule, sensors.

use crate::support::{qavoid, stderr, train_briefly};

#[test]
fn goal_pictures_draw_the_flights_that_failed_first() {
    let d = tempfile::tempdir().unwrap();
    // GIVEN a goal table trained for 20 episodes only, so that most of its flights fail
    let table = train_briefly(d.path(), "goal", "configs/goal.toml", "20");
    // WHEN 12 pairs are flown for 30 decisions each, with pictures
    let pics = d.path().join("pics");
    let o = qavoid(&[
        "eval",
        "--qtable",
        table.to_str().unwrap(),
        "--world",
        "configs/worlds/paper.toml",
        "--steps",
        "30",
        "--goals",
        "12",
        "--no-baselines",
        "--json",
        "--goal-pictures",
        pics.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let j: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let reached = (j[0]["reach_rate"].as_f64().unwrap() * 12.0).round() as usize;
    // THEN the world's picture (PNG and SVG) shows 8 flights, the failed ones first
    let svg = std::fs::read_dir(&pics)
        .unwrap()
        .filter_map(|e| e.ok().map(|e| e.path()))
        .find(|p| p.extension().is_some_and(|x| x == "svg"))
        .expect("an svg picture");
    assert!(svg.with_extension("png").is_file());
    let text = std::fs::read_to_string(&svg).unwrap();
    let failed = text.matches("not reached").count() + text.matches("gave up").count();
    assert_eq!(failed, (12 - reached).min(8), "{reached} of 12 reached");
    let labels = text.lines().filter(|l| l.starts_with("pair ")).count();
    assert_eq!(labels, 8, "{text}");
}

#[test]
fn goal_pairs_of_one_family_are_the_pairs_the_whole_suite_flies_there() {
    let d = tempfile::tempdir().unwrap();
    // GIVEN a goal table trained briefly, and the families suite
    let table = train_briefly(d.path(), "goal", "configs/goal.toml", "20");
    let fly = |extra: &[&str]| {
        let mut args = vec![
            "eval",
            "--qtable",
            table.to_str().unwrap(),
            "--suite",
            "configs/suites/families.toml",
            "--steps",
            "40",
            "--goals",
            "2",
            "--no-baselines",
            "--json",
        ];
        args.extend_from_slice(extra);
        let o = qavoid(&args);
        (o.status.code(), stderr(&o), o.stdout)
    };
    // WHEN the walls family alone is flown, and the whole suite
    let (code, e, walls) = fly(&["--family", "walls"]);
    assert_eq!(code, Some(0), "{e}");
    let (code, e, all) = fly(&[]);
    assert_eq!(code, Some(0), "{e}");
    // THEN the family's rows are the whole suite's rows of its worlds, and only those
    let rows = |b: &[u8]| serde_json::from_slice::<Vec<serde_json::Value>>(b).unwrap();
    let walls = rows(&walls);
    let of_walls: Vec<_> = rows(&all)
        .into_iter()
        .filter(|r| r["world"].as_str().unwrap().starts_with("walls-"))
        .collect();
    assert_eq!(walls.len(), 2, "{walls:?}");
    assert_eq!(walls, of_walls);
    // AND a family the suite does not hold is refused by name
    let (code, e, _) = fly(&["--family", "moon"]);
    assert_eq!(code, Some(2), "{e}");
    assert!(e.contains("--family moon"), "{e}");
}

#[test]
fn the_shields_side_rule_keeps_goal_flights_out_of_the_collision_distance() {
    let d = tempfile::tempdir().unwrap();
    // GIVEN a goal table trained for 200 episodes, whose flights pass obstacles near
    let table = train_briefly(d.path(), "goal", "configs/goal.toml", "200");
    let fly = |extra: &[&str]| {
        let mut args = vec![
            "eval",
            "--qtable",
            table.to_str().unwrap(),
            "--world",
            "configs/worlds/paper.toml",
            "--steps",
            "100",
            "--goals",
            "12",
            "--no-baselines",
            "--json",
        ];
        args.extend_from_slice(extra);
        let o = qavoid(&args);
        assert!(o.status.success(), "{}", stderr(&o));
        let j: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        (
            j[0]["eq12_events"].as_u64().unwrap(),
            j[0]["contacts"].as_u64().unwrap(),
        )
    };
    // WHEN the same 12 pairs are flown with the shield's cone alone, and with its side rule
    let (cone_eq12, _) = fly(&[]);
    let (side_eq12, side_contacts) = fly(&["--shield-side-m", "1.5"]);
    // THEN the cone lets some flights pass a return nearer than 1.2 m (eq. 12) beside the
    // track, and the side rule none
    assert!(cone_eq12 > 0, "the brief table should pass something near");
    assert_eq!((side_eq12, side_contacts), (0, 0));
}

#[test]
fn eval_flies_a_paper_a_design_and_a_goal_table_in_one_world_with_json() {
    let d = tempfile::tempdir().unwrap();
    // GIVEN a paper, a long-flight design and a goal table, each trained briefly by `train`
    let mut tables = Vec::new();
    for (name, config, episodes) in [
        ("paper", "configs/paper.toml", "60"),
        ("design", "configs/long-flight.toml", "20"),
        ("goal", "configs/goal.toml", "20"),
    ] {
        tables.push((name, train_briefly(d.path(), name, config, episodes)));
    }
    for (name, table) in &tables {
        // WHEN each is evaluated in one world file for 100 decisions, as JSON (the goal
        // table on 2 start/goal pairs, without the baseline pilots)
        let mut args = vec![
            "eval",
            "--qtable",
            table.to_str().unwrap(),
            "--world",
            "configs/worlds/paper.toml",
            "--steps",
            "100",
            "--json",
        ];
        if *name == "goal" {
            args.extend(["--goals", "2", "--no-baselines"]);
        } else {
            args.extend(["--starts", "10"]);
        }
        let o = qavoid(&args);
        // THEN it flew and printed its figures: random starts for the wander tables, start/goal
        // pairs for the goal table, each flight capped at 100 decisions
        assert!(o.status.success(), "{name}: {}", stderr(&o));
        let j: serde_json::Value = serde_json::from_slice(&o.stdout)
            .unwrap_or_else(|e| panic!("{name}: {e}: {}", String::from_utf8_lossy(&o.stdout)));
        if *name == "goal" {
            let rows = j.as_array().unwrap_or_else(|| panic!("goal: {j}"));
            assert_eq!(rows.len(), 1, "one world, the table only: {j}");
            assert_eq!(rows[0]["pairs"], 2, "{j}");
            assert!(rows[0]["reach_rate"].is_number(), "{j}");
        } else {
            assert_eq!(j["starts"], 10, "{name}: {j}");
            assert_eq!(j["steps"], 100, "{name}: {j}");
            assert!(j["mean_steps"].as_f64().unwrap() <= 100.0, "{name}: {j}");
            assert!(j["success_rate"].is_number(), "{name}: {j}");
        }
    }
    // AND a goal table without a world says what to give it
    let goal = &tables[2].1;
    let o = qavoid(&["eval", "--qtable", goal.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("--world FILE") && stderr(&o).contains("--suite FILE --goals N"),
        "{}",
        stderr(&o)
    );
}

#[test]
fn eval_suite_family_flies_only_that_familys_worlds_and_names_an_unknown_one() {
    // GIVEN a briefly trained long-flight table and the families suite
    let d = tempfile::tempdir().unwrap();
    let table = train_briefly(d.path(), "design", "configs/long-flight.toml", "20");
    let suite = |family: &str| {
        qavoid(&[
            "eval",
            "--suite",
            "configs/suites/families.toml",
            "--family",
            family,
            "--qtable",
            table.to_str().unwrap(),
            "--suite-starts",
            "2",
            "--json",
        ])
    };
    // WHEN one family is asked for THEN every row is one of that family's worlds
    let o = suite("walls");
    assert!(o.status.success(), "{}", stderr(&o));
    let j: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let rows = j["rows"].as_array().unwrap_or_else(|| panic!("{j}"));
    assert!(!rows.is_empty(), "{j}");
    for r in rows {
        let w = r["world"].as_str().unwrap();
        assert!(w.starts_with("walls"), "a world of another family: {w}");
    }
    // AND a family the suite does not have is bad input naming it
    let o = suite("volcanoes");
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("--family volcanoes"), "{}", stderr(&o));
}

#[test]
fn eval_delivers_8_sectors_through_a_sector_map_and_refuses_them_to_a_table_without_one() {
    let d = tempfile::tempdir().unwrap();
    // GIVEN two cruise tables of 72 sectors, trained briefly: configs/cruise-arducopter.toml
    // (a sector map) and configs/cruise.toml (none)
    let mut tables = Vec::new();
    for (name, config) in [
        ("map", "configs/cruise-arducopter.toml"),
        ("plain", "configs/cruise.toml"),
    ] {
        tables.push(train_briefly(d.path(), name, config, "5"));
    }
    let eval = |table: &std::path::Path| {
        qavoid(&[
            "eval",
            "--qtable",
            table.to_str().unwrap(),
            "--world",
            "configs/worlds/paper.toml",
            "--goals",
            "1",
            "--steps",
            "40",
            "--no-baselines",
            "--json",
            "--sensor",
            "distance_sensor8",
        ])
    };
    // WHEN each is evaluated on ArduPilot's 8 sectors
    // THEN the one with a sector map flies its pair
    let o = eval(&tables[0]);
    assert!(o.status.success(), "{}", stderr(&o));
    let j: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(j[0]["pairs"], 1, "{j}");
    // AND the other is refused, saying what it lacks
    let o = eval(&tables[1]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("[design.cruise.sector_map]"),
        "{}",
        stderr(&o)
    );
}

#[test]
fn eval_suite_lookahead_depth_names_the_bound_and_counts_failures_in_narrow_gaps() {
    // GIVEN a briefly trained long-flight table and the foreign suite, whose garage has a
    // 3.6 m pocket in each corner (the only place the map lookahead fails there)
    let d = tempfile::tempdir().unwrap();
    let table = train_briefly(d.path(), "design", "configs/long-flight.toml", "20");
    let eval = |extra: &[&str]| {
        let mut args = vec![
            "eval",
            "--suite",
            "configs/suites/foreign.toml",
            "--qtable",
            table.to_str().unwrap(),
            "--suite-starts",
            "4",
            "--json",
        ];
        args.extend_from_slice(extra);
        qavoid(&args)
    };
    // WHEN the baselines fly with a deeper lookahead
    let o = eval(&["--baselines", "--lookahead-depth", "4"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let j: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let rows = j["rows"].as_array().unwrap_or_else(|| panic!("{j}"));
    // THEN the bound's rows name the depth flown
    let bound: Vec<_> = rows
        .iter()
        .filter(|r| r["policy"] == "lookahead (map, depth 4)")
        .collect();
    assert_eq!(bound.len(), 15, "5 worlds x 3 budgets: {j}");
    // AND every failure of the bound in the garage is counted in a pocket, and none in the
    // warehouse or courtyard, which have none
    for r in bound {
        let failed = r["starts"].as_u64().unwrap()
            - r["successes"].as_u64().unwrap()
            - r["too_short"].as_u64().unwrap();
        let in_narrow_gap = r["why"]["in_narrow_gap"].as_u64().unwrap();
        match r["world"].as_str().unwrap() {
            "garage" => assert_eq!(in_narrow_gap, failed, "{r}"),
            "warehouse" | "courtyard" => assert_eq!(in_narrow_gap, 0, "{r}"),
            _ => assert!(in_narrow_gap <= failed, "{r}"),
        }
    }
    // AND a depth without the baselines, or out of range, is a usage error naming the flag
    for extra in [
        &["--lookahead-depth", "4"][..],
        &["--baselines", "--lookahead-depth", "9"],
    ] {
        let o = eval(extra);
        assert_eq!(o.status.code(), Some(2), "{extra:?}: {}", stderr(&o));
        assert!(stderr(&o).contains("--lookahead-depth"), "{}", stderr(&o));
    }
}
