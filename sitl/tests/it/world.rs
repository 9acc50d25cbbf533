//! World: contact exactly at the body sphere's surface, parry agreement, TOML round trips,
//! errors naming file and field, seeded generators, start sampling, the shipped worlds.

use std::path::{Path, PathBuf};

use qavoid_sitl::contract::config::ConfigError;
use qavoid_sitl::contract::geometry::{quat_from_rpy, Vec3};
use qavoid_sitl::contract::scan::Scan;
use qavoid_sitl::lidar::{Lidar, LidarConfig};
use qavoid_sitl::world::{CorridorSpec, CylinderField, ForestSpec, Obstacle, Rect, World};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn worlds_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs/worlds")
}

fn area(half_m: f64) -> Rect {
    Rect {
        north_min_m: -half_m,
        north_max_m: half_m,
        east_min_m: -half_m,
        east_max_m: half_m,
    }
}

/// The spec that produced `configs/worlds/forest.toml` (seed [`FOREST_SEED`]).
fn forest_spec() -> ForestSpec {
    ForestSpec {
        bounds: area(20.0),
        spawn: area(15.0),
        field: CylinderField {
            altitude_m: 2.0,
            density_per_100m2: 6.0,
            radius_min_m: 0.15,
            radius_max_m: 0.45,
            min_gap_m: 2.6,
            height_m: 5.0,
        },
        walls: true,
    }
}
const FOREST_SEED: u64 = 7;

/// The spec that produced `configs/worlds/corridor.toml` (seed [`CORRIDOR_SEED`]).
fn corridor_spec() -> CorridorSpec {
    CorridorSpec {
        length_m: 40.0,
        width_m: 8.0,
        field: CylinderField {
            altitude_m: 2.0,
            density_per_100m2: 4.0,
            radius_min_m: 0.2,
            radius_max_m: 0.4,
            min_gap_m: 2.8,
            height_m: 4.0,
        },
    }
}
const CORRIDOR_SEED: u64 = 3;

fn one(o: Obstacle) -> World {
    World::new("one", 2.0, area(20.0), area(5.0), vec![o])
}

#[test]
fn contact_starts_exactly_when_the_body_sphere_touches() {
    let r = 0.25;
    // GIVEN a 0.5 m tree at the origin
    let w = one(Obstacle::Cylinder {
        north_m: 0.0,
        east_m: 0.0,
        radius_m: 0.5,
        height_m: 4.0,
    });
    // WHEN the body sphere's centre is 0.75 m away (+- 1 mm) THEN contact only when inside
    assert!(!w.contact(&Vec3::new(0.751, 0.0, -2.0), r));
    assert!(w.contact(&Vec3::new(0.749, 0.0, -2.0), r));
    assert!(!w.contact(&Vec3::new(0.0, -0.7501, -2.0), r));
    assert!(w.contact(&Vec3::new(0.0, -0.7499, -2.0), r));
    // AND above the top: 4.25 m up touches, 4.26 m does not
    assert!(w.contact(&Vec3::new(0.0, 0.0, -4.249), r));
    assert!(!w.contact(&Vec3::new(0.0, 0.0, -4.251), r));

    // GIVEN a box yawed 30 degrees: along its rotated length axis
    let w = one(Obstacle::Box {
        north_m: 1.0,
        east_m: 1.0,
        half_length_m: 2.0,
        half_width_m: 0.5,
        yaw_deg: 30.0,
        height_m: 3.0,
    });
    let (s, c) = 30f64.to_radians().sin_cos();
    let along = |d: f64| Vec3::new(1.0 + c * d, 1.0 + s * d, -2.0);
    assert!(!w.contact(&along(2.251), r));
    assert!(w.contact(&along(2.249), r));

    // GIVEN a wall: beside it and past its rounded end
    let w = one(Obstacle::Wall {
        from: [0.0, 0.0],
        to: [10.0, 0.0],
        thickness_m: 0.2,
        height_m: 4.0,
    });
    assert!(!w.contact(&Vec3::new(5.0, 0.351, -2.0), r));
    assert!(w.contact(&Vec3::new(5.0, 0.349, -2.0), r));
    assert!(!w.contact(&Vec3::new(10.351, 0.0, -2.0), r));
    assert!(w.contact(&Vec3::new(10.349, 0.0, -2.0), r));
}

