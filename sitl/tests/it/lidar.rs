//! Lidar: ranges on the right beams (left positive), misses as `None`, tilt geometry, noise and
//! dropout statistics, and the fast ray caster proven equal to the parry3d reference.

use std::path::Path;

use qavoid_sitl::contract::geometry::{quat_from_rpy, Quat, Vec3};
use qavoid_sitl::contract::scan::Scan;
use qavoid_sitl::lidar::{Lidar, LidarConfig};
use qavoid_sitl::world::{CylinderField, ForestSpec, Obstacle, Rect, World};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn area(half_m: f64) -> Rect {
    Rect {
        north_min_m: -half_m,
        north_max_m: half_m,
        east_min_m: -half_m,
        east_max_m: half_m,
    }
}

fn world_with(obstacles: Vec<Obstacle>) -> World {
    World::new("test", 2.0, area(50.0), area(5.0), obstacles)
}

fn tree(north_m: f64, east_m: f64, radius_m: f64) -> Obstacle {
    Obstacle::Cylinder {
        north_m,
        east_m,
        radius_m,
        height_m: 4.0,
    }
}

fn scan(world: &World, pos: Vec3, att: Quat) -> Scan {
    let lidar = Lidar::new(LidarConfig::default());
    let mut out = Scan::default();
    lidar.scan_into(
        world,
        &pos,
        &att,
        &mut ChaCha8Rng::seed_from_u64(0),
        &mut out,
    );
    out
}

/// The beam whose angle is `deg` (the default lidar has 1 degree beams).
fn beam(s: &Scan, deg: f64) -> Option<f64> {
    s.beams
        .iter()
        .find(|b| (b.angle_deg - deg).abs() < 1e-9)
        .expect("a beam at every whole degree")
        .range_m
}

#[test]
fn beam_angles_are_left_positive_and_wrapped() {
    // GIVEN the default lidar WHEN it scans THEN beam i is at i degrees, wrapped to (-180, 180].
    let s = scan(
        &world_with(vec![]),
        Vec3::new(0.0, 0.0, -2.0),
        Quat::identity(),
    );
    assert_eq!(s.beams.len(), 360);
    assert_eq!(s.beams[0].angle_deg, 0.0);
    assert_eq!(s.beams[90].angle_deg, 90.0);
    assert_eq!(s.beams[180].angle_deg, 180.0);
    assert_eq!(s.beams[270].angle_deg, -90.0);
    assert_eq!(s.max_range_m, 8.0);
}

#[test]
fn obstacle_ahead_returns_its_range_on_the_forward_beam() {
    // GIVEN a 0.5 m tree 5 m north of a vehicle heading north at 2 m altitude
    let w = world_with(vec![tree(5.0, 0.0, 0.5)]);
    // WHEN it scans
    let s = scan(&w, Vec3::new(0.0, 0.0, -2.0), Quat::identity());
    // THEN the forward beam reads 4.5 m (to 1 cm) and the rear beam nothing
    let r = beam(&s, 0.0).expect("a return ahead");
    assert!((r - 4.5).abs() < 0.01, "{r}");
    assert_eq!(beam(&s, 180.0), None);
    // and the tree's angular width (asin(0.5/5) = 5.7 degrees) bounds the beams that see it
    assert!(beam(&s, 5.0).is_some() && beam(&s, -5.0).is_some());
    assert!(beam(&s, 7.0).is_none() && beam(&s, -7.0).is_none());
}

#[test]
fn obstacle_on_the_left_is_seen_on_positive_angles() {
    // GIVEN a vehicle heading north with a tree 3 m to its left (west: east = -3)
    let w = world_with(vec![tree(0.0, -3.0, 0.5)]);
    // WHEN it scans
    let s = scan(&w, Vec3::new(0.0, 0.0, -2.0), Quat::identity());
    // THEN the +90 degree beam reads 2.5 m and the -90 degree (right) beam nothing
    let r = beam(&s, 90.0).expect("a return on the left");
    assert!((r - 2.5).abs() < 0.01, "{r}");
    assert_eq!(beam(&s, -90.0), None);

    // GIVEN the vehicle heading east (yaw +90 deg, NED) and a tree to its north: its left
    let w = world_with(vec![tree(4.0, 0.0, 0.5)]);
    let s = scan(
        &w,
        Vec3::new(0.0, 0.0, -2.0),
        quat_from_rpy(0.0, 0.0, 90f64.to_radians()),
    );
    // THEN again the left beam sees it
    let r = beam(&s, 90.0).expect("a return on the left");
    assert!((r - 3.5).abs() < 0.01, "{r}");
    assert_eq!(beam(&s, -90.0), None);
    assert_eq!(beam(&s, 0.0), None);
}

