//! qavoid's simulator: an obstacle world, a 6-DOF quadrotor with a PX4-like control cascade, a
//! 360° lidar, and a MAVLink autopilot that serves it like a PX4 or ArduPilot SITL.
//!
//! # Layout
//! The contract first, then the simulator in the data flow's order (the companion's state,
//! policy and safety sit on the other side of the wire):
//! ... setpoint -> autopilot -> cascade -> dynamics -> world -> scan -> (the wire) ...
//!
//! - [`contract`]: the `qavoid-contract` crate (`sitl/contract/`), what the companion and the
//!   simulator share, naming no simulator part (it cannot: it does not depend on this crate):
//!   geometry aliases and angle wrapping, the scan ([`contract::Scan`], [`contract::Beam`]),
//!   the MAVLink dialect and frame facts, the PX4/ArduPilot profile and mode tables, signing,
//!   the tlog format, TOML/file-IO helpers.
//! - [`state`]: the setpoint the controller tracks, the true body state and the estimate: the
//!   plain data the parts below hand each other.
//! - [`autopilot`]: the MAVLink autopilot (PX4 / ArduPilot profiles): takes setpoints and
//!   commands off the wire, flies a [`sim::Sim`], sends telemetry and the scan back.
//! - [`control`]: the PX4-like cascade, one file per loop, flying on the estimate.
//! - [`dynamics`]: the 6-DOF quadrotor (motors, drag, gravity, ground contact).
//! - [`estimator`], [`wind`]: truth vs estimate (noise, drift); constant wind and gusts.
//! - [`world`]: obstacles, bounds, spawn region, seeded generators; contact (crash ground truth).
//! - [`lidar`]: the body-fixed planar scan cast against the world (left-positive angles,
//!   `Option` ranges), filling the contract's scan.
//! - [`lidar_sim`]: that lidar for a *real* autopilot (PX4, ArduPilot SITL): it follows the
//!   vehicle's pose off the autopilot's telemetry and sends the scan back as the vehicle's
//!   sensor (`qavoid lidar-sim`).
//! - [`sim`]: the simulator facade over state, control, dynamics, estimator, wind, world and
//!   lidar; event-based moves for the trainer. None of its parts imports it.
//! - [`netem`]: a loopback UDP link impairment proxy (loss, delay, jitter, duplication,
//!   reordering, cut) for tests and for users testing their own setup.
//! - `fixtures` (feature `fixtures`): frame builders, bad datagrams and test worlds for tests,
//!   benches and fuzzing.
//!
//! No module here depends on the companion crate; in flight, MAVLink is the only link.
//! `scripts/check-imports --crate sitl` checks that the files import each other without
//! circles and that no part imports the facade built on it.

/// The contract, its own crate (`sitl/contract`, `qavoid-contract`), so that the compiler
/// holds what it may name; re-exported here so every `qavoid_sitl::contract::...` path stays.
pub use qavoid_contract as contract;

pub mod autopilot;
pub mod control;
pub mod dynamics;
pub mod estimator;
pub mod lidar;
pub mod lidar_sim;
pub mod netem;
pub mod sim;
pub mod state;
pub mod wind;
pub mod world;

#[cfg(feature = "fixtures")]
pub mod fixtures;
