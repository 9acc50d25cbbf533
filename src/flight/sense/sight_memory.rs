//! Sight remembered past a tilted lidar (issue 19): the free space the last looks proved, so
//! the cruise brake can vouch for a corridor beyond what the lidar sees now.
//!
//! Why: a planar lidar bolted to the frame leans with the vehicle. Accelerating at 5 m/s², a
//! quadrotor 2 m up leans 27° and its forward beams meet the ground (whose returns flight
//! leaves out, `flight::ground`) 3.3 m ahead, while 4 m/s needs 7.4 m of corridor seen clear.
//! The brake vouches for nothing beyond the sight, so on the held-out suite the top level was
//! refused on 26-28% of decisions for sight alone (docs/RESULTS.md, "Cruise speed on held-out
//! worlds"). But the world is static and the look 0.2 s earlier, taken level, saw 8 m: what
//! it proved free is still free.
//!
//! Each look keeps, per sector, how far its sector was proved free: a return at r says
//! nothing in its sector (OBSTACLE_DISTANCE's 5°, ArduPilot's 45°) is nearer than r; nothing
//! in range proves the sector up to the range, and either only as far as the caller's sight
//! for that beam (flight's `Motion::proof_sight_m`: a beam tilted down proves nothing past
//! where it meets the ground, one tilted up nothing past 1 m above the lidar, where it may pass
//! over what the vehicle would fly into). A point is proved free
//! while some look younger than `keep_s` proves it. Rays (no sector layout) are not kept: a
//! ray proves its line, not the space between rays. A sensor that reports "no data" as
//! "nothing in range" (ArduPilot's faces, see `sector_map`) must not use it.
//!
//! Pure: time (`now_s`) and the sight are arguments.

use std::collections::VecDeque;

use qavoid_sitl::contract::geometry::Vec3;
use qavoid_sitl::contract::scan::Scan;

use crate::flight::policy::cruise_corridor::sector_width_deg;
use crate::flight::pose::Pose;
use crate::flight::sense::sensor::SensorLayout;

/// A look proves a point free only this much nearer than its sector's return or range, metres:
/// the reading's noise and the return's own surface.
const PROOF_MARGIN_M: f64 = 0.2;

/// The corridor is checked at points this far apart, along and across, metres: a 5° sector's
/// shadow behind a post 3 m away is 0.26 m wide, so a post in the corridor leaves a point
/// unproved.
const SAMPLE_STEP_M: f64 = 0.2;

/// What one look proved: where it was taken and how far each sector was free.
#[derive(Debug, Clone)]
struct Look {
    at_s: f64,
    pos_ned_m: Vec3,
    yaw_rad: f64,
    /// Sector width and the clockwise angle of sector 0's centre, degrees.
    step_deg: f64,
    offset_deg: f64,
    /// Per sector, free up to this range, metres (negative: the sector was not read).
    free_m: Vec<f64>,
}

impl Look {
    fn slot(&self, left_deg: f64) -> usize {
        let cw = (-left_deg).rem_euclid(360.0);
        let n = self.free_m.len();
        (((cw - self.offset_deg) / self.step_deg).round() as i64).rem_euclid(n as i64) as usize
    }

    fn proves(&self, north_m: f64, east_m: f64) -> bool {
        let (dn, de) = (north_m - self.pos_ned_m.x, east_m - self.pos_ned_m.y);
        let dist_m = dn.hypot(de);
        let left_deg = -(de.atan2(dn) - self.yaw_rad).to_degrees();
        dist_m < self.free_m[self.slot(left_deg)]
    }
}

/// See the module doc.
#[derive(Debug, Clone)]
pub struct SightMemory {
    keep_s: f64,
    looks: VecDeque<Look>,
}

impl SightMemory {
    /// A memory of looks younger than `keep_s` seconds of vehicle time.
    pub fn new(keep_s: f64) -> Self {
        Self {
            keep_s,
            looks: VecDeque::new(),
        }
    }

    /// Forgets every look (a new start).
    pub fn forget(&mut self) {
        self.looks.clear();
    }

    /// How many looks are remembered.
    pub fn len(&self) -> usize {
        self.looks.len()
    }

    pub fn is_empty(&self) -> bool {
        self.looks.is_empty()
    }

    /// Keeps what `scan`, taken at `pose` at `now_s`, proves free; `sight_m` is how far along
    /// a body angle (left positive, degrees) the lidar sees before its beam nears the ground.
    /// Looks older than `keep_s` are dropped, and all of them when time ran back (a reset).
    pub fn record(&mut self, scan: &Scan, pose: &Pose, sight_m: impl Fn(f64) -> f64, now_s: f64) {
        if self.looks.back().is_some_and(|l| l.at_s > now_s) {
            self.looks.clear();
        }
        // a forgotten look's buffer holds the new one (a look is kept every decision)
        let mut free_m = Vec::new();
        while self
            .looks
            .front()
            .is_some_and(|l| now_s - l.at_s > self.keep_s)
        {
            free_m = self.looks.pop_front().map_or(free_m, |l| l.free_m);
        }
        let (step_deg, offset_deg) = match SensorLayout::of_scan(scan) {
            Some(SensorLayout::DistanceSensor8) => (sector_width_deg(scan), 0.0),
            Some(SensorLayout::ObstacleDistance72) => {
                let w = sector_width_deg(scan);
                (w, w / 2.0)
            }
            _ => return,
        };
        let mut look = Look {
            at_s: now_s,
            pos_ned_m: pose.pos_ned_m,
            yaw_rad: pose.yaw_rad,
            step_deg,
            offset_deg,
            free_m,
        };
        look.free_m.clear();
        look.free_m
            .resize((360.0 / step_deg).round() as usize, -1.0);
        for b in &scan.beams {
            let reach_m = b.range_m.unwrap_or(scan.max_range_m);
            let free_m = (reach_m - PROOF_MARGIN_M).min(sight_m(b.angle_deg));
            let s = look.slot(b.angle_deg);
            look.free_m[s] = free_m;
        }
        self.looks.push_back(look);
    }

