//! The geometry of the cruise brake's corridor (issue 19): whether a beam of a scan, a ray or
//! the nearest return of a sector, can lie in the corridor along the travel. Pure code.

use qavoid_sitl::contract::scan::Scan;

use crate::flight::sense::sensor::SensorLayout;

/// The width of the sector each beam of `scan` stands for, degrees: 45 for ArduPilot's 8
/// proximity sectors, 5 for OBSTACLE_DISTANCE's 72, 0 for rays (the simulator's 1° beams, or
/// a scan of no known layout).
pub fn sector_width_deg(scan: &Scan) -> f64 {
    match SensorLayout::of_scan(scan) {
        Some(SensorLayout::DistanceSensor8) => 360.0 / 8.0,
        Some(SensorLayout::ObstacleDistance72) => {
            qavoid_sitl::contract::wire::OBSTACLE_DISTANCE_SECTOR_DEG
        }
        Some(SensorLayout::Beams360) | None => 0.0,
    }
}

/// Whether a return at `range_m` somewhere within `half_rad` of `centre_rad` (relative to
/// the travel, left positive) can lie in the corridor: ahead of the vehicle, nearer ahead
/// than `need_m` and within `half_width_m` either side. The corridor holds the
/// directions whose angle off the travel lies between `lo` (nearer than acos(need / r)
/// lies beyond `need_m`) and `hi` (beyond asin(half width / r) lies outside the side).
pub fn arc_in_corridor(
    range_m: f64,
    centre_rad: f64,
    half_rad: f64,
    need_m: f64,
    half_width_m: f64,
) -> bool {
    const AHEAD_RAD: f64 = std::f64::consts::FRAC_PI_2 - 1e-6;
    let hi = if range_m <= half_width_m {
        AHEAD_RAD
    } else {
        (half_width_m / range_m).asin()
    };
    let lo = if range_m < need_m {
        0.0
    } else {
        (need_m / range_m).acos()
    };
    let (a, b) = (centre_rad - half_rad, centre_rad + half_rad);
    lo < hi && (a.max(lo) <= b.min(hi) || a.max(-hi) <= b.min(-lo))
}
