//! Finer sight from coarse sectors (issue 19): a memory of the free space that ArduPilot's 8
//! proximity sectors prove, read back as OBSTACLE_DISTANCE's 72 sectors of 5°.
//!
//! Why: a DISTANCE_SENSOR sector says "the nearest return in these 45° is at r". Read alone it
//! is an arc 45° wide, and the cruise brake must assume the return lies anywhere on it: a post
//! 1.5 m beside the travel blocks 4 m/s from 8.8 m on, as if it stood in the way. On the same
//! legs through ArduPilot's post field, the same design flies 16.1 s per leg with 5° sectors
//! and 25.6 s with 45° ones (docs/RESULTS.md). But each reading also proves that everything in
//! its sector nearer than r is free. As the vehicle moves and turns, the sectors sweep over
//! the same ground from other places, and the free space they prove narrows down where the
//! returns can be: this is the wide-beam carving of sonar occupancy grids (Moravec and Elfes,
//! "High resolution maps from wide angle sonar", 1985), written small.
//!
//! The rule is conservative by construction: a cell is free only while a reading proved it
//! free within the last `forget_s` seconds (a static world, a pose without drift); every
//! other cell, never seen or seen long ago, counts as a possible return. A synthetic beam
//! reads the distance to the first cell of its 5° that is not proved free, so it never reads
//! farther than the world allows; where nothing was proved it reads the sector's own arc.
//!
//! The grid is a square window of `window_m` about the vehicle, recentred when the vehicle
//! passes a quarter of it, keeping what the old and the new window share. Pure: time
//! (`now_s`) is an argument.

use qavoid_sitl::contract::config::{Check, ConfigError};
use qavoid_sitl::contract::geometry::wrap_pi;
use qavoid_sitl::contract::scan::{Beam, Scan};
use qavoid_sitl::contract::wire::{OBSTACLE_DISTANCE_SECTORS, OBSTACLE_DISTANCE_SECTOR_DEG};

use crate::flight::policy::cruise_corridor::sector_width_deg;
use crate::flight::pose::Pose;

/// A cell nearer the vehicle than this is its own body: always free, metres.
const BODY_M: f64 = 0.4;

/// A reading carves free only up to this much short of its range, metres: the return's own
/// cell, the reading's noise (ArduPilot's simulated RPLidar: about 0.15 m) and a cell's half
/// diagonal.
const CARVE_MARGIN_M: f64 = 0.35;

/// Within this much of a sector's edge, degrees, a cell is carved only as far as both sectors
/// beside the edge read: the yaw the scan was read at and the yaw of the pose it is placed
/// with differ by up to a scan period's sweep (67°/s x 0.05 s), so a return at the edge may
/// belong to either.
const CARVE_GUARD_DEG: f64 = 4.0;

/// How long a fresh "nothing in range" proves its sector free, seconds: less than a decision
/// period (0.2 s), so it counts at the decision it is read at and is not remembered.
const NOTHING_NOW_S: f64 = 0.05;

/// A beam that has read nothing in range this long, seconds, proves its sector free for
/// `forget_s` like a return (the dropouts of ArduPilot's faces seen lasted 0.3-0.5 s).
const NOTHING_TRUSTED_AFTER_S: f64 = 1.0;

/// A return repeated exactly after the vehicle moved this far is stale, metres.
const STALE_MOVE_M: f64 = 0.2;

/// Sub-rays per synthetic 5° beam: one every degree, so a cell of 0.25 m at 14 m is not
/// stepped over between two of them.
const RAYS_PER_BEAM: usize = 6;