#[test]
fn contact_and_distance_agree_with_parry() {
    // GIVEN a world with every obstacle kind
    let w = World::load(&worlds_dir().join("paper-crowded.toml")).unwrap();
    let mut extra = w.obstacles.clone();
    extra.push(Obstacle::Box {
        north_m: 0.0,
        east_m: 0.0,
        half_length_m: 1.0,
        half_width_m: 0.4,
        yaw_deg: 20.0,
        height_m: 1.0,
    });
    let w = World::new("mixed", 2.0, w.bounds, w.spawn, extra);
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let (mut contacts, mut checked) = (0, 0);
    for _ in 0..20_000 {
        // WHEN random points and sphere radii are tested
        let p = Vec3::new(
            rng.random_range(-11.0..11.0),
            rng.random_range(-11.0..11.0),
            -rng.random_range(0.0..5.0),
        );
        let radius = rng.random_range(0.05..1.0);
        let d = w.distance_to_obstacles(&p);
        // THEN the analytic distance equals parry's outside (parry reads 0 inside)
        let dp = w.distance_to_obstacles_parry(&p);
        assert!((d.max(0.0) - dp).abs() < 1e-9, "{p:?}: {d} vs parry {dp}");
        // AND away from the exact boundary, contact agrees with parry's ball test
        if (d - radius).abs() > 1e-6 {
            checked += 1;
            let c = w.contact(&p, radius);
            assert_eq!(c, w.contact_parry(&p, radius), "{p:?} r {radius} d {d}");
            assert_eq!(c, d <= radius);
            contacts += usize::from(c);
        }
    }
    assert!(
        contacts > 500 && contacts < checked - 500,
        "{contacts}/{checked}"
    );
}

#[test]
fn distance_is_exact_far_from_everything_and_infinite_in_an_empty_world() {
    // GIVEN one tree WHEN asking from 30 m away THEN the exact distance comes back
    let w = one(Obstacle::Cylinder {
        north_m: 0.0,
        east_m: 0.0,
        radius_m: 0.5,
        height_m: 4.0,
    });
    assert!((w.distance_to_obstacles(&Vec3::new(30.0, 0.0, -2.0)) - 29.5).abs() < 1e-12);
    // AND inside the tree it is negative
    assert!((w.distance_to_obstacles(&Vec3::new(0.1, 0.0, -2.0)) + 0.4).abs() < 1e-12);
    let empty = World::new("empty", 2.0, area(5.0), area(5.0), vec![]);
    assert_eq!(empty.distance_to_obstacles(&Vec3::zeros()), f64::INFINITY);
    assert!(!empty.contact(&Vec3::zeros(), 1.0));
    // AND a diverged (NaN) position is reported, never hangs: NaN distance, contact
    let nan = Vec3::new(f64::NAN, 0.0, -2.0);
    assert!(w.distance_to_obstacles(&nan).is_nan());
    assert!(w.contact(&nan, 0.25));
    assert!(w.contact(&Vec3::new(f64::INFINITY, 0.0, -2.0), 0.25));
}

#[test]
fn shipped_worlds_round_trip_through_toml() {
    for name in [
        "paper.toml",
        "paper-crowded.toml",
        "forest.toml",
        "corridor.toml",
    ] {
        // GIVEN a shipped world WHEN loaded, written and parsed again THEN it is unchanged
        let path = worlds_dir().join(name);
        let w = World::load(&path).unwrap_or_else(|e| panic!("{e}"));
        let text = w.to_toml();
        let back: World = toml::from_str(&text).unwrap();
        assert_eq!(back, w, "{name}");
        // AND through a file too
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("w.toml");
        std::fs::write(&p, &text).unwrap();
        assert_eq!(World::load(&p).unwrap(), w);
    }
}

