//! Every generator family of the broad training config (`configs/broad.toml`): valid worlds,
//! the same seed the same world, starts that can be found, and the gaps each spec promises,
//! measured on the built geometry (sampled surfaces), not on the generator's own bookkeeping.

use std::path::{Path, PathBuf};

use qavoid_sitl::contract::geometry::Vec3;
use qavoid_sitl::world::{Generator, Obstacle, World};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

fn broad_path() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs/broad.toml")
}

#[derive(serde::Deserialize)]
struct Entry {
    family: String,
    seeds: [u64; 2],
    generator: Generator,
}

#[derive(serde::Deserialize)]
struct Broad {
    worlds: Vec<Entry>,
}

fn families() -> Vec<Entry> {
    let text = std::fs::read_to_string(broad_path()).unwrap();
    let b: Broad = toml::from_str(&text).unwrap_or_else(|e| panic!("{e}"));
    for e in &b.worlds {
        e.generator
            .validate(&broad_path(), &e.family)
            .unwrap_or_else(|err| panic!("{}: {err}", e.family));
    }
    b.worlds
}

/// The spec a seed's world was built from (a `vary` draws its own per seed).
fn drawn(g: &Generator, seed: u64) -> Generator {
    match g {
        Generator::Vary(v) => v.draw(seed),
        other => other.clone(),
    }
}

/// Points on an obstacle's outline, about every 2 cm, and the radius of a circle about
/// `centre` holding it.
fn outline(o: &Obstacle) -> (Vec<[f64; 2]>, [f64; 2], f64) {
    let ring = |c: [f64; 2], r: f64, n: usize| -> Vec<[f64; 2]> {
        (0..n)
            .map(|i| {
                let a = std::f64::consts::TAU * i as f64 / n as f64;
                [c[0] + r * a.cos(), c[1] + r * a.sin()]
            })
            .collect()
    };
    match *o {
        Obstacle::Cylinder {
            north_m,
            east_m,
            radius_m,
            ..
        } => {
            let n = (std::f64::consts::TAU * radius_m / 0.02).ceil().max(16.0) as usize;
            (
                ring([north_m, east_m], radius_m, n),
                [north_m, east_m],
                radius_m,
            )
        }
        Obstacle::Box {
            north_m,
            east_m,
            half_length_m: hl,
            half_width_m: hw,
            yaw_deg,
            ..
        } => {
            let (s, c) = yaw_deg.to_radians().sin_cos();
            let mut pts = Vec::new();
            let edge = |x0: f64, y0: f64, x1: f64, y1: f64, pts: &mut Vec<[f64; 2]>| {
                let n = ((x1 - x0).hypot(y1 - y0) / 0.02).ceil().max(1.0) as usize;
                for i in 0..=n {
                    let t = i as f64 / n as f64;
                    let (x, y) = (x0 + t * (x1 - x0), y0 + t * (y1 - y0));
                    pts.push([north_m + c * x - s * y, east_m + s * x + c * y]);
                }
            };
            edge(-hl, -hw, hl, -hw, &mut pts);
            edge(hl, -hw, hl, hw, &mut pts);
            edge(hl, hw, -hl, hw, &mut pts);
            edge(-hl, hw, -hl, -hw, &mut pts);
            (pts, [north_m, east_m], hl.hypot(hw))
        }
        Obstacle::Wall {
            from,
            to,
            thickness_m,
            ..
        } => {
            let r = thickness_m / 2.0;
            let len = (to[0] - from[0]).hypot(to[1] - from[1]);
            let n = (len / 0.02).ceil().max(1.0) as usize;
            let mut pts = Vec::new();
            for i in 0..=n {
                let t = i as f64 / n as f64;
                let p = [
                    from[0] + t * (to[0] - from[0]),
                    from[1] + t * (to[1] - from[1]),
                ];
                pts.extend(ring(p, r, 8));
            }
            let c = [(from[0] + to[0]) / 2.0, (from[1] + to[1]) / 2.0];
            (pts, c, len / 2.0 + r)
        }
    }
}

