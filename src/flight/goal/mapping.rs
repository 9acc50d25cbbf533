//! The goal seeker a flight flies: [`SeenMap`] remembers every lidar return it saw in an
//! occupancy grid (local NED), plans A* over it to the goal at each decision (unknown space
//! counts as free: it goes straight until it sees what is in the way), and hands the next
//! vertex of that path to the vector field histogram ([`Vfh`]) as its local target, so the
//! moves still come ranked, with fallbacks, for the safety rule to choose from.
//!
//! Why a memory: a purely reactive planner (VFH alone) slides along a wall to the point nearest
//! the goal and stays there (the local minimum every potential-field method has); remembering
//! the wall makes the plan go round its end or through its gap. This is the idea of PX4's old
//! local planner (`PX4-Avoidance`: a histogram built from remembered points) and of ArduPilot's
//! BendyRuler keeping an eye on the destination, written small.
//!
//! What was seen is forgotten when a later beam contradicts it: a beam reads the nearest return
//! in its sector, so a remembered point inside the sector and nearer than the reading (by
//! [`FORGET_MARGIN_M`]) is not there. A beam that reads nothing says nothing is within its
//! maximum range, and contradicts every point nearer than that.
//!
//! Why the first: ArduPilot's proximity (8 DISTANCE_SENSOR sectors of 45°) gives one beam per
//! sector at the sector's centre, so a post at the sector's edge is remembered up to 22.5°
//! beside where it stands; without forgetting, these ghosts piled up among ArduCopter SITL's
//! posts until the way home was walled off (scripts/bendyruler-compare: 1 of 8 legs in 3 of 3
//! runs). Why the second: a 2D lidar tilts with the vehicle, and a beam pitched down while the
//! vehicle brakes returns from the floor; such a return, remembered in a gap with open space
//! behind it, closed the gap for good (the beams through it read nothing, which forgot
//! nothing), and the flight stalled at the wall (tests/it/goals.rs: 2 of 15 flights beside two
//! busy cores). With a 1° lidar the sectors are 1° wide and nothing real is forgotten: a real
//! point always lies at or beyond the nearest return of its sector (unless the tilted beam
//! passed over or under what it saw: the next scan that sees it brings it back).
//!
//! Pure: the scan and pose come in as arguments; no clock.

use std::collections::HashMap;

use qavoid_sitl::contract::scan::Scan;

use super::baselines::{Vfh, VfhConfig};
use super::follow::Seeker;
use super::geo::PointNe;
use super::grid::{GridConfig, OccupancyGrid};
use crate::flight::policy::proposal::{Policy, Proposal};
use crate::flight::pose::Pose;

/// Returns are remembered one per cell of this size, metres (the grid's own cell).
const CELL_M: f64 = 0.25;

/// A remembered point is forgotten when a beam whose sector holds it reads farther than it by
/// more than this, metres (two cells: a point is remembered up to a cell off).
const FORGET_MARGIN_M: f64 = 2.0 * CELL_M;

/// See the module doc.
#[derive(Debug, Clone)]
pub struct SeenMap {
    goal: PointNe,
    grid: OccupancyGrid,
    cfg: GridConfig,
    /// The remembered returns, one per cell (the first seen there).
    points: HashMap<(i64, i64), PointNe>,
    vfh: Vfh,
    /// The path planned at the last decision (`None`: none through what was seen).
    pub path: Option<Vec<PointNe>>,
}

impl SeenMap {
    /// A map over the box `north_m` x `east_m` (min, max): the fence, or the route's
    /// surroundings. Paths keep `vfh.safety_radius_m + 0.3` m from what was seen where they
    /// can, the collision distance `collision_m` where they must.
    pub fn new(
        north_m: (f64, f64),
        east_m: (f64, f64),
        goal: PointNe,
        collision_m: f64,
        vfh: VfhConfig,
    ) -> Self {
        let cfg = GridConfig {
            cell_m: CELL_M,
            inflate_m: vfh.safety_radius_m + 0.3,
            collision_m,
            margin_m: 0.0,
            step_m: vfh.step_m,
        };
        Self {
            goal,
            grid: OccupancyGrid::empty(north_m, east_m, CELL_M),
            cfg,
            points: HashMap::new(),
            vfh: Vfh { goal, cfg: vfh },
            path: None,
        }
    }

