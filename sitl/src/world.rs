//! The static obstacle world: a bounded flight area, a spawn region, a flight altitude and
//! obstacles that are vertical extrusions standing on the floor (cylinders, yawed boxes, walls).
//!
//! Coordinates are local NED: `north_m`, `east_m`; heights are metres above the floor (z = 0).
//!
//! What lives here: the world file (serde), its validation, seeded generators ([`ForestSpec`],
//! [`CorridorSpec`]), start sampling for the trainer, contact (the crash ground truth) and a
//! spatial index ([`WorldIndex`]) that the lidar and the contact test share so that their cost
//! grows slowly with the obstacle count. The parry3d shapes of the world
//! ([`World::parry_compound`]) are the reference that the analytic fast paths are tested against.
//! No I/O except [`World::load`]; randomness is always an argument.

use std::path::Path;
use std::sync::{Arc, OnceLock};

use parry3d::math::{Isometry, Point, Vector};
use parry3d::shape::{Compound, SharedShape};
use rand::{Rng, SeedableRng};

use crate::contract::config::{Check, ConfigError};
use crate::contract::geometry::Vec3;

/// A rectangle in the horizontal plane, metres.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Rect {
    pub north_min_m: f64,
    pub north_max_m: f64,
    pub east_min_m: f64,
    pub east_max_m: f64,
}

impl Rect {
    /// Is the point inside or on the edge?
    pub fn contains(&self, north_m: f64, east_m: f64) -> bool {
        north_m >= self.north_min_m
            && north_m <= self.north_max_m
            && east_m >= self.east_min_m
            && east_m <= self.east_max_m
    }

    /// Area, square metres.
    pub fn area_m2(&self) -> f64 {
        (self.north_max_m - self.north_min_m) * (self.east_max_m - self.east_min_m)
    }

    /// The rectangle shrunk by `margin_m` on every side (it may become empty: min > max).
    pub fn inset(&self, margin_m: f64) -> Rect {
        Rect {
            north_min_m: self.north_min_m + margin_m,
            north_max_m: self.north_max_m - margin_m,
            east_min_m: self.east_min_m + margin_m,
            east_max_m: self.east_max_m - margin_m,
        }
    }

    /// Is `other` entirely inside this rectangle?
    pub fn contains_rect(&self, other: &Rect) -> bool {
        self.contains(other.north_min_m, other.east_min_m)
            && self.contains(other.north_max_m, other.east_max_m)
    }
}

/// One obstacle. All stand on the floor and rise to `height_m`.
///
/// Read through [`ObstacleFile`] so that an error names the field (an internally tagged enum
/// buffers its table, and serde's error would then only point at `[[obstacles]]`).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(
    tag = "type",
    rename_all = "snake_case",
    deny_unknown_fields,
    try_from = "ObstacleFile"
)]
pub enum Obstacle {
    /// A vertical cylinder (a tree, a pole).
    Cylinder {
        north_m: f64,
        east_m: f64,
        radius_m: f64,
        height_m: f64,
    },
    /// A box, yawed about the vertical (yaw in degrees, NED: clockwise from north).
    Box {
        north_m: f64,
        east_m: f64,
        half_length_m: f64,
        half_width_m: f64,
        #[serde(default)]
        yaw_deg: f64,
        height_m: f64,
    },
    /// A wall: a thick segment from `from` to `to` (each `[north_m, east_m]`). Its footprint is
    /// every point within `thickness_m / 2` of the segment (a stadium: rounded ends), so walls
    /// that share an end point close the corner without a gap.
    Wall {
        from: [f64; 2],
        to: [f64; 2],
        thickness_m: f64,
        height_m: f64,
    },
}

/// The `type` of an obstacle in a world file.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
enum ObstacleKind {
    Cylinder,
    Box,
    Wall,
}

/// An obstacle as written in a file: every field optional, so that a mistyped value is
/// reported on its own line, and the fields a `type` needs are checked by name when the
/// [`Obstacle`] is built from it.
#[derive(Debug, Clone, serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct ObstacleFile {
    #[serde(rename = "type")]
    kind: ObstacleKind,
    north_m: Option<f64>,
    east_m: Option<f64>,
    radius_m: Option<f64>,
    half_length_m: Option<f64>,
    half_width_m: Option<f64>,
    yaw_deg: Option<f64>,
    from: Option<[f64; 2]>,
    to: Option<[f64; 2]>,
    thickness_m: Option<f64>,
    height_m: Option<f64>,
}

impl TryFrom<ObstacleFile> for Obstacle {
    type Error = String;

