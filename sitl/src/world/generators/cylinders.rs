//! Seeded world generators: a forest ([`ForestSpec`]) and a corridor ([`CorridorSpec`]), both
//! a field of vertical cylinders ([`CylinderField`]: one set of fields, one set of checks, one
//! placement) in an area. Same spec and seed, same world. Randomness comes from the seed only.

use std::path::Path;

use rand::{Rng, SeedableRng};

use super::common::mm;
use crate::contract::config::{Check, ConfigError};
use crate::world::map::World;
use crate::world::shapes::{check_rect, Obstacle, Rect, MAX_GENERATED_OBSTACLES};

/// A field of vertical cylinders ("trees", "pillars") with a minimum surface gap: what both
/// generators place. Its fields sit at the top level of a generator's file (serde `flatten`):
/// `altitude_m`, `density_per_100m2`, `radius_min_m`, `radius_max_m`, `min_gap_m`, `height_m`.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct CylinderField {
    /// Flight altitude, metres above the floor.
    pub altitude_m: f64,
    /// Cylinders per 100 square metres of the area (the count is rounded; fewer are placed when
    /// the minimum gap leaves no room).
    pub density_per_100m2: f64,
    /// Cylinder radius range, metres (uniform).
    pub radius_min_m: f64,
    pub radius_max_m: f64,
    /// Minimum free gap between any two cylinder surfaces (and between a cylinder and a wall),
    /// metres.
    pub min_gap_m: f64,
    /// Cylinder (and wall) height, metres (above the altitude for a level scan to see them).
    pub height_m: f64,
}

impl CylinderField {
    /// How many cylinders the density asks for over `area_m2` square metres.
    pub fn count(&self, area_m2: f64) -> usize {
        (self.density_per_100m2 * area_m2.max(0.0) / 100.0)
            .round()
            .max(0.0) as usize
    }

    /// Checks every field, then that `area_m2` at this density gives at most
    /// [`MAX_GENERATED_OBSTACLES`] cylinders (`what` names them in the error: "trees").
    pub fn validate(&self, c: &Check, area_m2: f64, what: &str) -> Result<(), ConfigError> {
        c.range("altitude_m", self.altitude_m, 0.1, 1000.0)?;
        c.range("density_per_100m2", self.density_per_100m2, 0.0, 1000.0)?;
        c.positive("radius_min_m", self.radius_min_m)?;
        // Its own bound first, so a huge minimum is named, not the maximum it exceeds.
        c.range("radius_min_m", self.radius_min_m, 0.0, 1000.0)?;
        c.range("radius_max_m", self.radius_max_m, self.radius_min_m, 1000.0)?;
        c.range("min_gap_m", self.min_gap_m, 0.0, 1000.0)?;
        c.positive("height_m", self.height_m)?;
        c.range("height_m", self.height_m, 0.0, 1e4)?;
        let n = self.count(area_m2);
        c.require(
            n <= MAX_GENERATED_OBSTACLES,
            "density_per_100m2",
            self.density_per_100m2,
            &format!("gives {n} {what}; at most {MAX_GENERATED_OBSTACLES} are generated"),
        )
    }
}

/// A seeded random forest: vertical cylinders ("trees") with a minimum surface gap, optionally
/// walled in. Same spec and seed, same world ([`World::forest`]).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ForestSpec {
    /// The flight area; trees stand inside it.
    pub bounds: Rect,
    /// Where episodes start (inside `bounds`).
    pub spawn: Rect,
    /// The trees (their density is per 100 square metres of `bounds`).
    #[serde(flatten)]
    pub field: CylinderField,
    /// Enclose `bounds` with [`Obstacle::boundary_walls`] (0.2 m thick, `height_m` high).
    pub walls: bool,
}

impl ForestSpec {
    /// Checks every field; `path` names the file in errors.
    pub fn validate(&self, path: &Path) -> Result<(), ConfigError> {
        let c = Check::new(path);
        check_rect(&c, "bounds", &self.bounds)?;
        check_rect(&c, "spawn", &self.spawn)?;
        self.field.validate(&c, self.bounds.area_m2(), "trees")
    }
}

/// A seeded corridor: a straight walled corridor along north from 0 to `length_m`, `width_m`
/// wide (east from -width/2 to +width/2), with pillars placed like a [`ForestSpec`] forest
/// inside it; episodes start in its first quarter ([`World::corridor`]).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CorridorSpec {
    pub length_m: f64,
    pub width_m: f64,
    /// The pillars (density per 100 square metres of corridor floor; walls and pillars are
    /// `height_m` high).
    #[serde(flatten)]
    pub field: CylinderField,
}