fn load_text(text: &str) -> Result<World, ConfigError> {
    let d = tempfile::tempdir().unwrap();
    let p = d.path().join("broken.toml");
    std::fs::write(&p, text).unwrap();
    World::load(&p)
}

const GOOD_HEAD: &str = r#"
name = "t"
altitude_m = 2.0
[bounds]
north_min_m = -5.0
north_max_m = 5.0
east_min_m = -5.0
east_max_m = 5.0
[spawn]
north_min_m = -1.0
north_max_m = 1.0
east_min_m = -1.0
east_max_m = 1.0
"#;

#[test]
fn broken_world_files_name_the_file_and_the_field() {
    // GIVEN an unknown field in an obstacle
    let e = load_text(&format!(
        "{GOOD_HEAD}[[obstacles]]\ntype = \"cylinder\"\nnorth_m = 1.0\neast_m = 1.0\nradius_m = 0.5\nheight_m = 4.0\ncolour = \"red\"\n"
    ))
    .unwrap_err()
    .to_string();
    // THEN the error names the file and the field
    assert!(e.contains("broken.toml") && e.contains("colour"), "{e}");

    // GIVEN a wrong type
    let e = load_text(&GOOD_HEAD.replace("altitude_m = 2.0", "altitude_m = \"high\""))
        .unwrap_err()
        .to_string();
    assert!(e.contains("broken.toml") && e.contains("altitude_m"), "{e}");

    // GIVEN a negative radius
    let e = load_text(&format!(
        "{GOOD_HEAD}[[obstacles]]\ntype = \"cylinder\"\nnorth_m = 1.0\neast_m = 1.0\nradius_m = -0.5\nheight_m = 4.0\n"
    ))
    .unwrap_err()
    .to_string();
    assert!(
        e.contains("broken.toml") && e.contains("obstacles[0].radius_m") && e.contains("> 0"),
        "{e}"
    );

    // GIVEN an unknown obstacle type
    let e = load_text(&format!("{GOOD_HEAD}[[obstacles]]\ntype = \"tower\"\n"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("broken.toml") && e.contains("tower"), "{e}");

    // GIVEN a spawn region outside the bounds
    let e = load_text(&GOOD_HEAD.replace("north_max_m = 1.0", "north_max_m = 9.0"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("broken.toml") && e.contains("spawn"), "{e}");

    // GIVEN a missing file THEN the error names it
    let e = World::load(Path::new("no/such/world.toml"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("no/such/world.toml"), "{e}");
}

#[test]
fn forest_generator_is_deterministic_and_keeps_its_gaps() {
    let spec = forest_spec();
    // GIVEN the same seed twice WHEN generating THEN the worlds are identical
    let a = World::forest(&spec, 5);
    assert_eq!(a, World::forest(&spec, 5));
    // AND another seed gives another world
    assert_ne!(a.obstacles, World::forest(&spec, 6).obstacles);
    // AND trees stand inside the bounds with every surface gap >= min_gap_m
    let trees: Vec<(f64, f64, f64)> = a
        .obstacles
        .iter()
        .filter_map(|o| match o {
            Obstacle::Cylinder {
                north_m,
                east_m,
                radius_m,
                ..
            } => Some((*north_m, *east_m, *radius_m)),
            _ => None,
        })
        .collect();
    assert!(trees.len() > 60, "{}", trees.len());
    for (i, t) in trees.iter().enumerate() {
        assert!(a.bounds.inset(t.2).contains(t.0, t.1));
        assert!((spec.field.radius_min_m..=spec.field.radius_max_m).contains(&t.2));
        for u in &trees[i + 1..] {
            let gap = ((t.0 - u.0).powi(2) + (t.1 - u.1).powi(2)).sqrt() - t.2 - u.2;
            assert!(gap >= spec.field.min_gap_m - 1e-9, "gap {gap}");
        }
    }
    // AND the boundary walls are there, and the world validates
    assert_eq!(
        a.obstacles
            .iter()
            .filter(|o| matches!(o, Obstacle::Wall { .. }))
            .count(),
        4
    );
    a.validate(Path::new("<generated>")).unwrap();
    spec.validate(Path::new("<spec>")).unwrap();
    // AND a bad spec is refused naming its field
    let bad = ForestSpec {
        field: CylinderField {
            radius_max_m: 0.1,
            ..spec.field.clone()
        },
        ..spec
    };
    let e = bad.validate(Path::new("gen.toml")).unwrap_err().to_string();
    assert!(e.contains("radius_max_m"), "{e}");
}

#[test]
fn corridor_generator_is_deterministic_and_walled() {
    let spec = corridor_spec();
    spec.validate(Path::new("<spec>")).unwrap();
    let bad = CorridorSpec {
        width_m: -1.0,
        ..spec.clone()
    };
    let e = bad.validate(Path::new("gen.toml")).unwrap_err().to_string();
    assert!(e.contains("gen.toml") && e.contains("width_m"), "{e}");
    let a = World::corridor(&spec, 1);
    assert_eq!(a, World::corridor(&spec, 1));
    assert_ne!(a.obstacles, World::corridor(&spec, 2).obstacles);
    assert_eq!(a.bounds.east_max_m - a.bounds.east_min_m, 8.0);
    assert!(a.obstacles.len() > 4 + 5);
    // Starts exist in the corridor's first quarter
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let (p, _) = a.sample_start(&mut rng, 1.2).expect("a start");
    assert!(p.x <= 10.0 && a.contains(&p));
}

/// Writes `world` with `header` to `path` when `QAVOID_REGENERATE_WORLDS` is set, else checks
/// that the file holds exactly this world.
fn check_generated(path: &Path, header: &str, world: &World) {
    if std::env::var_os("QAVOID_REGENERATE_WORLDS").is_some() {
        std::fs::write(path, format!("{header}\n{}", world.to_toml())).unwrap();
    }
    let on_disk = World::load(path).unwrap();
    assert_eq!(
        &on_disk,
        world,
        "{} is not the generator's output: run the world tests with \
         QAVOID_REGENERATE_WORLDS=1 to rewrite it",
        path.display()
    );
}

#[test]
fn shipped_forest_and_corridor_are_the_generators_output() {
    // GIVEN the specs and seeds in this file WHEN generating THEN the shipped files match
    check_generated(
        &worlds_dir().join("forest.toml"),
        "# A dense random forest: World::forest with density 6 per 100 m2, radius 0.15-0.45 m,\n\
         # minimum surface gap 2.6 m, 5 m high, walled 40 x 40 m area, seed 7 (the spec is in\n\
         # sitl/tests/it/world.rs, which checks this file is exactly the generator's output).",
        &World::forest(&forest_spec(), FOREST_SEED),
    );
    check_generated(
        &worlds_dir().join("corridor.toml"),
        "# A walled corridor 40 m long and 8 m wide with pillars: World::corridor with density 4\n\
         # per 100 m2, radius 0.2-0.4 m, minimum gap 2.8 m, seed 3 (the spec is in\n\
         # sitl/tests/it/world.rs, which checks this file is exactly the generator's output).",
        &World::corridor(&corridor_spec(), CORRIDOR_SEED),
    );
}

#[test]
fn sample_start_is_clear_uniform_seeded_and_gives_up() {
    let w = World::load(&worlds_dir().join("paper.toml")).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let (mut sum_n, mut min_yaw, mut max_yaw) = (0.0, f64::MAX, f64::MIN);
    for _ in 0..2000 {
        // WHEN sampling starts with the paper's 1.2 m clearance
        let (p, yaw) = w
            .sample_start(&mut rng, 1.2)
            .expect("the paper world has room");
        // THEN each is in the spawn region at the altitude, clear of obstacles by > 1.2 m
        assert!(w.spawn.contains(p.x, p.y) && w.contains(&p));
        assert_eq!(p.z, -w.altitude_m);
        assert!(w.distance_to_obstacles(&p) > 1.2);
        assert!((-std::f64::consts::PI..std::f64::consts::PI).contains(&yaw));
        sum_n += p.x;
        min_yaw = min_yaw.min(yaw);
        max_yaw = max_yaw.max(yaw);
    }
    // AND they spread over the region and the headings over the circle
    assert!((sum_n / 2000.0).abs() < 0.5);
    assert!(min_yaw < -3.0 && max_yaw > 3.0);
    // AND the same seed gives the same starts
    let a = w.sample_start(&mut ChaCha8Rng::seed_from_u64(1), 1.2);
    assert_eq!(a, w.sample_start(&mut ChaCha8Rng::seed_from_u64(1), 1.2));
    // GIVEN a spawn region filled by an obstacle THEN sampling gives up with None
    let blocked = World::new(
        "blocked",
        2.0,
        area(10.0),
        area(1.0),
        vec![Obstacle::Cylinder {
            north_m: 0.0,
            east_m: 0.0,
            radius_m: 3.0,
            height_m: 4.0,
        }],
    );
    assert_eq!(blocked.sample_start(&mut rng, 1.2), None);
}

#[test]
fn paper_world_is_walled_crowded_in_the_middle_and_passable() {
    let w = World::load(&worlds_dir().join("paper-crowded.toml")).unwrap();
    // THEN: four boundary walls, obstacles taller than the flight altitude
    let walls = w
        .obstacles
        .iter()
        .filter(|o| matches!(o, Obstacle::Wall { .. }))
        .count();
    assert_eq!(walls, 4);
    assert!(w.obstacles.iter().all(|o| o.height_m() > w.altitude_m));
    // AND 10-30 obstacles inside, every gap between them > 2.4 m (twice the collision distance)
    let inner: Vec<World> = w
        .obstacles
        .iter()
        .filter(|o| !matches!(o, Obstacle::Wall { .. }))
        .map(|o| World::new("o", 2.0, w.bounds, w.spawn, vec![o.clone()]))
        .collect();
    assert!((10..=30).contains(&inner.len()), "{}", inner.len());
    // Gaps measured by sampling each obstacle's distance field at the other's surface points.
    let lidar = Lidar::new(LidarConfig {
        beams: 720,
        range_m: 30.0,
        ..Default::default()
    });
    let mut scan = Scan::default();
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let mut min_gap = f64::INFINITY;
    for (i, a) in inner.iter().enumerate() {
        // Points on obstacle i's surface: cast from its centre outwards (the sensor is inside,
        // so cast from far outside inwards instead: from 20 m away in each direction).
        let c = match &a.obstacles[0] {
            Obstacle::Cylinder {
                north_m, east_m, ..
            }
            | Obstacle::Box {
                north_m, east_m, ..
            } => Vec3::new(*north_m, *east_m, -2.0),
            Obstacle::Wall { .. } => unreachable!(),
        };
        for k in 0..72 {
            let th = k as f64 * 5f64.to_radians();
            let from = c + Vec3::new(th.cos(), th.sin(), 0.0) * 20.0;
            let yaw = (c - from).y.atan2((c - from).x);
            lidar.scan_into(a, &from, &quat_from_rpy(0.0, 0.0, yaw), &mut rng, &mut scan);
            let t = scan.beams[0].range_m.expect("aimed at the obstacle");
            let surf = from + (c - from).normalize() * t;
            for (j, b) in inner.iter().enumerate() {
                if i != j {
                    min_gap = min_gap.min(b.distance_to_obstacles(&surf));
                }
            }
        }
    }
    assert!(min_gap > 3.9, "narrowest gap {min_gap} m");
    // AND the middle is crowded: from most starts an obstacle is within 5.5 m (x1/x2 < 2) and
    // from many within 3 m (bin 0)
    let (mut near3, mut near55) = (0, 0);
    for _ in 0..1000 {
        let (p, _) = w.sample_start(&mut rng, 1.2).unwrap();
        let d = w.distance_to_obstacles(&p);
        near3 += usize::from(d < 3.0);
        near55 += usize::from(d < 5.5);
    }
    assert!(
        near55 > 950 && near3 > 400,
        "{near3} / {near55} of 1000 starts near obstacles"
    );
}

#[test]
fn paper_world_lets_almost_every_start_survive_ten_moves() {
    // GIVEN the paper world and the paper's actions (1 m, yaw 0 / +45 / -45 degrees)
    let w = World::load(&worlds_dir().join("paper-crowded.toml")).unwrap();
    let lidar = Lidar::new(LidarConfig::default());
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let mut scan = Scan::default();
    // Collision as in eq. 12: any lidar return closer than 1.2 m.
    let mut safe = |p: &Vec3, yaw: f64, rng: &mut ChaCha8Rng| {
        lidar.scan_into(&w, p, &quat_from_rpy(0.0, 0.0, yaw), rng, &mut scan);
        scan.beams
            .iter()
            .all(|b| b.range_m.is_none_or(|r| r >= 1.2))
    };
    // Depth-first: is there a 10-move sequence without collision?
    fn search(
        p: Vec3,
        yaw: f64,
        depth: u32,
        safe: &mut dyn FnMut(&Vec3, f64, &mut ChaCha8Rng) -> bool,
        rng: &mut ChaCha8Rng,
    ) -> bool {
        if depth == 0 {
            return true;
        }
        for turn in [0.0, 45f64.to_radians(), -45f64.to_radians()] {
            // left positive (SPEC): a left turn decreases the NED yaw
            let y = yaw - turn;
            let q = p + Vec3::new(y.cos(), y.sin(), 0.0);
            if safe(&q, y, rng) && search(q, y, depth - 1, safe, rng) {
                return true;
            }
        }
        false
    }
    let n = 300;
    let mut survivable = |clearance_m: f64, rng: &mut ChaCha8Rng| {
        let mut ok = 0;
        for _ in 0..n {
            let (p, yaw) = w.sample_start(rng, clearance_m).unwrap();
            let mut r2 = ChaCha8Rng::seed_from_u64(0);
            ok += usize::from(search(p, yaw, 10, &mut safe, &mut r2));
        }
        ok as f64 / n as f64
    };
    // THEN with the SPEC's 1.2 m start clearance >= 97% of starts have one (the rest start
    // facing an obstacle too close to turn away), and with 2.0 m clearance all but a few
    let at_1_2 = survivable(1.2, &mut rng);
    assert!(at_1_2 >= 0.97, "{at_1_2} of starts can survive 10 moves");
    let at_2_0 = survivable(2.0, &mut rng);
    assert!(
        at_2_0 >= 0.995,
        "{at_2_0} of starts (2 m clearance) can survive 10 moves"
    );
}

#[test]
fn paper_world_is_the_crowded_layout_scaled_by_1_6() {
    // GIVEN the two paper worlds
    let crowded = World::load(&worlds_dir().join("paper-crowded.toml")).unwrap();
    let paper = World::load(&worlds_dir().join("paper.toml")).unwrap();
    let s = 1.6;
    let close = |a: f64, b: f64| (a - b).abs() < 1e-9;
    // THEN bounds and spawn are scaled
    for (a, b) in [(crowded.bounds, paper.bounds), (crowded.spawn, paper.spawn)] {
        assert!(close(a.north_min_m * s, b.north_min_m) && close(a.east_max_m * s, b.east_max_m));
    }
    assert_eq!(crowded.altitude_m, paper.altitude_m);
    // AND every obstacle keeps its kind and size with its centre scaled (walls stay on the bounds)
    assert_eq!(crowded.obstacles.len(), paper.obstacles.len());
    for (a, b) in crowded.obstacles.iter().zip(&paper.obstacles) {
        match (a, b) {
            (
                Obstacle::Cylinder {
                    north_m: n1,
                    east_m: e1,
                    radius_m: r1,
                    height_m: h1,
                },
                Obstacle::Cylinder {
                    north_m: n2,
                    east_m: e2,
                    radius_m: r2,
                    height_m: h2,
                },
            ) => assert!(close(n1 * s, *n2) && close(e1 * s, *e2) && r1 == r2 && h1 == h2),
            (
                Obstacle::Box {
                    north_m: n1,
                    east_m: e1,
                    half_length_m: l1,
                    half_width_m: w1,
                    yaw_deg: y1,
                    height_m: h1,
                },
                Obstacle::Box {
                    north_m: n2,
                    east_m: e2,
                    half_length_m: l2,
                    half_width_m: w2,
                    yaw_deg: y2,
                    height_m: h2,
                },
            ) => assert!(
                close(n1 * s, *n2) && close(e1 * s, *e2) && (l1, w1, y1, h1) == (l2, w2, y2, h2)
            ),
            (
                Obstacle::Wall {
                    thickness_m: t1, ..
                },
                Obstacle::Wall {
                    thickness_m: t2,
                    from,
                    to,
                    ..
                },
            ) => {
                assert_eq!(t1, t2);
                for v in from.iter().chain(to) {
                    assert!(close(v.abs(), paper.bounds.north_max_m + t2 / 2.0), "{v}");
                }
            }
            _ => panic!("obstacle kinds differ: {a:?} vs {b:?}"),
        }
    }
}

#[test]
fn an_obstacle_with_a_field_of_another_type_or_without_one_it_needs_names_it() {
    // GIVEN a cylinder given a wall's `from`
    let e = load_text(&format!(
        "{GOOD_HEAD}[[obstacles]]\ntype = \"cylinder\"\nnorth_m = 1.0\neast_m = 1.0\nradius_m = 0.5\nheight_m = 4.0\nfrom = [0.0, 0.0]\n"
    ))
    .unwrap_err()
    .to_string();
    // THEN the error names the file, the field, the type and the fields it has
    assert!(
        e.contains("broken.toml") && e.contains("`from`") && e.contains("cylinder"),
        "{e}"
    );
    assert!(e.contains("radius_m"), "{e}");
    // GIVEN a wall without `to`
    let e = load_text(&format!(
        "{GOOD_HEAD}[[obstacles]]\ntype = \"wall\"\nfrom = [0.0, 0.0]\nthickness_m = 0.2\nheight_m = 4.0\n"
    ))
    .unwrap_err()
    .to_string();
    assert!(
        e.contains("missing field `to`") && e.contains("wall"),
        "{e}"
    );
    // GIVEN a mistyped radius THEN the error points at its own line
    let e = load_text(&format!(
        "{GOOD_HEAD}[[obstacles]]\ntype = \"cylinder\"\nnorth_m = 1.0\neast_m = 1.0\nradius_m = \"big\"\nheight_m = 4.0\n"
    ))
    .unwrap_err()
    .to_string();
    assert!(e.contains("radius_m = \"big\""), "{e}");
    // AND a box may leave out its yaw (0°)
    let w = load_text(&format!(
        "{GOOD_HEAD}[[obstacles]]\ntype = \"box\"\nnorth_m = 3.0\neast_m = 3.0\nhalf_length_m = 0.5\nhalf_width_m = 0.5\nheight_m = 4.0\n"
    ))
    .unwrap();
    assert!(matches!(w.obstacles[0], Obstacle::Box { yaw_deg, .. } if yaw_deg == 0.0));
}

#[test]
fn generator_specs_read_their_flat_toml_and_refuse_unknown_fields() {
    use qavoid_sitl::contract::config::parse_toml;
    // GIVEN the generator specs as flat TOML (the cylinder field's keys at the top level)
    let forest = r#"
        altitude_m = 2.0
        density_per_100m2 = 6.0
        radius_min_m = 0.15
        radius_max_m = 0.45
        min_gap_m = 2.6
        height_m = 5
        walls = true
        bounds = { north_min_m = -20.0, north_max_m = 20.0, east_min_m = -20.0, east_max_m = 20.0 }
        spawn = { north_min_m = -15.0, north_max_m = 15.0, east_min_m = -15.0, east_max_m = 15.0 }
    "#;
    let corridor = r#"
        length_m = 40.0
        width_m = 8.0
        altitude_m = 2.0
        density_per_100m2 = 4.0
        radius_min_m = 0.2
        radius_max_m = 0.4
        min_gap_m = 2.8
        height_m = 4.0
    "#;
    // WHEN parsed THEN they are the specs of the shipped worlds (an integer height included)
    let f: ForestSpec = parse_toml(forest, Path::new("forest-gen.toml")).unwrap();
    assert_eq!(f, forest_spec());
    let c: CorridorSpec = parse_toml(corridor, Path::new("corridor-gen.toml")).unwrap();
    assert_eq!(c, corridor_spec());
    // AND writing one back reads back the same
    let again: ForestSpec =
        parse_toml(&toml::to_string(&f).unwrap(), Path::new("again.toml")).unwrap();
    assert_eq!(again, f);
    // AND an unknown key or a missing one is refused, naming the file and the key
    let typo = forest.replace("min_gap_m", "min_gap");
    let e = parse_toml::<ForestSpec>(&typo, Path::new("typo.toml"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("typo.toml") && e.contains("min_gap"), "{e}");
    let extra = format!("{corridor}\nwalls = true\n");
    let e = parse_toml::<CorridorSpec>(&extra, Path::new("extra.toml"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("extra.toml") && e.contains("walls"), "{e}");
}

/// A wall's rectangle: its centre, yaw and half length give back the two end points, and each
/// corner lies half the thickness to the side of an end, for walls in every direction.
#[test]
fn a_wall_rect_spans_the_wall_and_its_thickness() {
    use qavoid_sitl::world::wall_rect;
    let mut rng = ChaCha8Rng::seed_from_u64(22);
    for _ in 0..200 {
        let from = [rng.random_range(-50.0..50.0), rng.random_range(-50.0..50.0)];
        let to = [rng.random_range(-50.0..50.0), rng.random_range(-50.0..50.0)];
        let thickness_m = rng.random_range(0.05..2.0);
        let w = wall_rect(from, to, thickness_m);
        let (s, c) = w.yaw_rad.sin_cos();
        for (end, sign) in [(from, -1.0), (to, 1.0)] {
            let back = [
                w.centre_ne_m[0] + sign * w.half_length_m * c,
                w.centre_ne_m[1] + sign * w.half_length_m * s,
            ];
            assert!((back[0] - end[0]).abs() < 1e-9 && (back[1] - end[1]).abs() < 1e-9);
        }
        assert_eq!(w.half_width_m, thickness_m / 2.0);
        for (k, end) in [from, to, to, from].iter().enumerate() {
            let q = w.corners_ne_m[k];
            let d = ((q[0] - end[0]).powi(2) + (q[1] - end[1]).powi(2)).sqrt();
            assert!(
                (d - w.half_width_m).abs() < 1e-9,
                "corner {k} is {d} m from its end"
            );
            // Square to the segment: the offset has no component along the wall.
            let along = (q[0] - end[0]) * c + (q[1] - end[1]) * s;
            assert!(along.abs() < 1e-9, "corner {k} is {along} m along the wall");
        }
    }
}