/// The free gap between two obstacles' surfaces (<= 0 when they touch or overlap), from
/// `a`'s sampled outline; `None` when their bounding circles are more than `within_m` apart.
fn gap(a: &Obstacle, b: &Obstacle, within_m: f64) -> Option<f64> {
    let (pts, ca, ra) = outline(a);
    let (_, cb, rb) = outline(b);
    if (ca[0] - cb[0]).hypot(ca[1] - cb[1]) - ra - rb > within_m {
        return None;
    }
    let w = World::new(
        "pair",
        2.0,
        qavoid_sitl::world::Rect {
            north_min_m: -1e4,
            north_max_m: 1e4,
            east_min_m: -1e4,
            east_max_m: 1e4,
        },
        qavoid_sitl::world::Rect {
            north_min_m: 0.0,
            north_max_m: 1.0,
            east_min_m: 0.0,
            east_max_m: 1.0,
        },
        vec![b.clone()],
    );
    let inside = pts
        .iter()
        .any(|p| w.distance_to_obstacles(&Vec3::new(p[0], p[1], -1.0)) <= 0.0);
    Some(if inside {
        0.0
    } else {
        pts.iter()
            .map(|p| w.distance_to_obstacles(&Vec3::new(p[0], p[1], -1.0)))
            .fold(f64::INFINITY, f64::min)
    })
}

/// A generated wall of a room, a boundary or an L (not a polygon's thin outline edge).
fn is_structure(o: &Obstacle) -> bool {
    matches!(o, Obstacle::Wall { thickness_m, .. } if *thickness_m > 0.15)
}

fn is_outline_edge(o: &Obstacle) -> bool {
    matches!(o, Obstacle::Wall { thickness_m, .. } if *thickness_m <= 0.15)
}

/// The piece each obstacle belongs to: a polygon is its outline edges (in a row) and the
/// cylinder filling it (right after them); anything else is its own piece.
fn pieces(obs: &[Obstacle]) -> Vec<usize> {
    let mut out = Vec::with_capacity(obs.len());
    for i in 0..obs.len() {
        let prev_edge = i > 0 && is_outline_edge(&obs[i - 1]);
        out.push(if prev_edge { out[i - 1] } else { i });
    }
    out
}

/// What a drawn spec promises: the narrowest gap between two pieces, between a piece and a
/// wall, and the slot range of a piece placed beside a wall on purpose.
fn promised(g: &Generator) -> (f64, f64, Option<[f64; 2]>) {
    match g {
        Generator::Forest(s) => (s.field.min_gap_m, s.field.min_gap_m, None),
        Generator::Corridor(s) => (s.field.min_gap_m, s.field.min_gap_m, None),
        Generator::Field(s) => (s.min_gap_m, s.min_gap_m, None),
        // neighbours in a row or column: centres at least spacing - 2 jitter apart
        Generator::Orchard(s) => (
            s.spacing_m - 2.0 * s.radius_m - 2.0 * s.jitter_m,
            s.margin_m - s.radius_m - s.jitter_m,
            None,
        ),
        Generator::Walls(s) => (s.min_gap_m, s.min_gap_m, Some([s.slot_min_m, s.slot_max_m])),
        Generator::Rooms(s) => (s.min_gap_m, s.min_gap_m, Some([s.slot_min_m, s.slot_max_m])),
        Generator::Clutter(s) => (s.gap_min_m, s.gap_min_m, None),
        Generator::Vary(_) => unreachable!("drawn"),
    }
}

#[test]
fn every_family_gives_valid_seeded_worlds_with_starts() {
    let fams = families();
    assert_eq!(fams.len(), 8);
    for e in &fams {
        for seed in e.seeds[0]..e.seeds[0] + 4 {
            let w = e.generator.build(seed);
            w.validate(Path::new(&e.family))
                .unwrap_or_else(|err| panic!("{} {seed}: {err}", e.family));
            assert_eq!(w, e.generator.build(seed), "{} {seed}", e.family);
            assert_ne!(w.obstacles, e.generator.build(seed + 1).obstacles);
            let pieces = w.obstacles.iter().filter(|o| !is_structure(o)).count();
            assert!(pieces >= 5, "{} {seed}: {pieces} pieces", e.family);
            // a start with the collision distance's clearance exists in the spawn region
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            let (p, _) = w
                .sample_start(&mut rng, 1.2)
                .unwrap_or_else(|| panic!("{} {seed}: no start", e.family));
            assert!(w.spawn.contains(p.x, p.y) && w.distance_to_obstacles(&p) > 1.2);
        }
    }
}

