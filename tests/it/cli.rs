//! The `train`, `eval` and `inspect` commands, run as the built binary.

use std::path::Path;
use std::process::{Command, Output};

use crate::support::{qavoid, read_stderr_until, stderr};

#[test]
fn train_refuses_a_bad_config_with_exit_2_naming_file_and_field() {
    let d = tempfile::tempdir().unwrap();
    let p = d.path().join("bad.toml");
    std::fs::write(
        &p,
        "world = \"worlds/paper.toml\"\n[training]\nalpha = 1.5\n",
    )
    .unwrap();
    let o = qavoid(&["train", "--config", p.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    let e = stderr(&o);
    assert!(
        e.contains("bad.toml") && e.contains("training.alpha") && e.contains("[0, 1]"),
        "{e}"
    );
    // a missing world file is also bad input
    std::fs::write(&p, "world = \"nowhere.toml\"\n").unwrap();
    let o = qavoid(&["train", "--config", p.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("nowhere.toml"));
    // a missing config file too
    let o = qavoid(&["train", "--config", "no/such/config.toml"]);
    assert_eq!(o.status.code(), Some(2));
}

#[test]
fn eval_and_inspect_refuse_a_bad_table_with_exit_2() {
    let d = tempfile::tempdir().unwrap();
    let p = d.path().join("q.json");
    std::fs::write(&p, "{\"format\": \"qavoid-qtable\", \"format_version\": 7}").unwrap();
    for cmd in ["eval", "inspect"] {
        let o = qavoid(&[cmd, "--qtable", p.to_str().unwrap()]);
        assert_eq!(o.status.code(), Some(2), "{cmd}: {}", stderr(&o));
        let e = stderr(&o);
        assert!(e.contains("q.json") && e.contains("format_version"), "{e}");
    }
}

fn json_of(o: &Output) -> serde_json::Value {
    let out = String::from_utf8_lossy(&o.stdout);
    assert_eq!(out.trim().lines().count(), 1, "one JSON object: {out}");
    serde_json::from_str(out.trim()).unwrap()
}

#[test]
fn train_then_eval_then_inspect_the_paper_config() {
    let d = tempfile::tempdir().unwrap();
    let out = d.path().join("run");
    // GIVEN a short kinematic training of configs/paper.toml from the repository root
    let o = qavoid(&[
        "train",
        "--config",
        "configs/paper.toml",
        "--episodes",
        "60",
        "--fidelity",
        "kinematic",
        "--eval-starts",
        "40",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    for f in [
        "qtable.json",
        "training.csv",
        "summary.json",
        "training.png",
        "qtable.png",
    ] {
        assert!(out.join(f).is_file(), "{f}");
    }
    let csv = std::fs::read_to_string(out.join("training.csv")).unwrap();
    assert_eq!(csv.lines().count(), 61);
    let q = out.join("qtable.json");
    // (its last line names the table to fly)
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        stdout.contains(&format!("table: {}", q.display())),
        "{stdout}"
    );
    // WHEN evaluated with --json THEN one object with the promised fields
    let o = qavoid(&[
        "eval",
        "--qtable",
        q.to_str().unwrap(),
        "--starts",
        "30",
        "--json",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let j = json_of(&o);
    assert_eq!(j["starts"], 30);
    for k in [
        "success_rate",
        "collisions",
        "contacts",
        "mean_steps",
        "mean_path_m",
    ] {
        assert!(j[k].is_number(), "{k}: {j}");
    }
    // (--json writes nothing but its JSON: no picture unless --figure asks for one)
    assert!(!out.join("eval-10.png").exists());
    // AND inspect prints all 144 states decoded
    let o = qavoid(&["inspect", "--qtable", q.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(text.contains("2233    2  2  3  3"), "{text}");
    assert!(text.contains("0000    0  0  0  0"));
    assert!(text.contains("of 144 states visited"));
}

#[test]
fn train_several_seeds_writes_each_and_the_spread() {
    let d = tempfile::tempdir().unwrap();
    let out = d.path().join("multi");
    let o = qavoid(&[
        "train",
        "--config",
        "configs/paper.toml",
        "--episodes",
        "30",
        "--fidelity",
        "kinematic",
        "--seed",
        "4",
        "--seeds",
        "2",
        "--eval-starts",
        "20",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(out.join("seed-4/qtable.json").is_file());
    assert!(out.join("seed-5/qtable.json").is_file());
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    for k in ["mean", "std", "min", "max"] {
        assert!(s["success_rate"][k].is_number(), "{k}: {s}");
    }
}

#[test]
fn ctrl_c_stops_training_cleanly_and_keeps_the_table() {
    let d = tempfile::tempdir().unwrap();
    let out = d.path().join("run");
    // GIVEN a training far too long to finish
    let mut child = Command::new(env!("CARGO_BIN_EXE_qavoid"))
        .args([
            "train",
            "--config",
            "configs/paper.toml",
            "--fidelity",
            "kinematic",
            "--episodes",
            "100000000",
            "--eval-starts",
            "0",
            "--out",
            out.to_str().unwrap(),
        ])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    // (the "training ..." line comes after the Ctrl-C handler is registered)
    let mut err = read_stderr_until(&mut child, "training");
    std::thread::sleep(std::time::Duration::from_millis(300));
    // WHEN it gets SIGINT (Ctrl-C)
    let k = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(k.success());
    let mut rest = String::new();
    std::io::Read::read_to_string(&mut err, &mut rest).unwrap();
    let o = child.wait_with_output().unwrap();
    // THEN it exits cleanly, and the table trained so far is on disk, marked interrupted
    assert!(o.status.success(), "{rest}");
    assert!(rest.contains("Ctrl-C"), "{rest}");
    let t = qavoid::flight::policy::table::DesignTable::load(&out.join("qtable.json")).unwrap();
    assert!(t.meta.interrupted);
    assert!(t.meta.episodes > 0 && t.meta.episodes < 100_000_000);
    let csv = std::fs::read_to_string(out.join("training.csv")).unwrap();
    assert_eq!(csv.lines().count() as u32, t.meta.episodes + 1);
}

#[test]
fn a_world_without_room_to_start_is_bad_input() {
    // GIVEN a world whose spawn region is filled by one big obstacle
    let d = tempfile::tempdir().unwrap();
    let w = d.path().join("full.toml");
    std::fs::write(
        &w,
        "name = \"full\"\naltitude_m = 2.0\n[bounds]\nnorth_min_m = -5.0\nnorth_max_m = 5.0\n\
         east_min_m = -5.0\neast_max_m = 5.0\n[spawn]\nnorth_min_m = -1.0\nnorth_max_m = 1.0\n\
         east_min_m = -1.0\neast_max_m = 1.0\n[[obstacles]]\ntype = \"cylinder\"\nnorth_m = 0.0\n\
         east_m = 0.0\nradius_m = 3.0\nheight_m = 5.0\n",
    )
    .unwrap();
    let o = qavoid(&[
        "train",
        "--config",
        "configs/paper.toml",
        "--world",
        w.to_str().unwrap(),
        "--episodes",
        "1",
        "--out",
        d.path().join("run").to_str().unwrap(),
    ]);
    // THEN exit 2 with a message naming the world and the clearance
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("full") && stderr(&o).contains("clearance"));
}

#[test]
fn train_design_takes_the_sensor_layout_from_the_command_line() {
    // GIVEN the long-flight config (72 OBSTACLE_DISTANCE sectors)
    let d = tempfile::tempdir().unwrap();
    let out = d.path().to_str().unwrap();
    // WHEN trained for ArduPilot's 8 proximity sectors from the command line
    let o = qavoid(&[
        "train-design",
        "--config",
        "configs/long-flight.toml",
        "--sensor",
        "distance_sensor8",
        "--episodes",
        "20",
        "-q",
        "--out",
        out,
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    // THEN the table records that layout (what `qavoid fly` checks against the vehicle)
    let t = qavoid::flight::policy::table::DesignTable::load(&d.path().join("seed-1/qtable.json"))
        .unwrap();
    assert_eq!(
        t.design().sensor,
        qavoid::flight::sense::sensor::SensorLayout::DistanceSensor8
    );
    // AND an unknown layout is bad input naming the ones there are
    let o = qavoid(&[
        "train-design",
        "--config",
        "configs/long-flight.toml",
        "--sensor",
        "lidar9",
        "--out",
        out,
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("lidar9") && stderr(&o).contains("distance_sensor8"),
        "{}",
        stderr(&o)
    );
}

/// `qavoid ARGS` run from `dir` (not the repository root).
fn qavoid_in(dir: &Path, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_qavoid"))
        .args(args)
        .current_dir(dir)
        .output()
        .expect("the qavoid binary runs")
}

#[test]
fn every_north_east_and_lat_lon_flag_takes_comma_separated_negatives() {
    // GIVEN the documented forms with negatives, each with an input that fails after parsing
    // (so the command stops on the ground)
    for args in [
        vec![
            "fly",
            "--fence",
            "-10,10,-10,10",
            "--qtable",
            "nothing.json",
        ],
        vec!["fly", "--goal", "-5,3", "--qtable", "nothing.json"],
        vec![
            "fly",
            "--goal-geo",
            "-33.9,151.2",
            "--qtable",
            "nothing.json",
        ],
        vec!["sitl", "--spawn", "-5,3", "--world", "nothing.toml"],
        vec!["sitl", "--spawn", "-5,3,-90", "--world", "nothing.toml"],
        vec![
            "sitl",
            "--home",
            "-33.9,151.2,10",
            "--world",
            "nothing.toml",
        ],
        vec!["demo", "--goal", "-5,3", "--config", "nothing.toml"],
    ] {
        let o = qavoid(&args);
        // THEN each parses: the error is the missing file's, not the flag's
        let e = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {e}");
        assert!(e.contains("nothing."), "{args:?}: {e}");
        assert!(!e.contains("unexpected argument"), "{args:?}: {e}");
    }
    // AND a bad value is refused by the flag's own parser, saying the form
    for (args, needle) in [
        (vec!["fly", "--fence", "10,-10,-10,10"], "N_MIN < N_MAX"),
        (
            vec!["fly", "--fence", "0,10,0"],
            "expected 4 comma-separated numbers",
        ),
        (vec!["sitl", "--spawn", "-5"], "expected 2 or 3"),
        (vec!["sitl", "--home", "-95,151.2,10"], "latitude -95"),
        (
            vec!["fly", "--goal", "-5,x"],
            "E `x` is not a finite number",
        ),
    ] {
        let o = qavoid(&args);
        assert_eq!(o.status.code(), Some(2), "{args:?}");
        assert!(stderr(&o).contains(needle), "{args:?}: {}", stderr(&o));
    }
}

#[test]
fn help_shows_the_forms_and_defaults_and_one_name_per_idea() {
    let help = |cmd: &str| String::from_utf8_lossy(&qavoid(&[cmd, "--help"]).stdout).into_owned();
    let fly = help("fly");
    assert!(fly.contains("--fence <N_MIN,N_MAX,E_MIN,E_MAX>"), "{fly}");
    assert!(fly.contains("default: 50"), "{fly}");
    let demo = help("demo");
    assert!(
        demo.contains("--steps <N>") && demo.contains("[alias: --decisions]"),
        "{demo}"
    );
    assert!(
        !demo.contains("hold (or land with --land-at-end)"),
        "{demo}"
    );
    for cmd in ["proxy", "sweep"] {
        assert!(!help(cmd).contains("-v: each decision"), "{cmd}");
    }
    // AND the old name still works (a bad config makes it stop before flying)
    let o = qavoid(&["demo", "--decisions", "5", "--config", "nothing.toml"]);
    assert!(stderr(&o).contains("nothing.toml"), "{}", stderr(&o));
}

#[test]
fn outside_the_repository_the_defaults_are_found_or_the_error_says_what_to_do() {
    // GIVEN a directory that is not the repository
    let d = tempfile::tempdir().unwrap();
    // WHEN the demo is given a config that is not there
    let o = qavoid_in(
        d.path(),
        &["demo", "--config", "configs/none.toml", "--out", "runs/x"],
    );
    // THEN it says where it looked and what to do, and created nothing
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("run from the repository root") && stderr(&o).contains("--config"),
        "{}",
        stderr(&o)
    );
    assert!(!d.path().join("runs").exists());
    // AND `qavoid sitl` there serves the paper world found beside the binary, not an empty one
    let mut child = Command::new(env!("CARGO_BIN_EXE_qavoid"))
        .args(["sitl", "--no-gcs", "--offboard-bind", "127.0.0.1:0"])
        .args(["--offboard-send", "127.0.0.1:9"])
        .current_dir(d.path())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let mut out = std::io::BufReader::new(child.stdout.take().unwrap());
    let mut first = String::new();
    std::io::BufRead::read_line(&mut out, &mut first).unwrap();
    let mut line = String::new();
    while std::io::BufRead::read_line(&mut out, &mut line).unwrap() > 0 && !line.contains("to stop")
    {
        line.clear();
    }
    let _ = Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status();
    let o = child.wait_with_output().unwrap();
    assert!(first.contains("configs/worlds/paper.toml"), "{first}");
    assert!(o.status.success(), "SIGTERM stops the SITL cleanly");
}

#[test]
fn a_file_of_the_wrong_kind_is_named_with_what_to_run_instead() {
    // GIVEN the paper's config where a table or a tlog is expected (`train-design` is an
    // alias of `train` now, which takes every config)
    let o = qavoid(&["inspect", "--qtable", "configs/paper.toml"]);
    assert_eq!(o.status.code(), Some(2));
    let e = stderr(&o);
    assert!(
        e.contains("a TOML file") && e.contains("not a Q-table") && !e.contains("corrupted"),
        "{e}"
    );
    let o = qavoid(&["replay", "configs/paper.toml"]);
    assert_eq!(
        o.status.code(),
        Some(2),
        "a non-tlog is an error: {}",
        stderr(&o)
    );
    let e = stderr(&o);
    assert!(e.contains("not a tlog") && e.contains("--tlog FILE"), "{e}");
}

/// `qavoid train --config CONFIG --episodes N -q --out DIR/NAME` (a brief training), asserted to
/// succeed: the table it wrote.
fn train_briefly(dir: &Path, name: &str, config: &str, episodes: &str) -> std::path::PathBuf {
    let out = dir.join(name);
    let o = qavoid(&[
        "train",
        "--config",
        config,
        "--episodes",
        episodes,
        "-q",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{name}: {}", stderr(&o));
    trained_table(&out)
}

/// The table `qavoid train` wrote under `out` (one seed: `out/qtable.json` or
/// `out/seed-1/qtable.json`).
fn trained_table(out: &Path) -> std::path::PathBuf {
    [out.join("qtable.json"), out.join("seed-1/qtable.json")]
        .into_iter()
        .find(|p| p.is_file())
        .unwrap_or_else(|| panic!("no qtable.json under {}", out.display()))
}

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
fn a_table_trained_with_mirror_images_says_so_and_a_lopsided_design_is_refused() {
    let d = tempfile::tempdir().unwrap();
    // GIVEN the long-flight config (generated worlds only) with `mirror = true` in [training]
    let text = std::fs::read_to_string("configs/long-flight.toml").unwrap();
    assert!(text.contains("\n[training]\n"));
    let mirrored = text.replace("\n[training]\n", "\n[training]\nmirror = true\n");
    let cfg = d.path().join("mirror.toml");
    std::fs::write(&cfg, &mirrored).unwrap();
    // WHEN it trains and the table is inspected THEN inspect says how it learned
    let table = train_briefly(d.path(), "mirror", cfg.to_str().unwrap(), "5");
    let o = qavoid(&["inspect", "--qtable", table.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(out.contains("learned with its mirror image too"), "{out}");
    // AND a design whose moves have no mirror image is refused, naming the file, the field
    // and the move
    let lopsided = d.path().join("lopsided.toml");
    let one_sided = mirrored.replace(
        "[0.0, 45.0, -45.0, 90.0, -90.0]",
        "[0.0, 45.0, -45.0, 90.0]",
    );
    assert_ne!(one_sided, mirrored);
    std::fs::write(&lopsided, one_sided).unwrap();
    let o = qavoid(&[
        "train",
        "--config",
        lopsided.to_str().unwrap(),
        "--episodes",
        "1",
    ]);
    let e = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{e}");
    assert!(
        e.contains("training.mirror") && e.contains("h+90") && e.contains("lopsided.toml"),
        "{e}"
    );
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
fn eval_suite_lookahead_depth_names_the_bound_and_counts_failures_in_pockets() {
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
        let in_pocket = r["why"]["in_pocket"].as_u64().unwrap();
        match r["world"].as_str().unwrap() {
            "garage" => assert_eq!(in_pocket, failed, "{r}"),
            "warehouse" | "courtyard" => assert_eq!(in_pocket, 0, "{r}"),
            _ => assert!(in_pocket <= failed, "{r}"),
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
