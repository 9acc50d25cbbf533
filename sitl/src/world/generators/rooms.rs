//! Rooms and doors: a floor of `rows` x `cols` square rooms, every wall between two rooms cut
//! by a door (or left out: an open plan), furniture against and near the room walls and a few
//! free pieces in the rooms.

use std::path::Path;

use rand::{Rng, SeedableRng};

use super::clutter::{free_standing_world, FreeStanding};
use super::common::{check_flight_layer, mm, GENERATED_WALL_THICKNESS_M};
use super::place::{beside, uniform, Beside, Placed, BESIDE_TRIES};
use crate::contract::config::{Check, ConfigError};
use crate::world::map::World;
use crate::world::shapes::{Obstacle, Rect};

/// A floor plan: `rows` x `cols` rooms of `room_m` x `room_m` (the floor from (0, 0) north and
/// east), walled outside. Each wall between two neighbouring rooms is left out with
/// probability `open_share`, else has one door `door_m` wide (free width between the wall
/// ends) at a random place along it. `furniture_per_room` pieces (on average) stand beside a
/// wall of a room, a slot of `slot_min_m`-`slot_max_m` from it; `free_per_room` stand free.
/// Pieces are `size_min_m`-`size_max_m` across, a share `box_fraction` boxes; every piece keeps
/// `min_gap_m` from everything but the wall it stands by. Starts anywhere 1 m inside.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RoomsSpec {
    pub rows: u32,
    pub cols: u32,
    pub room_m: f64,
    pub door_m: f64,
    pub open_share: f64,
    pub altitude_m: f64,
    pub height_m: f64,
    pub furniture_per_room: f64,
    pub free_per_room: f64,
    pub slot_min_m: f64,
    pub slot_max_m: f64,
    pub size_min_m: f64,
    pub size_max_m: f64,
    pub box_fraction: f64,
    pub min_gap_m: f64,
}

impl RoomsSpec {
    /// Checks every field; `f` names a field where it sits in the file.
    pub fn validate(&self, path: &Path, f: &dyn Fn(&str) -> String) -> Result<(), ConfigError> {
        let c = Check::new(path);
        c.int_range(&f("rows"), self.rows as u64, 1, 100)?;
        c.int_range(&f("cols"), self.cols as u64, 1, 100)?;
        c.range(&f("door_m"), self.door_m, 0.5, 100.0)?;
        c.range(&f("room_m"), self.room_m, self.door_m + 1.0, 1000.0)?;
        c.range(&f("open_share"), self.open_share, 0.0, 1.0)?;
        check_flight_layer(&c, f, self.altitude_m, self.height_m)?;
        c.range(
            &f("furniture_per_room"),
            self.furniture_per_room,
            0.0,
            100.0,
        )?;
        c.range(&f("free_per_room"), self.free_per_room, 0.0, 100.0)?;
        c.range(&f("slot_min_m"), self.slot_min_m, 0.0, 100.0)?;
        c.range(&f("slot_max_m"), self.slot_max_m, self.slot_min_m, 100.0)?;
        c.range(&f("size_min_m"), self.size_min_m, 0.02, 100.0)?;
        c.range(&f("size_max_m"), self.size_max_m, self.size_min_m, 100.0)?;
        c.range(&f("box_fraction"), self.box_fraction, 0.0, 1.0)?;
        c.range(&f("min_gap_m"), self.min_gap_m, 0.0, 1000.0)
    }

    fn bounds(&self) -> Rect {
        Rect {
            north_min_m: 0.0,
            north_max_m: self.rows as f64 * self.room_m,
            east_min_m: 0.0,
            east_max_m: self.cols as f64 * self.room_m,
        }
    }
}

/// The inner walls: for every wall between two rooms (from `a` to `b`, `room_m` long), none
/// (open), or the two pieces either side of a door.
fn inner_walls<R: Rng>(rng: &mut R, s: &RoomsSpec) -> Vec<([f64; 2], [f64; 2])> {
    let mut lines: Vec<([f64; 2], [f64; 2])> = Vec::new();
    let l = s.room_m;
    for i in 1..s.rows {
        for j in 0..s.cols {
            let n = i as f64 * l;
            lines.push(([n, j as f64 * l], [n, (j + 1) as f64 * l]));
        }
    }
    for j in 1..s.cols {
        for i in 0..s.rows {
            let e = j as f64 * l;
            lines.push(([i as f64 * l, e], [(i + 1) as f64 * l, e]));
        }
    }
    let t = GENERATED_WALL_THICKNESS_M;
    // A piece's rounded ends reach t/2 beyond it: cut the door that much wider.
    let cut = s.door_m + t;
    let mut out = Vec::new();
    for (a, b) in lines {
        if rng.random::<f64>() < s.open_share {
            continue;
        }
        let at = uniform(rng, cut / 2.0 + t, l - cut / 2.0 - t);
        let point = |d: f64| {
            let k = d / l;
            [mm(a[0] + k * (b[0] - a[0])), mm(a[1] + k * (b[1] - a[1]))]
        };
        out.push((a, point(at - cut / 2.0)));
        out.push((point(at + cut / 2.0), b));
    }
    out
}

impl World {
    /// A seeded floor plan ([`RoomsSpec`]), named `rooms-<seed>`.
    pub fn rooms(s: &RoomsSpec, seed: u64) -> World {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let bounds = s.bounds();
        let t = GENERATED_WALL_THICKNESS_M;
        let mut placed = Placed::default();
        for w in Obstacle::boundary_walls(&bounds, t, s.height_m) {
            placed.push(w, s.min_gap_m);
        }
        for (from, to) in inner_walls(&mut rng, s) {
            let wall = Obstacle::Wall {
                from,
                to,
                thickness_m: t,
                height_m: s.height_m,
            };
            placed.push(wall, s.min_gap_m);
        }
        let walls = placed.len();
        let rooms = (s.rows * s.cols) as f64;
        let beside_spec = Beside {
            area: bounds,
            size_m: [s.size_min_m, s.size_max_m],
            box_fraction: s.box_fraction,
            slot_m: [s.slot_min_m, s.slot_max_m],
            gap_m: s.min_gap_m,
            height_m: s.height_m,
        };
        for _ in 0..(s.furniture_per_room * rooms).round() as usize {
            for _ in 0..BESIDE_TRIES {
                let k = rng.random_range(0..walls);
                if beside(&mut rng, &mut placed, k, &beside_spec) {
                    break;
                }
            }
        }
        free_standing_world(
            &mut rng,
            placed,
            FreeStanding {
                count: (s.free_per_room * rooms).round() as usize,
                size_m: [s.size_min_m, s.size_max_m],
                box_fraction: s.box_fraction,
                gap_m: s.min_gap_m,
                height_m: s.height_m,
            },
            (format!("rooms-{seed}"), s.altitude_m, bounds),
        )
    }
}
