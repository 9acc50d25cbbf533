//! A goal-conditioned Q-table (`configs/goal.toml`, issue 12) flown by the `qavoid fly`
//! binary over real MAVLink (loopback UDP, a free port) against the built-in SITL (PX4
//! profile, 4x, 72-sector OBSTACLE_DISTANCE): `--goal` across a post field with a post on the
//! straight line is reached with 0 contacts, and the same table without a goal is refused
//! before take-off. The table is trained here (seed 1, the shipped config, fewer episodes).

use std::path::{Path, PathBuf};

use qavoid::offline::train::design::{train, DesignTrainOptions};

use crate::goals::{args, fly, serve};

/// Posts in a walled 24 x 20 m field, one of them on the line from the start to the goal.
const POSTS: &str = "name = \"goal-posts\"\naltitude_m = 2.0\n\
    [bounds]\nnorth_min_m = -4.0\nnorth_max_m = 20.0\neast_min_m = -10.0\neast_max_m = 10.0\n\
    [spawn]\nnorth_min_m = -0.5\nnorth_max_m = 0.5\neast_min_m = -0.5\neast_max_m = 0.5\n\
    [[obstacles]]\ntype = \"cylinder\"\nnorth_m = 8.0\neast_m = 0.0\nradius_m = 0.5\nheight_m = 4.0\n\
    [[obstacles]]\ntype = \"cylinder\"\nnorth_m = 6.0\neast_m = 4.5\nradius_m = 0.4\nheight_m = 4.0\n\
    [[obstacles]]\ntype = \"cylinder\"\nnorth_m = 11.0\neast_m = -4.0\nradius_m = 0.4\nheight_m = 4.0\n";

