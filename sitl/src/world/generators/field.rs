//! The field: cylinders and yawed boxes at random, mixed by `box_fraction`, every two
//! footprints' bounding circles at least `min_gap_m` apart (`box_fraction = 1` is "box
//! buildings", `0.5` a mixed world).

use std::path::Path;

use rand::{Rng, SeedableRng};

use super::common::{mm, renamed, GENERATED_WALL_THICKNESS_M};
use crate::contract::config::{Check, ConfigError};
use crate::world::map::World;
use crate::world::shapes::{Obstacle, Rect, MAX_GENERATED_OBSTACLES};

/// Cylinders and yawed boxes at random: `density_per_100m2` footprints per 100 m² of
/// `bounds`, a share `box_fraction` of them boxes (half sizes uniform in
/// `[box_half_min_m, box_half_max_m]`, yaw uniform), the rest cylinders (radius uniform in
/// `[radius_min_m, radius_max_m]`); every two bounding circles `min_gap_m` apart (so every two
/// surfaces are at least that far apart), also from the walls when `walls`.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FieldSpec {
    pub bounds: Rect,
    pub spawn: Rect,
    pub altitude_m: f64,
    pub density_per_100m2: f64,
    pub box_fraction: f64,
    pub radius_min_m: f64,
    pub radius_max_m: f64,
    pub box_half_min_m: f64,
    pub box_half_max_m: f64,
    pub min_gap_m: f64,
    pub height_m: f64,
    pub walls: bool,
}

impl FieldSpec {
    /// Checks every field; `f` names a field where it sits in the file, `field` the spec.
    pub fn validate(
        &self,
        path: &Path,
        field: &str,
        f: &dyn Fn(&str) -> String,
    ) -> Result<(), ConfigError> {
        let c = Check::new(path);
        let s = self;
        c.range(&f("altitude_m"), s.altitude_m, 0.1, 1000.0)?;
        c.range(&f("density_per_100m2"), s.density_per_100m2, 0.0, 1000.0)?;
        c.range(&f("box_fraction"), s.box_fraction, 0.0, 1.0)?;
        c.range(&f("radius_min_m"), s.radius_min_m, 0.01, 100.0)?;
        c.range(&f("radius_max_m"), s.radius_max_m, s.radius_min_m, 100.0)?;
        c.range(&f("box_half_min_m"), s.box_half_min_m, 0.01, 100.0)?;
        c.range(
            &f("box_half_max_m"),
            s.box_half_max_m,
            s.box_half_min_m,
            100.0,
        )?;
        c.range(&f("min_gap_m"), s.min_gap_m, 0.0, 1000.0)?;
        c.range(&f("height_m"), s.height_m, 0.1, 1e4)?;
        let probe = World::new("-", s.altitude_m, s.bounds, s.spawn, vec![]);
        probe.validate(path).map_err(|e| renamed(e, field))?;
        let n = (s.density_per_100m2 * s.bounds.area_m2() / 100.0).round();
        c.require(
            n <= MAX_GENERATED_OBSTACLES as f64,
            &f("density_per_100m2"),
            s.density_per_100m2,
            &format!("gives {n} obstacles; at most {MAX_GENERATED_OBSTACLES}"),
        )
    }
}

