//! Designable sensor (issue 11): the lidar as the vehicle delivers it. A table records the
//! layout it was trained on, and flight checks the vehicle sends that layout. (Training and
//! evaluation see the scan exactly as flight does through
//! [`SensorView`](crate::offline::view::SensorView).)
//!
//! - `beams360`: the simulator's 1° beams as they are (no vehicle sends this);
//! - `obstacle_distance72`: PX4-style OBSTACLE_DISTANCE, 72 sectors of 5°, cm;
//! - `distance_sensor8`: ArduPilot-style proximity, 8 DISTANCE_SENSOR sectors of 45°, cm.

use qavoid_sitl::contract::scan::{Beam, Scan};
use qavoid_sitl::contract::wire::{OBSTACLE_DISTANCE_SECTORS, OBSTACLE_DISTANCE_SECTOR_DEG};

/// A lidar layout.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SensorLayout {
    Beams360,
    ObstacleDistance72,
    DistanceSensor8,
}

impl SensorLayout {
    /// Beams in a delivered full scan.
    pub fn beams(self) -> usize {
        match self {
            SensorLayout::Beams360 => 360,
            SensorLayout::ObstacleDistance72 => OBSTACLE_DISTANCE_SECTORS,
            SensorLayout::DistanceSensor8 => 8,
        }
    }

    /// What a flight scan's beam count says the vehicle sends (`None`: none of these layouts:
    /// a partial scan, or another sensor).
    pub fn of_beam_count(n: usize) -> Option<SensorLayout> {
        [
            SensorLayout::Beams360,
            SensorLayout::ObstacleDistance72,
            SensorLayout::DistanceSensor8,
        ]
        .into_iter()
        .find(|l| l.beams() == n)
    }

    /// The layout in words.
    pub fn describe(self) -> &'static str {
        match self {
            SensorLayout::Beams360 => "the simulator's 360 beams of 1°",
            SensorLayout::ObstacleDistance72 => "OBSTACLE_DISTANCE, 72 sectors of 5°",
            SensorLayout::DistanceSensor8 => "DISTANCE_SENSOR proximity, 8 sectors of 45°",
        }
    }

    /// The name used in files and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            SensorLayout::Beams360 => "beams360",
            SensorLayout::ObstacleDistance72 => "obstacle_distance72",
            SensorLayout::DistanceSensor8 => "distance_sensor8",
        }
    }

    /// The layout of a [`SensorLayout::name`] (the command line's `--sensor`); `Err` lists
    /// the names.
    pub fn parse(s: &str) -> Result<SensorLayout, String> {
        use SensorLayout::*;
        [Beams360, ObstacleDistance72, DistanceSensor8]
            .into_iter()
            .find(|l| l.name() == s)
            .ok_or_else(|| {
                format!("`{s}`: expected beams360, obstacle_distance72 or distance_sensor8")
            })
    }
}

/// Width of one ArduPilot proximity sector (DISTANCE_SENSOR orientations 0..7), degrees.
pub const PROXIMITY_SECTOR_DEG: f64 = 45.0;
/// Angles closer than this are the same direction, degrees (the decoder writes exact centres).
const ANGLE_EPS_DEG: f64 = 1e-6;

impl SensorLayout {
    /// The layout a flight scan is in, read from where its beams point (not their count: a
    /// sector may be unknown or not yet heard): beams only at multiples of 45° and at most 8
    /// are ArduPilot's proximity sectors; only at 5° sector centres (2.5 + 5k, clockwise) and at
    /// most 72, OBSTACLE_DISTANCE; more than 72 beams, the simulator's. `None`: an empty scan,
    /// or another sensor.
    pub fn of_scan(scan: &Scan) -> Option<SensorLayout> {
        let n = scan.beams.len();
        let on_grid = |step: f64, offset: f64| {
            scan.beams.iter().all(|b| {
                let cw = (-b.angle_deg).rem_euclid(360.0);
                let k = ((cw - offset) / step).round();
                ((cw - offset) - k * step).abs() < ANGLE_EPS_DEG
            })
        };
        if n == 0 {
            None
        } else if n <= 8 && on_grid(PROXIMITY_SECTOR_DEG, 0.0) {
            Some(SensorLayout::DistanceSensor8)
        } else if n <= OBSTACLE_DISTANCE_SECTORS
            && on_grid(
                OBSTACLE_DISTANCE_SECTOR_DEG,
                OBSTACLE_DISTANCE_SECTOR_DEG / 2.0,
            )
        {
            Some(SensorLayout::ObstacleDistance72)
        } else if n > OBSTACLE_DISTANCE_SECTORS {
            Some(SensorLayout::Beams360)
        } else {
            None
        }
    }

