//! Flies the paper's training protocol in physics fidelity, without the learning: 600 episodes
//! of 10 next-pose moves (forward, diagonal left, diagonal right in turn), each an event-based
//! `fly_to` to the SPEC tolerance (0.15 m, 5°), and reports how long that takes.
//!
//! Run: `cargo run --release -p qavoid-sitl --example paper_protocol [physics_dt_s]`
//! (default 0.01, the paper's training step). Doubles as a smoke test of the simulator.

use std::path::Path;
use std::sync::Arc;
use std::time::Instant;

use qavoid_sitl::contract::config::parse_toml;
use qavoid_sitl::contract::geometry::{wrap_pi, Vec3};
use qavoid_sitl::sim::{MoveResult, Sim, SimConfig, Tolerance};
use qavoid_sitl::world::World;

fn main() {
    let dt = match std::env::args().nth(1).map(|a| a.parse::<f64>()) {
        None => 0.01,
        Some(Ok(v)) => v,
        Some(Err(e)) => {
            eprintln!("physics_dt_s must be a number of seconds (e.g. 0.01): {e}");
            std::process::exit(2);
        }
    };
    // An open area: this measures flight, not the lidar or the world.
    let text = r#"
        name = "open"
        altitude_m = 2.0
        bounds = { north_min_m = -100.0, north_max_m = 100.0, east_min_m = -100.0, east_max_m = 100.0 }
        spawn = { north_min_m = -1.0, north_max_m = 1.0, east_min_m = -1.0, east_max_m = 1.0 }
    "#;
    let world: World = match parse_toml(text, Path::new("<open world>")) {
        Ok(w) => w,
        Err(e) => {
            eprintln!("{e}");
            std::process::exit(2);
        }
    };
    let world = Arc::new(world);
    let config = SimConfig {
        physics_dt_s: dt,
        ..SimConfig::default()
    };
    let mut sim = match Sim::new(config, world, 1) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("{e}");
            std::process::exit(2);
        }
    };
    let tol = Tolerance::default();
    let (mut simulated_s, mut reached, mut moves) = (0.0, 0, 0);
    let start = Instant::now();
    for _episode in 0..600 {
        let (mut pos, mut yaw) = (Vec3::new(0.0, 0.0, -2.0), 0.0f64);
        sim.reset_hover(pos, yaw);
        for step in 0..10 {
            // Left is counter-clockwise in the paper: a negative NED yaw change.
            let turn_deg = [0.0, -45.0, 45.0][step % 3];
            yaw = wrap_pi(yaw + f64::to_radians(turn_deg));
            pos += Vec3::new(yaw.cos(), yaw.sin(), 0.0);
            let o = sim.fly_to(pos, yaw, &tol, 5.0);
            simulated_s += o.time_s;
            moves += 1;
            if o.result == MoveResult::Reached {
                reached += 1;
            }
        }
    }
    let wall = start.elapsed();
    println!(
        "physics_dt_s {dt}: {moves} moves, {reached} reached, {simulated_s:.0} s simulated \
         ({:.3} s per move) in {:.3} s of wall time ({:.0}x real time)",
        simulated_s / moves as f64,
        wall.as_secs_f64(),
        simulated_s / wall.as_secs_f64()
    );
}