/// `[design.cruise.sector_map]`: how long free space is remembered and how the yaw sweeps.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SectorMapDesign {
    /// Grid cell, metres.
    pub cell_m: f64,
    /// Free space proved this long ago is forgotten, seconds of vehicle time (bounds what a
    /// drifting position estimate can carve wrongly).
    pub forget_s: f64,
    /// The side of the square window remembered about the vehicle, metres.
    pub window_m: f64,
    /// The yaw swings this far either side of the travel, degrees (0: yaw along the travel):
    /// a turning sector sweeps its edge across the returns, which narrows them down where
    /// travel alone cannot (a post ahead stays in the front sector until it is 2.4 times its
    /// side offset away).
    #[serde(default)]
    pub sweep_deg: f64,
    /// One swing left, right and back, seconds of vehicle time.
    #[serde(default = "default_sweep_period_s")]
    pub sweep_period_s: f64,
}

fn default_sweep_period_s() -> f64 {
    1.2
}

impl SectorMapDesign {
    /// The yaw swing this design flies.
    pub fn sweep(&self) -> YawSweep {
        YawSweep {
            amplitude_deg: self.sweep_deg,
            period_s: self.sweep_period_s,
        }
    }

    pub fn validate(&self, c: &Check, prefix: &str) -> Result<(), ConfigError> {
        c.range(&format!("{prefix}.cell_m"), self.cell_m, 0.05, 1.0)?;
        c.range(&format!("{prefix}.forget_s"), self.forget_s, 0.1, 60.0)?;
        c.range(&format!("{prefix}.window_m"), self.window_m, 10.0, 200.0)?;
        c.range(&format!("{prefix}.sweep_deg"), self.sweep_deg, 0.0, 45.0)?;
        c.range(
            &format!("{prefix}.sweep_period_s"),
            self.sweep_period_s,
            0.2,
            10.0,
        )
    }
}

/// A yaw swinging about the travel (the sector map's sweep): zero amplitude is yaw along the
/// travel.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct YawSweep {
    pub amplitude_deg: f64,
    pub period_s: f64,
}

impl YawSweep {
    /// The yaw offset from the travel at `now_s` (vehicle seconds), radians: a triangle wave,
    /// so the sweep rate is constant (ArduCopter slews its yaw at ATC_SLEW_YAW, 60°/s by
    /// default; 4 x 20° per 1.2 s is 67°/s).
    pub fn offset_rad(&self, now_s: f64) -> f64 {
        if self.amplitude_deg <= 0.0 || self.period_s <= 0.0 {
            return 0.0;
        }
        let phase = (now_s / self.period_s).rem_euclid(1.0);
        let tri = if phase < 0.25 {
            4.0 * phase
        } else if phase < 0.75 {
            2.0 - 4.0 * phase
        } else {
            4.0 * phase - 4.0
        };
        self.amplitude_deg.to_radians() * tri
    }
}

/// What one beam read last: its angle (tenths of a degree), its last return and where the
/// vehicle was when that value was first read (a value repeated while the vehicle moves is
/// stale), and since when it has read nothing in range (`None`: it read a return last).
#[derive(Debug, Clone, Copy)]
struct LastReading {
    key: i32,
    range_m: Option<f64>,
    first_at_ne_m: (f64, f64),
    nothing_since_s: Option<f64>,
}

/// See the module doc.
#[derive(Debug, Clone)]
pub struct SectorMap {
    design: SectorMapDesign,
    /// Cells per side (odd), and the NED cell index of the window's centre.
    side: usize,
    centre: (i64, i64),
    /// Per cell: until when it is proved free, vehicle seconds (NEG_INFINITY: never).
    free_until_s: Vec<f64>,
    /// The sensor's maximum range, metres (from the last scan).
    max_range_m: f64,
    /// What each beam (by angle) read last.
    last: Vec<LastReading>,
}

impl SectorMap {
    pub fn new(design: SectorMapDesign) -> Self {
        let side = ((design.window_m / design.cell_m).ceil() as usize) | 1;
        Self {
            design,
            side,
            centre: (0, 0),
            free_until_s: vec![f64::NEG_INFINITY; side * side],
            max_range_m: 0.0,
            last: Vec::new(),
        }
    }

    pub fn design(&self) -> &SectorMapDesign {
        &self.design
    }

