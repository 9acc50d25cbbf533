//! The simulated 360° planar lidar: a body-fixed fan of rays cast against the [`World`].
//!
//! Beam angles are measured from the vehicle's heading, **positive to the left** (counter-
//! clockwise seen from above), in degrees in (-180, 180] (SPEC "Frames and angles"). A beam that
//! returns nothing within range is `None`, never a magic number.

use crate::math::{Quat, Vec3};
use crate::world::World;

/// One beam of a scan.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Beam {
    /// Angle from the heading, degrees, left positive, in (-180, 180].
    pub angle_deg: f64,
    /// Range to the first return, metres; `None` when nothing is within range (or dropped out).
    pub range_m: Option<f64>,
}

/// A planar scan: beams in increasing index order (for the simulator: beam `i` at `i * 360/n`
/// degrees left of the heading, wrapped to (-180, 180]).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Scan {
    pub beams: Vec<Beam>,
    /// Maximum range of the sensor, metres (a return is always < this).
    pub max_range_m: f64,
}

/// Lidar parameters (part of the vehicle / sim config).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LidarConfig {
    /// Number of beams over 360° (default 360: 1° beams).
    #[serde(default = "default_beams")]
    pub beams: u32,
    /// Maximum range, metres (default 8.0).
    #[serde(default = "default_range")]
    pub range_m: f64,
    /// Standard deviation of Gaussian range noise, metres (default 0).
    #[serde(default)]
    pub noise_std_m: f64,
    /// Probability that a beam returns nothing (default 0).
    #[serde(default)]
    pub dropout_prob: f64,
}

fn default_beams() -> u32 {
    360
}
fn default_range() -> f64 {
    8.0
}

impl Default for LidarConfig {
    fn default() -> Self {
        Self {
            beams: default_beams(),
            range_m: default_range(),
            noise_std_m: 0.0,
            dropout_prob: 0.0,
        }
    }
}

/// The lidar: configuration plus precomputed beam directions.
#[derive(Debug, Clone)]
pub struct Lidar {
    pub config: LidarConfig,
}

impl Lidar {
    pub fn new(config: LidarConfig) -> Self {
        Self { config }
    }

    /// Scans `world` from a sensor at `pos_ned` with attitude `att` (body FRD -> NED), writing
    /// into `out` (reused to avoid allocation). `rng` drives noise and dropout.
    pub fn scan_into<R: rand::Rng>(
        &self,
        world: &World,
        pos_ned: &Vec3,
        att: &Quat,
        rng: &mut R,
        out: &mut Scan,
    ) {
        let _ = (world, pos_ned, att, rng, out);
        todo!("lidar ray casting: sitl world/lidar work package")
    }
}