    fn try_from(f: ObstacleFile) -> Result<Obstacle, String> {
        let (name, fields): (&str, &[&str]) = match f.kind {
            ObstacleKind::Cylinder => ("cylinder", &["north_m", "east_m", "radius_m", "height_m"]),
            ObstacleKind::Box => (
                "box",
                &[
                    "north_m",
                    "east_m",
                    "half_length_m",
                    "half_width_m",
                    "yaw_deg",
                    "height_m",
                ],
            ),
            ObstacleKind::Wall => ("wall", &["from", "to", "thickness_m", "height_m"]),
        };
        let given = [
            ("north_m", f.north_m.is_some()),
            ("east_m", f.east_m.is_some()),
            ("radius_m", f.radius_m.is_some()),
            ("half_length_m", f.half_length_m.is_some()),
            ("half_width_m", f.half_width_m.is_some()),
            ("yaw_deg", f.yaw_deg.is_some()),
            ("from", f.from.is_some()),
            ("to", f.to.is_some()),
            ("thickness_m", f.thickness_m.is_some()),
            ("height_m", f.height_m.is_some()),
        ];
        if let Some((extra, _)) = given.iter().find(|(k, g)| *g && !fields.contains(k)) {
            return Err(format!(
                "unknown field `{extra}` for a {name} obstacle; its fields are {}",
                fields.join(", ")
            ));
        }
        fn need<T>(v: Option<T>, field: &str, name: &str) -> Result<T, String> {
            v.ok_or_else(|| format!("missing field `{field}`: a {name} obstacle needs it"))
        }
        Ok(match f.kind {
            ObstacleKind::Cylinder => Obstacle::Cylinder {
                north_m: need(f.north_m, "north_m", name)?,
                east_m: need(f.east_m, "east_m", name)?,
                radius_m: need(f.radius_m, "radius_m", name)?,
                height_m: need(f.height_m, "height_m", name)?,
            },
            ObstacleKind::Box => Obstacle::Box {
                north_m: need(f.north_m, "north_m", name)?,
                east_m: need(f.east_m, "east_m", name)?,
                half_length_m: need(f.half_length_m, "half_length_m", name)?,
                half_width_m: need(f.half_width_m, "half_width_m", name)?,
                yaw_deg: f.yaw_deg.unwrap_or(0.0),
                height_m: need(f.height_m, "height_m", name)?,
            },
            ObstacleKind::Wall => Obstacle::Wall {
                from: need(f.from, "from", name)?,
                to: need(f.to, "to", name)?,
                thickness_m: need(f.thickness_m, "thickness_m", name)?,
                height_m: need(f.height_m, "height_m", name)?,
            },
        })
    }
}

impl Obstacle {
    /// Four walls enclosing `bounds`: their inner faces lie on the rectangle's edges (the
    /// flight area stays the whole of `bounds`), and their rounded ends close the corners.
    pub fn boundary_walls(bounds: &Rect, thickness_m: f64, height_m: f64) -> Vec<Obstacle> {
        let h = thickness_m / 2.0;
        let (n0, n1) = (bounds.north_min_m - h, bounds.north_max_m + h);
        let (e0, e1) = (bounds.east_min_m - h, bounds.east_max_m + h);
        let corners = [[n0, e0], [n0, e1], [n1, e1], [n1, e0]];
        (0..4)
            .map(|k| Obstacle::Wall {
                from: corners[k],
                to: corners[(k + 1) % 4],
                thickness_m,
                height_m,
            })
            .collect()
    }

    /// Height of the obstacle's top above the floor, metres.
    pub fn height_m(&self) -> f64 {
        match self {
            Obstacle::Cylinder { height_m, .. }
            | Obstacle::Box { height_m, .. }
            | Obstacle::Wall { height_m, .. } => *height_m,
        }
    }
}

/// The world file (`configs/worlds/*.toml`).
///
/// Build one with [`World::load`], [`World::new`] or a generator ([`World::forest`],
/// [`World::corridor`]). A spatial index is built on first use and cached inside (never
/// serialised); if you edit `obstacles` afterwards, call [`World::invalidate_index`] (a changed
/// obstacle *count* is detected on its own and answered correctly, only more slowly).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct World {
    /// A short name, recorded in Q-table files and logs.
    pub name: String,
    /// The scenario's flight altitude, metres above the floor.
    pub altitude_m: f64,
    /// The flight area.
    pub bounds: Rect,
    /// Where episodes start.
    pub spawn: Rect,
    /// The obstacles (boundary walls included, if the world has them).
    #[serde(default)]
    pub obstacles: Vec<Obstacle>,
    /// Lazily built spatial index (not part of the file; equal for every world).
    #[serde(skip)]
    index: IndexCache,
}

/// The cached index: cloning shares it, comparing ignores it (it is a function of the
/// obstacles, which are compared).
#[derive(Default)]
struct IndexCache(OnceLock<Arc<WorldIndex>>);

impl Clone for IndexCache {
    fn clone(&self) -> Self {
        let c = OnceLock::new();
        if let Some(i) = self.0.get() {
            let _ = c.set(i.clone());
        }
        IndexCache(c)
    }
}

impl PartialEq for IndexCache {
    fn eq(&self, _: &Self) -> bool {
        true
    }
}

impl std::fmt::Debug for IndexCache {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(if self.0.get().is_some() {
            "IndexCache(built)"
        } else {
            "IndexCache(empty)"
        })
    }
}

/// How many random positions [`World::sample_start`] tries before it gives up.
pub const SAMPLE_START_MAX_TRIES: usize = 10_000;

impl World {
    /// A world from its parts (not validated: call [`World::validate`] for untrusted values).
    pub fn new(
        name: impl Into<String>,
        altitude_m: f64,
        bounds: Rect,
        spawn: Rect,
        obstacles: Vec<Obstacle>,
    ) -> World {
        World {
            name: name.into(),
            altitude_m,
            bounds,
            spawn,
            obstacles,
            index: IndexCache::default(),
        }
    }

    /// Loads and validates a world file.
    pub fn load(path: &Path) -> Result<World, ConfigError> {
        let w: World = crate::contract::config::load_toml(path)?;
        w.validate(path)?;
        Ok(w)
    }

    /// The world as TOML text (round-trips through [`World::load`]).
    pub fn to_toml(&self) -> String {
        toml::to_string(self).expect("a World always serialises: plain numbers and strings")
    }

