//! Training end to end over the real simulator: reproducibility, learning, interruption, the run
//! directory.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

use rand::SeedableRng;

use qavoid::config::{Fidelity, PaperConfig};
use qavoid::flight::policy::action_design::ActionDesign;
use qavoid::flight::policy::actions::Action;
use qavoid::flight::policy::table::DesignTable;
use qavoid::offline::env::Env;
use qavoid::offline::eval::paper::{evaluate, evaluate_policy, EvalOptions};
use qavoid::offline::suite::eval::Pilot;
use qavoid::offline::train::paper::{run_seed, run_seeds, train, TrainOptions};
use qavoid_sitl::sim::{MoveResult, SimConfig};
use qavoid_sitl::world::World;

pub fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn paper_config() -> PaperConfig {
    PaperConfig::load(&repo().join("configs/paper.toml")).unwrap()
}

fn paper_world() -> Arc<World> {
    Arc::new(World::load(&repo().join("configs/worlds/paper.toml")).unwrap())
}

/// The crowded variant (`paper-crowded.toml`, ~4 m gaps): the layout `paper.toml` scales by 1.6.
fn crowded_world() -> Arc<World> {
    Arc::new(World::load(&repo().join("configs/worlds/paper-crowded.toml")).unwrap())
}

fn options(fidelity: Fidelity, seed: u64, episodes: u32) -> TrainOptions {
    let mut config = paper_config();
    config.sim.fidelity = fidelity;
    TrainOptions {
        config,
        sim: SimConfig::default(),
        world: paper_world(),
        world_path: "configs/worlds/paper.toml".into(),
        seed,
        episodes: Some(episodes),
        stop: None,
    }
}

#[test]
fn same_seed_gives_the_same_table_bit_for_bit() {
    for (fid, n) in [(Fidelity::Kinematic, 200), (Fidelity::Physics, 40)] {
        // GIVEN two trainings with one seed and one with another
        let a = train(&options(fid, 11, n), &mut |_| {}).unwrap();
        let b = train(&options(fid, 11, n), &mut |_| {}).unwrap();
        let c = train(&options(fid, 12, n), &mut |_| {}).unwrap();
        // THEN the first two are identical to the bit (file text included), the third differs
        assert_eq!(a.table, b.table, "{fid:?}");
        assert_eq!(a.table.to_json(), b.table.to_json());
        assert_eq!(a.log, b.log);
        assert_ne!(a.log, c.log, "{fid:?}: another seed explores differently");
    }
}

fn random_baseline(world: Arc<World>, opts: &EvalOptions) -> f64 {
    let rng = rand_chacha::ChaCha8Rng::seed_from_u64(99);
    let mut cfg = paper_config();
    cfg.sim.fidelity = Fidelity::Kinematic;
    let actions = ActionDesign::paper(&cfg.actions);
    evaluate_policy(
        &cfg,
        SimConfig::default(),
        world,
        opts,
        &actions,
        &mut Pilot::Random(Box::new(rng)),
    )
    .unwrap()
    .success_rate
}

#[test]
fn a_short_training_learns_to_beat_a_random_policy() {
    // (world, minimum learned success, learned must beat random by this factor in success and
    // in failures)
    for (world, min_learned, factor) in [
        // GIVEN the paper protocol (kinematic: fast) in the paper world
        (paper_world(), 0.85, 2.0),
        // and in its crowded variant, where the coarse state tops out low
        (crowded_world(), 0.08, 3.0),
    ] {
        let mut o = options(Fidelity::Kinematic, 3, 600);
        o.world = world.clone();
        let r = train(&o, &mut |_| {}).unwrap();
        let opts = EvalOptions {
            starts: 300,
            ..EvalOptions::default()
        };
        // WHEN its greedy policy and a uniformly random policy fly the same 300 starts
        let learned = evaluate(&r.table, None, &opts).unwrap().success_rate;
        let random = random_baseline(world.clone(), &opts);
        // THEN the learned policy survives clearly more often
        assert!(
            learned >= min_learned
                && (learned > factor * random || (1.0 - learned) * factor < 1.0 - random),
            "{}: learned {learned:.3} vs random {random:.3}",
            world.name
        );
    }
}

#[test]
fn stopping_keeps_the_table_trained_so_far() {
    // GIVEN a stop flag raised after the 25th episode
    let stop = Arc::new(AtomicBool::new(false));
    let mut o = options(Fidelity::Kinematic, 5, 600);
    o.stop = Some(stop.clone());
    let d = tempfile::tempdir().unwrap();
    let s = stop.clone();
    let summary = run_seed(&o, d.path(), Some(&EvalOptions::default()), &mut |e| {
        if e.episode == 24 {
            s.store(true, Ordering::SeqCst);
        }
    })
    .unwrap();
    // THEN training ends there, and the saved table says so and holds the 25 episodes' visits
    assert!(summary.interrupted);
    assert_eq!(summary.episodes, 25);
    let t = DesignTable::load(&d.path().join("qtable.json")).unwrap();
    assert!(t.meta.interrupted);
    assert_eq!(t.meta.episodes, 25);
    assert!(summary.visited_pairs > 0);
}

fn assert_run_dir(d: &Path) {
    for f in [
        "qtable.json",
        "training.csv",
        "summary.json",
        "training.png",
        "training.svg",
        "qtable.png",
        "qtable.svg",
        "trajectories.png",
        "trajectories.svg",
    ] {
        assert!(d.join(f).is_file(), "{} missing", d.join(f).display());
    }
    let csv = std::fs::read_to_string(d.join("training.csv")).unwrap();
    assert!(csv.starts_with("episode,reward,steps,epsilon,collided,contact\n"));
}