#[test]
fn nothing_in_range_is_none() {
    // GIVEN a tree 9 m ahead (beyond the 8 m range) WHEN scanning THEN every beam is None
    let w = world_with(vec![tree(9.0, 0.0, 0.5)]);
    let s = scan(&w, Vec3::new(0.0, 0.0, -2.0), Quat::identity());
    assert!(s.beams.iter().all(|b| b.range_m.is_none()));
    // AND a tree 8.4 m away whose surface is at 7.9 m is seen
    let w = world_with(vec![tree(8.4, 0.0, 0.5)]);
    let s = scan(&w, Vec3::new(0.0, 0.0, -2.0), Quat::identity());
    assert!((beam(&s, 0.0).unwrap() - 7.9).abs() < 0.01);
}

#[test]
fn pitched_down_forward_beam_hits_the_floor_at_altitude_over_sin_pitch() {
    // GIVEN an empty world, the vehicle at 2 m, pitched 20 degrees nose down
    let pitch = -20f64.to_radians();
    let s = scan(
        &world_with(vec![]),
        Vec3::new(0.0, 0.0, -2.0),
        quat_from_rpy(0.0, pitch, 0.3),
    );
    // THEN the forward beam reads altitude / sin(20 deg) = 5.85 m; the rear beam points up
    let r = beam(&s, 0.0).expect("the floor");
    assert!((r - 2.0 / 20f64.to_radians().sin()).abs() < 0.01, "{r}");
    assert_eq!(beam(&s, 180.0), None);
    // AND the side beams stay level: no floor at +-90 degrees
    assert_eq!(beam(&s, 90.0), None);
    assert_eq!(beam(&s, -90.0), None);
}

#[test]
fn rolled_right_the_right_beams_hit_the_floor() {
    // GIVEN the vehicle at 2 m rolled 30 degrees right (right side down)
    let s = scan(
        &world_with(vec![]),
        Vec3::new(0.0, 0.0, -2.0),
        quat_from_rpy(30f64.to_radians(), 0.0, 0.0),
    );
    // THEN the -90 (right) beam reads 2 / sin(30) = 4 m and the left beam nothing
    assert!((beam(&s, -90.0).unwrap() - 4.0).abs() < 0.01);
    assert_eq!(beam(&s, 90.0), None);
}

#[test]
fn pitched_up_beam_passes_over_a_low_box() {
    // GIVEN a 2.5 m high box 5 m ahead of a vehicle at 2 m
    let w = world_with(vec![Obstacle::Box {
        north_m: 5.5,
        east_m: 0.0,
        half_length_m: 0.5,
        half_width_m: 1.0,
        yaw_deg: 0.0,
        height_m: 2.5,
    }]);
    // WHEN level THEN the forward beam hits its face at 5 m
    let level = scan(&w, Vec3::new(0.0, 0.0, -2.0), Quat::identity());
    assert!((beam(&level, 0.0).unwrap() - 5.0).abs() < 0.01);
    // WHEN pitched 10 degrees up THEN the beam is 2 + 5 tan(10) = 2.88 m high there: over it
    let up = scan(
        &w,
        Vec3::new(0.0, 0.0, -2.0),
        quat_from_rpy(0.0, 10f64.to_radians(), 0.0),
    );
    assert_eq!(beam(&up, 0.0), None);
    // WHEN pitched 3 degrees up THEN it is 2.26 m high at the face: it hits, slightly farther
    let up3 = scan(
        &w,
        Vec3::new(0.0, 0.0, -2.0),
        quat_from_rpy(0.0, 3f64.to_radians(), 0.0),
    );
    let r = beam(&up3, 0.0).unwrap();
    assert!((r - 5.0 / 3f64.to_radians().cos()).abs() < 0.01, "{r}");
    // AND a level vehicle flying above the box (3 m) does not see it
    let above = scan(&w, Vec3::new(0.0, 0.0, -3.0), Quat::identity());
    assert_eq!(beam(&above, 0.0), None);
}