    /// Checks every field; `path` names the file in errors.
    pub fn validate(&self, path: &Path) -> Result<(), ConfigError> {
        let c = Check::new(path);
        c.range("altitude_m", self.altitude_m, 0.1, 1000.0)?;
        check_rect(&c, "bounds", &self.bounds)?;
        check_rect(&c, "spawn", &self.spawn)?;
        c.require(
            self.bounds.contains_rect(&self.spawn),
            "spawn",
            format!("{:?}", self.spawn),
            "must lie inside `bounds`",
        )?;
        c.int_range(
            "obstacles",
            self.obstacles.len() as u64,
            0,
            MAX_GENERATED_OBSTACLES as u64,
        )?;
        for (i, o) in self.obstacles.iter().enumerate() {
            let f = |s: &str| format!("obstacles[{i}].{s}");
            match o {
                Obstacle::Cylinder {
                    north_m,
                    east_m,
                    radius_m,
                    height_m,
                } => {
                    c.range(&f("north_m"), *north_m, -MAX_COORD_M, MAX_COORD_M)?;
                    c.range(&f("east_m"), *east_m, -MAX_COORD_M, MAX_COORD_M)?;
                    c.positive_max(&f("radius_m"), *radius_m, MAX_COORD_M)?;
                    c.positive_max(&f("height_m"), *height_m, MAX_HEIGHT_M)?;
                }
                Obstacle::Box {
                    north_m,
                    east_m,
                    half_length_m,
                    half_width_m,
                    yaw_deg,
                    height_m,
                } => {
                    c.range(&f("north_m"), *north_m, -MAX_COORD_M, MAX_COORD_M)?;
                    c.range(&f("east_m"), *east_m, -MAX_COORD_M, MAX_COORD_M)?;
                    c.positive_max(&f("half_length_m"), *half_length_m, MAX_COORD_M)?;
                    c.positive_max(&f("half_width_m"), *half_width_m, MAX_COORD_M)?;
                    c.range(&f("yaw_deg"), *yaw_deg, -360.0, 360.0)?;
                    c.positive_max(&f("height_m"), *height_m, MAX_HEIGHT_M)?;
                }
                Obstacle::Wall {
                    from,
                    to,
                    thickness_m,
                    height_m,
                } => {
                    for (k, v) in from.iter().chain(to.iter()).enumerate() {
                        c.range(
                            &f(if k < 2 { "from" } else { "to" }),
                            *v,
                            -MAX_COORD_M,
                            MAX_COORD_M,
                        )?;
                    }
                    c.require(
                        from != to,
                        &f("to"),
                        format!("{to:?}"),
                        "must differ from `from`",
                    )?;
                    c.positive_max(&f("thickness_m"), *thickness_m, MAX_COORD_M)?;
                    c.positive_max(&f("height_m"), *height_m, MAX_HEIGHT_M)?;
                }
            }
        }
        Ok(())
    }

    /// Drops the cached spatial index (call after editing `obstacles` in place).
    pub fn invalidate_index(&mut self) {
        self.index = IndexCache::default();
    }

    /// The spatial index over the obstacles, built once and cached. If the obstacle count
    /// changed since it was built (someone pushed obstacles), a fresh, uncached index is
    /// returned so that answers stay right.
    pub fn index(&self) -> Arc<WorldIndex> {
        let cached = self
            .index
            .0
            .get_or_init(|| Arc::new(WorldIndex::build(&self.obstacles)));
        if cached.n_obstacles == self.obstacles.len() {
            cached.clone()
        } else {
            Arc::new(WorldIndex::build(&self.obstacles))
        }
    }

    /// Runs `f` on the index without touching its reference count (scans from many threads
    /// sharing one world would otherwise contend on it).
    pub(crate) fn with_index<T>(&self, f: impl FnOnce(&WorldIndex) -> T) -> T {
        let cached = self
            .index
            .0
            .get_or_init(|| Arc::new(WorldIndex::build(&self.obstacles)));
        if cached.n_obstacles == self.obstacles.len() {
            f(cached)
        } else {
            f(&WorldIndex::build(&self.obstacles))
        }
    }

    /// Signed distance (metres) from a point (NED) to the nearest obstacle's surface; negative
    /// inside. `f64::INFINITY` when the world has no obstacles, NaN for a non-finite point.
    ///
    /// Exact: the index is searched in growing horizontal radii; an obstacle whose footprint's
    /// bounding circle lies farther than the radius cannot be nearer than the radius.
    pub fn distance_to_obstacles(&self, p_ned: &Vec3) -> f64 {
        if self.obstacles.is_empty() {
            return f64::INFINITY;
        }
        if !(p_ned.x.is_finite() && p_ned.y.is_finite() && p_ned.z.is_finite()) {
            return f64::NAN;
        }
        self.with_index(|idx| self.nearest_distance(idx, p_ned))
    }

    /// Exact nearest distance over the index, for a finite point: candidates within growing
    /// radii until the best one lies within the radius searched.
    fn nearest_distance(&self, idx: &WorldIndex, p_ned: &Vec3) -> f64 {
        let p2 = [p_ned.x, p_ned.y];
        let mut r = idx.cell_m.max(1.0);
        loop {
            let mut best = f64::INFINITY;
            idx.any_near(p2, r, |prim| {
                let d = obstacle_distance(&self.obstacles[prim.obstacle as usize], p_ned);
                best = best.min(d);
                false
            });
            if best <= r {
                return best;
            }
            if r >= idx.farthest_from(p2) {
                // Every obstacle was a candidate: `best` is the minimum over all of them.
                return best;
            }
            r *= 4.0;
        }
    }

    /// The same distance computed by parry3d, except that it reads 0 inside an obstacle:
    /// slower than [`World::distance_to_obstacles`] and used to prove it right in tests.
    pub fn distance_to_obstacles_parry(&self, p_ned: &Vec3) -> f64 {
        use parry3d::query::PointQuery;
        match self.parry_compound() {
            Some(c) => c.distance_to_point(&Isometry::identity(), &Point::from(*p_ned), true),
            None => f64::INFINITY,
        }
    }

