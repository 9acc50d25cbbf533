//! The static obstacle world: a bounded flight area, a spawn region, a flight altitude and
//! obstacles that are vertical extrusions standing on the floor (cylinders, yawed boxes, walls).
//!
//! Coordinates are local NED: `north_m`, `east_m`; heights are metres above the floor (z = 0).
//! The world is the simulator's map; the companion reads it too, for training and evaluation.
//!
//! # Layout
//! - [`shapes`]: [`Rect`], [`Obstacle`] and the limits every world file is checked against.
//! - [`map`]: [`World`] itself: the file (serde), its validation, the cached index.
//! - [`index`]: the spatial grid index ([`WorldIndex`]) that the lidar and the contact test
//!   share, so that their cost grows slowly with the obstacle count.
//! - [`queries`]: distances, contact (the crash ground truth), start sampling for the trainer,
//!   and the parry3d shapes ([`World::parry_compound`]) the analytic fast paths are tested
//!   against.
//! - [`gaps`]: the free gaps between obstacles ([`World::gaps_below`]), what a suite world's
//!   stated narrowest gap is checked against.
//! - [`generators`]: every seeded generator ([`Generator`]): forests and corridors (one
//!   [`CylinderField`]), orchards, fields of trees and boxes.
//!
//! No I/O except [`World::load`]; randomness is always an argument.

pub mod gaps;
pub mod generators;
pub mod index;
pub mod map;
pub mod queries;
pub mod shapes;

pub use gaps::Gap;
pub use generators::{
    CorridorSpec, CylinderField, FieldSpec, ForestSpec, Generator, OrchardSpec,
    GENERATED_WALL_THICKNESS_M,
};
pub use index::{Prim, WorldIndex};
pub use map::{World, SAMPLE_START_MAX_TRIES};
pub use shapes::{
    wall_rect, Footprint, Obstacle, Rect, WallRect, YawedRect, MAX_COORD_M,
    MAX_GENERATED_OBSTACLES, MAX_HEIGHT_M,
};