    /// Forgets what `scan` contradicts (the module doc), then remembers its returns.
    fn observe(&mut self, scan: &Scan, pose: &Pose) {
        let reach_m = self.cfg.inflate_m + CELL_M;
        self.forget_contradicted(scan, pose, reach_m);
        for b in &scan.beams {
            let Some(r) = b.range_m else { continue };
            // Left-positive body angle -> NED bearing (yaw grows clockwise).
            let bearing = pose.yaw_rad - b.angle_deg.to_radians();
            let p = PointNe::new(
                pose.pos_ned_m.x + r * bearing.cos(),
                pose.pos_ned_m.y + r * bearing.sin(),
            );
            if let std::collections::hash_map::Entry::Vacant(v) = self.points.entry(cell_key(&p)) {
                self.grid.add_point(&p, reach_m);
                v.insert(p);
            }
        }
    }

    /// Drops the remembered points a beam of `scan` reads beyond, and redraws the grid around
    /// each (its cells cleared, the points left near it added again).
    fn forget_contradicted(&mut self, scan: &Scan, pose: &Pose, reach_m: f64) {
        let sectors = Sectors::of(scan);
        let (n0, e0) = (pose.pos_ned_m.x, pose.pos_ned_m.y);
        let mut gone = Vec::new();
        self.points.retain(|_, p| {
            let (dn, de) = (p.north_m - n0, p.east_m - e0);
            // NED bearing -> left-positive body angle (as `observe`, inverted).
            let angle_deg = (pose.yaw_rad - de.atan2(dn)).to_degrees();
            let keep = !sectors
                .holding(angle_deg)
                .is_some_and(|r| dn.hypot(de) < r - FORGET_MARGIN_M);
            if !keep {
                gone.push(*p);
            }
            keep
        });
        // Cleared cells (a square of half side `reach_m`) took their clearance from points
        // within `reach_m` of them: within 2.5 `reach_m` of `p`.
        let k = (2.5 * reach_m / CELL_M).ceil() as i64;
        for p in &gone {
            self.grid.clear_around(p, reach_m);
            let (r0, c0) = cell_key(p);
            for r in r0 - k..=r0 + k {
                for c in c0 - k..=c0 + k {
                    if let Some(q) = self.points.get(&(r, c)) {
                        self.grid.add_point(q, reach_m);
                    }
                }
            }
        }
    }

    /// The path from `here`: with the full margin, else with the collision distance only.
    fn plan(&self, here: PointNe) -> Option<Vec<PointNe>> {
        self.grid
            .shortest_path(here, self.goal, &self.cfg)
            .or_else(|| {
                let tight = GridConfig {
                    inflate_m: self.cfg.collision_m + 0.1,
                    ..self.cfg.clone()
                };
                self.grid.shortest_path(here, self.goal, &tight)
            })
    }
}

/// The remembered-point key of `p`: its cell.
fn cell_key(p: &PointNe) -> (i64, i64) {
    (
        (p.north_m / CELL_M).floor() as i64,
        (p.east_m / CELL_M).floor() as i64,
    )
}

/// A scan's beams by angle, each standing for half the gap to its nearer neighbour either
/// side (8 sectors: 22.5°; a 1° lidar: 0.5°; a lone beam: its own line only).
struct Sectors {
    /// (angle in [0, 360), half width, range), degrees and metres, sorted by angle.
    beams: Vec<(f64, f64, Option<f64>)>,
    /// The sensor's maximum range, metres: what a beam with no return reads at least.
    max_range_m: f64,
}

impl Sectors {
    fn of(scan: &Scan) -> Sectors {
        let mut beams: Vec<(f64, f64, Option<f64>)> = scan
            .beams
            .iter()
            .map(|b| (b.angle_deg.rem_euclid(360.0), 0.0, b.range_m))
            .collect();
        beams.sort_by(|a, b| a.0.total_cmp(&b.0));
        let n = beams.len();
        if n > 1 {
            for i in 0..n {
                let prev = beams[(i + n - 1) % n].0;
                let next = beams[(i + 1) % n].0;
                let a = beams[i].0;
                beams[i].1 = angle_between_deg(a, prev).min(angle_between_deg(a, next)) / 2.0;
            }
        }
        Sectors {
            beams,
            max_range_m: scan.max_range_m,
        }
    }

