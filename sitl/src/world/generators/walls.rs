//! Walls inside the area: long straight walls and L-shaped ones, and obstacles against and
//! near every wall, leaving slots narrower than the passages (a slot narrower than twice the
//! collision distance cannot be flown and must not be entered), among free obstacles.

use std::path::Path;

use rand::{Rng, SeedableRng};

use super::common::{check_flight_layer, GENERATED_WALL_THICKNESS_M};
use super::place::{beside, uniform, Beside, Placed, BESIDE_TRIES};
use crate::contract::config::{Check, ConfigError};
use crate::world::map::World;
use crate::world::shapes::{check_rect, Obstacle, Rect, MAX_GENERATED_OBSTACLES};

/// Tries per wall before it is given up (the area may be too full for it).
const WALL_TRIES: usize = 60;

/// A walled area with `walls` interior walls (`l_share` of them L-shaped: two legs at a right
/// angle, each leg `wall_length_min_m`-`wall_length_max_m` long), every two walls at least
/// `min_gap_m` apart; `near_wall_per_10m` obstacles per 10 m of wall (boundary walls included)
/// stand beside a wall with a slot of `slot_min_m`-`slot_max_m` (0: against it) between them;
/// free obstacles (`density_per_100m2`) keep `min_gap_m` from everything. Obstacles are
/// cylinders or, a share `box_fraction`, boxes (a box beside a wall lies along it),
/// `size_min_m`-`size_max_m` across. Starts anywhere at least 1 m inside the boundary.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WallsSpec {
    pub bounds: Rect,
    pub altitude_m: f64,
    pub height_m: f64,
    pub walls: u32,
    pub wall_length_min_m: f64,
    pub wall_length_max_m: f64,
    pub l_share: f64,
    pub near_wall_per_10m: f64,
    pub slot_min_m: f64,
    pub slot_max_m: f64,
    pub density_per_100m2: f64,
    pub box_fraction: f64,
    pub size_min_m: f64,
    pub size_max_m: f64,
    pub min_gap_m: f64,
}

impl WallsSpec {
    /// Checks every field; `f` names a field where it sits in the file.
    pub fn validate(&self, path: &Path, f: &dyn Fn(&str) -> String) -> Result<(), ConfigError> {
        let c = Check::new(path);
        check_rect(&c, &f("bounds"), &self.bounds)?;
        check_flight_layer(&c, f, self.altitude_m, self.height_m)?;
        c.int_range(&f("walls"), self.walls as u64, 0, 1000)?;
        c.range(&f("wall_length_min_m"), self.wall_length_min_m, 0.5, 1e4)?;
        c.range(
            &f("wall_length_max_m"),
            self.wall_length_max_m,
            self.wall_length_min_m,
            1e4,
        )?;
        c.range(&f("l_share"), self.l_share, 0.0, 1.0)?;
        c.range(&f("near_wall_per_10m"), self.near_wall_per_10m, 0.0, 100.0)?;
        c.range(&f("slot_min_m"), self.slot_min_m, 0.0, 100.0)?;
        c.range(&f("slot_max_m"), self.slot_max_m, self.slot_min_m, 100.0)?;
        c.range(&f("density_per_100m2"), self.density_per_100m2, 0.0, 1000.0)?;
        c.range(&f("box_fraction"), self.box_fraction, 0.0, 1.0)?;
        c.range(&f("size_min_m"), self.size_min_m, 0.02, 100.0)?;
        c.range(&f("size_max_m"), self.size_max_m, self.size_min_m, 100.0)?;
        c.range(&f("min_gap_m"), self.min_gap_m, 0.0, 1000.0)?;
        let n = self.density_per_100m2 * self.bounds.area_m2() / 100.0;
        c.require(
            n <= MAX_GENERATED_OBSTACLES as f64,
            &f("density_per_100m2"),
            self.density_per_100m2,
            &format!("gives {n:.0} obstacles; at most {MAX_GENERATED_OBSTACLES}"),
        )
    }
}

