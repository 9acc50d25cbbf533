//! The contract the companion and the simulator share: everything on the wire or in a file
//! that both sides read, and nothing of the simulator itself (no world, lidar, dynamics,
//! control, estimator, wind, sim, autopilot or netem here; those import from this, never the
//! other way round).
//!
//! # Layout
//! - [`wire`]: the MAVLink dialect ([`mav`]) and frame layout facts (`packet_len`).

pub mod wire;

pub use wire::mav;
