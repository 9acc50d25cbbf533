//! The paper protocol (600 episodes x 10 steps) in `physics` and in `kinematic` fidelity: wall
//! time and agent steps per second; and the per-step cost of perception + reward on a 360-beam
//! scan. A plain timing harness (`harness = false`): each protocol run takes about a second, so
//! criterion's sampling would add minutes without adding information.
//!
//! And one seed of cruise training (`configs/cruise.toml`, issue 19: physics, decisions on the
//! move): wall time and cruise decisions per second on one core.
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

fn main() {
    // `cargo bench` passes --bench; nothing else to parse.
    cruise_seed();
    perception_and_reward();
    protocol(Fidelity::Kinematic, 10);
    protocol(Fidelity::Physics, 5);
}
