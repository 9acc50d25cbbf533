//! Lidar over MAVLink -> the left-positive [`Scan`] perception takes. Pure: no I/O, no clock
//! (every call gets `now_s`).
//!
//! Conventions, once, at this boundary (SPEC "Frames and angles"):
//! - OBSTACLE_DISTANCE element `i` is a beam at **clockwise** angle `angle_offset + i *
//!   increment` degrees (the centre of its sector), from the vehicle's heading for
//!   `MAV_FRAME_BODY_FRD`, from north for the north-aligned frames (`GLOBAL*`, `LOCAL_NED`: the
//!   vehicle yaw is subtracted). It becomes `angle_deg = -cw`, wrapped to (-180, 180].
//! - `increment_f` wins over `increment` when non-zero (the MAVLink spec).
//! - `UINT16_MAX` = unknown: the beam is left out of the scan (perception sees no beam there).
//! - `>= max_distance` (senders write `max_distance + 1`) = nothing in range: `range_m: None`.
//! - `< min_distance` (including 0, "practically touching", which ArduPilot drops): treated as
//!   the nearest valid reading, `min_distance`. Dropping it, as ArduPilot does, would make an
//!   obstacle that is too close vanish; reporting the minimum keeps it the nearest thing seen.
//! - DISTANCE_SENSOR (ArduPilot's proximity sectors): orientation `MAV_SENSOR_ROTATION_NONE` =
//!   forward, `YAW_45` = 45° clockwise (right), ... `YAW_315` = 45° left; one beam per sector at
//!   its centre, each standing for a 45° sector. Other orientations (up, down) are ignored.
//!
//! Messages that cover parts of the circle are merged: a new beam replaces the older beams
//! inside its own sector (half an increment either side), unless its sensor timestamp is older
//! (UDP reorders). Beams older than [`BEAM_MAX_AGE_S`] are dropped.
//!
//! A message with invalid fields (no increment, NaN or huge increment_f / angle_offset,
//! min > max, max = 0, an unsupported frame, a north-aligned frame without a finite vehicle
//! yaw) never panics: it is rejected and counted, and the scan is left as it was (nothing is
//! made up from it; older beams still age out after [`BEAM_MAX_AGE_S`]).
//!
//! "Unknown, not made up", precisely: a sector gets a beam only from an element the message
//! can place, i.e. a valid message, an element that is not `UINT16_MAX`, and an element within
//! the first full turn (`360 / increment`). Every other sector is unknown: no beam, so
//! perception sees nothing there rather than a made-up range. Held by the property tests in
//! `lidar/tests.rs` and by the `obstacle_distance_to_scan` fuzz target.

use mavlink::dialects::ardupilotmega::{
    MavFrame, MavSensorOrientation, DISTANCE_SENSOR_DATA, OBSTACLE_DISTANCE_DATA,
};
use qavoid_sitl::contract::geometry::wrap_180;
use qavoid_sitl::contract::scan::{Beam, Scan};

/// OBSTACLE_DISTANCE / DISTANCE_SENSOR: "unknown, no data" (MAVLink spec).
pub const UNKNOWN_CM: u16 = u16::MAX;
/// A beam older than this is dropped from the merged scan, seconds (PX4's collision prevention
/// uses the same 0.5 s: `RANGE_STREAM_TIMEOUT_US`).
pub const BEAM_MAX_AGE_S: f64 = 0.5;
/// A sensor timestamp this far behind the one it would replace means the sender restarted its
/// clock (a reboot), not a reordered packet: accept it, microseconds.
const CLOCK_RESET_US: u64 = 1_000_000;
/// Width of one ArduPilot proximity sector, degrees.
pub const DISTANCE_SENSOR_SECTOR_DEG: f64 = 45.0;

/// Why a lidar message was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LidarReject {
    #[error("OBSTACLE_DISTANCE has no angular increment (increment = 0 and increment_f = 0)")]
    NoIncrement,
    #[error("OBSTACLE_DISTANCE increment {0} deg is not in (0, 360]")]
    BadIncrement(f64),
    #[error("OBSTACLE_DISTANCE angle_offset {0} deg is not finite in [-360, 360]")]
    BadOffset(f64),
    #[error("min_distance {min_cm} cm > max_distance {max_cm} cm (or max_distance = 0)")]
    BadLimits { min_cm: u16, max_cm: u16 },
    #[error("OBSTACLE_DISTANCE frame {0:?} is not supported (use MAV_FRAME_BODY_FRD, or a north-aligned frame)")]
    UnsupportedFrame(MavFrame),
    /// A north-aligned message cannot be turned into the body frame without a heading.
    #[error("OBSTACLE_DISTANCE frame {0:?} is north-aligned but the vehicle yaw is unknown or not finite")]
    NoHeading(MavFrame),
}

/// One converted beam, with the sector it stands for and when it was measured.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SectorBeam {
    /// Body frame, degrees, left positive, in (-180, 180].
    pub angle_deg: f64,
    /// Half the sector width this beam stands for, degrees.
    pub half_width_deg: f64,
    pub range_m: Option<f64>,
    /// The sender's timestamp, microseconds (its clock).
    pub sensor_time_us: u64,
    /// When we received it, seconds (our clock).
    pub recv_s: f64,
}