    /// Physical contact: does a sphere of `radius_m` at `p_ned` touch any obstacle? This is the
    /// ground truth for "did it crash" (the floor is not an obstacle). Exact, using the index:
    /// only obstacles whose footprint may lie within `radius_m` are measured. A non-finite
    /// position (diverged simulation) counts as contact.
    pub fn contact(&self, p_ned: &Vec3, radius_m: f64) -> bool {
        self.any_obstacle_within(p_ned, radius_m)
    }

    /// The same question asked of parry3d (ball vs the world's compound shape): the reference
    /// that [`World::contact`] is tested against.
    pub fn contact_parry(&self, p_ned: &Vec3, radius_m: f64) -> bool {
        let Some(c) = self.parry_compound() else {
            return false;
        };
        let ball = parry3d::shape::Ball::new(radius_m.max(0.0));
        parry3d::query::intersection_test(
            &Isometry::translation(p_ned.x, p_ned.y, p_ned.z),
            &ball,
            &Isometry::identity(),
            &c,
        )
        .unwrap_or(false)
    }

    /// Is some obstacle's surface within `r_m` of `p_ned` (distance <= r_m)? A non-finite
    /// position counts as yes: a vehicle whose state diverged has left the physical world, and
    /// a start sampler must never accept it.
    fn any_obstacle_within(&self, p_ned: &Vec3, r_m: f64) -> bool {
        if !(p_ned.x.is_finite() && p_ned.y.is_finite() && p_ned.z.is_finite()) {
            return true;
        }
        if self.obstacles.is_empty() {
            return false;
        }
        self.with_index(|idx| {
            idx.any_near([p_ned.x, p_ned.y], r_m.max(0.0), |prim| {
                obstacle_distance(&self.obstacles[prim.obstacle as usize], p_ned) <= r_m
            })
        })
    }

    /// Is `p_ned` inside the flight area (horizontally; altitude is not checked)?
    pub fn contains(&self, p_ned: &Vec3) -> bool {
        self.bounds.contains(p_ned.x, p_ned.y)
    }

    /// A random start for an episode: a uniform position in `spawn` at the world's altitude
    /// (z = -altitude_m) whose distance to every obstacle exceeds `clearance_m` (the paper's
    /// d_collision = 1.2 m), and a uniform heading `yaw_rad` in [-pi, pi). `None` when
    /// [`SAMPLE_START_MAX_TRIES`] positions all failed (the spawn region is too crowded).
    pub fn sample_start<R: Rng>(&self, rng: &mut R, clearance_m: f64) -> Option<(Vec3, f64)> {
        let s = &self.spawn;
        if !(s.north_min_m <= s.north_max_m && s.east_min_m <= s.east_max_m) {
            return None;
        }
        for _ in 0..SAMPLE_START_MAX_TRIES {
            let n = s.north_min_m + (s.north_max_m - s.north_min_m) * rng.random::<f64>();
            let e = s.east_min_m + (s.east_max_m - s.east_min_m) * rng.random::<f64>();
            let p = Vec3::new(n, e, -self.altitude_m);
            if !self.any_obstacle_within(&p, clearance_m) {
                let yaw_rad = -std::f64::consts::PI + std::f64::consts::TAU * rng.random::<f64>();
                // random::<f64>() is in [0, 1), so yaw < pi except for rounding at the top.
                let yaw_rad = if yaw_rad >= std::f64::consts::PI {
                    -std::f64::consts::PI
                } else {
                    yaw_rad
                };
                return Some((p, yaw_rad));
            }
        }
        None
    }

