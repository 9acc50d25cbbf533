//! Simulator speed: one physics + control step, a simulated second, event-based 1 m moves, and
//! the paper's training protocol (600 episodes x 10 moves) in physics fidelity.
//!
//! Run: `cargo bench -p qavoid-sitl --bench sim`. Figures are in docs/PERFORMANCE.md.

use std::hint::black_box;
use std::path::Path;
use std::sync::Arc;

use criterion::{criterion_group, criterion_main, Criterion};
use qavoid_sitl::contract::config::parse_toml;
use qavoid_sitl::contract::geometry::{wrap_pi, Vec3};
use qavoid_sitl::sim::{MoveResult, Sim, SimConfig, Tolerance};
use qavoid_sitl::world::{Obstacle, World};

fn world() -> Arc<World> {
    let text = r#"
        name = "open"
        altitude_m = 2.0
        bounds = { north_min_m = -1000.0, north_max_m = 1000.0, east_min_m = -1000.0, east_max_m = 1000.0 }
        spawn = { north_min_m = -1.0, north_max_m = 1.0, east_min_m = -1.0, east_max_m = 1.0 }
    "#;
    Arc::new(parse_toml(text, Path::new("<bench world>")).expect("the bench world parses"))
}

/// The open world with `n` poles on rings 2-7.5 m around the origin (all within lidar range,
/// none within reach of the hovering vehicle).
fn ring_world(n: usize) -> Arc<World> {
    let mut w = (*world()).clone();
    w.obstacles = (0..n)
        .map(|i| {
            let a = i as f64 * 2.399_963; // golden angle: spread evenly
            let r = 2.0 + 5.5 * (i as f64 + 0.5) / n as f64;
            Obstacle::Cylinder {
                north_m: r * a.cos(),
                east_m: r * a.sin(),
                radius_m: 0.1,
                height_m: 5.0,
            }
        })
        .collect();
    Arc::new(w)
}

fn sim(dt: f64) -> Sim {
    let c = SimConfig {
        physics_dt_s: dt,
        ..SimConfig::default()
    };
    let mut s = Sim::new(c, world(), 1).expect("default config is valid");
    s.reset_hover(Vec3::new(0.0, 0.0, -2.0), 0.0);
    s
}

/// One episode of the paper's protocol: 10 next-pose moves (forward / diagonal left / right)
/// from a hover, each flown to the SPEC tolerance.
fn episode(s: &mut Sim, moves: usize) -> f64 {
    s.reset_hover(Vec3::new(0.0, 0.0, -2.0), 0.0);
    let tol = Tolerance::default();
    let (mut pos, mut yaw, mut t) = (Vec3::new(0.0, 0.0, -2.0), 0.0f64, 0.0);
    for i in 0..moves {
        let turn = [0.0, 45.0, -45.0, 45.0, 0.0][i % 5];
        yaw = wrap_pi(yaw + f64::to_radians(turn));
        pos += Vec3::new(yaw.cos(), yaw.sin(), 0.0);
        let o = s.fly_to(pos, yaw, &tol, 5.0);
        assert_eq!(o.result, MoveResult::Reached, "bench move must be reached");
        t += o.time_s;
    }
    t
}

fn benches(c: &mut Criterion) {
    for dt in [0.001, 0.01] {
        let mut s = sim(dt);
        c.bench_function(&format!("step (physics + control), dt {dt}"), |b| {
            b.iter(|| {
                s.step();
                black_box(s.truth());
            })
        });
    }
    let mut s = sim(0.001);
    c.bench_function("simulated second, dt 0.001 (no lidar)", |b| {
        b.iter(|| {
            s.run_for(1.0);
            black_box(s.truth());
        })
    });
    for n in [10, 100] {
        let mut s = Sim::new(SimConfig::default(), ring_world(n), 1).expect("valid");
        s.reset_hover(Vec3::new(0.0, 0.0, -2.0), 0.0);
        c.bench_function(
            &format!("simulated second, dt 0.001, lidar at 10 Hz, {n} poles"),
            |b| {
                b.iter(|| {
                    for _ in 0..10 {
                        s.run_for(0.1);
                        black_box(s.scan());
                    }
                    assert!(!s.crashed(), "the bench vehicle must keep hovering");
                })
            },
        );
    }
    for dt in [0.001, 0.01] {
        let mut s = sim(dt);
        c.bench_function(&format!("fly_to 1 m forward, dt {dt}"), |b| {
            b.iter(|| {
                s.reset_hover(Vec3::new(0.0, 0.0, -2.0), 0.0);
                black_box(s.fly_to(Vec3::new(1.0, 0.0, -2.0), 0.0, &Tolerance::default(), 5.0))
            })
        });
        let mut s = sim(dt);
        c.bench_function(&format!("episode of 10 moves, dt {dt}"), |b| {
            b.iter(|| black_box(episode(&mut s, 10)))
        });
    }
}

criterion_group!(sim_benches, benches);
criterion_main!(sim_benches);