    /// Forgets everything (a new flight, or a jump of the pose).
    pub fn forget(&mut self) {
        self.free_until_s.fill(f64::NEG_INFINITY);
    }

    fn cell_of(&self, north_m: f64, east_m: f64) -> (i64, i64) {
        (
            (north_m / self.design.cell_m).round() as i64,
            (east_m / self.design.cell_m).round() as i64,
        )
    }

    /// The slot of NED cell `c` in the window, `None` outside it.
    fn slot(&self, c: (i64, i64)) -> Option<usize> {
        let h = (self.side / 2) as i64;
        let (r, q) = (c.0 - self.centre.0 + h, c.1 - self.centre.1 + h);
        let s = self.side as i64;
        (0..s).contains(&r).then_some(())?;
        (0..s).contains(&q).then(|| (r * s + q) as usize)
    }

    /// Recentres the window on the vehicle when the vehicle is past half way to its edge,
    /// keeping what the old and the new window share (what falls out lies more than a quarter
    /// window behind: not needed to fly on). A jump far outside the window forgets it all.
    fn follow(&mut self, pose: &Pose) {
        let here = self.cell_of(pose.pos_ned_m.x, pose.pos_ned_m.y);
        let quarter = (self.side / 4) as i64;
        if (here.0 - self.centre.0).abs() <= quarter && (here.1 - self.centre.1).abs() <= quarter {
            return;
        }
        let old = std::mem::replace(
            &mut self.free_until_s,
            vec![f64::NEG_INFINITY; self.side * self.side],
        );
        let old_centre = std::mem::replace(&mut self.centre, here);
        let (s, h) = (self.side as i64, (self.side / 2) as i64);
        for r in 0..s {
            for q in 0..s {
                let t = old[(r * s + q) as usize];
                if t == f64::NEG_INFINITY {
                    continue;
                }
                let cell = (old_centre.0 + r - h, old_centre.1 + q - h);
                if let Some(k) = self.slot(cell) {
                    self.free_until_s[k] = t;
                }
            }
        }
    }

    /// Carves what `scan` (seen from `pose` at `now_s`) proves free: in each beam's sector,
    /// every cell nearer than its return (all of its range when it has none).
    pub fn observe(&mut self, scan: &Scan, pose: &Pose, now_s: f64) {
        self.follow(pose);
        self.max_range_m = scan.max_range_m;
        let width_deg = sector_width_deg(scan);
        let half_deg = (width_deg / 2.0).max(0.5);
        let guard_deg = if width_deg > 4.0 * CARVE_GUARD_DEG {
            CARVE_GUARD_DEG
        } else {
            0.0
        };
        let free_of = |r: Option<f64>| r.unwrap_or(scan.max_range_m) - CARVE_MARGIN_M;
        // The free reach of the beam `width_deg` beside `angle_deg` (left positive), 0 when
        // that sector was not heard.
        let neighbour = |angle_deg: f64, side: f64| {
            let want = angle_deg + side * width_deg;
            scan.beams
                .iter()
                .find(|n| wrap_deg(n.angle_deg - want).abs() < 1.0)
                .map_or(0.0, |n| free_of(n.range_m))
        };
        let cell = self.design.cell_m;
        let (n0, e0) = (pose.pos_ned_m.x, pose.pos_ned_m.y);
        for b in &scan.beams {
            let proves_s = self.proves_for_s(b.angle_deg, b.range_m, n0, e0, now_s);
            let free_m = free_of(b.range_m);
            if free_m <= 0.0 || proves_s <= 0.0 {
                continue;
            }
            let until = now_s + proves_s;
            let reach = [neighbour(b.angle_deg, -1.0), neighbour(b.angle_deg, 1.0)];
            // Left-positive body angle -> NED bearing (yaw grows clockwise).
            let bearing = pose.yaw_rad - b.angle_deg.to_radians();
            // The return's own arc: if memory holds all of it free, memory is wrong there.
            let arc_m = b.range_m.map(|r| (r - CARVE_MARGIN_M, r + cell));
            let mut arc: Vec<usize> = Vec::new();
            let mut arc_free = arc_m.is_some();
            let radius_m = arc_m.map_or(free_m, |(_, a1)| a1);
            let box_ = wedge_box(n0, e0, bearing, half_deg + guard_deg, radius_m);
            let (lo, hi) = (
                self.cell_of(box_.0 .0, box_.0 .1),
                self.cell_of(box_.1 .0, box_.1 .1),
            );
            for r in lo.0..=hi.0 {
                for q in lo.1..=hi.1 {
                    let (dn, de) = (r as f64 * cell - n0, q as f64 * cell - e0);
                    let d = dn.hypot(de);
                    // The cell's angle off the beam, left positive.
                    let off_deg = wrap_deg((bearing - de.atan2(dn)).to_degrees());
                    let core = off_deg.abs() <= half_deg - guard_deg;
                    let Some(s) = self.slot((r, q)) else { continue };
                    if arc_m.is_some_and(|(a0, a1)| core && d >= a0 && d <= a1) {
                        arc.push(s);
                        arc_free &= self.free_until_s[s] > now_s;
                    }
                    if d >= free_m {
                        continue;
                    }
                    let proved = d <= BODY_M
                        || core
                        || (off_deg.abs() <= half_deg + guard_deg
                            && d < reach[usize::from(off_deg > 0.0)]);
                    if proved {
                        self.free_until_s[s] = self.free_until_s[s].max(until);
                    }
                }
            }
            if arc_free && !arc.is_empty() {
                for s in arc {
                    self.free_until_s[s] = f64::NEG_INFINITY;
                }
            }
        }
    }

