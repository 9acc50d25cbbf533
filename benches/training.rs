//! The paper protocol (600 episodes x 10 steps) in `physics` and in `kinematic` fidelity: wall
//! time and agent steps per second; and the per-step cost of perception + reward on a 360-beam
//! scan. A plain timing harness (`harness = false`): each protocol run takes about a second, so
//! criterion's sampling would add minutes without adding information.
//!
//! And one seed of cruise training (`configs/cruise.toml`, issue 19: physics, decisions on the
//! move): wall time and cruise decisions per second on one core; and one cruise decision in
//! process (the policy's row and proposal on a 72-sector scan, then the one rule
//! `choose_cruise` with its tilt-aware brake): the compute a decision adds to sense-to-act at
//! the cruise rate (5 Hz: 200 ms between decisions).
//!
//! Run: `cargo bench --bench training` (release build). Figures go in docs/PERFORMANCE.md.

use std::path::PathBuf;
use std::sync::Arc;
use std::time::Instant;

use qavoid::config::{Fidelity, PaperConfig, W2};
use qavoid::flight::sense::perception::{BeamLayout, PerceptionConfig};
use qavoid::offline::train::paper::{train, TrainOptions};
use qavoid_sitl::contract::scan::{Beam, Scan};
use qavoid_sitl::sim::SimConfig;
use qavoid_sitl::world::World;

fn median(mut xs: Vec<f64>) -> f64 {
    xs.sort_by(|a, b| a.total_cmp(b));
    xs[xs.len() / 2]
}

fn protocol(fidelity: Fidelity, runs: u64) {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let mut config =
        PaperConfig::load(&root.join("configs/paper.toml")).expect("configs/paper.toml");
    config.sim.fidelity = fidelity;
    let world =
        Arc::new(World::load(&root.join("configs/worlds/paper.toml")).expect("paper world"));
    let mut walls = vec![];
    let mut steps = 0;
    let mut sim_s = 0.0;
    for seed in 0..runs {
        let o = TrainOptions {
            config: config.clone(),
            sim: SimConfig::default(),
            world: world.clone(),
            world_path: "configs/worlds/paper.toml".into(),
            seed,
            episodes: None,
            stop: None,
        };
        let t0 = Instant::now();
        let r = train(&o, &mut |_| {}).expect("training runs");
        walls.push(t0.elapsed().as_secs_f64());
        steps += r.agent_steps;
        sim_s += r.sim_time_s;
    }
    let total: f64 = walls.iter().sum();
    println!(
        "paper protocol, {fidelity:?}: median {:.3} s per 600-episode run (min {:.3}, max {:.3}, \
         {runs} seeds), {:.0} agent steps/s, {:.0} agent steps per run, {:.0} s simulated per run",
        median(walls.clone()),
        walls.iter().copied().fold(f64::INFINITY, f64::min),
        walls.iter().copied().fold(0.0, f64::max),
        steps as f64 / total,
        steps as f64 / runs as f64,
        sim_s / runs as f64,
    );
}

fn perception_and_reward() {
    let cfg = PerceptionConfig::default();
    let rc = qavoid::config::RewardConfig::default();
    let scan = Scan {
        beams: (0..360)
            .map(|i| Beam {
                angle_deg: qavoid_sitl::contract::geometry::wrap_180(i as f64),
                range_m: (i % 3 != 0).then_some(1.5 + (i % 50) as f64 / 10.0),
            })
            .collect(),
        max_range_m: 8.0,
    };
    let layout = BeamLayout::new(&scan, &cfg, W2::Cos);
    let n = 200_000;
    let t0 = Instant::now();
    let mut acc = 0usize;
    for _ in 0..n {
        let o = layout.observe(std::hint::black_box(&scan), &cfg);
        let c = o.min_range_m.is_some_and(|d| rc.w_t * d < rc.d_collision_m);
        acc += o.state.index() + (o.view_sum > 0.0) as usize + c as usize;
    }
    let per = t0.elapsed().as_secs_f64() / n as f64;
    std::hint::black_box(acc);
    println!(
        "perception (state + D_t + nearest return, one pass) on 360 beams: {:.0} ns per agent step",
        per * 1e9
    );
}

