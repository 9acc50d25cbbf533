//! Sensor faults in `qavoid eval`: the evaluation loop the companion's shield is measured with,
//! and the command line.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::{Arc, OnceLock};

use qavoid::config::{Fidelity, PaperConfig};
use qavoid::flight::mission::settings::FlightSettings;
use qavoid::flight::mission::MissionConfig;
use qavoid::flight::policy::design_policy::DesignPolicy;
use qavoid::flight::policy::table::DesignTable;
use qavoid::offline::eval::paper::{
    evaluate, evaluate_faulted, evaluate_shielded, EvalOptions, EvalReport,
};
use qavoid::offline::faults::SensorFaults;
use qavoid::offline::fixtures::decide_once;
use qavoid::offline::train::paper::{train, TrainOptions};
use qavoid_sitl::sim::SimConfig;
use qavoid_sitl::world::World;

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// A table trained with the paper's defaults (physics, 600 episodes, seed 1) in the paper
/// world, trained once per test binary and saved (for the CLI tests) under the target's
/// temporary directory.
fn paper_table() -> (&'static DesignTable, &'static Path) {
    static T: OnceLock<(DesignTable, PathBuf)> = OnceLock::new();
    let (t, p) = T.get_or_init(|| {
        let config = PaperConfig::load(&repo().join("configs/paper.toml")).unwrap();
        assert_eq!(config.sim.fidelity, Fidelity::Physics);
        let world = Arc::new(World::load(&repo().join("configs/worlds/paper.toml")).unwrap());
        let r = train(
            &TrainOptions {
                config,
                sim: SimConfig::default(),
                world,
                world_path: "configs/worlds/paper.toml".into(),
                seed: 1,
                episodes: None,
                stop: None,
            },
            &mut |_| {},
        )
        .unwrap();
        let d = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("faults-paper-seed-1");
        std::fs::create_dir_all(&d).unwrap();
        let p = d.join("qtable.json");
        r.table.save(&p).unwrap();
        (r.table, p)
    });
    (t, p)
}

fn opts(starts: u32) -> EvalOptions {
    EvalOptions {
        starts,
        keep_trajectories: 0,
        ..EvalOptions::default()
    }
}

/// The parts of a report that say what happened (not how it is labelled).
fn outcome(r: &EvalReport) -> (u32, u32, u32, f64, f64, u64) {
    (
        r.successes,
        r.collisions,
        r.contacts,
        r.mean_steps,
        r.mean_path_m,
        r.move_timeouts,
    )
}

#[test]
fn no_faults_and_no_shield_is_exactly_the_plain_evaluation() {
    // GIVEN a paper table WHEN evaluated by the faulted loop with nothing faulty and the shield
    // off, and by the plain evaluation
    let (t, _) = paper_table();
    let plain = evaluate(t, None, &opts(200)).unwrap();
    let f = evaluate_faulted(t, None, &opts(200), &SensorFaults::default(), false).unwrap();
    // THEN they flew the same starts the same way
    assert_eq!(outcome(&plain), outcome(&f));
    assert_eq!(f.shield_interventions, 0);
}

#[test]
fn the_same_seed_gives_the_same_faulty_evaluation_and_another_seed_another() {
    // GIVEN every lidar fault and a drift at once
    let (t, _) = paper_table();
    let faults = SensorFaults {
        lidar_noise_std_m: 0.3,
        lidar_dropout_prob: 0.2,
        drift_mps: 0.2,
        ..SensorFaults::default()
    };
    // WHEN evaluated twice with one seed and once with another
    let a = evaluate_faulted(t, None, &opts(60), &faults, true).unwrap();
    let b = evaluate_faulted(t, None, &opts(60), &faults, true).unwrap();
    let c = evaluate_faulted(
        t,
        None,
        &EvalOptions {
            seed: 7,
            ..opts(60)
        },
        &faults,
        true,
    )
    .unwrap();
    // THEN the first two agree to the bit and the third does not
    assert_eq!(outcome(&a), outcome(&b));
    assert_eq!(a.shield_interventions, b.shield_interventions);
    assert_ne!(
        (outcome(&a), a.shield_interventions),
        (outcome(&c), c.shield_interventions)
    );
}