impl World {
    /// A seeded field ([`FieldSpec`]), named `field-<seed>`.
    pub fn field(s: &FieldSpec, seed: u64) -> World {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let count = ((s.density_per_100m2 * s.bounds.area_m2() / 100.0).round() as usize)
            .min(MAX_GENERATED_OBSTACLES);
        let r_max = s
            .radius_max_m
            .max(s.box_half_max_m * std::f64::consts::SQRT_2);
        let wall_margin = if s.walls { s.min_gap_m } else { 0.0 };
        let area = s.bounds.inset(r_max + wall_margin);
        // A hash grid of placed bounding circles, cell = the largest possible centre distance
        // that can still conflict, so only the 3 x 3 neighbouring cells are looked at.
        let cell = (2.0 * r_max + s.min_gap_m).max(1e-3);
        let key = |n: f64, e: f64| ((n / cell).floor() as i64, (e / cell).floor() as i64);
        let mut grid: std::collections::HashMap<(i64, i64), Vec<[f64; 3]>> = Default::default();
        let mut obstacles = Vec::with_capacity(count);
        let mut tries = 0usize;
        let max_tries = count.saturating_mul(60).max(1000);
        while obstacles.len() < count && tries < max_tries && area.area_m2() > 0.0 {
            tries += 1;
            let n =
                mm(area.north_min_m + (area.north_max_m - area.north_min_m) * rng.random::<f64>());
            let e = mm(area.east_min_m + (area.east_max_m - area.east_min_m) * rng.random::<f64>());
            let is_box = rng.random::<f64>() < s.box_fraction;
            let u = |rng: &mut rand_chacha::ChaCha8Rng, lo: f64, hi: f64| {
                mm(lo + (hi - lo) * rng.random::<f64>())
            };
            let (ob, r) = if is_box {
                let hl = u(&mut rng, s.box_half_min_m, s.box_half_max_m);
                let hw = u(&mut rng, s.box_half_min_m, s.box_half_max_m);
                let yaw = mm(180.0 * rng.random::<f64>());
                let ob = Obstacle::Box {
                    north_m: n,
                    east_m: e,
                    half_length_m: hl,
                    half_width_m: hw,
                    yaw_deg: yaw,
                    height_m: s.height_m,
                };
                (ob, (hl * hl + hw * hw).sqrt())
            } else {
                let r = u(&mut rng, s.radius_min_m, s.radius_max_m);
                let ob = Obstacle::Cylinder {
                    north_m: n,
                    east_m: e,
                    radius_m: r,
                    height_m: s.height_m,
                };
                (ob, r)
            };
            let (ki, kj) = key(n, e);
            let clash = (ki - 1..=ki + 1).any(|i| {
                (kj - 1..=kj + 1).any(|j| {
                    grid.get(&(i, j)).is_some_and(|v| {
                        v.iter().any(|&[n2, e2, r2]| {
                            ((n - n2).powi(2) + (e - e2).powi(2)).sqrt() - r - r2 < s.min_gap_m
                        })
                    })
                })
            });
            if !clash {
                grid.entry((ki, kj)).or_default().push([n, e, r]);
                obstacles.push(ob);
            }
        }
        if s.walls {
            obstacles.extend(Obstacle::boundary_walls(
                &s.bounds,
                GENERATED_WALL_THICKNESS_M,
                s.height_m,
            ));
        }
        World::new(
            format!("field-{seed}"),
            s.altitude_m,
            s.bounds,
            s.spawn,
            obstacles,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn field_spec(box_fraction: f64) -> FieldSpec {
        FieldSpec {
            bounds: Rect {
                north_min_m: 0.0,
                north_max_m: 40.0,
                east_min_m: 0.0,
                east_max_m: 40.0,
            },
            spawn: Rect {
                north_min_m: 5.0,
                north_max_m: 35.0,
                east_min_m: 5.0,
                east_max_m: 35.0,
            },
            altitude_m: 2.0,
            density_per_100m2: 3.0,
            box_fraction,
            radius_min_m: 0.2,
            radius_max_m: 0.5,
            box_half_min_m: 0.5,
            box_half_max_m: 1.5,
            min_gap_m: 4.0,
            height_m: 4.0,
            walls: true,
        }
    }

    /// The surface gap between every two non-wall obstacles, from the world's own geometry:
    /// the distance from a point on one footprint's boundary... approximated from below by
    /// the map distance at each obstacle centre minus its bounding radius.
    #[test]
    fn field_keeps_its_minimum_gap_and_is_seeded() {
        for bf in [0.0, 0.5, 1.0] {
            let s = field_spec(bf);
            let w = World::field(&s, 7);
            assert_eq!(w, World::field(&s, 7));
            assert_ne!(w.obstacles, World::field(&s, 8).obstacles);
            let inner: Vec<_> = w
                .obstacles
                .iter()
                .filter(|o| !matches!(o, Obstacle::Wall { .. }))
                .collect();
            assert!(inner.len() > 10, "{bf}: {}", inner.len());
            let boxes = inner
                .iter()
                .filter(|o| matches!(o, Obstacle::Box { .. }))
                .count();
            assert_eq!(boxes == 0, bf == 0.0);
            assert_eq!(boxes == inner.len(), bf == 1.0);
            // every obstacle's centre is at least its bounding radius + gap from the others
            for o in &inner {
                let (n, e, r) = match o {
                    Obstacle::Cylinder {
                        north_m,
                        east_m,
                        radius_m,
                        ..
                    } => (*north_m, *east_m, *radius_m),
                    Obstacle::Box {
                        north_m,
                        east_m,
                        half_length_m,
                        half_width_m,
                        ..
                    } => (*north_m, *east_m, half_length_m.hypot(*half_width_m)),
                    Obstacle::Wall { .. } => unreachable!(),
                };
                let alone = World::new(
                    "x",
                    2.0,
                    w.bounds,
                    w.spawn,
                    inner
                        .iter()
                        .filter(|p| **p != *o)
                        .map(|p| (*p).clone())
                        .collect(),
                );
                let d =
                    alone.distance_to_obstacles(&crate::contract::geometry::Vec3::new(n, e, -2.0));
                assert!(d >= r + s.min_gap_m - 1e-6, "{bf}: {d} < {r} + gap");
            }
            w.validate(Path::new("gen")).unwrap();
        }
    }
}