#[test]
fn every_family_keeps_the_gaps_it_promises_and_its_slots() {
    for e in families() {
        let mut slots = 0;
        for seed in e.seeds[0]..e.seeds[0] + 2 {
            let spec = drawn(&e.generator, seed);
            let (min_gap, wall_gap, slot) = promised(&spec);
            let w = e.generator.build(seed);
            let obs = &w.obstacles;
            let piece = pieces(obs);
            for (i, a) in obs.iter().enumerate() {
                if is_structure(a) {
                    continue;
                }
                for (j, b) in obs.iter().enumerate() {
                    if piece[i] == piece[j] || (!is_structure(b) && j < i) {
                        continue;
                    }
                    let Some(g) = gap(a, b, min_gap + 0.1) else {
                        continue;
                    };
                    // a piece beside a wall leaves a slot
                    let in_slot = is_structure(b)
                        && slot.is_some_and(|[lo, hi]| g >= lo - 0.03 && g <= hi + 0.03);
                    slots += in_slot as usize;
                    let want = if is_structure(b) { wall_gap } else { min_gap };
                    assert!(
                        in_slot || g >= want - 0.03,
                        "{} seed {seed}: obstacles {i} and {j} are {g:.3} m apart (< {want})",
                        e.family
                    );
                }
            }
        }
        if matches!(e.family.as_str(), "walls" | "rooms") {
            assert!(slots > 5, "{}: only {slots} slots", e.family);
        }
    }
}

/// Free cells (0.5 m) where the vehicle keeps more than the collision distance, and how
/// many of them the largest 4-connected region holds.
fn free_regions(w: &World) -> (usize, usize) {
    let b = w.bounds;
    let (nx, ny) = (
        ((b.north_max_m - b.north_min_m) / 0.5) as usize,
        ((b.east_max_m - b.east_min_m) / 0.5) as usize,
    );
    let free: Vec<bool> = (0..nx * ny)
        .map(|k| {
            let p = Vec3::new(
                b.north_min_m + 0.25 + 0.5 * (k / ny) as f64,
                b.east_min_m + 0.25 + 0.5 * (k % ny) as f64,
                -w.altitude_m,
            );
            w.distance_to_obstacles(&p) > 1.25
        })
        .collect();
    let mut seen = vec![false; free.len()];
    let (mut total, mut best) = (0, 0);
    for s in 0..free.len() {
        if !free[s] || seen[s] {
            continue;
        }
        let (mut stack, mut size) = (vec![s], 0);
        seen[s] = true;
        while let Some(k) = stack.pop() {
            size += 1;
            let (i, j) = (k / ny, k % ny);
            let near = [
                (i.wrapping_sub(1), j),
                (i + 1, j),
                (i, j.wrapping_sub(1)),
                (i, j + 1),
            ];
            for (a, c) in near {
                if a < nx && c < ny && free[a * ny + c] && !seen[a * ny + c] {
                    seen[a * ny + c] = true;
                    stack.push(a * ny + c);
                }
            }
        }
        total += size;
        best = best.max(size);
    }
    (total, best)
}

#[test]
fn rooms_walls_and_clutter_leave_one_flyable_space() {
    for e in families() {
        if !matches!(e.family.as_str(), "rooms" | "walls" | "clutter") {
            continue;
        }
        for seed in e.seeds[0]..e.seeds[0] + 3 {
            let w = e.generator.build(seed);
            let (total, best) = free_regions(&w);
            assert!(
                best as f64 >= 0.95 * total as f64,
                "{} seed {seed}: the largest flyable region is {best} of {total} cells",
                e.family
            );
        }
    }
}

#[test]
fn vary_draws_every_range_per_seed_and_refuses_bad_ranges() {
    let fams = families();
    let rooms = fams.iter().find(|e| e.family == "rooms").unwrap();
    let Generator::Vary(v) = &rooms.generator else {
        panic!("rooms varies")
    };
    let draws: Vec<Generator> = (1..=20).map(|s| v.draw(s)).collect();
    let doors: Vec<f64> = draws
        .iter()
        .map(|g| match g {
            Generator::Rooms(r) => r.door_m,
            _ => panic!("a rooms spec"),
        })
        .collect();
    let r = v.ranges["door_m"];
    assert!(doors.iter().all(|d| (r[0]..=r[1]).contains(d)), "{doors:?}");
    assert!(doors.iter().any(|d| *d != doors[0]), "{doors:?}");
    assert_eq!(v.draw(3), v.draw(3));
    // a path that is not a number of the spec, and a range whose corner breaks the spec
    let p = broad_path();
    let mut bad = v.clone();
    bad.ranges = [("no_such_m".to_string(), [1.0, 2.0])].into();
    let e = bad.validate(&p, "rooms").unwrap_err().to_string();
    assert!(e.contains("no_such_m"), "{e}");
    let mut bad = v.clone();
    bad.ranges = [("slot_max_m".to_string(), [-1.0, 1.0])].into();
    let e = bad.validate(&p, "rooms").unwrap_err().to_string();
    assert!(e.contains("slot_max_m"), "{e}");
}