    /// Records what the beam at `angle_deg` read at `now_s` from (`n0`, `e0`), and says how
    /// long it proves its sector free, seconds (0: not at all):
    /// - a return repeated exactly while the vehicle moved on is a held value, not a
    ///   measurement (ArduPilot resends a sector's last distance until its face updates): 0;
    /// - a fresh return: `forget_s`;
    /// - "nothing in range": only for the decision it is read at ([`NOTHING_NOW_S`], as the
    ///   raw sectors are read), until the beam has read nothing for
    ///   [`NOTHING_TRUSTED_AFTER_S`], then `forget_s`. ArduPilot sends its maximum range for a
    ///   sector it has no valid face for: on the real ArduCopter front sectors read nothing for
    ///   0.3-0.5 s while a post stood 5-7 m ahead, and remembering that for 0.3 s flew the
    ///   vehicle to 0.15 m from the post; for 4 s, into it.
    fn proves_for_s(
        &mut self,
        angle_deg: f64,
        range_m: Option<f64>,
        n0: f64,
        e0: f64,
        now_s: f64,
    ) -> f64 {
        let key = (angle_deg * 10.0).round() as i32;
        let i = match self.last.iter().position(|l| l.key == key) {
            Some(i) => i,
            None => {
                self.last.push(LastReading {
                    key,
                    range_m: None,
                    first_at_ne_m: (n0, e0),
                    nothing_since_s: None,
                });
                self.last.len() - 1
            }
        };
        let forget_s = self.design.forget_s;
        let l = &mut self.last[i];
        match range_m {
            Some(r) if l.range_m == Some(r) => {
                let moved_m = (l.first_at_ne_m.0 - n0).hypot(l.first_at_ne_m.1 - e0);
                if moved_m > STALE_MOVE_M {
                    0.0
                } else {
                    forget_s
                }
            }
            Some(r) => {
                *l = LastReading {
                    key,
                    range_m: Some(r),
                    first_at_ne_m: (n0, e0),
                    nothing_since_s: None,
                };
                forget_s
            }
            None => {
                let since = *l.nothing_since_s.get_or_insert(now_s);
                l.range_m = None;
                if now_s - since >= NOTHING_TRUSTED_AFTER_S {
                    forget_s
                } else {
                    NOTHING_NOW_S
                }
            }
        }
    }