    /// The obstacles as one parry3d [`Compound`] (cylinders, yawed cuboids, and each wall as a
    /// cuboid plus two end cylinders), in NED. `None` for a world without obstacles. This is
    /// the reference geometry for the lidar's and the contact test's analytic fast paths.
    pub fn parry_compound(&self) -> Option<Compound> {
        let mut parts: Vec<(Isometry<f64>, SharedShape)> = Vec::new();
        // parry's cylinder axis is its local y; a +90 degree turn about x puts it along z.
        let upright = Vector::x() * std::f64::consts::FRAC_PI_2;
        for o in &self.obstacles {
            match o {
                Obstacle::Cylinder {
                    north_m,
                    east_m,
                    radius_m,
                    height_m,
                } => parts.push((
                    Isometry::new(Vector::new(*north_m, *east_m, -height_m / 2.0), upright),
                    SharedShape::cylinder(height_m / 2.0, *radius_m),
                )),
                Obstacle::Box {
                    north_m,
                    east_m,
                    half_length_m,
                    half_width_m,
                    yaw_deg,
                    height_m,
                } => parts.push((
                    Isometry::new(
                        Vector::new(*north_m, *east_m, -height_m / 2.0),
                        Vector::z() * yaw_deg.to_radians(),
                    ),
                    SharedShape::cuboid(*half_length_m, *half_width_m, height_m / 2.0),
                )),
                Obstacle::Wall {
                    from,
                    to,
                    thickness_m,
                    height_m,
                } => {
                    let (vn, ve) = (to[0] - from[0], to[1] - from[1]);
                    let len = (vn * vn + ve * ve).sqrt();
                    let mid = Vector::new(
                        (from[0] + to[0]) / 2.0,
                        (from[1] + to[1]) / 2.0,
                        -height_m / 2.0,
                    );
                    parts.push((
                        Isometry::new(mid, Vector::z() * ve.atan2(vn)),
                        SharedShape::cuboid(len / 2.0, thickness_m / 2.0, height_m / 2.0),
                    ));
                    for end in [from, to] {
                        parts.push((
                            Isometry::new(Vector::new(end[0], end[1], -height_m / 2.0), upright),
                            SharedShape::cylinder(height_m / 2.0, thickness_m / 2.0),
                        ));
                    }
                }
            }
        }
        if parts.is_empty() {
            None
        } else {
            Some(Compound::new(parts))
        }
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
    /// Flight altitude, metres above the floor.
    pub altitude_m: f64,
    /// Trees per 100 square metres of `bounds` (the count is rounded; fewer are placed when
    /// the minimum gap leaves no room).
    pub density_per_100m2: f64,
    /// Tree radius range, metres (uniform).
    pub radius_min_m: f64,
    pub radius_max_m: f64,
    /// Minimum free gap between any two tree surfaces (and between a tree and a wall), metres.
    pub min_gap_m: f64,
    /// Tree height, metres (above the altitude for a level scan to see them).
    pub height_m: f64,
    /// Enclose `bounds` with [`Obstacle::boundary_walls`] (0.2 m thick, `height_m` high).
    pub walls: bool,
}

impl ForestSpec {
    /// Checks every field; `path` names the file in errors.
    pub fn validate(&self, path: &Path) -> Result<(), ConfigError> {
        let c = Check::new(path);
        check_rect(&c, "bounds", &self.bounds)?;
        check_rect(&c, "spawn", &self.spawn)?;
        c.range("altitude_m", self.altitude_m, 0.1, 1000.0)?;
        c.range("density_per_100m2", self.density_per_100m2, 0.0, 1000.0)?;
        c.positive("radius_min_m", self.radius_min_m)?;
        c.range("radius_max_m", self.radius_max_m, self.radius_min_m, 1000.0)?;
        c.non_negative("min_gap_m", self.min_gap_m)?;
        c.positive("height_m", self.height_m)?;
        let n = forest_count(self);
        c.require(
            n <= MAX_GENERATED_OBSTACLES,
            "density_per_100m2",
            self.density_per_100m2,
            &format!("gives {n} trees; at most {MAX_GENERATED_OBSTACLES} are generated"),
        )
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
    pub altitude_m: f64,
    /// Pillars per 100 square metres of corridor floor.
    pub density_per_100m2: f64,
    pub radius_min_m: f64,
    pub radius_max_m: f64,
    /// Minimum free gap between pillar surfaces and between a pillar and a wall, metres.
    pub min_gap_m: f64,
    /// Height of walls and pillars, metres.
    pub height_m: f64,
}

impl CorridorSpec {
    /// Checks every field; `path` names the file in errors.
    pub fn validate(&self, path: &Path) -> Result<(), ConfigError> {
        let c = Check::new(path);
        c.range("length_m", self.length_m, 4.0, 1e5)?;
        c.range("width_m", self.width_m, 2.0, 1e4)?;
        c.range("altitude_m", self.altitude_m, 0.1, 1000.0)?;
        c.range("density_per_100m2", self.density_per_100m2, 0.0, 1000.0)?;
        c.positive("radius_min_m", self.radius_min_m)?;
        c.range("radius_max_m", self.radius_max_m, self.radius_min_m, 1000.0)?;
        c.non_negative("min_gap_m", self.min_gap_m)?;
        c.positive("height_m", self.height_m)?;
        let n = (self.density_per_100m2 * self.length_m * self.width_m / 100.0).round();
        c.require(
            n <= MAX_GENERATED_OBSTACLES as f64,
            "density_per_100m2",
            self.density_per_100m2,
            &format!("gives {n} pillars; at most {MAX_GENERATED_OBSTACLES} are generated"),
        )
    }
}

/// The most obstacles a generator places (keeps a typo in a density from eating the machine).
pub const MAX_GENERATED_OBSTACLES: usize = 1_000_000;

/// Thickness of generated boundary walls, metres.
pub const GENERATED_WALL_THICKNESS_M: f64 = 0.2;

fn forest_count(spec: &ForestSpec) -> usize {
    let a = spec.bounds.area_m2().max(0.0);
    (spec.density_per_100m2 * a / 100.0).round().max(0.0) as usize
}

/// The largest coordinate (and extent) a world may use, metres: 100 km, far beyond any flight
/// area, small enough that a typo (`1e30`) is refused rather than flown.
pub const MAX_COORD_M: f64 = 1e5;

/// The tallest obstacle, metres.
pub const MAX_HEIGHT_M: f64 = 1e4;

fn check_rect(c: &Check, name: &str, r: &Rect) -> Result<(), ConfigError> {
    for (f, v) in [
        ("north_min_m", r.north_min_m),
        ("north_max_m", r.north_max_m),
        ("east_min_m", r.east_min_m),
        ("east_max_m", r.east_max_m),
    ] {
        c.range(&format!("{name}.{f}"), v, -MAX_COORD_M, MAX_COORD_M)?;
    }
    c.require(
        r.north_min_m.is_finite() && r.north_max_m.is_finite() && r.north_min_m < r.north_max_m,
        &format!("{name}.north_min_m"),
        r.north_min_m,
        "must be finite and < north_max_m",
    )?;
    c.require(
        r.east_min_m.is_finite() && r.east_max_m.is_finite() && r.east_min_m < r.east_max_m,
        &format!("{name}.east_min_m"),
        r.east_min_m,
        "must be finite and < east_max_m",
    )
}

/// Rounds to a millimetre so generated files read well (and round-trip exactly).
fn mm(v: f64) -> f64 {
    (v * 1000.0).round() / 1000.0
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
        let wall_margin = if spec.walls { spec.min_gap_m } else { 0.0 };
        let area = spec.bounds.inset(spec.radius_max_m + wall_margin);
        let mut obstacles = place_cylinders(
            &mut rng,
            &area,
            forest_count(spec).min(MAX_GENERATED_OBSTACLES),
            spec.radius_min_m,
            spec.radius_max_m,
            spec.min_gap_m,
            spec.height_m,
        );
        if spec.walls {
            obstacles.extend(Obstacle::boundary_walls(
                &spec.bounds,
                GENERATED_WALL_THICKNESS_M,
                spec.height_m,
            ));
        }
        World::new(
            format!("forest-{seed}"),
            spec.altitude_m,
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
            altitude_m: spec.altitude_m,
            density_per_100m2: spec.density_per_100m2,
            radius_min_m: spec.radius_min_m,
            radius_max_m: spec.radius_max_m,
            min_gap_m: spec.min_gap_m,
            height_m: spec.height_m,
            walls: true,
        };
        let mut w = World::forest(&forest, seed);
        w.name = format!("corridor-{seed}");
        w
    }
}

/// One convex piece of an obstacle's footprint, extruded from the floor to `height_m`: a circle
/// or a yawed rectangle. A cylinder is one circle, a box one rectangle, a wall a rectangle and
/// two end circles. The lidar casts rays against these; contact measures the whole obstacle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Prim {
    /// Footprint centre `[north_m, east_m]`.
    pub c: [f64; 2],
    /// Circle: `hx` is the radius. Rectangle: half extents along its own x (`(cos, sin)` in NED)
    /// and y axes.
    pub is_circle: bool,
    pub cos: f64,
    pub sin: f64,
    pub hx: f64,
    pub hy: f64,
    /// Top above the floor, metres.
    pub height_m: f64,
    /// Radius of a circle about `c` that holds the footprint, metres.
    pub bound_m: f64,
    /// Index of the obstacle this piece belongs to.
    pub obstacle: u32,
}