    /// How far the beam whose sector holds `angle_deg` (left-positive body angle) sees free
    /// space, metres: its return, or the maximum range when it has none; `None` when no
    /// beam's sector holds the angle (a beam left out as unknown leaves a hole).
    fn holding(&self, angle_deg: f64) -> Option<f64> {
        let n = self.beams.len();
        if n == 0 {
            return None;
        }
        let a = angle_deg.rem_euclid(360.0);
        // The nearest beam is one of the two around `a` (the circle wraps): only it can hold
        // `a`, since no sector reaches past half the gap to its neighbour.
        let i = self.beams.partition_point(|b| b.0 < a);
        let (lo, hi) = (&self.beams[(i + n - 1) % n], &self.beams[i % n]);
        let b = if angle_between_deg(a, lo.0) <= angle_between_deg(a, hi.0) {
            lo
        } else {
            hi
        };
        (angle_between_deg(a, b.0) <= b.1).then(|| b.2.unwrap_or(self.max_range_m))
    }
}

/// The angle between two directions, degrees in [0, 180].
fn angle_between_deg(a_deg: f64, b_deg: f64) -> f64 {
    let d = (a_deg - b_deg).rem_euclid(360.0);
    d.min(360.0 - d)
}

impl Seeker for SeenMap {
    fn aim(&mut self, goal: PointNe) {
        self.goal = goal;
        self.vfh.goal = goal;
    }
}