#[test]
fn walls_and_yawed_boxes_give_their_geometric_ranges() {
    // GIVEN a wall 3 m east (0.2 m thick) and a box yawed 45 degrees 4 m west
    let w = world_with(vec![
        Obstacle::Wall {
            from: [-10.0, 3.1],
            to: [10.0, 3.1],
            thickness_m: 0.2,
            height_m: 4.0,
        },
        Obstacle::Box {
            north_m: 0.0,
            east_m: -4.0,
            half_length_m: 0.5,
            half_width_m: 0.5,
            yaw_deg: 45.0,
            height_m: 4.0,
        },
    ]);
    let s = scan(&w, Vec3::new(0.0, 0.0, -2.0), Quat::identity());
    // THEN the right beam meets the wall at 3 m, the 45-degree-right beam at 3 / cos 45
    assert!((beam(&s, -90.0).unwrap() - 3.0).abs() < 0.01);
    assert!((beam(&s, -45.0).unwrap() - 3.0 * 2f64.sqrt()).abs() < 0.01);
    // AND the left beam meets the diamond's corner at 4 - 0.5 * sqrt(2)
    assert!((beam(&s, 90.0).unwrap() - (4.0 - 0.5 * 2f64.sqrt())).abs() < 0.01);
}

/// A world with every obstacle kind: a seeded forest, boxes and walls.
fn mixed_world(seed: u64) -> World {
    let spec = ForestSpec {
        bounds: area(15.0),
        spawn: area(10.0),
        field: CylinderField {
            altitude_m: 2.0,
            density_per_100m2: 6.0,
            radius_min_m: 0.2,
            radius_max_m: 0.8,
            min_gap_m: 0.5,
            height_m: 4.0,
        },
        walls: true,
    };
    let mut w = World::forest(&spec, seed);
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0xb0c5);
    for _ in 0..12 {
        w.obstacles.push(Obstacle::Box {
            north_m: rng.random_range(-14.0..14.0),
            east_m: rng.random_range(-14.0..14.0),
            half_length_m: rng.random_range(0.2..2.0),
            half_width_m: rng.random_range(0.2..1.0),
            yaw_deg: rng.random_range(-180.0..180.0),
            height_m: rng.random_range(0.5..4.0),
        });
        // Cylinders of random heights too, so tilted beams pass over some.
        w.obstacles.push(Obstacle::Cylinder {
            north_m: rng.random_range(-14.0..14.0),
            east_m: rng.random_range(-14.0..14.0),
            radius_m: rng.random_range(0.1..1.0),
            height_m: rng.random_range(0.5..4.0),
        });
    }
    for _ in 0..4 {
        w.obstacles.push(Obstacle::Wall {
            from: [rng.random_range(-14.0..14.0), rng.random_range(-14.0..14.0)],
            to: [rng.random_range(-14.0..14.0), rng.random_range(-14.0..14.0)],
            thickness_m: rng.random_range(0.1..0.5),
            height_m: rng.random_range(1.0..4.0),
        });
    }
    w.invalidate_index();
    w
}

/// Scans `w` from random poses (half level, half tilted up to 35 degrees, some near 90) with the fast path
/// and the parry reference; returns (beams compared, returns, worst |fast - parry|) and checks
/// that both agree on hit/miss and that every fast hit point lies on a surface to 1e-9 m.
fn compare_with_parry(w: &World, poses: usize, seed: u64, tol_m: f64) -> (usize, usize, f64) {
    let lidar = Lidar::new(LidarConfig::default());
    let (mut fast, mut reference) = (Scan::default(), Scan::default());
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let (mut compared, mut returns, mut worst) = (0usize, 0usize, 0.0f64);
    for pose in 0..poses {
        let pos = Vec3::new(
            rng.random_range(-13.0..13.0),
            rng.random_range(-13.0..13.0),
            -rng.random_range(0.3..4.5),
        );
        let (roll, pitch) = if pose % 2 == 0 {
            (0.0, 0.0)
        } else if pose % 10 == 5 {
            // Tilted past 78 degrees: the beam-major caster answers
            (rng.random_range(-0.3..0.3), rng.random_range(1.4..1.57))
        } else {
            (rng.random_range(-0.6..0.6), rng.random_range(-0.6..0.6))
        };
        let att = quat_from_rpy(roll, pitch, rng.random_range(-3.2..3.2));
        lidar.scan_into(w, &pos, &att, &mut rng, &mut fast);
        lidar.scan_parry_into(w, &pos, &att, &mut reference);
        for (i, (a, b)) in fast.beams.iter().zip(&reference.beams).enumerate() {
            assert_eq!(a.angle_deg, b.angle_deg);
            compared += 1;
            match (a.range_m, b.range_m) {
                (None, None) => {}
                (Some(x), Some(y)) => {
                    returns += 1;
                    worst = worst.max((x - y).abs());
                    assert!(
                        (x - y).abs() <= tol_m,
                        "pose {pose} beam {}: fast {x} parry {y}",
                        a.angle_deg
                    );
                    if x > 0.0 {
                        let hit = pos + lidar.beam_dir_ned(i, &att) * x;
                        let off = w.distance_to_obstacles(&hit).abs().min(hit.z.abs());
                        assert!(off < 1e-9, "fast hit {hit:?} is {off} m off every surface");
                    }
                }
                (x, y) => panic!(
                    "pose {pose} {pos:?} beam {}: fast {x:?} parry {y:?}",
                    a.angle_deg
                ),
            }
        }
    }
    assert!(
        returns > compared / 4,
        "the test must exercise hits: {returns}/{compared}"
    );
    (compared, returns, worst)
}

