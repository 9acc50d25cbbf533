//! The planar scan both sides read: the simulator's lidar fills it, the companion's perception
//! reads it (from OBSTACLE_DISTANCE in flight). Beam angles are measured from the vehicle's
//! heading, **positive to the left**, in degrees in (-180, 180] (SPEC "Frames and angles"); a beam
//! that returns nothing within range is `None`, never a magic number. Also the one model of a
//! beam's faults ([`read_beam`]: dropout and noise), pure, randomness as an argument.

use rand_distr::{Distribution, StandardNormal};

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

/// What one beam reads through the sensor's faults (see [`read_beam`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum BeamReading {
    /// A return at this range, metres (in `[0, range_m)`).
    Return(f64),
    /// Nothing within range.
    Nothing,
    /// The beam dropped out: no data at all. The simulator's scan reports it as nothing in
    /// range; a fault model that must tell "unknown" from "free" (MAVLink's UINT16_MAX) can.
    Dropped,
}

/// One beam through dropout and noise: the single model of both, used by [`Lidar::scan_into`]
/// and by the companion's evaluation faults, so training and evaluation corrupt ranges alike.
///
/// `exact_m` is the geometric range (`None`: nothing within `range_m`). First the beam drops
/// out with probability `dropout_prob` (one uniform draw when `dropout_prob > 0`, for every
/// beam); then a remaining return gets Gaussian noise of `noise_std_m` (one normal draw when
/// `noise_std_m > 0`). A noisy range below 0 reads 0; one at or beyond `range_m` reads
/// nothing, as a real sensor reports nothing past its maximum range. Noise never turns a miss
/// into a return.
pub fn read_beam<R: rand::Rng + ?Sized>(
    exact_m: Option<f64>,
    range_m: f64,
    dropout_prob: f64,
    noise_std_m: f64,
    rng: &mut R,
) -> BeamReading {
    if dropout_prob > 0.0 && rng.random::<f64>() < dropout_prob {
        return BeamReading::Dropped;
    }
    match exact_m {
        None => BeamReading::Nothing,
        Some(x) if noise_std_m > 0.0 => {
            let z: f64 = StandardNormal.sample(rng);
            let x = x + noise_std_m * z;
            if x >= range_m {
                BeamReading::Nothing
            } else {
                BeamReading::Return(x.max(0.0))
            }
        }
        Some(x) => BeamReading::Return(x),
    }
}