impl Policy for SeenMap {
    fn propose(&mut self, scan: &Scan, pose: &Pose) -> Proposal {
        self.observe(scan, pose);
        let here = PointNe::new(pose.pos_ned_m.x, pose.pos_ned_m.y);
        self.path = self.plan(here);
        // The local target: the path's next vertex (no path: the goal itself, and the
        // watchdog decides when to give up).
        self.vfh.goal = self
            .path
            .as_ref()
            .and_then(|p| p.get(1).copied())
            .unwrap_or(self.goal);
        self.vfh.propose(scan, pose)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::flight::goal::features::tests::pose;
    use qavoid_sitl::contract::scan::Beam;

    /// A scan from the origin facing north of a wall across at north 5 m from east -10 to
    /// `gap_edge_m` (negative: the wall ends left of the straight line).
    fn wall_scan(gap_edge_m: f64) -> Scan {
        let mut beams = Vec::new();
        for k in 0..360 {
            let a = k as f64 - 179.0;
            // Body left-positive angle a; the ray direction in NED from yaw 0.
            let (n, e) = ((-a).to_radians().cos(), (-a).to_radians().sin());
            let range_m = (n > 1e-6)
                .then(|| 5.0 / n)
                .filter(|r| *r < 10.0)
                .filter(|r| {
                    let east = r * e;
                    (-10.0..=gap_edge_m).contains(&east)
                });
            beams.push(Beam {
                angle_deg: a,
                range_m,
            });
        }
        Scan {
            beams,
            ..Scan::default()
        }
    }

    /// A map over 20 x 24 m, the goal 10 m north of the origin.
    fn map_to_10_north() -> SeenMap {
        SeenMap::new(
            (-5.0, 15.0),
            (-12.0, 12.0),
            PointNe::new(10.0, 0.0),
            1.2,
            VfhConfig::default(),
        )
    }

    #[test]
    fn a_seen_wall_is_planned_round_and_the_first_move_heads_for_its_end() {
        // GIVEN a wall seen ahead ending at east +2 m, the goal straight behind it
        let mut m = map_to_10_north();
        let p = m.propose(&wall_scan(2.0), &pose(0.0, 0.0, 0.0));
        // THEN the plan passes east of the wall's end with the margin
        let path = m.path.clone().expect("a path round the wall");
        assert!(
            path.iter()
                .any(|v| (v.north_m - 5.0).abs() < 2.5 && v.east_m > 2.0 + 1.5),
            "{path:?}"
        );
        // AND the first proposed move goes east of north
        assert!(
            p.candidates[0].next.pos_ned_m.y > 0.2,
            "{:?}",
            p.candidates[0]
        );
    }

    /// ArduPilot's 8 proximity sectors from one pose: `front_m` in the forward sector (`None`:
    /// nothing within the 40 m range), the others nothing within range.
    fn sectors8(front_m: Option<f64>) -> Scan {
        Scan {
            beams: (0..8)
                .map(|k| Beam {
                    angle_deg: -45.0 * k as f64,
                    range_m: if k == 0 { front_m } else { None },
                })
                .collect(),
            max_range_m: 40.0,
        }
    }

    #[test]
    fn a_wide_sector_reading_farther_forgets_what_was_seen_nearer_in_it() {
        // GIVEN a return 3 m ahead through the 45° forward sector: the plan goes round it
        let mut m = map_to_10_north();
        m.propose(&sectors8(Some(3.0)), &pose(0.0, 0.0, 0.0));
        assert!(m.path.as_ref().is_some_and(|p| p.len() > 2), "{:?}", m.path);
        // WHEN, turned 10° right, the same sector (it still holds that point) reads 12 m
        m.propose(&sectors8(Some(12.0)), &pose(0.0, 0.0, 10.0));
        // THEN the point 3 m ahead is forgotten and the way to the goal is straight again
        assert_eq!(m.points.len(), 1, "{:?}", m.points);
        assert_eq!(m.path.as_ref().map(Vec::len), Some(2), "{:?}", m.path);
    }

    #[test]
    fn a_beam_reading_nothing_forgets_what_it_holds_within_its_range() {
        // GIVEN a return 3 m ahead (a floor return of a pitched lidar, say): it blocks the way
        let mut m = map_to_10_north();
        m.propose(&sectors8(Some(3.0)), &pose(0.0, 0.0, 0.0));
        assert_eq!(m.points.len(), 1);
        // WHEN the forward sector then reads nothing within 40 m
        m.propose(&sectors8(None), &pose(0.0, 0.0, 0.0));
        // THEN the point is gone and the way is straight
        assert!(m.points.is_empty(), "{:?}", m.points);
        assert_eq!(m.path.as_ref().map(Vec::len), Some(2), "{:?}", m.path);
        // AND a sensor whose range ends short of a point says nothing about it
        m.propose(&sectors8(Some(5.0)), &pose(0.0, 0.0, 0.0));
        let short = Scan {
            max_range_m: 4.0,
            ..sectors8(None)
        };
        m.propose(&short, &pose(0.0, 0.0, 0.0));
        assert_eq!(m.points.len(), 1, "{:?}", m.points);
    }

    #[test]
    fn a_reading_nearer_or_an_unknown_sector_forgets_nothing() {
        let mut m = map_to_10_north();
        m.propose(&sectors8(Some(5.0)), &pose(0.0, 0.0, 0.0));
        // Nearer in the same sector: the point 5 m ahead may still be there, behind.
        m.propose(&sectors8(Some(3.0)), &pose(0.0, 0.0, 0.0));
        assert_eq!(m.points.len(), 2);
        // The forward sector left out (UINT16_MAX, unknown): no beam holds the points.
        let mut unknown = sectors8(None);
        unknown.beams.remove(0);
        m.propose(&unknown, &pose(0.0, 0.0, 0.0));
        assert_eq!(m.points.len(), 2);
        // A 1° lidar's beams stand for 0.5° each: 0.6° beside a beam is no beam's sector.
        let wall = Sectors::of(&wall_scan(2.0));
        assert!(wall.beams.iter().all(|b| (b.1 - 0.5).abs() < 1e-9));
        assert_eq!(wall.holding(0.3), Some(5.0));
        // Two beams 10° apart stand for 5° each, across the wrap at 0° too.
        let two = Sectors::of(&two_beams_scan());
        assert_eq!(
            (two.holding(-4.0), two.holding(6.0)),
            (Some(1.0), Some(11.0))
        );
        assert_eq!((two.holding(-6.0), two.holding(16.0)), (None, None));
        // A beam with no return sees free space to the maximum range.
        let mut none = two_beams_scan();
        none.beams[1].range_m = None;
        assert_eq!(Sectors::of(&none).holding(6.0), Some(40.0));
    }

    /// Beams at 0° and 10°, reading 1 m and 11 m, in a 40 m sensor.
    fn two_beams_scan() -> Scan {
        Scan {
            beams: [0.0, 10.0]
                .map(|a| Beam {
                    angle_deg: a,
                    range_m: Some(a + 1.0),
                })
                .to_vec(),
            max_range_m: 40.0,
        }
    }

    #[test]
    fn nothing_seen_means_straight_to_the_goal() {
        let mut m = map_to_10_north();
        let p = m.propose(&Scan::default(), &pose(0.0, 0.0, 0.0));
        let next = p.candidates[0].next.pos_ned_m;
        assert!(
            (next.x - 1.0).abs() < 1e-6 && next.y.abs() < 1e-6,
            "{next:?}"
        );
        assert_eq!(m.path.as_ref().map(Vec::len), Some(2));
    }
}
