//! Clutter: pieces of every size from a pole to a car (0.1-3 m across: cylinders, yawed boxes
//! and random convex polygons), each keeping its own gap, so one world mixes wide passages with
//! narrow ones (down to 2.5 m: a gap that can just be flown, or not).

use std::path::Path;

use rand::{Rng, SeedableRng};

use super::common::{check_flight_layer, GENERATED_WALL_THICKNESS_M};
use super::place::{piece, uniform, PieceKind, Placed};
use crate::contract::config::{Check, ConfigError};
use crate::world::map::World;
use crate::world::shapes::{check_rect, Obstacle, Rect, MAX_GENERATED_OBSTACLES};

/// Candidates drawn per piece asked for, before the area is taken as full.
const TRIES_PER_PIECE: usize = 60;

/// `density_per_100m2` pieces per 100 m² of `bounds`, `size_min_m`-`size_max_m` across; a share
/// `box_fraction` are yawed boxes, `polygon_fraction` convex polygons of 5-8 corners, the rest
/// cylinders. Each piece draws its gap in `gap_min_m`-`gap_max_m`; two pieces keep the smaller
/// of their two gaps (so `gap_min_m` is the narrowest gap in the world). Walled (`walls`) or
/// open; starts anywhere at least 1 m inside `bounds`.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ClutterSpec {
    pub bounds: Rect,
    pub walls: bool,
    pub altitude_m: f64,
    pub height_m: f64,
    pub density_per_100m2: f64,
    pub size_min_m: f64,
    pub size_max_m: f64,
    pub box_fraction: f64,
    pub polygon_fraction: f64,
    pub gap_min_m: f64,
    pub gap_max_m: f64,
}

impl ClutterSpec {
    /// Checks every field; `f` names a field where it sits in the file.
    pub fn validate(&self, path: &Path, f: &dyn Fn(&str) -> String) -> Result<(), ConfigError> {
        let c = Check::new(path);
        check_rect(&c, &f("bounds"), &self.bounds)?;
        check_flight_layer(&c, f, self.altitude_m, self.height_m)?;
        c.range(&f("density_per_100m2"), self.density_per_100m2, 0.0, 1000.0)?;
        c.range(&f("size_min_m"), self.size_min_m, 0.02, 100.0)?;
        c.range(&f("size_max_m"), self.size_max_m, self.size_min_m, 100.0)?;
        c.range(&f("box_fraction"), self.box_fraction, 0.0, 1.0)?;
        c.range(
            &f("polygon_fraction"),
            self.polygon_fraction,
            0.0,
            1.0 - self.box_fraction,
        )?;
        c.range(&f("gap_min_m"), self.gap_min_m, 0.0, 1000.0)?;
        c.range(&f("gap_max_m"), self.gap_max_m, self.gap_min_m, 1000.0)?;
        let n = self.density_per_100m2 * self.bounds.area_m2() / 100.0;
        c.require(
            n <= MAX_GENERATED_OBSTACLES as f64,
            &f("density_per_100m2"),
            self.density_per_100m2,
            &format!("gives {n:.0} obstacles; at most {MAX_GENERATED_OBSTACLES}"),
        )
    }
}

/// What [`scatter`] places: `count` pieces (fewer when the area fills up) with centres in
/// `area` (each piece wholly inside it), the shapes and sizes as a [`ClutterSpec`] says.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Scatter {
    pub area: Rect,
    pub count: usize,
    pub size_m: [f64; 2],
    pub box_fraction: f64,
    pub polygon_fraction: f64,
    pub gap_m: [f64; 2],
    pub height_m: f64,
}

/// What the structured generators (walls, rooms) scatter between the structure they built:
/// free-standing cylinders and boxes, no polygons, one gap.
pub(crate) struct FreeStanding {
    pub count: usize,
    pub size_m: [f64; 2],
    pub box_fraction: f64,
    pub gap_m: f64,
    pub height_m: f64,
}

/// Scatters `free` over `bounds` among what is `placed`, and closes the world: `name` at
/// `altitude_m`, walled by `bounds`, spawning 1 m inside them.
pub(crate) fn free_standing_world<R: Rng>(
    rng: &mut R,
    mut placed: Placed,
    free: FreeStanding,
    (name, altitude_m, bounds): (String, f64, Rect),
) -> World {
    scatter(
        rng,
        &mut placed,
        &Scatter {
            area: bounds,
            count: free.count,
            size_m: free.size_m,
            box_fraction: free.box_fraction,
            polygon_fraction: 0.0,
            gap_m: [free.gap_m, free.gap_m],
            height_m: free.height_m,
        },
    );
    World::new(
        name,
        altitude_m,
        bounds,
        bounds.inset(1.0),
        placed.into_obstacles(),
    )
}

/// Places free pieces by rejection sampling, each keeping its gap from everything placed
/// (the shared rule of [`Placed::fits`]).
pub(crate) fn scatter<R: Rng>(rng: &mut R, placed: &mut Placed, s: &Scatter) {
    let a = s.area;
    if !(a.north_min_m < a.north_max_m && a.east_min_m < a.east_max_m) {
        return;
    }
    let mut done = 0;
    let max_tries = s.count.saturating_mul(TRIES_PER_PIECE);
    let mut tries = 0;
    while done < s.count && tries < max_tries {
        tries += 1;
        let n = uniform(rng, a.north_min_m, a.north_max_m);
        let e = uniform(rng, a.east_min_m, a.east_max_m);
        let size = uniform(rng, s.size_m[0], s.size_m[1]);
        let gap = uniform(rng, s.gap_m[0], s.gap_m[1]);
        let u = rng.random::<f64>();
        let kind = if u < s.box_fraction {
            PieceKind::Box
        } else if u < s.box_fraction + s.polygon_fraction {
            PieceKind::Polygon
        } else {
            PieceKind::Cylinder
        };
        let (pieces, r) = piece(rng, kind, n, e, size, None, s.height_m);
        if a.inset(r).contains(n, e) && placed.fits(n, e, r, gap, None) {
            for p in pieces {
                placed.push(p, gap);
            }
            done += 1;
        }
    }
}

impl World {
    /// A seeded clutter world ([`ClutterSpec`]), named `clutter-<seed>`.
    pub fn clutter(s: &ClutterSpec, seed: u64) -> World {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let mut placed = Placed::default();
        if s.walls {
            for w in Obstacle::boundary_walls(&s.bounds, GENERATED_WALL_THICKNESS_M, s.height_m) {
                placed.push(w, s.gap_max_m);
            }
        }
        let count = (s.density_per_100m2 * s.bounds.area_m2() / 100.0).round() as usize;
        scatter(
            &mut rng,
            &mut placed,
            &Scatter {
                area: s.bounds,
                count: count.min(MAX_GENERATED_OBSTACLES),
                size_m: [s.size_min_m, s.size_max_m],
                box_fraction: s.box_fraction,
                polygon_fraction: s.polygon_fraction,
                gap_m: [s.gap_min_m, s.gap_max_m],
                height_m: s.height_m,
            },
        );
        World::new(
            format!("clutter-{seed}"),
            s.altitude_m,
            s.bounds,
            s.bounds.inset(1.0),
            placed.into_obstacles(),
        )
    }
}
