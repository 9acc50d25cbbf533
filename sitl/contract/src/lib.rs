//! The contract the companion and the simulator share (`qavoid-contract`, also reached as
//! `qavoid_sitl::contract`): everything on the wire or in a file that both sides read, and
//! nothing of the simulator itself. This crate does not depend on the simulator crate, so the
//! compiler keeps any module here from naming a simulator part (world, lidar, dynamics,
//! control, estimator, wind, state, sim, autopilot, netem); those import from the contract,
//! never the other way round, so the companion's flight side can depend on this alone.
//!
//! # Layout
//! - [`geometry`]: vector and angle types (nalgebra, f64, NED) and angle wrapping.
//! - [`scan`]: the planar scan ([`Scan`], [`Beam`]) and the one model of a beam's faults.
//! - [`wire`]: the MAVLink dialect ([`mav`]) and frame layout facts (`packet_len`).
//! - [`profile`], [`modes`]: which firmware ([`Profile`]) and its flight-mode encodings (PX4's
//!   custom mode, ArduCopter's mode numbers).
//! - [`signing`]: MAVLink 2 signing keys, a signer and a verifier on raw frames (time as an
//!   argument).
//! - [`tlog`]: MAVProxy-format telemetry logs.
//! - [`config`]: TOML loading with errors naming file, field and allowed range; atomic writes.

pub mod config;
pub mod geometry;
pub mod modes;
pub mod profile;
pub mod scan;
pub mod signing;
pub mod tlog;
pub mod wire;

pub use profile::Profile;
pub use scan::{Beam, Scan};
pub use wire::mav;
