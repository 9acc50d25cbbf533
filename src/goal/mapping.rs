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
//! Pure: the scan and pose come in as arguments; no clock.

use std::collections::HashSet;

use qavoid_sitl::contract::scan::Scan;

use super::baselines::{Vfh, VfhConfig};
use super::follow::Seeker;
use super::geo::PointNe;
use super::grid::{GridConfig, OccupancyGrid};
use crate::agent::policy::{Policy, Proposal};
use crate::pose::Pose;

/// Returns are remembered one per cell of this size, metres (the grid's own cell).
const CELL_M: f64 = 0.25;

/// See the module doc.
#[derive(Debug, Clone)]
pub struct SeenMap {
    goal: PointNe,
    grid: OccupancyGrid,
    cfg: GridConfig,
    /// Cells that already hold a remembered return.
    seen: HashSet<(i64, i64)>,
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
            seen: HashSet::new(),
            vfh: Vfh { goal, cfg: vfh },
            path: None,
        }
    }

    /// Remembers the returns of `scan` seen from `pose`.
    fn observe(&mut self, scan: &Scan, pose: &Pose) {
        let reach_m = self.cfg.inflate_m + CELL_M;
        for b in &scan.beams {
            let Some(r) = b.range_m else { continue };
            // Left-positive body angle -> NED bearing (yaw grows clockwise).
            let bearing = pose.yaw_rad - b.angle_deg.to_radians();
            let p = PointNe::new(
                pose.pos_ned_m.x + r * bearing.cos(),
                pose.pos_ned_m.y + r * bearing.sin(),
            );
            let key = (
                (p.north_m / CELL_M).floor() as i64,
                (p.east_m / CELL_M).floor() as i64,
            );
            if self.seen.insert(key) {
                self.grid.add_point(&p, reach_m);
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
    use crate::goal::features::tests::pose;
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
