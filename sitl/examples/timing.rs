use qavoid_sitl::math::*;
use qavoid_sitl::sim::*;
use qavoid_sitl::world::*;
use std::sync::Arc;
fn main() {
    let w = Arc::new(World {
        name: "empty".into(),
        altitude_m: 2.0,
        bounds: Rect {
            north_min_m: -50.0,
            north_max_m: 50.0,
            east_min_m: -50.0,
            east_max_m: 50.0,
        },
        spawn: Rect {
            north_min_m: -1.0,
            north_max_m: 1.0,
            east_min_m: -1.0,
            east_max_m: 1.0,
        },
        obstacles: vec![],
    });
    let dts: Vec<f64> = std::env::args()
        .skip(1)
        .map(|a| a.parse().unwrap())
        .collect();
    for dt in dts {
        let mut sim = Sim::new(
            SimConfig {
                physics_dt_s: dt,
                ..Default::default()
            },
            w.clone(),
            1,
        )
        .unwrap();
        sim.reset_hover(Vec3::new(0.0, 0.0, -2.0), 0.0);
        let n = 2_000_000usize;
        let t = std::time::Instant::now();
        for _ in 0..n {
            sim.step();
        }
        println!(
            "dt {dt}: {:.1} ns/step",
            t.elapsed().as_nanos() as f64 / n as f64
        );
        let tol = Tolerance::default();
        let t = std::time::Instant::now();
        let mut simt = 0.0;
        for _ in 0..600 {
            sim.reset_hover(Vec3::new(0.0, 0.0, -2.0), 0.0);
            let mut pos = Vec3::new(0.0, 0.0, -2.0);
            let mut yaw: f64 = 0.0;
            for i in 0..10 {
                let d = [0.0, 45.0, -45.0, 45.0, 0.0][i % 5];
                yaw = wrap_pi(yaw + f64::to_radians(d));
                pos += Vec3::new(yaw.cos(), yaw.sin(), 0.0);
                let o = sim.fly_to(pos, yaw, &tol, 5.0);
                simt += o.time_s;
                assert_eq!(o.result, MoveResult::Reached);
            }
        }
        println!(
            "dt {dt}: 600x10 moves wall {:?}, simulated {:.0} s ({:.3} s/move)",
            t.elapsed(),
            simt,
            simt / 6000.0
        );
    }
}
