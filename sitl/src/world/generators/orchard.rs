//! The orchard: trees on a regular grid, each moved by a seeded jitter, inside walls. Long
//! straight lanes, which no random placement makes.

use std::path::Path;

use rand::{Rng, SeedableRng};

use super::common::{mm, GENERATED_WALL_THICKNESS_M};
use crate::contract::config::{Check, ConfigError};
use crate::world::map::World;
use crate::world::shapes::{Obstacle, Rect};

/// Trees on a grid: `rows` x `cols` with `spacing_m` between centres, each moved by up to
/// `jitter_m` (seeded), inside walls `margin_m` beyond the outer trees. Starts anywhere inside.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OrchardSpec {
    pub rows: u32,
    pub cols: u32,
    pub spacing_m: f64,
    pub radius_m: f64,
    pub jitter_m: f64,
    pub margin_m: f64,
    pub altitude_m: f64,
    pub height_m: f64,
}

impl OrchardSpec {
    /// Checks every field; `f` names a field where it sits in the file.
    pub fn validate(&self, path: &Path, f: &dyn Fn(&str) -> String) -> Result<(), ConfigError> {
        let c = Check::new(path);
        c.int_range(&f("rows"), self.rows as u64, 1, 1000)?;
        c.int_range(&f("cols"), self.cols as u64, 1, 1000)?;
        c.range(&f("radius_m"), self.radius_m, 0.01, 100.0)?;
        c.range(
            &f("spacing_m"),
            self.spacing_m,
            2.0 * self.radius_m + 0.01,
            1000.0,
        )?;
        c.range(&f("jitter_m"), self.jitter_m, 0.0, self.spacing_m / 4.0)?;
        c.range(&f("margin_m"), self.margin_m, 0.5, 1000.0)?;
        c.range(&f("altitude_m"), self.altitude_m, 0.1, 1000.0)?;
        c.range(&f("height_m"), self.height_m, 0.1, 1e4)
    }
}

impl World {
    /// A seeded orchard ([`OrchardSpec`]), named `orchard-<seed>`.
    pub fn orchard(s: &OrchardSpec, seed: u64) -> World {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let mut obstacles = Vec::with_capacity((s.rows * s.cols) as usize + 4);
        for i in 0..s.rows {
            for j in 0..s.cols {
                let jn = s.jitter_m * (2.0 * rng.random::<f64>() - 1.0);
                let je = s.jitter_m * (2.0 * rng.random::<f64>() - 1.0);
                obstacles.push(Obstacle::Cylinder {
                    north_m: mm(i as f64 * s.spacing_m + jn),
                    east_m: mm(j as f64 * s.spacing_m + je),
                    radius_m: s.radius_m,
                    height_m: s.height_m,
                });
            }
        }
        let bounds = Rect {
            north_min_m: -s.margin_m,
            north_max_m: (s.rows - 1) as f64 * s.spacing_m + s.margin_m,
            east_min_m: -s.margin_m,
            east_max_m: (s.cols - 1) as f64 * s.spacing_m + s.margin_m,
        };
        obstacles.extend(Obstacle::boundary_walls(
            &bounds,
            GENERATED_WALL_THICKNESS_M,
            s.height_m,
        ));
        let spawn = bounds.inset(0.5);
        World::new(
            format!("orchard-{seed}"),
            s.altitude_m,
            bounds,
            spawn,
            obstacles,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn orchard_is_a_grid_inside_walls() {
        let s = OrchardSpec {
            rows: 5,
            cols: 6,
            spacing_m: 5.0,
            radius_m: 0.3,
            jitter_m: 0.5,
            margin_m: 3.0,
            altitude_m: 2.0,
            height_m: 4.0,
        };
        let w = World::orchard(&s, 3);
        assert_eq!(w.obstacles.len(), 30 + 4);
        assert_eq!(w.bounds.north_max_m, 23.0);
        w.validate(Path::new("gen")).unwrap();
    }
}