fn goal_table(dir: &Path) -> PathBuf {
    let config = Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/goal.toml");
    let mut o = DesignTrainOptions::from_file(&config, 1).unwrap();
    o.episodes = Some(2000);
    let rep = train(&o, &mut |_| {}).unwrap();
    assert!(rep.table.design().goal.is_some());
    let p = dir.join("goal-qtable.json");
    rep.table.save(&p).unwrap();
    p
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_goal_table_flies_round_a_post_to_its_goal_and_refuses_to_fly_without_one() {
    // GIVEN a goal table and a post field with a post 8 m ahead on the line to the goal
    let dir = tempfile::tempdir().unwrap();
    let world = dir.path().join("posts.toml");
    std::fs::write(&world, POSTS).unwrap();
    let qtable = goal_table(dir.path());

    // WHEN it is flown without a goal THEN it is refused before take-off, saying what to give
    let (addr, sitl) = serve(&world).await;
    let out = fly(args(&addr, &qtable, &world, &["--steps", "5"])).await;
    let stats = sitl.stop().await;
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{stderr}");
    assert!(stderr.contains("trained to fly to goals"), "{stderr}");
    assert!(stderr.contains("--goal"), "{stderr}");
    assert_eq!(stats.collisions, 0);

    // WHEN `qavoid fly --goal 16,0` flies it
    let (addr, sitl) = serve(&world).await;
    let mut a = args(&addr, &qtable, &world, &["--goal", "16,0", "--land-at-end"]);
    a.push("--picture".into());
    a.push(dir.path().join("posts.png").display().to_string());
    let out = fly(a).await;
    let stats = sitl.stop().await;
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    // THEN the table steered, the goal was reached and the vehicle landed, nothing was
    // touched (the SITL's own contact count and the companion's path check agree), and the
    // path went round the post, not far off the straight line
    assert!(out.status.success(), "{stdout}\n{stderr}");
    assert!(
        stderr.contains("steering: the goal-conditioned table"),
        "{stderr}"
    );
    assert!(stdout.contains("waypoints reached 1/1"), "{stdout}");
    assert!(stdout.contains("flight completed, landed"), "{stdout}");
    assert!(
        stdout.contains("collisions (path samples touching the world's obstacles): 0"),
        "{stdout}"
    );
    assert_eq!(stats.collisions, 0, "{stats:?}");
    let ratio: f64 = stdout
        .split(" x)")
        .next()
        .and_then(|s| s.rsplit('(').next())
        .and_then(|s| s.trim().parse().ok())
        .unwrap_or_else(|| panic!("no path ratio in {stdout}"));
    assert!(
        (1.0..2.0).contains(&ratio),
        "path / straight {ratio}: {stdout}"
    );
}

#[test]
fn replaying_with_a_goal_table_is_refused_naming_why() {
    // GIVEN a goal-conditioned table (untrained: only its design matters) and a tlog
    let dir = tempfile::tempdir().unwrap();
    let mut config = qavoid::offline::train::long_flight::LongFlightConfig::paper("w.toml");
    config.design.goal = Some(qavoid::flight::goal::features::GoalStateDesign::default());
    config.goal = Some(Default::default());
    let table = dir.path().join("goal.json");
    qavoid::offline::fixtures::design_table(config)
        .save(&table)
        .unwrap();
    let tlog = dir.path().join("empty.tlog");
    std::fs::write(&tlog, b"").unwrap();
    // WHEN `qavoid replay --qtable` is asked what that table would have decided
    let o = crate::support::qavoid(&[
        "replay",
        tlog.to_str().unwrap(),
        "--qtable",
        table.to_str().unwrap(),
    ]);
    // THEN it refuses: the tlog does not say where the goal lay
    let err = crate::support::stderr(&o);
    assert!(!o.status.success(), "{err}");
    assert!(
        err.contains("goal-conditioned") && err.contains("goal.json"),
        "{err}"
    );
}

#[test]
fn goal_training_learns_to_reach_goals_it_never_trained_on() {
    // GIVEN the shipped goal design (configs/goal.toml) trained over its worlds, seed 1
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/goal.toml");
    let mut o = DesignTrainOptions::from_file(&p, 1).unwrap();
    o.episodes = Some(2000);
    let rep = train(&o, &mut |_| {}).unwrap();
    let design = rep.table.design().clone();
    let g = design.goal.clone().expect("a goal design");
    assert_eq!(rep.table.states(), design.state.count() * g.count());
    assert!(rep.agent_steps > 20_000, "{}", rep.agent_steps);
    // WHEN it flies 6 goals in a development world of the training generators at a seed
    // training never draws, in physics with the shield, through the evaluation's follower
    let suite = qavoid::offline::suite::Suite::load(
        &Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/suites/goal-dev.toml"),
    )
    .unwrap();
    let world = std::sync::Arc::new(suite.suite.worlds[0].build(&suite.path).unwrap());
    let mut cfg = o.config.paper_config();
    cfg.sim.fidelity = qavoid::config::Fidelity::Physics;
    let sim = qavoid::offline::env::env_sim_config(&cfg, o.sim.clone());
    let opts = qavoid::offline::eval::goals::GoalEvalOptions {
        pairs: 6,
        ..Default::default()
    };
    let mut env =
        qavoid::offline::env::Env::new(&cfg, sim.clone(), world.clone(), opts.seed).unwrap();
    let pairs = qavoid::offline::eval::goals::goal_pairs(&mut env, &world, 2.0, &opts).unwrap();
    let policy = qavoid::flight::policy::design_policy::DesignPolicy::new(rep.table);
    let runs = qavoid::offline::eval::goals::fly_goals(
        &cfg,
        sim,
        world,
        qavoid::offline::eval::goals::Pilot::Learned(&policy),
        &pairs,
        &opts,
    )
    .unwrap();
    // THEN most are reached, none touches anything, and the reached ones went somewhere
    // near the straight line (not round and round)
    let reached: Vec<_> = runs.iter().filter(|r| r.reached).collect();
    assert!(reached.len() >= 5, "{runs:?}");
    assert!(runs.iter().all(|r| !r.contact), "{runs:?}");
    for r in &reached {
        assert!(r.path_m < 2.0 * r.straight_m + 3.0, "{r:?}");
    }
}