/// The legs (one, or two for an L) of an interior wall candidate.
fn wall_legs<R: Rng>(rng: &mut R, s: &WallsSpec, area: &Rect) -> Vec<([f64; 2], [f64; 2])> {
    let a = [
        uniform(rng, area.north_min_m, area.north_max_m),
        uniform(rng, area.east_min_m, area.east_max_m),
    ];
    let yaw = std::f64::consts::PI * rng.random::<f64>();
    let len = uniform(rng, s.wall_length_min_m, s.wall_length_max_m);
    let b = [
        super::common::mm(a[0] + len * yaw.cos()),
        super::common::mm(a[1] + len * yaw.sin()),
    ];
    let mut legs = vec![(a, b)];
    if rng.random::<f64>() < s.l_share {
        let turn =
            yaw + std::f64::consts::FRAC_PI_2 * if rng.random::<bool>() { 1.0 } else { -1.0 };
        let len2 = uniform(rng, s.wall_length_min_m, s.wall_length_max_m);
        let c = [
            super::common::mm(b[0] + len2 * turn.cos()),
            super::common::mm(b[1] + len2 * turn.sin()),
        ];
        legs.push((b, c));
    }
    legs
}

/// Places the interior walls (each kept `min_gap_m` from everything before it).
fn place_walls<R: Rng>(rng: &mut R, s: &WallsSpec, placed: &mut Placed) {
    let t = GENERATED_WALL_THICKNESS_M;
    let area = s.bounds.inset(s.min_gap_m + t);
    if !(area.north_min_m < area.north_max_m && area.east_min_m < area.east_max_m) {
        return;
    }
    for _ in 0..s.walls {
        for _ in 0..WALL_TRIES {
            let legs = wall_legs(rng, s, &area);
            let inside = legs.iter().all(|(_, b)| area.contains(b[0], b[1]));
            if inside
                && legs
                    .iter()
                    .all(|(a, b)| placed.wall_fits(*a, *b, t, s.min_gap_m))
            {
                for (a, b) in legs {
                    placed.push(
                        Obstacle::Wall {
                            from: a,
                            to: b,
                            thickness_m: t,
                            height_m: s.height_m,
                        },
                        s.min_gap_m,
                    );
                }
                break;
            }
        }
    }
}

impl World {
    /// A seeded world of walls ([`WallsSpec`]), named `walls-<seed>`.
    pub fn walls(s: &WallsSpec, seed: u64) -> World {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let mut placed = Placed::default();
        for w in Obstacle::boundary_walls(&s.bounds, GENERATED_WALL_THICKNESS_M, s.height_m) {
            placed.push(w, s.min_gap_m);
        }
        place_walls(&mut rng, s, &mut placed);
        let walls: Vec<(usize, f64)> = (0..placed.len())
            .filter_map(|k| match placed.get(k) {
                Obstacle::Wall { from, to, .. } => {
                    Some((k, (to[0] - from[0]).hypot(to[1] - from[1])))
                }
                _ => None,
            })
            .collect();
        let total_m: f64 = walls.iter().map(|w| w.1).sum();
        let near = (s.near_wall_per_10m * total_m / 10.0).round() as usize;
        let spec = Beside {
            area: s.bounds,
            size_m: [s.size_min_m, s.size_max_m],
            box_fraction: s.box_fraction,
            slot_m: [s.slot_min_m, s.slot_max_m],
            gap_m: s.min_gap_m,
            height_m: s.height_m,
        };
        for _ in 0..near.min(MAX_GENERATED_OBSTACLES) {
            for _ in 0..BESIDE_TRIES {
                // A wall drawn by its length, so every metre of wall is as likely.
                let mut u = total_m * rng.random::<f64>();
                let k = walls
                    .iter()
                    .find(|w| {
                        u -= w.1;
                        u <= 0.0
                    })
                    .map_or(walls[walls.len() - 1].0, |w| w.0);
                if beside(&mut rng, &mut placed, k, &spec) {
                    break;
                }
            }
        }
        let free = (s.density_per_100m2 * s.bounds.area_m2() / 100.0).round() as usize;
        super::clutter::free_standing_world(
            &mut rng,
            placed,
            super::clutter::FreeStanding {
                count: free.min(MAX_GENERATED_OBSTACLES),
                size_m: [s.size_min_m, s.size_max_m],
                box_fraction: s.box_fraction,
                gap_m: s.min_gap_m,
                height_m: s.height_m,
            },
            (format!("walls-{seed}"), s.altitude_m, s.bounds),
        )
    }
}