/// Converts one reading in cm with the message's limits (rules in the module docs).
/// `None` = unknown (leave the beam out); `Some(None)` = free; `Some(Some(r))` = a return.
fn range_of(d_cm: u16, min_cm: u16, max_cm: u16) -> Option<Option<f64>> {
    if d_cm == UNKNOWN_CM {
        None
    } else if d_cm >= max_cm {
        Some(None)
    } else {
        Some(Some(f64::from(d_cm.max(min_cm)) / 100.0))
    }
}

/// Is this frame north-aligned (angles from north), body-aligned, or unsupported?
fn frame_yaw_offset_deg(frame: MavFrame, vehicle_yaw_rad: f64) -> Result<f64, LidarReject> {
    #[allow(deprecated)]
    match frame {
        MavFrame::MAV_FRAME_BODY_FRD => Ok(0.0),
        MavFrame::MAV_FRAME_GLOBAL
        | MavFrame::MAV_FRAME_LOCAL_NED
        | MavFrame::MAV_FRAME_GLOBAL_INT
        | MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT
        | MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
        | MavFrame::MAV_FRAME_GLOBAL_TERRAIN_ALT
        | MavFrame::MAV_FRAME_GLOBAL_TERRAIN_ALT_INT => {
            let yaw_deg = vehicle_yaw_rad.to_degrees();
            if yaw_deg.is_finite() {
                Ok(yaw_deg)
            } else {
                Err(LidarReject::NoHeading(frame))
            }
        }
        other => Err(LidarReject::UnsupportedFrame(other)),
    }
}

/// OBSTACLE_DISTANCE -> beams in the body frame, left positive. `vehicle_yaw_rad` (NED, from
/// north, clockwise) is used only for north-aligned frames.
pub fn obstacle_distance_beams(
    m: &OBSTACLE_DISTANCE_DATA,
    vehicle_yaw_rad: f64,
    recv_s: f64,
    out: &mut Vec<SectorBeam>,
) -> Result<f64, LidarReject> {
    out.clear();
    let inc_deg = if m.increment_f != 0.0 {
        f64::from(m.increment_f)
    } else if m.increment != 0 {
        f64::from(m.increment)
    } else {
        return Err(LidarReject::NoIncrement);
    };
    if !(inc_deg.is_finite() && inc_deg > 0.0 && inc_deg <= 360.0) {
        return Err(LidarReject::BadIncrement(inc_deg));
    }
    let offset_deg = f64::from(m.angle_offset);
    if !(offset_deg.is_finite() && offset_deg.abs() <= 360.0) {
        return Err(LidarReject::BadOffset(offset_deg));
    }
    if m.max_distance == 0 || m.min_distance > m.max_distance {
        return Err(LidarReject::BadLimits {
            min_cm: m.min_distance,
            max_cm: m.max_distance,
        });
    }
    let frame_offset_deg = frame_yaw_offset_deg(m.frame, vehicle_yaw_rad)?;
    // Elements past one full turn would alias earlier ones: only the first 360/inc count.
    let n = ((360.0 / inc_deg + 1e-9).floor() as usize).clamp(1, m.distances.len());
    for (i, &d_cm) in m.distances.iter().take(n).enumerate() {
        let Some(range_m) = range_of(d_cm, m.min_distance, m.max_distance) else {
            continue;
        };
        let cw_deg = offset_deg + i as f64 * inc_deg - frame_offset_deg;
        out.push(SectorBeam {
            angle_deg: wrap_180(-cw_deg),
            half_width_deg: inc_deg / 2.0,
            range_m,
            sensor_time_us: m.time_usec,
            recv_s,
        });
    }
    Ok(f64::from(m.max_distance) / 100.0)
}

/// DISTANCE_SENSOR from a horizontal orientation -> one beam; `Ok(None)` for orientations that
/// are not in the horizontal plane (up/down: not part of the scan).
pub fn distance_sensor_beam(
    m: &DISTANCE_SENSOR_DATA,
    recv_s: f64,
) -> Result<Option<(SectorBeam, f64)>, LidarReject> {
    use MavSensorOrientation as O;
    let cw_deg = match m.orientation {
        O::MAV_SENSOR_ROTATION_NONE => 0.0,
        O::MAV_SENSOR_ROTATION_YAW_45 => 45.0,
        O::MAV_SENSOR_ROTATION_YAW_90 => 90.0,
        O::MAV_SENSOR_ROTATION_YAW_135 => 135.0,
        O::MAV_SENSOR_ROTATION_YAW_180 => 180.0,
        O::MAV_SENSOR_ROTATION_YAW_225 => 225.0,
        O::MAV_SENSOR_ROTATION_YAW_270 => 270.0,
        O::MAV_SENSOR_ROTATION_YAW_315 => 315.0,
        _ => return Ok(None),
    };
    if m.max_distance == 0 || m.min_distance > m.max_distance {
        return Err(LidarReject::BadLimits {
            min_cm: m.min_distance,
            max_cm: m.max_distance,
        });
    }
    let Some(range_m) = range_of(m.current_distance, m.min_distance, m.max_distance) else {
        return Ok(None);
    };
    Ok(Some((
        SectorBeam {
            angle_deg: wrap_180(-cw_deg),
            half_width_deg: DISTANCE_SENSOR_SECTOR_DEG / 2.0,
            range_m,
            sensor_time_us: u64::from(m.time_boot_ms) * 1000,
            recv_s,
        },
        f64::from(m.max_distance) / 100.0,
    )))
}