#[test]
fn a_frozen_lidar_costs_successes() {
    // GIVEN a lidar frozen at the start's scan WHEN evaluated THEN fewer starts succeed than
    // with a live lidar: the agent keeps deciding on what it saw at the start
    let (t, _) = paper_table();
    let live = evaluate(t, None, &opts(300)).unwrap();
    let frozen = SensorFaults {
        frozen_after: Some(0),
        ..SensorFaults::default()
    };
    let f = evaluate_faulted(t, None, &opts(300), &frozen, false).unwrap();
    assert!(
        f.success_rate + 0.05 < live.success_rate,
        "frozen {} vs live {}",
        f.success_rate,
        live.success_rate
    );
}

fn qavoid(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_qavoid"))
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("the qavoid binary runs")
}

fn json_of(o: &Output) -> serde_json::Value {
    let out = String::from_utf8_lossy(&o.stdout);
    serde_json::from_str(out.trim()).unwrap_or_else(|e| panic!("{e}: {out}"))
}

#[test]
fn out_of_range_fault_values_exit_2_naming_the_flag() {
    let (_, p) = paper_table();
    let q = p.to_str().unwrap();
    let fig = tempfile::tempdir().unwrap();
    let fig = fig.path().join("f.png");
    let fig = fig.to_str().unwrap();
    for (flag, value) in [
        ("--lidar-noise-m", "11"),
        ("--lidar-noise-m", "NaN"),
        ("--lidar-dropout", "1.5"),
        ("--lidar-dropout", "-0.1"),
        ("--stale-decisions", "1001"),
        ("--stale-s", "61"),
        ("--drift-mps", "-1"),
        ("--drift-mps", "inf"),
    ] {
        // GIVEN a value out of its range WHEN eval runs
        let o = qavoid(&[
            "eval",
            "--qtable",
            q,
            "--starts",
            "1",
            "--figure",
            fig,
            &format!("{flag}={value}"),
        ]);
        // THEN it refuses with exit code 2 and names the flag
        let e = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{flag} {value}: {e}");
        assert!(e.contains(flag), "{flag} {value}: {e}");
    }
    // a delay in seconds cannot be modelled where moves take no time
    let o = qavoid(&[
        "eval",
        "--qtable",
        q,
        "--starts",
        "1",
        "--figure",
        fig,
        "--fidelity",
        "kinematic",
        "--stale-s",
        "1",
    ]);
    let e = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{e}");
    assert!(e.contains("--stale-s") && e.contains("physics"), "{e}");
    // faults apply to the greedy policy only
    let o = qavoid(&[
        "eval", "--qtable", q, "--figure", fig, "--policy", "forward", "--shield", "on",
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--policy"));
}

#[test]
fn a_bad_shield_distance_exits_2_naming_the_flag() {
    let (_, p) = paper_table();
    let q = p.to_str().unwrap();
    let dir = tempfile::tempdir().unwrap();
    let fig = dir.path().join("f.png");
    let fig = fig.to_str().unwrap();
    // GIVEN a threshold that is not a distance inside the 8 m lidar range, with the shield on
    for value in ["0", "-1", "8", "20", "NaN", "inf"] {
        // WHEN eval runs
        let o = qavoid(&[
            "eval",
            "--qtable",
            q,
            "--starts",
            "1",
            "--figure",
            fig,
            "--shield",
            "on",
            &format!("--shield-distance-m={value}"),
        ]);
        // THEN it refuses with exit code 2 and names the flag
        let e = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{value}: {e}");
        assert!(e.contains("--shield-distance-m"), "{value}: {e}");
    }
    // GIVEN a good threshold but the shield off WHEN eval runs THEN it says to turn it on
    let o = qavoid(&[
        "eval",
        "--qtable",
        q,
        "--starts",
        "1",
        "--figure",
        fig,
        "--shield-distance-m",
        "1.5",
    ]);
    let e = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{e}");
    assert!(
        e.contains("--shield-distance-m") && e.contains("--shield on"),
        "{e}"
    );
}

/// `qavoid fly EXTRA` with the paper table towards a port nobody answers: its stderr, after
/// checking it refused on the ground with exit code 2.
fn fly_refusal(extra: &[&str]) -> String {
    let (_, p) = paper_table();
    let mut args = vec![
        "fly",
        "--connect",
        "udpout:127.0.0.1:9",
        "--qtable",
        p.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    let o = qavoid(&args);
    let e = String::from_utf8_lossy(&o.stderr).into_owned();
    assert_eq!(o.status.code(), Some(2), "{extra:?}: {e}");
    e
}

#[test]
fn fly_refuses_a_bad_shield_distance_before_connecting() {
    // GIVEN a threshold past the table's 8 m lidar range WHEN fly plans the flight
    // THEN it refuses on the ground with exit code 2, naming the flag
    let e = fly_refusal(&["--shield-distance-m", "9"]);
    assert!(
        e.contains("--shield-distance-m") && e.contains("lidar"),
        "{e}"
    );
}

#[test]
fn the_side_rule_is_refused_where_it_cannot_be_flown_naming_the_flag() {
    // GIVEN side clearances that are no distance inside the 8 m lidar, or the shield off
    for (extra, needle) in [
        (vec!["--shield-side-m", "9"], "lidar"),
        (vec!["--shield-side-m=-1"], "must be a finite distance"),
        (vec!["--shield-side-m", "1.5", "--no-shield"], "--no-shield"),
    ] {
        // WHEN fly plans the flight THEN it refuses on the ground, naming the flag
        let e = fly_refusal(&extra);
        assert!(e.contains("--shield-side-m") && e.contains(needle), "{e}");
    }
    // GIVEN the paper table WHEN eval flies its random starts (not a suite, not goals) with
    // the side rule THEN it says where the rule is flown
    let (_, p) = paper_table();
    let o = qavoid(&[
        "eval",
        "--qtable",
        p.to_str().unwrap(),
        "--starts",
        "1",
        "--shield",
        "on",
        "--shield-side-m",
        "1.5",
    ]);
    let e = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{e}");
    assert!(
        e.contains("--shield-side-m 1.5") && e.contains("--suite or --goals"),
        "{e}"
    );
}

#[test]
fn fly_refuses_a_ground_clearance_it_cannot_fly_before_connecting() {
    // GIVEN a ground clearance at the flight's altitude, or not a distance
    for (value, needle) in [
        ("2", "--altitude"),
        ("-0.5", "must be 0"),
        ("NaN", "must be 0"),
    ] {
        // WHEN fly plans a flight at 2 m
        // THEN it refuses on the ground with exit code 2, naming the flag and the fix
        let flag = format!("--ground-clearance-m={value}");
        let e = fly_refusal(&["--altitude", "2", &flag]);
        assert!(
            e.contains("--ground-clearance-m") && e.contains(needle),
            "{value}: {e}"
        );
    }
}

#[test]
fn a_larger_shield_distance_intervenes_more_on_the_same_starts() {
    // GIVEN a paper table and no faults, the same 200 starts
    let (t, _) = paper_table();
    let none = SensorFaults::default();
    // WHEN the shield is on at the collision distance and at 2 m
    let at_col = evaluate_faulted(t, None, &opts(200), &none, true).unwrap();
    let at_1_2 = evaluate_shielded(t, None, &opts(200), &none, Some(1.2)).unwrap();
    let at_2_0 = evaluate_shielded(t, None, &opts(200), &none, Some(2.0)).unwrap();
    // THEN 1.2 m is the default, flown exactly, and 2 m steps in more often
    assert_eq!(outcome(&at_col), outcome(&at_1_2));
    assert_eq!(at_col.shield_interventions, at_1_2.shield_interventions);
    assert_eq!(at_2_0.shield_distance_m, Some(2.0));
    assert!(
        at_2_0.shield_interventions > at_1_2.shield_interventions,
        "2.0 m: {}, 1.2 m: {}",
        at_2_0.shield_interventions,
        at_1_2.shield_interventions
    );
}

#[test]
fn evaluation_and_the_mission_take_the_same_decisions_on_the_same_starts() {
    // GIVEN a paper table evaluated from 40 starts under lidar noise and dropout with the
    // shield on at 3 m (so that it steps in), every decision kept
    let (t, _) = paper_table();
    let faults = SensorFaults {
        lidar_noise_std_m: 0.05,
        lidar_dropout_prob: 0.1,
        ..SensorFaults::default()
    };
    let o = EvalOptions {
        starts: 40,
        keep_trajectories: 40,
        ..EvalOptions::default()
    };
    let r = evaluate_shielded(t, None, &o, &faults, Some(3.0)).unwrap();
    let starts: std::collections::BTreeSet<u32> = r.decisions.iter().map(|e| e.start).collect();
    assert_eq!(
        starts,
        (0..40).collect(),
        "every start's decisions are kept"
    );
    // WHEN the mission logic, with the same table and the shield at 3 m (no fence: evaluation
    // has none), decides at each of those poses on each of those (faulty) scans
    let cfg = MissionConfig {
        shield_distance_m: 3.0,
        fence: None,
        ..qavoid::offline::env::mission_in(
            &FlightSettings::of(&qavoid::offline::provenance::paper_config(&t.meta).unwrap()),
            &qavoid::offline::provenance::world(&t.meta)
                .unwrap()
                .unwrap(),
            None,
        )
    };
    let mut policy = DesignPolicy::new(t.clone());
    let mut overrides = 0;
    for e in &r.decisions {
        let d = decide_once(&cfg, &mut policy, &e.scan, &e.pose).expect("the mission decides");
        // THEN each decision is the evaluation's: state, greedy move, move flown, override
        let at = format!("start {} at {:?}", e.start, e.pose);
        assert_eq!(d.state_id, e.state_id, "{at}");
        assert_eq!(d.greedy_action, e.decision.greedy_name(), "{at}");
        assert_eq!(d.action, e.decision.action_name(), "{at}");
        assert_eq!(d.next, e.decision.next, "{at}");
        assert_eq!(d.shield_override, e.decision.shield_override(), "{at}");
        overrides += d.shield_override as u32;
    }
    assert!(overrides > 0, "the shield stepped in at least once");
}

#[test]
fn the_shield_cuts_physical_contacts_under_a_strong_drift() {
    // GIVEN the estimate drifting away from the truth at 0.5 m/s
    let (_, p) = paper_table();
    let dir = tempfile::tempdir().unwrap();
    let fig = dir.path().join("f.png");
    let run = |shield: &str| {
        let o = qavoid(&[
            "eval",
            "--qtable",
            p.to_str().unwrap(),
            "--starts",
            "300",
            "--drift-mps",
            "0.5",
            "--shield",
            shield,
            "--json",
            "--figure",
            fig.to_str().unwrap(),
        ]);
        assert_eq!(
            o.status.code(),
            Some(0),
            "{}",
            String::from_utf8_lossy(&o.stderr)
        );
        json_of(&o)
    };
    // WHEN evaluated with the shield off and on
    let off = run("off");
    let on = run("on");
    let contacts = |j: &serde_json::Value| j["contacts"].as_u64().unwrap();
    // THEN without it the vehicle touches obstacles, and with it far less often (it stops
    // moves whose way ahead shows a return within the collision distance)
    assert!(contacts(&off) >= 10, "off: {off}");
    assert!(contacts(&on) * 3 <= contacts(&off), "on {on} vs off {off}");
    assert!(on["shield_interventions"].as_u64().unwrap() > 0);
    assert_eq!(off["shield_interventions"].as_u64(), Some(0));
    assert_eq!(on["shield"], true);
    assert_eq!(on["faults"]["drift_mps"], 0.5);
}

#[test]
fn the_fault_sweep_flies_every_fault_with_the_shield_off_and_on() {
    // GIVEN a table given twice (so the spread over tables must be nil)
    let (_, p) = paper_table();
    let q = p.to_str().unwrap();
    let sweep = |extra: &[&str]| {
        let mut args = vec![
            "eval",
            "--qtable",
            q,
            "--fault-sweep",
            q,
            "--starts",
            "4",
            "--steps",
            "3",
            "--json",
        ];
        args.extend_from_slice(extra);
        let o = qavoid(&args);
        assert_eq!(
            o.status.code(),
            Some(0),
            "{}",
            String::from_utf8_lossy(&o.stderr)
        );
        json_of(&o)
    };
    // WHEN the sweep runs in physics fidelity
    let j = sweep(&[]);
    let rows = j["rows"].as_array().unwrap();
    // THEN every fault kind is there, each level with the shield off and on
    let kinds: std::collections::BTreeSet<&str> =
        rows.iter().map(|r| r["fault"].as_str().unwrap()).collect();
    assert_eq!(
        kinds.into_iter().collect::<Vec<_>>(),
        ["drift", "dropout", "frozen", "noise", "none", "stale"]
    );
    assert_eq!(rows.len(), 18);
    assert_eq!(j["evaluations"], 2 * 2 * 18);
    for r in rows {
        assert_eq!(r["off"]["shield"], false);
        assert_eq!(r["on"]["shield"], true);
        assert_eq!(r["off"]["interventions_per_start"], 0.0);
        for c in [&r["off"], &r["on"]] {
            assert_eq!(c["success_min_pct"], c["success_max_pct"], "{r}");
        }
    }
    // and in kinematic fidelity the levels in seconds and m/s are left out, not failed
    let k = sweep(&["--fidelity", "kinematic"]);
    assert_eq!(k["rows"].as_array().unwrap().len(), 18 - 2 - 3);
    // and the sweep sets the faults itself
    let o = qavoid(&["eval", "--qtable", q, "--fault-sweep", "--drift-mps", "0.1"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--fault-sweep"));
}
