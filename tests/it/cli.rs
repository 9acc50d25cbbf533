//! The `train`, `eval` and `inspect` commands, run as the built binary.

use std::path::Path;
use std::process::{Command, Output};

use crate::support::{qavoid, read_stderr_until, stderr, train_briefly};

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