#[test]
fn fast_scan_equals_parry_reference_to_1e9_on_boxes_and_floor() {
    // GIVEN worlds of yawed boxes of mixed heights (parry casts cuboids analytically)
    for seed in 0..3 {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let obstacles = (0..60)
            .map(|_| Obstacle::Box {
                north_m: rng.random_range(-14.0..14.0),
                east_m: rng.random_range(-14.0..14.0),
                half_length_m: rng.random_range(0.2..2.0),
                half_width_m: rng.random_range(0.2..1.0),
                yaw_deg: rng.random_range(-180.0..180.0),
                height_m: rng.random_range(0.5..4.0),
            })
            .collect();
        let w = world_with(obstacles);
        // WHEN scanning from random level and tilted poses
        // THEN every beam agrees with parry to 1e-9 m
        let (c, r, worst) = compare_with_parry(&w, 60, seed, 1e-9);
        eprintln!("boxes: {c} beams, {r} returns, worst {worst:e} m");
    }
}

#[test]
fn fast_scan_equals_parry_reference_over_random_poses() {
    // GIVEN worlds with cylinders, yawed boxes and walls of mixed heights
    for seed in 0..4 {
        let w = mixed_world(seed);
        // WHEN scanning from random level and tilted poses
        // THEN every beam agrees with parry on hit/miss and to 1e-6 m in range: parry casts
        // rays on cylinders with GJK, whose hit points lie up to ~2e-8 m off the surface (the
        // range error grows at grazing angles), while every fast hit lies on a surface to 1e-9
        let (c, r, worst) = compare_with_parry(&w, 60, 100 + seed, 1e-6);
        eprintln!("mixed: {c} beams, {r} returns, worst {worst:e} m");
    }
}

#[test]
fn noise_and_dropout_have_the_configured_statistics_and_are_seeded() {
    // GIVEN a long wall 4 m ahead that fills the forward beams
    let w = world_with(vec![Obstacle::Wall {
        from: [4.1, -40.0],
        to: [4.1, 40.0],
        thickness_m: 0.2,
        height_m: 4.0,
    }]);
    let pos = Vec3::new(0.0, 0.0, -2.0);
    let att = Quat::identity();
    let exact = scan(&w, pos, att);
    let lidar = Lidar::new(LidarConfig {
        noise_std_m: 0.05,
        dropout_prob: 0.2,
        ..LidarConfig::default()
    });
    // WHEN scanning 200 times with a seeded rng
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let mut out = Scan::default();
    let (mut n_hit_beams, mut dropped, mut sum, mut sum2, mut n) = (0, 0, 0.0, 0.0, 0.0);
    for _ in 0..200 {
        lidar.scan_into(&w, &pos, &att, &mut rng, &mut out);
        for (b, e) in out.beams.iter().zip(&exact.beams) {
            if let Some(r0) = e.range_m {
                if r0 > 7.5 {
                    continue; // near max range noise may push a return out: not counted
                }
                n_hit_beams += 1;
                match b.range_m {
                    None => dropped += 1,
                    Some(r) => {
                        sum += r - r0;
                        sum2 += (r - r0).powi(2);
                        n += 1.0;
                    }
                }
            } else {
                // THEN noise never invents a return
                assert_eq!(b.range_m, None);
            }
        }
    }
    // THEN about 20% dropped, errors with mean ~0 and std ~0.05 m
    let frac = dropped as f64 / n_hit_beams as f64;
    assert!((frac - 0.2).abs() < 0.02, "dropout fraction {frac}");
    let mean = sum / n;
    let std = (sum2 / n - mean * mean).sqrt();
    assert!(mean.abs() < 0.003, "mean {mean}");
    assert!((std - 0.05).abs() < 0.003, "std {std}");
    // AND the same seed gives the same scan
    let mut a = Scan::default();
    let mut b = Scan::default();
    lidar.scan_into(&w, &pos, &att, &mut ChaCha8Rng::seed_from_u64(3), &mut a);
    lidar.scan_into(&w, &pos, &att, &mut ChaCha8Rng::seed_from_u64(3), &mut b);
    assert_eq!(a, b);
    lidar.scan_into(&w, &pos, &att, &mut ChaCha8Rng::seed_from_u64(4), &mut b);
    assert_ne!(a, b);
}