    fn free_at(&self, north_m: f64, east_m: f64, now_s: f64) -> bool {
        self.slot(self.cell_of(north_m, east_m))
            .is_some_and(|s| self.free_until_s[s] > now_s)
    }

    /// How far along NED `bearing_rad` from `pose` the free space proved runs, metres
    /// (`None`: all the way to the maximum range).
    fn free_run_m(&self, pose: &Pose, bearing_rad: f64, now_s: f64) -> Option<f64> {
        let step = self.design.cell_m / 2.0;
        let (n0, e0) = (pose.pos_ned_m.x, pose.pos_ned_m.y);
        let (c, s) = (bearing_rad.cos(), bearing_rad.sin());
        let mut d = BODY_M;
        // A sector that read nothing carved up to its range less the margin: free that far is
        // free to the sensor's range.
        while d < self.max_range_m - CARVE_MARGIN_M {
            if !self.free_at(n0 + d * c, e0 + d * s, now_s) {
                return Some(d);
            }
            d += step;
        }
        None
    }

    /// The synthetic OBSTACLE_DISTANCE scan from `pose` at `now_s` into `out`: 72 sectors of
    /// 5° at OBSTACLE_DISTANCE's centres (2.5° + 5k clockwise), each the nearest cell of its
    /// sector not proved free (`None`: free to the maximum range).
    pub fn scan_into(&self, pose: &Pose, now_s: f64, out: &mut Scan) {
        out.max_range_m = self.max_range_m;
        out.beams.clear();
        let w = OBSTACLE_DISTANCE_SECTOR_DEG;
        for k in 0..OBSTACLE_DISTANCE_SECTORS {
            let cw_deg = w / 2.0 + w * k as f64;
            let angle_deg = -((cw_deg + 180.0).rem_euclid(360.0) - 180.0);
            let range_m = (0..RAYS_PER_BEAM)
                .filter_map(|i| {
                    let off = -w / 2.0 + w * (i as f64 + 0.5) / RAYS_PER_BEAM as f64;
                    let bearing = pose.yaw_rad + (cw_deg + off).to_radians();
                    self.free_run_m(pose, bearing, now_s)
                })
                .min_by(f64::total_cmp);
            out.beams.push(Beam { angle_deg, range_m });
        }
    }
}

/// `deg` wrapped to [-180, 180).
fn wrap_deg(deg: f64) -> f64 {
    (deg + 180.0).rem_euclid(360.0) - 180.0
}

/// The NED box (min, max corners) holding the sector of `half_deg` either side of
/// `bearing_rad` out to `radius_m` from (`n0`, `e0`), and the body about it: the apex, the
/// arc's ends and middle, and each compass point the arc passes.
fn wedge_box(
    n0: f64,
    e0: f64,
    bearing_rad: f64,
    half_deg: f64,
    radius_m: f64,
) -> ((f64, f64), (f64, f64)) {
    let half = half_deg.to_radians();
    let mut lo = (n0 - BODY_M, e0 - BODY_M);
    let mut hi = (n0 + BODY_M, e0 + BODY_M);
    let mut add = |a: f64| {
        let (n, e) = (n0 + radius_m * a.cos(), e0 + radius_m * a.sin());
        lo = (lo.0.min(n), lo.1.min(e));
        hi = (hi.0.max(n), hi.1.max(e));
    };
    add(bearing_rad - half);
    add(bearing_rad + half);
    add(bearing_rad);
    for k in 0..4 {
        let axis = k as f64 * std::f64::consts::FRAC_PI_2;
        if wrap_pi(axis - bearing_rad).abs() <= half {
            add(axis);
        }
    }
    (lo, hi)
}

#[cfg(test)]
#[path = "sector_map_tests.rs"]
mod tests;
