//! Lidar and world benchmarks: one 360-beam scan against 10 .. 10,000 obstacles (level and
//! tilted), the paper world, contact and start sampling.
//!
//! Run: `cargo bench -p qavoid-sitl --bench lidar`. Figures go in docs/PERFORMANCE.md.

use std::hint::black_box;
use std::path::Path;
use std::time::Duration;

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use qavoid_sitl::contract::geometry::{quat_from_rpy, Quat, Vec3};
use qavoid_sitl::contract::scan::Scan;
use qavoid_sitl::lidar::{Lidar, LidarConfig};
use qavoid_sitl::world::{CylinderField, ForestSpec, Rect, World};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

fn square(half_m: f64) -> Rect {
    Rect {
        north_min_m: -half_m,
        north_max_m: half_m,
        east_min_m: -half_m,
        east_max_m: half_m,
    }
}

/// `n` trees at a constant 10 per 100 m2 (the world grows with `n`, as a bigger forest does).
fn growing_forest(n: usize) -> World {
    let half = (n as f64 * 10.0).sqrt() / 2.0;
    World::forest(
        &ForestSpec {
            bounds: square(half),
            spawn: square(half.min(3.0)),
            field: CylinderField {
                altitude_m: 2.0,
                density_per_100m2: 10.0,
                radius_min_m: 0.2,
                radius_max_m: 0.5,
                min_gap_m: 0.5,
                height_m: 5.0,
            },
            walls: false,
        },
        1,
    )
}

/// `n` thin trees in a fixed 100 x 100 m area (density grows with `n`).
fn crowding_forest(n: usize) -> World {
    World::forest(
        &ForestSpec {
            bounds: square(50.0),
            spawn: square(3.0),
            field: CylinderField {
                altitude_m: 2.0,
                density_per_100m2: n as f64 / 100.0,
                radius_min_m: 0.1,
                radius_max_m: 0.2,
                min_gap_m: 0.1,
                height_m: 5.0,
            },
            walls: false,
        },
        1,
    )
}

/// A start near the middle (clear of trees), so every scan sees the forest around it.
fn start(w: &World) -> Vec3 {
    w.sample_start(&mut ChaCha8Rng::seed_from_u64(3), 0.3)
        .map(|(p, _)| p)
        .unwrap_or(Vec3::new(0.0, 0.0, -2.0))
}

fn bench_scan(c: &mut Criterion, group: &str, make: fn(usize) -> World) {
    let lidar = Lidar::new(LidarConfig::default());
    let mut g = c.benchmark_group(group);
    for n in [10usize, 100, 1_000, 10_000] {
        let w = make(n);
        let p = start(&w);
        let _ = w.index(); // built once per world, outside the timing
        let mut out = Scan::default();
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        for (tilt, att) in [
            ("level", quat_from_rpy(0.0, 0.0, 0.3)),
            ("tilted", quat_from_rpy(0.1, -0.2, 0.3)),
        ] {
            g.bench_with_input(
                BenchmarkId::new(tilt, w.obstacles.len()),
                &att,
                |b, att: &Quat| {
                    b.iter(|| {
                        lidar.scan_into(&w, black_box(&p), att, &mut rng, &mut out);
                        black_box(&out);
                    })
                },
            );
        }
    }
    g.finish();
}

fn scans(c: &mut Criterion) {
    bench_scan(c, "scan360_growing_forest", growing_forest);
    bench_scan(c, "scan360_fixed_100m_area", crowding_forest);
}

fn paper(c: &mut Criterion) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs/worlds/paper.toml");
    let w = World::load(&path).expect("the shipped paper world loads");
    let lidar = Lidar::new(LidarConfig::default());
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let starts: Vec<(Vec3, f64)> = (0..64)
        .map(|_| w.sample_start(&mut rng, 1.2).expect("room to start"))
        .collect();
    let mut out = Scan::default();
    let mut g = c.benchmark_group("paper_world");
    let mut k = 0;
    g.bench_function("scan360_level", |b| {
        b.iter(|| {
            let (p, yaw) = starts[k % starts.len()];
            k += 1;
            lidar.scan_into(&w, &p, &quat_from_rpy(0.0, 0.0, yaw), &mut rng, &mut out);
            black_box(&out);
        })
    });
    g.bench_function("scan360_tilted", |b| {
        b.iter(|| {
            let (p, yaw) = starts[k % starts.len()];
            k += 1;
            lidar.scan_into(&w, &p, &quat_from_rpy(0.05, -0.1, yaw), &mut rng, &mut out);
            black_box(&out);
        })
    });
    g.bench_function("scan360_parry_reference", |b| {
        b.iter(|| {
            let (p, yaw) = starts[k % starts.len()];
            k += 1;
            lidar.scan_parry_into(&w, &p, &quat_from_rpy(0.0, 0.0, yaw), &mut out);
            black_box(&out);
        })
    });
    g.bench_function("contact", |b| {
        b.iter(|| {
            let (p, _) = starts[k % starts.len()];
            k += 1;
            black_box(w.contact(black_box(&p), 0.25))
        })
    });
    g.bench_function("sample_start", |b| {
        b.iter(|| black_box(w.sample_start(&mut rng, 1.2)))
    });
    g.finish();
    let big = growing_forest(1_000);
    c.bench_function("index_build_1000", |b| {
        b.iter(|| black_box(qavoid_sitl::world::WorldIndex::build(&big.obstacles)))
    });
}

criterion_group! {
    name = benches;
    config = Criterion::default()
        .sample_size(30)
        .warm_up_time(Duration::from_millis(500))
        .measurement_time(Duration::from_secs(2));
    targets = scans, paper
}
criterion_main!(benches);
