//! qavoid's simulator: an obstacle world, a 6-DOF quadrotor with a PX4-like control cascade, a
//! 360° lidar, and a MAVLink autopilot that serves it like a PX4 or ArduPilot SITL.
//!
//! # Layout
//! - [`math`]: vector and angle types (nalgebra, f64, NED) used everywhere.
//! - [`config`]: TOML loading with errors naming file, field and allowed range; atomic writes.
//! - [`world`]: obstacles, bounds, spawn region; contact (ground truth for crashes).
//! - [`lidar`]: the body-fixed planar scan (left-positive angles, `Option` ranges).
//! - [`sim`]: the simulator facade (dynamics + control + estimator + lidar), event-based moves.
//!
//! No module here depends on the companion crate; in flight, MAVLink is the only link.

pub mod config;
pub mod lidar;
pub mod math;
pub mod sim;
pub mod world;