/// One seed of `configs/cruise.toml` as `qavoid train` runs it (on this thread: one core).
fn cruise_seed() {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let o = qavoid::offline::train::design::DesignTrainOptions::from_file(
        &root.join("configs/cruise.toml"),
        1,
    )
    .expect("configs/cruise.toml");
    let t0 = Instant::now();
    let r = qavoid::offline::train::cruise::train(&o, &mut |_| {}).expect("cruise training runs");
    let wall_s = t0.elapsed().as_secs_f64();
    println!(
        "cruise training, seed 1 of configs/cruise.toml ({} episodes, physics): {wall_s:.1} s, \
         {} decisions, {:.0} cruise decisions/s on one core, {} rows visited",
        r.log.len(),
        r.agent_steps,
        r.agent_steps as f64 / wall_s,
        r.table.visited_states()
    );
}

/// One cruise decision of the shipped design, in process, on one thread: p50 / p99 of
/// 20,000 (a table of zeros: the cost does not depend on what was learned).
fn cruise_decision() {
    use qavoid::flight::policy::cruise::Motion;
    use qavoid::flight::policy::cruise_policy::CruisePolicy;
    use qavoid::flight::safety::{choose_cruise, CruiseRules};
    use qavoid_sitl::contract::geometry::Vec3;
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let o = qavoid::offline::train::design::DesignTrainOptions::from_file(
        &root.join("configs/cruise.toml"),
        1,
    )
    .expect("configs/cruise.toml");
    let mut policy = CruisePolicy::new(qavoid::offline::fixtures::design_table(o.config))
        .expect("a cruise design");
    policy.set_goal(Some(qavoid::flight::goal::geo::PointNe::new(30.0, 10.0)));
    let rules = CruiseRules {
        brake: Some(policy.cruise().brake),
        fence: None,
    };
    let scan = |k: usize| Scan {
        beams: (0..72)
            .map(|i| Beam {
                // OBSTACLE_DISTANCE's sector centres, 2.5° + 5k clockwise
                angle_deg: qavoid_sitl::contract::geometry::wrap_180(-(2.5 + 5.0 * i as f64)),
                range_m: (!(i + k).is_multiple_of(7))
                    .then(|| 1.0 + ((i * 13 + k) % 70) as f64 / 10.0),
            })
            .collect(),
        max_range_m: 8.0,
    };
    let scans: Vec<Scan> = (0..16).map(scan).collect();
    let motion = |k: usize| Motion {
        pose: qavoid::flight::pose::Pose {
            pos_ned_m: Vec3::new(k as f64 * 0.01, 0.0, -2.0),
            yaw_rad: 0.1,
        },
        vel_ned_mps: Vec3::new(3.0, 0.5, 0.0),
        tilt: Some(qavoid::flight::ground::Tilt {
            roll_rad: 0.02,
            // leaning 17°: the sight (5 m) is shorter than the top level's corridor, so the
            // brake asks its sight memory
            pitch_rad: -0.3,
            height_m: 2.0,
        }),
        commanded_mps: 3.0,
    };
    let mut took = Vec::with_capacity(20_000);
    let mut flown = 0u32;
    for k in 0..20_000 {
        let (s, mut m) = (&scans[k % scans.len()], motion(k));
        let t0 = Instant::now();
        policy.perceive(s, &mut m, k as f64 * 0.2);
        let p = policy.propose(s, &m);
        let d = choose_cruise(&p, policy.seen(s), &m, &rules);
        took.push(t0.elapsed().as_secs_f64());
        flown += u32::from(d.action.is_some());
    }
    took.sort_by(|a, b| a.total_cmp(b));
    println!(
        "cruise decision (sight memory + row + proposal + choose_cruise, 72 sectors, leaning 17°, configs/cruise.toml): \
         p50 {:.1} us, p99 {:.1} us over {} decisions ({flown} flew a column)",
        took[took.len() / 2] * 1e6,
        took[took.len() * 99 / 100] * 1e6,
        took.len()
    );
}

fn main() {
    // `cargo bench` passes --bench; nothing else to parse.
    cruise_decision();
    cruise_seed();
    perception_and_reward();
    protocol(Fidelity::Kinematic, 10);
    protocol(Fidelity::Physics, 5);
}