    /// Whether the remembered looks prove free the corridor along the body angle `left_deg`
    /// from the vehicle at `pose`, between `from_m` and `to_m` ahead and `half_width_m` either
    /// side: every point of it, sampled every 0.2 m, proved by some look.
    pub fn proves_corridor(
        &self,
        pose: &Pose,
        left_deg: f64,
        from_m: f64,
        to_m: f64,
        half_width_m: f64,
    ) -> bool {
        if self.looks.is_empty() {
            return false;
        }
        if to_m.is_nan() || to_m <= from_m {
            return true;
        }
        let h = pose.yaw_rad - left_deg.to_radians();
        let (sh, ch) = h.sin_cos();
        let along = ((to_m - from_m) / SAMPLE_STEP_M).ceil() as usize;
        let across = ((2.0 * half_width_m) / SAMPLE_STEP_M).ceil().max(1.0) as usize;
        (0..=along).all(|i| {
            let s = from_m + (to_m - from_m) * i as f64 / along.max(1) as f64;
            (0..=across).all(|j| {
                let l = -half_width_m + 2.0 * half_width_m * j as f64 / across as f64;
                // forward (cos h, sin h); left of it (sin h, -cos h), NED
                let n = pose.pos_ned_m.x + ch * s + sh * l;
                let e = pose.pos_ned_m.y + sh * s - ch * l;
                self.looks.iter().rev().any(|look| look.proves(n, e))
            })
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use qavoid_sitl::contract::scan::Beam;

    /// 72 sectors of 5°, every one reading `range(angle)`.
    fn sectors(range: impl Fn(f64) -> Option<f64>) -> Scan {
        Scan {
            beams: (0..72)
                .map(|i| {
                    let cw = 2.5 + 5.0 * i as f64;
                    let a = qavoid_sitl::contract::geometry::wrap_180(-cw);
                    Beam {
                        angle_deg: a,
                        range_m: range(a),
                    }
                })
                .collect(),
            max_range_m: 8.0,
        }
    }

    fn at(north_m: f64) -> Pose {
        Pose {
            pos_ned_m: Vec3::new(north_m, 0.0, -2.0),
            yaw_rad: 0.0,
        }
    }

    #[test]
    fn a_level_look_vouches_for_what_a_tilted_one_cannot_see_and_is_forgotten_after_keep_s() {
        let mut m = SightMemory::new(1.0);
        let open = sectors(|_| None);
        m.record(&open, &at(0.0), |_| f64::INFINITY, 0.0);
        // 0.2 s later, 1 m on, leaning: the beams meet the ground 3 m ahead
        m.record(&open, &at(1.0), |_| 3.0, 0.2);
        assert!(m.proves_corridor(&at(1.0), 0.0, 3.0, 6.5, 0.8));
        // the level look saw 7.8 m from 0: 7.8 m ahead of 1 m is past it
        assert!(!m.proves_corridor(&at(1.0), 0.0, 3.0, 7.5, 0.8));
        // 1.1 s on, only tilted looks are left
        m.record(&open, &at(4.0), |_| 3.0, 1.1);
        assert!(!m.proves_corridor(&at(4.0), 0.0, 3.0, 4.0, 0.8));
        assert!(m.proves_corridor(&at(4.0), 0.0, 0.5, 2.5, 0.8));
    }

    #[test]
    fn a_post_in_the_corridor_leaves_its_shadow_unproved_and_one_beside_it_does_not() {
        // a post 5 m ahead, 0.3 m left of the line: the front sectors read 4.9 m
        let post = sectors(|a| (a.abs() < 5.0).then_some(4.9));
        let mut m = SightMemory::new(1.0);
        m.record(&post, &at(0.0), |_| f64::INFINITY, 0.0);
        assert!(!m.proves_corridor(&at(0.0), 0.0, 3.0, 6.0, 0.8));
        assert!(m.proves_corridor(&at(0.0), 0.0, 3.0, 4.5, 0.8));
        // a corridor 60° off sees past it
        assert!(m.proves_corridor(&at(0.0), 60.0, 3.0, 7.0, 0.8));
        // a look beyond the post from elsewhere does not clear what the post hides now
        m.record(&sectors(|_| None), &at(0.0), |_| 2.0, 0.2);
        assert!(!m.proves_corridor(&at(0.0), 0.0, 3.0, 6.0, 0.8));
    }

    #[test]
    fn rays_are_not_kept_and_time_running_back_forgets() {
        let rays = Scan {
            beams: (0..360)
                .map(|i| Beam {
                    angle_deg: qavoid_sitl::contract::geometry::wrap_180(i as f64),
                    range_m: None,
                })
                .collect(),
            max_range_m: 8.0,
        };
        let mut m = SightMemory::new(1.0);
        m.record(&rays, &at(0.0), |_| f64::INFINITY, 0.0);
        assert!(m.is_empty());
        m.record(&sectors(|_| None), &at(0.0), |_| f64::INFINITY, 5.0);
        assert_eq!(m.len(), 1);
        m.record(&sectors(|_| None), &at(0.0), |_| f64::INFINITY, 1.0);
        assert_eq!(m.len(), 1, "a reset keeps only the new look");
    }
}