    /// How a table trained on this layout reads scans of `flown`.
    pub fn fit(self, flown: SensorLayout) -> ScanFit {
        use SensorLayout::*;
        match (self, flown) {
            (a, b) if a == b => ScanFit::AsIs,
            // What the project has always done: SPEC puts the paper's borders on 5° sector
            // borders, so 72 sectors read like the 360 beams trained on.
            (Beams360, ObstacleDistance72) => ScanFit::AsIs,
            // A finer scan reduced to the trained sectors: the nearest return in each, as the
            // autopilot itself reduces its lidar (ArduPilot's AP_Proximity boundaries).
            (DistanceSensor8, ObstacleDistance72 | Beams360) | (ObstacleDistance72, Beams360) => {
                ScanFit::Reduce
            }
            // A coarser scan cannot be refined: the table's inputs would be made up.
            _ => ScanFit::Refuse,
        }
    }
}

/// What flight does with a scan of another layout than the table's.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ScanFit {
    /// Read it as it is.
    AsIs,
    /// Reduce it to the table's sectors first ([`reduce`]).
    Reduce,
    /// It cannot be read: coarser than what the table was trained on.
    Refuse,
}

/// `scan` reduced to `to`'s sectors into `out` (in angle order): each sector's nearest return (none if nothing
/// of the sector is in range; the sector left out if no beam of it was known). 8 sectors are
/// centred on 0°, 45°, ... (boundaries at ±22.5°, as ArduPilot's proximity and the SITL's
/// DISTANCE_SENSOR encoder), 72 on 2.5° + 5k clockwise (OBSTACLE_DISTANCE's). `to` =
/// [`SensorLayout::Beams360`] copies.
pub fn reduce(scan: &Scan, to: SensorLayout, out: &mut Scan) {
    out.max_range_m = scan.max_range_m;
    out.beams.clear();
    let (n, width, first_centre) = match to {
        SensorLayout::Beams360 => {
            out.beams.extend_from_slice(&scan.beams);
            return;
        }
        SensorLayout::DistanceSensor8 => (8, PROXIMITY_SECTOR_DEG, 0.0),
        SensorLayout::ObstacleDistance72 => (
            OBSTACLE_DISTANCE_SECTORS,
            OBSTACLE_DISTANCE_SECTOR_DEG,
            OBSTACLE_DISTANCE_SECTOR_DEG / 2.0,
        ),
    };
    // per sector: known at all, nearest return
    let mut known = [false; OBSTACLE_DISTANCE_SECTORS];
    let mut nearest: [Option<f64>; OBSTACLE_DISTANCE_SECTORS] = [None; OBSTACLE_DISTANCE_SECTORS];
    for b in &scan.beams {
        let cw = (-b.angle_deg - first_centre + width / 2.0).rem_euclid(360.0);
        let k = ((cw / width).floor() as usize).min(n - 1);
        known[k] = true;
        if let Some(r) = b.range_m.filter(|r| r.is_finite() && *r < scan.max_range_m) {
            nearest[k] = Some(nearest[k].map_or(r, |m: f64| m.min(r)));
        }
    }
    for k in 0..n {
        if known[k] {
            let cw = first_centre + k as f64 * width;
            let left = -cw;
            out.beams.push(Beam {
                angle_deg: if left <= -180.0 { left + 360.0 } else { left },
                range_m: nearest[k],
            });
        }
    }
    // In angle order, as the companion's scan assembler gives them.
    out.beams
        .sort_unstable_by(|a, b| a.angle_deg.total_cmp(&b.angle_deg));
}