#[test]
fn noisy_ranges_are_clamped_to_zero_and_below_max_range() {
    // GIVEN huge noise on a wall 1 m ahead
    let w = world_with(vec![Obstacle::Wall {
        from: [1.1, -40.0],
        to: [1.1, 40.0],
        thickness_m: 0.2,
        height_m: 4.0,
    }]);
    let lidar = Lidar::new(LidarConfig {
        noise_std_m: 5.0,
        ..LidarConfig::default()
    });
    let mut out = Scan::default();
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let (mut zeros, mut beyond) = (0, 0);
    for _ in 0..50 {
        lidar.scan_into(
            &w,
            &Vec3::new(0.0, 0.0, -2.0),
            &Quat::identity(),
            &mut rng,
            &mut out,
        );
        for b in &out.beams[..30] {
            match b.range_m {
                // THEN every return is in [0, 8)
                Some(r) => {
                    assert!((0.0..8.0).contains(&r), "{r}");
                    zeros += usize::from(r == 0.0);
                }
                None => beyond += 1,
            }
        }
    }
    // AND both clamps were exercised
    assert!(zeros > 0 && beyond > 0, "{zeros} {beyond}");
}

#[test]
fn lidar_config_validation_names_the_field() {
    // GIVEN bad configs WHEN validated THEN the error names the file and the field
    let p = Path::new("vehicle.toml");
    for (cfg, field) in [
        (
            LidarConfig {
                beams: 0,
                ..Default::default()
            },
            "beams",
        ),
        (
            LidarConfig {
                beams: 3601,
                ..Default::default()
            },
            "beams",
        ),
        (
            LidarConfig {
                range_m: 0.0,
                ..Default::default()
            },
            "range_m",
        ),
        (
            LidarConfig {
                noise_std_m: -0.1,
                ..Default::default()
            },
            "noise_std_m",
        ),
        (
            LidarConfig {
                dropout_prob: 1.5,
                ..Default::default()
            },
            "dropout_prob",
        ),
    ] {
        let e = cfg.validate(p).unwrap_err().to_string();
        assert!(e.contains("vehicle.toml") && e.contains(field), "{e}");
    }
    assert!(LidarConfig::default().validate(p).is_ok());
}

#[test]
fn upside_down_scan_is_mirrored() {
    // GIVEN a tree on the world's west and the vehicle rolled 180 degrees, heading north
    let w = world_with(vec![tree(0.0, -3.0, 0.5)]);
    let s = scan(
        &w,
        Vec3::new(0.0, 0.0, -2.0),
        quat_from_rpy(std::f64::consts::PI, 0.0, 0.0),
    );
    // THEN its body-left now points east: the tree appears on the right (-90)
    assert!((beam(&s, -90.0).unwrap() - 2.5).abs() < 0.01);
    assert_eq!(beam(&s, 90.0), None);
}

#[test]
fn a_diverged_pose_scans_without_panicking() {
    // GIVEN a NaN position or attitude WHEN scanning THEN no panic, no hang, 360 beams back
    let w = world_with(vec![tree(5.0, 0.0, 0.5)]);
    let s = scan(&w, Vec3::new(f64::NAN, 0.0, -2.0), Quat::identity());
    assert_eq!(s.beams.len(), 360);
    let q = Quat::new_unchecked(nalgebra::Quaternion::new(f64::NAN, 0.0, 0.0, 0.0));
    let s = scan(&w, Vec3::new(0.0, 0.0, -2.0), q);
    assert_eq!(s.beams.len(), 360);
}

#[test]
fn fast_scan_equals_parry_reference_in_a_dense_forest() {
    // GIVEN a dense forest (0.4 trees per m2: ~80 pieces within range, the nearest-first path)
    let w = World::forest(
        &ForestSpec {
            bounds: area(15.0),
            spawn: area(10.0),
            field: CylinderField {
                altitude_m: 2.0,
                density_per_100m2: 40.0,
                radius_min_m: 0.1,
                radius_max_m: 0.3,
                min_gap_m: 0.3,
                height_m: 4.0,
            },
            walls: true,
        },
        9,
    );
    assert!(w.obstacles.len() > 300, "{}", w.obstacles.len());
    // WHEN scanning from random poses THEN the fast scan equals parry's
    let (c, r, worst) = compare_with_parry(&w, 40, 7, 1e-6);
    eprintln!("dense: {c} beams, {r} returns, worst {worst:e} m");
}