impl Prim {
    /// The horizontal-distance interval `[tau_in, tau_out]` over which the 2D ray `o + tau u`
    /// (`u` a unit vector) is inside the footprint, or `None` if it misses.
    #[inline]
    pub fn interval2(&self, o: [f64; 2], u: [f64; 2]) -> Option<(f64, f64)> {
        let w = [o[0] - self.c[0], o[1] - self.c[1]];
        if self.is_circle {
            let b = w[0] * u[0] + w[1] * u[1];
            let cc = w[0] * w[0] + w[1] * w[1] - self.hx * self.hx;
            let disc = b * b - cc;
            if disc < 0.0 {
                return None;
            }
            let sq = disc.sqrt();
            Some((-b - sq, -b + sq))
        } else {
            // Into the rectangle's frame, then the slab method.
            let ox = self.cos * w[0] + self.sin * w[1];
            let oy = -self.sin * w[0] + self.cos * w[1];
            let ux = self.cos * u[0] + self.sin * u[1];
            let uy = -self.sin * u[0] + self.cos * u[1];
            let (lo_x, hi_x) = slab(ox, ux, self.hx)?;
            let (lo_y, hi_y) = slab(oy, uy, self.hy)?;
            let (lo, hi) = (lo_x.max(lo_y), hi_x.min(hi_y));
            if lo <= hi {
                Some((lo, hi))
            } else {
                None
            }
        }
    }

    /// Is the horizontal point inside (or on) the footprint?
    #[inline]
    pub fn contains2(&self, p: [f64; 2]) -> bool {
        let w = [p[0] - self.c[0], p[1] - self.c[1]];
        if self.is_circle {
            w[0] * w[0] + w[1] * w[1] <= self.hx * self.hx
        } else {
            let x = self.cos * w[0] + self.sin * w[1];
            let y = -self.sin * w[0] + self.cos * w[1];
            x.abs() <= self.hx && y.abs() <= self.hy
        }
    }

    /// First hit (metres along the ray, 0 if the origin is inside) of the 3D ray `o + t d`
    /// (`d` a unit vector, NED) with this extruded piece, if at most `max_t`.
    #[inline]
    pub fn ray_hit(&self, o: &Vec3, d: &Vec3, max_t: f64) -> Option<f64> {
        // Vertical slab: the height above the floor, up(t) = -o.z - d.z t, within [0, H].
        let (h0, v) = (-o.z, -d.z);
        let (mut lo, mut hi) = (0.0_f64, max_t);
        if v == 0.0 {
            if !(h0 >= 0.0 && h0 <= self.height_m) {
                return None;
            }
        } else {
            let (a, b) = ((0.0 - h0) / v, (self.height_m - h0) / v);
            let (a, b) = if a < b { (a, b) } else { (b, a) };
            lo = lo.max(a);
            hi = hi.min(b);
        }
        if lo > hi {
            return None;
        }
        // Horizontal footprint.
        let s = (d.x * d.x + d.y * d.y).sqrt();
        if s <= 1e-12 {
            if !self.contains2([o.x, o.y]) {
                return None;
            }
        } else {
            let u = [d.x / s, d.y / s];
            let (a, b) = self.interval2([o.x, o.y], u)?;
            lo = lo.max(a / s);
            hi = hi.min(b / s);
        }
        if lo <= hi {
            Some(lo)
        } else {
            None
        }
    }
}

/// The interval of `tau` where `|o + tau u| <= h` (one axis of the slab method).
#[inline(always)]
fn slab(o: f64, u: f64, h: f64) -> Option<(f64, f64)> {
    if u == 0.0 {
        if o.abs() > h {
            None
        } else {
            Some((f64::NEG_INFINITY, f64::INFINITY))
        }
    } else {
        let inv = 1.0 / u;
        let (a, b) = ((-h - o) * inv, (h - o) * inv);
        Some((a.min(b), a.max(b)))
    }
}

/// Footprint pieces larger than this (bounding radius, metres) are kept in a separate list
/// that every query checks, instead of in grid cells (long walls, large buildings).
const BIG_PRIM_M: f64 = 4.0;

