//! [`World`]: the world file (`configs/worlds/*.toml`, serde), its validation and its lazily
//! built, cached spatial index. The queries on it live in `queries`, its generators in
//! `generators`.

use std::path::Path;
use std::sync::{Arc, OnceLock};

use super::index::WorldIndex;
use super::shapes::{
    check_rect, Obstacle, Rect, MAX_COORD_M, MAX_GENERATED_OBSTACLES, MAX_HEIGHT_M,
};
use crate::contract::config::{Check, ConfigError};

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
}