#[test]
fn seeds_train_in_parallel_into_their_own_directories() {
    let d = tempfile::tempdir().unwrap();
    let o = options(Fidelity::Kinematic, 20, 100);
    let ev = EvalOptions {
        starts: 50,
        ..EvalOptions::default()
    };
    let s = run_seeds(&o, &[20, 21, 22], d.path(), Some(&ev), 2, &|_, _| {}).unwrap();
    assert_eq!(s.seeds, vec![20, 21, 22]);
    for seed in [20, 21, 22] {
        assert_run_dir(&d.path().join(format!("seed-{seed}")));
    }
    assert!(d.path().join("training-seeds.png").is_file());
    let st = s.success_rate.unwrap();
    assert!(st.min <= st.mean && st.mean <= st.max);
    let j: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.path().join("summary.json")).unwrap())
            .unwrap();
    assert!(j["success_rate"]["std"].is_number());
    // AND a seed trained alone gives the same table as within the parallel run
    let alone = train(&options(Fidelity::Kinematic, 21, 100), &mut |_| {}).unwrap();
    let par = DesignTable::load(&d.path().join("seed-21/qtable.json")).unwrap();
    assert_eq!(alone.table, par);
}

#[test]
fn physics_steps_fly_the_vehicle_and_report_collision_and_contact_apart() {
    let o = options(Fidelity::Physics, 1, 1);
    let mut env = Env::new(&o.config, SimConfig::default(), o.world.clone(), 1).unwrap();
    let mut flown = 0;
    let mut reached = 0;
    let mut moved = 0.0;
    for ep in 0..20 {
        env.reset(ep).unwrap();
        loop {
            let (p0, _) = env.pose();
            let st = env.step(Action::Forward);
            let p1 = st.info.pos_ned_m;
            moved += ((p1.x - p0.x).powi(2) + (p1.y - p0.y).powi(2)).sqrt();
            flown += 1;
            reached += (st.info.move_result == Some(MoveResult::Reached)) as u32;
            assert!(st.info.move_time_s > 0.0, "physics moves take time");
            // altitude held within the tolerance band
            assert!((p1.z + o.world.altitude_m).abs() < 0.5, "{p1:?}");
            if st.info.contact {
                assert!(st.terminated);
            }
            if st.terminated || st.truncated {
                break;
            }
        }
    }
    // every forward move is about L = 1 m (reached within the 0.15 m tolerance: a bit less)
    let mean = moved / flown as f64;
    assert!((mean - 1.0).abs() < 0.2, "mean move {mean}");
    assert!(
        reached * 10 >= flown * 9,
        "{reached} of {flown} moves reached"
    );
}

#[test]
fn evaluation_accounts_for_every_start() {
    let r = train(&options(Fidelity::Kinematic, 2, 200), &mut |_| {}).unwrap();
    let e = evaluate(
        &r.table,
        None,
        &EvalOptions {
            starts: 200,
            ..EvalOptions::default()
        },
    )
    .unwrap();
    // GIVEN 200 starts THEN successes + failures = 200, the regions hold all starts, and the
    // rates agree with the counts
    assert_eq!(e.starts, 200);
    assert!(e.successes + e.collisions.max(e.contacts) <= 200);
    assert_eq!(e.regions.len(), 9);
    assert_eq!(e.regions.iter().map(|g| g.starts).sum::<u32>(), 200);
    assert_eq!(
        e.regions.iter().map(|g| g.successes).sum::<u32>(),
        e.successes
    );
    assert!((e.success_rate - e.successes as f64 / 200.0).abs() < 1e-12);
    assert!(e.mean_steps <= 10.0 && e.mean_steps >= 0.0);
    assert_eq!(e.trajectories.len(), 8);
    // a different evaluation seed draws other starts
    let f = evaluate(
        &r.table,
        None,
        &EvalOptions {
            starts: 200,
            seed: 5,
            ..EvalOptions::default()
        },
    )
    .unwrap();
    assert_ne!(
        e.trajectories[0].points_ne_m[0],
        f.trajectories[0].points_ne_m[0]
    );
}

#[test]
fn the_map_aware_lookahead_bounds_the_learned_policy_from_above() {
    // GIVEN the crowded paper world and a table trained there
    let mut o = options(Fidelity::Kinematic, 4, 600);
    o.world = crowded_world();
    let r = train(&o, &mut |_| {}).unwrap();
    let opts = EvalOptions {
        starts: 200,
        ..EvalOptions::default()
    };
    let learned = evaluate(&r.table, None, &opts).unwrap().success_rate;
    // WHEN a planner that sees the true map flies the same starts
    let cfg = qavoid::offline::provenance::paper_config(&r.table.meta).unwrap();
    let actions = r.table.design().actions.clone();
    let bound = evaluate_policy(
        &cfg,
        SimConfig::default(),
        crowded_world(),
        &opts,
        &actions,
        &mut Pilot::Lookahead {
            depth: 5,
            clearance_m: 1.25,
        },
    )
    .unwrap()
    .success_rate;
    // THEN it survives far more often: the starts are savable, the state is what limits
    assert!(
        bound > 0.85 && bound > learned + 0.2,
        "bound {bound} vs learned {learned}"
    );
}
