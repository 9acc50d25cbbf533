//! Every seeded world generator, in one place: world geometry is the simulator's. A
//! [`Generator`] is one of them with its spec; [`Generator::build`] gives the world of a seed.
//! Same spec and seed, same world; randomness comes from the seed only.
//!
//! - [`cylinders`]: the forest and the corridor, both a [`CylinderField`] in an area;
//! - [`orchard`]: trees on a jittered grid (long straight lanes);
//! - [`field`]: cylinders and yawed boxes at random (trees, box buildings, mixed);
//! - [`walls`]: long and L-shaped walls, obstacles against and near them (slots);
//! - [`rooms`]: a floor plan of rooms and doors, with furniture by the walls;
//! - [`clutter`]: pieces 0.1-3 m across (cylinders, boxes, convex polygons), mixed gaps;
//! - [`vary`]: any of these with numbers of its spec drawn per seed (domain randomization).
//!
//! [`place`] holds the placement they share (every gap checked against real surfaces).

pub mod clutter;
mod common;
pub mod cylinders;
pub mod field;
mod generator;
pub mod orchard;
mod place;
pub mod rooms;
pub mod walls;

pub use clutter::ClutterSpec;
pub use common::GENERATED_WALL_THICKNESS_M;
pub use cylinders::{CorridorSpec, CylinderField, ForestSpec};
pub use field::FieldSpec;
pub use generator::{Generator, VarySpec};
pub use orchard::OrchardSpec;
pub use rooms::RoomsSpec;
pub use walls::WallsSpec;