impl CorridorSpec {
    /// Checks every field; `path` names the file in errors.
    pub fn validate(&self, path: &Path) -> Result<(), ConfigError> {
        let c = Check::new(path);
        c.range("length_m", self.length_m, 4.0, 1e5)?;
        c.range("width_m", self.width_m, 2.0, 1e4)?;
        self.field
            .validate(&c, self.length_m * self.width_m, "pillars")
    }
}

/// Places up to `count` cylinders with centres in `area` (already inset for radius and walls),
/// uniform radii in [r_min, r_max], every surface gap >= `gap`. Rejection sampling with a
/// bucket grid: deterministic for a given rng state.
fn place_cylinders<R: Rng>(
    rng: &mut R,
    area: &Rect,
    count: usize,
    r_min: f64,
    r_max: f64,
    gap: f64,
    height_m: f64,
) -> Vec<Obstacle> {
    let mut out: Vec<Obstacle> = Vec::with_capacity(count);
    if count == 0 || !(area.north_min_m <= area.north_max_m && area.east_min_m <= area.east_max_m) {
        return out;
    }
    let cell = (2.0 * r_max + gap).max(1e-3);
    let nx = (((area.north_max_m - area.north_min_m) / cell).floor() as usize + 1).min(4096);
    let ny = (((area.east_max_m - area.east_min_m) / cell).floor() as usize + 1).min(4096);
    let mut buckets: Vec<Vec<(f64, f64, f64)>> = vec![Vec::new(); nx * ny];
    let cell_of = |n: f64, e: f64| {
        let i = (((n - area.north_min_m) / cell) as usize).min(nx - 1);
        let j = (((e - area.east_min_m) / cell) as usize).min(ny - 1);
        (i, j)
    };
    let max_tries = count.saturating_mul(60).max(1000);
    let mut tries = 0;
    while out.len() < count && tries < max_tries {
        tries += 1;
        let n = mm(area.north_min_m + (area.north_max_m - area.north_min_m) * rng.random::<f64>());
        let e = mm(area.east_min_m + (area.east_max_m - area.east_min_m) * rng.random::<f64>());
        let r = mm(r_min + (r_max - r_min) * rng.random::<f64>());
        let (i, j) = cell_of(n, e);
        let mut ok = true;
        'scan: for ii in i.saturating_sub(1)..=(i + 1).min(nx - 1) {
            for jj in j.saturating_sub(1)..=(j + 1).min(ny - 1) {
                for &(n2, e2, r2) in &buckets[ii * ny + jj] {
                    let d = ((n - n2).powi(2) + (e - e2).powi(2)).sqrt();
                    if d - r - r2 < gap {
                        ok = false;
                        break 'scan;
                    }
                }
            }
        }
        if ok {
            buckets[i * ny + j].push((n, e, r));
            out.push(Obstacle::Cylinder {
                north_m: n,
                east_m: e,
                radius_m: r,
                height_m,
            });
        }
    }
    out
}

impl World {
    /// A seeded random forest ([`ForestSpec`]); same spec and seed give the same world. The
    /// name is `forest-<seed>`. Trees may stand in `spawn` (as in the paper, starts are among
    /// the obstacles): [`World::sample_start`] keeps each start clear of them.
    pub fn forest(spec: &ForestSpec, seed: u64) -> World {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let f = &spec.field;
        let wall_margin = if spec.walls { f.min_gap_m } else { 0.0 };
        let area = spec.bounds.inset(f.radius_max_m + wall_margin);
        let count = f.count(spec.bounds.area_m2()).min(MAX_GENERATED_OBSTACLES);
        let mut obstacles = place_cylinders(
            &mut rng,
            &area,
            count,
            f.radius_min_m,
            f.radius_max_m,
            f.min_gap_m,
            f.height_m,
        );
        if spec.walls {
            obstacles.extend(Obstacle::boundary_walls(
                &spec.bounds,
                super::common::GENERATED_WALL_THICKNESS_M,
                f.height_m,
            ));
        }
        World::new(
            format!("forest-{seed}"),
            f.altitude_m,
            spec.bounds,
            spec.spawn,
            obstacles,
        )
    }

    /// A seeded corridor ([`CorridorSpec`]); same spec and seed give the same world. The name
    /// is `corridor-<seed>`.
    pub fn corridor(spec: &CorridorSpec, seed: u64) -> World {
        let w2 = spec.width_m / 2.0;
        let bounds = Rect {
            north_min_m: 0.0,
            north_max_m: spec.length_m,
            east_min_m: -w2,
            east_max_m: w2,
        };
        let spawn = Rect {
            north_min_m: 0.5,
            north_max_m: (spec.length_m / 4.0).max(1.0),
            east_min_m: -w2 + 0.5,
            east_max_m: w2 - 0.5,
        };
        let forest = ForestSpec {
            bounds,
            spawn,
            field: spec.field.clone(),
            walls: true,
        };
        let mut w = World::forest(&forest, seed);
        w.name = format!("corridor-{seed}");
        w
    }
}