/// A uniform grid over the footprint pieces of a world: each small piece sits in the one cell
/// that holds its centre, pieces stored cell by cell so that a query reads contiguous memory.
/// A query for "everything within r of p" visits the cells within r + (largest small piece) of
/// p, so its cost depends on the obstacles *near* p, not on how many the world has.
#[derive(Debug, Clone)]
pub struct WorldIndex {
    pub(crate) n_obstacles: usize,
    /// Small pieces in cell order, then the big ones.
    pub(crate) prims: Vec<Prim>,
    pub(crate) n_small: usize,
    pub(crate) cell_m: f64,
    origin: [f64; 2],
    nx: usize,
    ny: usize,
    /// `prims[cell_start[k]..cell_start[k + 1]]` are the pieces of cell `k = i * ny + j`.
    cell_start: Vec<u32>,
    /// Largest bounding radius of a small piece, metres.
    small_reach_m: f64,
    /// Bounding box of every piece (centre +- bound), `[n_min, n_max, e_min, e_max]`.
    bbox: [f64; 4],
}

impl WorldIndex {
    /// Builds the index (O(n log n)); [`World::index`] caches it.
    pub fn build(obstacles: &[Obstacle]) -> WorldIndex {
        let mut prims = Vec::with_capacity(obstacles.len());
        for (k, o) in obstacles.iter().enumerate() {
            push_prims(o, k as u32, &mut prims);
        }
        let mut bbox = [
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
        ];
        for p in &prims {
            bbox[0] = bbox[0].min(p.c[0] - p.bound_m);
            bbox[1] = bbox[1].max(p.c[0] + p.bound_m);
            bbox[2] = bbox[2].min(p.c[1] - p.bound_m);
            bbox[3] = bbox[3].max(p.c[1] + p.bound_m);
        }
        let (mut small, big): (Vec<Prim>, Vec<Prim>) =
            prims.into_iter().partition(|p| p.bound_m <= BIG_PRIM_M);
        let small_reach_m = small.iter().map(|p| p.bound_m).fold(0.0, f64::max);
        let (mut cn, mut ce) = (
            [f64::INFINITY, f64::NEG_INFINITY],
            [f64::INFINITY, f64::NEG_INFINITY],
        );
        for p in &small {
            cn = [cn[0].min(p.c[0]), cn[1].max(p.c[0])];
            ce = [ce[0].min(p.c[1]), ce[1].max(p.c[1])];
        }
        let (origin, cell_m, nx, ny) = if small.is_empty() {
            ([0.0, 0.0], 1.0, 1, 1)
        } else {
            let (w, h) = ((cn[1] - cn[0]).max(1e-6), (ce[1] - ce[0]).max(1e-6));
            // About one piece per cell, but no finer than 1 m and no coarser than 8 m.
            let cell = (w * h / small.len() as f64).sqrt().clamp(1.0, 8.0);
            let nx = ((w / cell) as usize + 1).min(1 << 12);
            let ny = ((h / cell) as usize + 1).min(1 << 12);
            (
                [cn[0], ce[0]],
                cell.max(w / nx as f64).max(h / ny as f64),
                nx,
                ny,
            )
        };
        let cell_of = |p: &Prim| -> usize {
            let i = (((p.c[0] - origin[0]) / cell_m) as usize).min(nx - 1);
            let j = (((p.c[1] - origin[1]) / cell_m) as usize).min(ny - 1);
            i * ny + j
        };
        // Stable sort keeps obstacle order within a cell: scans are deterministic.
        small.sort_by_key(|p| cell_of(p));
        let mut cell_start = vec![0u32; nx * ny + 1];
        for p in &small {
            cell_start[cell_of(p) + 1] += 1;
        }
        for k in 0..nx * ny {
            cell_start[k + 1] += cell_start[k];
        }
        let n_small = small.len();
        small.extend(big);
        WorldIndex {
            n_obstacles: obstacles.len(),
            prims: small,
            n_small,
            cell_m,
            origin,
            nx,
            ny,
            cell_start,
            small_reach_m,
            bbox,
        }
    }

    /// Number of footprint pieces.
    pub fn len(&self) -> usize {
        self.prims.len()
    }

    /// True when the world has no obstacles.
    pub fn is_empty(&self) -> bool {
        self.prims.is_empty()
    }

    /// An upper bound on the horizontal distance from `p` to any point of any piece.
    pub(crate) fn farthest_from(&self, p: [f64; 2]) -> f64 {
        let dn = (p[0] - self.bbox[0]).abs().max((p[0] - self.bbox[1]).abs());
        let de = (p[1] - self.bbox[2]).abs().max((p[1] - self.bbox[3]).abs());
        (dn * dn + de * de).sqrt()
    }

    /// Calls `f` on every piece whose bounding circle comes within `r` (horizontally) of `p`,
    /// each once, until `f` returns true; returns whether it did.
    #[inline]
    pub fn any_near(&self, p: [f64; 2], r: f64, mut f: impl FnMut(&Prim) -> bool) -> bool {
        self.any_near_indexed(p, r, |_, q| f(q))
    }

    /// The piece at position `k` (as passed by [`WorldIndex::any_near_indexed`]); panics for a
    /// `k` that did not come from there (a caller bug).
    #[inline]
    pub fn prim(&self, k: u32) -> &Prim {
        &self.prims[k as usize]
    }

