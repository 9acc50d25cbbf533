//! qavoid's simulator: an obstacle world, a 6-DOF quadrotor with a PX4-like control cascade, a
//! 360° lidar, and a MAVLink autopilot that serves it like a PX4 or ArduPilot SITL.
//!
//! # Layout
//! - [`math`]: vector and angle types (nalgebra, f64, NED) used everywhere.
//! - [`config`]: TOML loading with errors naming file, field and allowed range; atomic writes.
//! - [`world`]: obstacles, bounds, spawn region, seeded generators; contact (crash ground truth).
//! - [`lidar`]: the body-fixed planar scan (left-positive angles, `Option` ranges).
//! - [`dynamics`]: the 6-DOF quadrotor (motors, drag, gravity, ground contact).
//! - [`control`]: the PX4-like cascade, one file per loop.
//! - [`estimator`], [`wind`]: truth vs estimate (noise, drift); constant wind and gusts.
//! - [`sim`]: the simulator facade, event-based moves for the trainer.
//! - [`autopilot`]: the MAVLink autopilot (PX4 / ArduPilot profiles) serving a [`sim::Sim`].
//! - [`tlog`]: MAVProxy-format telemetry logs.
//! - [`signing`]: MAVLink 2 signing keys, a signer and a verifier on raw frames (time as an argument).
//! - [`netem`]: a loopback UDP link impairment proxy (loss, delay, jitter, duplication,
//!   reordering, cut) for tests and for users testing their own setup.
//!
//! No module here depends on the companion crate; in flight, MAVLink is the only link.

pub mod autopilot;
pub mod config;
pub mod contract;
pub mod control;
pub mod dynamics;
pub mod estimator;
#[cfg(feature = "fixtures")]
pub mod fixtures;
pub mod lidar;
pub mod math;
pub mod netem;
pub mod signing;
pub mod sim;
pub mod state;
pub mod tlog;
pub mod wind;
pub mod world;