/// Angular distance between two angles in degrees, in [0, 180].
fn angle_between_deg(a: f64, b: f64) -> f64 {
    wrap_180(a - b).abs()
}

/// Merges partial lidar messages into one scan; counts what it refused.
#[derive(Debug, Clone, Default)]
pub struct ScanAssembler {
    beams: Vec<SectorBeam>,
    max_range_m: f64,
    /// When the last accepted message arrived, seconds (our clock).
    pub last_update_s: Option<f64>,
    /// Messages accepted / refused since the start.
    pub accepted: u64,
    pub rejected: u64,
    /// The last refusal, for the warning.
    pub last_reject: Option<LidarReject>,
    scratch: Vec<SectorBeam>,
}

impl ScanAssembler {
    pub fn new() -> Self {
        Self::default()
    }

    /// Adds an OBSTACLE_DISTANCE message received at `recv_s`.
    pub fn add_obstacle_distance(
        &mut self,
        m: &OBSTACLE_DISTANCE_DATA,
        vehicle_yaw_rad: f64,
        recv_s: f64,
    ) -> Result<(), LidarReject> {
        let mut scratch = std::mem::take(&mut self.scratch);
        let r = obstacle_distance_beams(m, vehicle_yaw_rad, recv_s, &mut scratch);
        let out = match r {
            Ok(max_range_m) => {
                let full_circle = scratch.len() as f64
                    * scratch.first().map_or(0.0, |b| 2.0 * b.half_width_deg)
                    >= 360.0 - 1e-6;
                if full_circle && self.beams.iter().all(|b| b.sensor_time_us <= m.time_usec) {
                    // The common case (one message, whole circle): replace everything.
                    self.beams.clear();
                    self.beams.extend_from_slice(&scratch);
                } else {
                    for b in &scratch {
                        self.merge(*b);
                    }
                }
                self.accept(max_range_m, recv_s);
                Ok(())
            }
            Err(e) => Err(self.reject(e)),
        };
        self.scratch = scratch;
        out
    }

    /// Adds a DISTANCE_SENSOR message received at `recv_s`.
    pub fn add_distance_sensor(
        &mut self,
        m: &DISTANCE_SENSOR_DATA,
        recv_s: f64,
    ) -> Result<(), LidarReject> {
        match distance_sensor_beam(m, recv_s) {
            Ok(Some((b, max_range_m))) => {
                self.merge(b);
                self.accept(max_range_m, recv_s);
                Ok(())
            }
            Ok(None) => Ok(()),
            Err(e) => Err(self.reject(e)),
        }
    }

    fn accept(&mut self, max_range_m: f64, recv_s: f64) {
        self.max_range_m = max_range_m;
        self.last_update_s = Some(recv_s);
        self.accepted += 1;
    }

    fn reject(&mut self, e: LidarReject) -> LidarReject {
        self.rejected += 1;
        self.last_reject = Some(e.clone());
        e
    }

    /// A new beam replaces older beams within its own sector.
    fn merge(&mut self, b: SectorBeam) {
        let mut newer_exists = false;
        self.beams.retain(|old| {
            let overlaps = angle_between_deg(old.angle_deg, b.angle_deg) < b.half_width_deg;
            if !overlaps {
                return true;
            }
            let reordered = old.sensor_time_us > b.sensor_time_us
                && old.sensor_time_us - b.sensor_time_us < CLOCK_RESET_US;
            if reordered {
                newer_exists = true;
            }
            reordered
        });
        if !newer_exists {
            self.beams.push(b);
        }
    }

    /// The merged scan at `now_s` (beams older than [`BEAM_MAX_AGE_S`] dropped), sorted by
    /// angle; `None` when no beam is fresh.
    pub fn scan(&self, now_s: f64, out: &mut Scan) -> bool {
        out.beams.clear();
        out.max_range_m = self.max_range_m;
        out.beams.extend(
            self.beams
                .iter()
                .filter(|b| now_s - b.recv_s <= BEAM_MAX_AGE_S)
                .map(|b| Beam {
                    angle_deg: b.angle_deg,
                    range_m: b.range_m,
                }),
        );
        out.beams
            .sort_by(|a, b| a.angle_deg.total_cmp(&b.angle_deg));
        !out.beams.is_empty()
    }

    /// Seconds since the last accepted message, `None` if none yet.
    pub fn age_s(&self, now_s: f64) -> Option<f64> {
        self.last_update_s.map(|t| now_s - t)
    }
}

#[cfg(test)]
mod tests;