    /// [`WorldIndex::any_near`], also passing each piece's position in the index.
    #[inline]
    pub fn any_near_indexed(
        &self,
        p: [f64; 2],
        r: f64,
        mut f: impl FnMut(u32, &Prim) -> bool,
    ) -> bool {
        let near = |q: &Prim| {
            let (dn, de) = (q.c[0] - p[0], q.c[1] - p[1]);
            let lim = r + q.bound_m;
            dn * dn + de * de <= lim * lim
        };
        if self.n_small > 0 {
            let reach = r + self.small_reach_m;
            let lo = |v: f64, o: f64, n: usize| -> Option<usize> {
                let c = ((v - o) / self.cell_m).floor();
                if c >= n as f64 {
                    None
                } else {
                    Some(c.max(0.0) as usize)
                }
            };
            let hi = |v: f64, o: f64, n: usize| -> Option<usize> {
                let c = ((v - o) / self.cell_m).floor();
                if c < 0.0 {
                    None
                } else {
                    Some((c as usize).min(n - 1))
                }
            };
            if let (Some(i0), Some(i1), Some(j0), Some(j1)) = (
                lo(p[0] - reach, self.origin[0], self.nx),
                hi(p[0] + reach, self.origin[0], self.nx),
                lo(p[1] - reach, self.origin[1], self.ny),
                hi(p[1] + reach, self.origin[1], self.ny),
            ) {
                for i in i0..=i1 {
                    let a = self.cell_start[i * self.ny + j0] as usize;
                    let b = self.cell_start[i * self.ny + j1 + 1] as usize;
                    for (k, q) in self.prims[a..b].iter().enumerate() {
                        if near(q) && f((a + k) as u32, q) {
                            return true;
                        }
                    }
                }
            }
        }
        for (k, q) in self.prims[self.n_small..].iter().enumerate() {
            if near(q) && f((self.n_small + k) as u32, q) {
                return true;
            }
        }
        false
    }
}

/// The convex footprint pieces of one obstacle.
fn push_prims(o: &Obstacle, k: u32, out: &mut Vec<Prim>) {
    let circle = |c: [f64; 2], r: f64, h: f64| Prim {
        c,
        is_circle: true,
        cos: 1.0,
        sin: 0.0,
        hx: r,
        hy: r,
        height_m: h,
        bound_m: r,
        obstacle: k,
    };
    let rect = |c: [f64; 2], yaw_rad: f64, hx: f64, hy: f64, h: f64| {
        let (sin, cos) = yaw_rad.sin_cos();
        Prim {
            c,
            is_circle: false,
            cos,
            sin,
            hx,
            hy,
            height_m: h,
            bound_m: (hx * hx + hy * hy).sqrt(),
            obstacle: k,
        }
    };
    match o {
        Obstacle::Cylinder {
            north_m,
            east_m,
            radius_m,
            height_m,
        } => out.push(circle([*north_m, *east_m], *radius_m, *height_m)),
        Obstacle::Box {
            north_m,
            east_m,
            half_length_m,
            half_width_m,
            yaw_deg,
            height_m,
        } => out.push(rect(
            [*north_m, *east_m],
            yaw_deg.to_radians(),
            *half_length_m,
            *half_width_m,
            *height_m,
        )),
        Obstacle::Wall {
            from,
            to,
            thickness_m,
            height_m,
        } => {
            let (vn, ve) = (to[0] - from[0], to[1] - from[1]);
            let len = (vn * vn + ve * ve).sqrt();
            let mid = [(from[0] + to[0]) / 2.0, (from[1] + to[1]) / 2.0];
            out.push(rect(
                mid,
                ve.atan2(vn),
                len / 2.0,
                thickness_m / 2.0,
                *height_m,
            ));
            out.push(circle(*from, thickness_m / 2.0, *height_m));
            out.push(circle(*to, thickness_m / 2.0, *height_m));
        }
    }
}

/// Signed distance from a point to one obstacle (exact for these extrusions).
fn obstacle_distance(o: &Obstacle, p: &Vec3) -> f64 {
    let (n, e, up) = (p.x, p.y, -p.z);
    let (d2, h) = match o {
        Obstacle::Cylinder {
            north_m,
            east_m,
            radius_m,
            height_m,
        } => (
            ((n - north_m).powi(2) + (e - east_m).powi(2)).sqrt() - radius_m,
            *height_m,
        ),
        Obstacle::Box {
            north_m,
            east_m,
            half_length_m,
            half_width_m,
            yaw_deg,
            height_m,
        } => {
            let (s, c) = yaw_deg.to_radians().sin_cos();
            let (dn, de) = (n - north_m, e - east_m);
            // Into the box frame: x along its length (yaw from north, clockwise).
            let x = c * dn + s * de;
            let y = -s * dn + c * de;
            (box2(x, y, *half_length_m, *half_width_m), *height_m)
        }
        Obstacle::Wall {
            from,
            to,
            thickness_m,
            height_m,
        } => {
            let (an, ae, bn, be) = (from[0], from[1], to[0], to[1]);
            let (vn, ve) = (bn - an, be - ae);
            let len2 = vn * vn + ve * ve;
            let t = (((n - an) * vn + (e - ae) * ve) / len2).clamp(0.0, 1.0);
            let (qn, qe) = (an + t * vn, ae + t * ve);
            (
                ((n - qn).powi(2) + (e - qe).powi(2)).sqrt() - thickness_m / 2.0,
                *height_m,
            )
        }
    };
    // Vertical extent [0, h].
    let dz = if up > h {
        up - h
    } else if up < 0.0 {
        -up
    } else {
        0.0
    };
    if d2 <= 0.0 {
        if dz > 0.0 {
            dz
        } else {
            d2.max(-(h - up).min(up))
        }
    } else {
        (d2 * d2 + dz * dz).sqrt()
    }
}

/// Signed distance to an axis-aligned rectangle centred at the origin.
fn box2(x: f64, y: f64, hx: f64, hy: f64) -> f64 {
    let qx = x.abs() - hx;
    let qy = y.abs() - hy;
    let outside = (qx.max(0.0).powi(2) + qy.max(0.0).powi(2)).sqrt();
    outside + qx.max(qy).min(0.0)
}
