//! A simulated lidar for a real autopilot: the simulator's lidar playing a sensor on a vehicle
//! that a real PX4 or ArduPilot SITL flies. The real SITLs model flat ground and no obstacle
//! sensor, so nothing could be flown among obstacles on them; this places the autopilot's
//! local origin at a spawn point of a world file, follows the vehicle's pose from the
//! autopilot's own telemetry ([`pose`]), casts the same [`Lidar`] (model, noise, dropout) that
//! `qavoid sitl` casts, and sends the scan as a lidar on the vehicle would appear on the wire:
//! OBSTACLE_DISTANCE for PX4 (PX4 forwards it from its GCS link to its offboard link, both
//! links start with `-f`), the eight 45° DISTANCE_SENSOR sectors for ArduPilot, each as the
//! vehicle's system id with a peripheral component id.
//!
//! [`caster`] is pure (the pose in, the messages out; randomness from a seed); [`link`] holds
//! the loop over a MAVLink connection. No part of the companion is involved: in flight the
//! companion reads the scan off its own link like any lidar's.

pub mod caster;
pub mod link;
pub mod pose;

pub use caster::*;
pub use pose::{PoseTracker, VehiclePose};

#[cfg(test)]
mod tests;
