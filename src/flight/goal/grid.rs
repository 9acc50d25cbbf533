//! The map-aware upper bound for goal evaluation: A* on an occupancy grid of the known world,
//! inflated by the collision distance plus a margin, shortened by line of sight, then followed
//! one step at a time ([`MapPlanner`], a [`Policy`] like the others). It knows every obstacle,
//! which no flying policy does: the best any of them could hope for.
//!
//! The grid covers only the box around start and goal (plus `margin_m`, clipped to the world's
//! bounds), so a 10,000-obstacle world costs what its neighbourhood costs. Each cell holds the
//! clearance of its centre (`World::distance_to_obstacles` at the flight altitude); a cell is
//! free when that clearance is at least `inflate_m`. Near the start a vehicle may stand closer
//! than `inflate_m` to an obstacle (starts need only the collision distance): cells within
//! `inflate_m` of the start are free from the collision distance on, so the path can leave.

use std::cmp::Reverse;
use std::collections::BinaryHeap;

use qavoid_sitl::contract::scan::Scan;

use super::baselines::step_towards;
use super::geo::PointNe;
use crate::flight::policy::proposal::{ActionId, Candidate, Policy, Proposal};
use crate::flight::pose::Pose;

/// The A* follower's move in the decision log (no table: column 0).
pub const ASTAR: ActionId = ActionId {
    index: 0,
    name: "astar",
};

/// The planner's settings.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GridConfig {
    /// Cell size, metres.
    pub cell_m: f64,
    /// Required clearance of a path cell, metres: the collision distance (1.2 m) + a margin.
    pub inflate_m: f64,
    /// The hard limit near the start, metres: the paper's collision distance.
    pub collision_m: f64,
    /// The grid reaches this far beyond the start-goal box, metres.
    pub margin_m: f64,
    /// The follower's step, metres.
    pub step_m: f64,
}

impl Default for GridConfig {
    fn default() -> Self {
        Self {
            cell_m: 0.25,
            inflate_m: 1.5,
            collision_m: 1.2,
            margin_m: 15.0,
            step_m: 1.0,
        }
    }
}

/// Clearance per cell over a box of the world.
#[derive(Debug, Clone, PartialEq)]
pub struct OccupancyGrid {
    pub north_min_m: f64,
    pub east_min_m: f64,
    pub cell_m: f64,
    pub rows: usize,
    pub cols: usize,
    clearance_m: Vec<f32>,
}

type Cell = (usize, usize);

/// A map the grid can be built over: its bounds and the clearance at a point. The simulator's
/// world is one (`goal::eval`, offline); flight plans over what the lidar saw
/// (`goal::mapping`), so this module names no world type.
pub trait KnownMap {
    /// The flight area: north min, north max, east min, east max, metres.
    fn bounds_ne_m(&self) -> [f64; 4];
    /// Distance from `p` at flight altitude to the nearest obstacle surface, metres.
    fn clearance_m(&self, p: PointNe) -> f64;
}

impl OccupancyGrid {
    /// The grid over `map` around `a` and `b` (see the module doc).
    pub fn around(map: &dyn KnownMap, a: PointNe, b: PointNe, cfg: &GridConfig) -> OccupancyGrid {
        let [n_min, n_max, e_min, e_max] = map.bounds_ne_m();
        let n0 = (a.north_m.min(b.north_m) - cfg.margin_m).max(n_min);
        let n1 = (a.north_m.max(b.north_m) + cfg.margin_m).min(n_max);
        let e0 = (a.east_m.min(b.east_m) - cfg.margin_m).max(e_min);
        let e1 = (a.east_m.max(b.east_m) + cfg.margin_m).min(e_max);
        let rows = (((n1 - n0) / cfg.cell_m).ceil() as usize).max(1);
        let cols = (((e1 - e0) / cfg.cell_m).ceil() as usize).max(1);
        let mut g = OccupancyGrid {
            north_min_m: n0,
            east_min_m: e0,
            cell_m: cfg.cell_m,
            rows,
            cols,
            clearance_m: Vec::with_capacity(rows * cols),
        };
        for r in 0..rows {
            for c in 0..cols {
                let p = g.centre((r, c));
                let d = map.clearance_m(p);
                g.clearance_m.push(d.min(f32::MAX as f64) as f32);
            }
        }
        g
    }

    /// A grid over the box `north_m` x `east_m` (min, max) with nothing in it (every
    /// clearance infinite): the map a flight builds from what its lidar saw
    /// ([`OccupancyGrid::add_point`], `goal::mapping`).
    pub fn empty(north_m: (f64, f64), east_m: (f64, f64), cell_m: f64) -> OccupancyGrid {
        let rows = (((north_m.1 - north_m.0) / cell_m).ceil() as usize).max(1);
        let cols = (((east_m.1 - east_m.0) / cell_m).ceil() as usize).max(1);
        OccupancyGrid {
            north_min_m: north_m.0,
            east_min_m: east_m.0,
            cell_m,
            rows,
            cols,
            clearance_m: vec![f32::MAX; rows * cols],
        }
    }

    /// An obstacle point at `p`: the clearance of every cell within `reach_m` of it becomes at
    /// most its distance to `p` (farther cells are not needed: a path only asks whether the
    /// clearance reaches the inflation).
    pub fn add_point(&mut self, p: &PointNe, reach_m: f64) {
        let (rows, cols) = self.square_around(p, reach_m);
        for r in rows {
            for c in cols.clone() {
                let cell = (r as usize, c as usize);
                let d = self.centre(cell).distance_m(p);
                if d <= reach_m {
                    let v = &mut self.clearance_m[cell.0 * self.cols + cell.1];
                    *v = v.min(d as f32);
                }
            }
        }
    }

    /// Forgets what was added near `p`: every cell of the square of half side `reach_m`
    /// around it back to infinite clearance (the caller adds again the points it still
    /// remembers there; `goal::mapping`).
    pub fn clear_around(&mut self, p: &PointNe, reach_m: f64) {
        let (rows, cols) = self.square_around(p, reach_m);
        if cols.is_empty() {
            return; // the square misses the grid
        }
        for r in rows {
            let row = r as usize * self.cols;
            self.clearance_m[row + *cols.start() as usize..=row + *cols.end() as usize]
                .fill(f32::MAX);
        }
    }

    /// The rows and columns of the square of half side `reach_m` (whole cells) around `p`,
    /// clipped to the grid (empty ranges when the square misses it).
    fn square_around(
        &self,
        p: &PointNe,
        reach_m: f64,
    ) -> (std::ops::RangeInclusive<i64>, std::ops::RangeInclusive<i64>) {
        let k = (reach_m / self.cell_m).ceil() as i64;
        let r0 = ((p.north_m - self.north_min_m) / self.cell_m).floor() as i64;
        let c0 = ((p.east_m - self.east_min_m) / self.cell_m).floor() as i64;
        (
            (r0 - k).max(0)..=(r0 + k).min(self.rows as i64 - 1),
            (c0 - k).max(0)..=(c0 + k).min(self.cols as i64 - 1),
        )
    }

    pub fn centre(&self, (r, c): Cell) -> PointNe {
        PointNe::new(
            self.north_min_m + (r as f64 + 0.5) * self.cell_m,
            self.east_min_m + (c as f64 + 0.5) * self.cell_m,
        )
    }

    pub fn cell_of(&self, p: &PointNe) -> Option<Cell> {
        let r = ((p.north_m - self.north_min_m) / self.cell_m).floor();
        let c = ((p.east_m - self.east_min_m) / self.cell_m).floor();
        (r >= 0.0 && c >= 0.0 && (r as usize) < self.rows && (c as usize) < self.cols)
            .then_some((r as usize, c as usize))
    }

    /// The clearance of a cell's centre, metres.
    pub fn clearance_m(&self, (r, c): Cell) -> f64 {
        self.clearance_m[r * self.cols + c] as f64
    }

    fn free(&self, cell: Cell, start: &PointNe, cfg: &GridConfig) -> bool {
        let d = self.clearance_m(cell);
        d >= cfg.inflate_m
            || (d >= cfg.collision_m && self.centre(cell).distance_m(start) <= cfg.inflate_m)
    }

    /// The shortest 8-connected path of free cells from `start` to `goal` (no corner
    /// cutting), as cell centres from start to goal, shortened by line of sight, with the exact
    /// start and goal at its ends. `None`: no path (or an end outside the grid or not free).
    pub fn shortest_path(
        &self,
        start: PointNe,
        goal: PointNe,
        cfg: &GridConfig,
    ) -> Option<Vec<PointNe>> {
        let s = self.cell_of(&start)?;
        let g = self.cell_of(&goal)?;
        if !self.free(g, &start, cfg) {
            return None;
        }
        let idx = |(r, c): Cell| r * self.cols + c;
        let h = |(r, c): Cell| {
            let (dr, dc) = (r.abs_diff(g.0) as f64, c.abs_diff(g.1) as f64);
            (dr.max(dc) + (std::f64::consts::SQRT_2 - 1.0) * dr.min(dc)) * self.cell_m
        };
        let mut cost = vec![f64::INFINITY; self.rows * self.cols];
        let mut parent = vec![usize::MAX; self.rows * self.cols];
        let mut open = BinaryHeap::new();
        cost[idx(s)] = 0.0;
        // Non-negative f64 order is the order of their bits.
        open.push(Reverse((h(s).to_bits(), idx(s))));
        while let Some(Reverse((_, i))) = open.pop() {
            let cell = (i / self.cols, i % self.cols);
            if cell == g {
                break;
            }
            for (dr, dc) in [
                (-1i64, 0i64),
                (1, 0),
                (0, -1),
                (0, 1),
                (-1, -1),
                (-1, 1),
                (1, -1),
                (1, 1),
            ] {
                let (r, c) = (cell.0 as i64 + dr, cell.1 as i64 + dc);
                if r < 0 || c < 0 || r >= self.rows as i64 || c >= self.cols as i64 {
                    continue;
                }
                let next = (r as usize, c as usize);
                if !self.free(next, &start, cfg) {
                    continue;
                }
                if dr != 0 && dc != 0 {
                    let side_a = (cell.0, next.1);
                    let side_b = (next.0, cell.1);
                    if !self.free(side_a, &start, cfg) || !self.free(side_b, &start, cfg) {
                        continue;
                    }
                }
                let step = if dr != 0 && dc != 0 {
                    std::f64::consts::SQRT_2
                } else {
                    1.0
                };
                let c2 = cost[i] + step * self.cell_m;
                if c2 < cost[idx(next)] {
                    cost[idx(next)] = c2;
                    parent[idx(next)] = i;
                    open.push(Reverse(((c2 + h(next)).to_bits(), idx(next))));
                }
            }
        }
        if !cost[idx(g)].is_finite() {
            return None;
        }
        let mut cells = vec![g];
        let mut i = idx(g);
        while parent[i] != usize::MAX {
            i = parent[i];
            cells.push((i / self.cols, i % self.cols));
        }
        cells.reverse();
        let mut pts: Vec<PointNe> = cells.iter().map(|&c| self.centre(c)).collect();
        pts[0] = start;
        *pts.last_mut().expect("at least the goal") = goal;
        Some(self.shorten(&pts, &start, cfg))
    }

    /// Is the straight segment from `a` to `b` over free cells (sampled every half cell)?
    fn visible(&self, a: &PointNe, b: &PointNe, start: &PointNe, cfg: &GridConfig) -> bool {
        let n = ((a.distance_m(b) / (self.cell_m * 0.5)).ceil() as usize).max(1);
        (0..=n).all(|k| {
            let t = k as f64 / n as f64;
            let p = PointNe::new(
                a.north_m + t * (b.north_m - a.north_m),
                a.east_m + t * (b.east_m - a.east_m),
            );
            self.cell_of(&p).is_some_and(|c| self.free(c, start, cfg))
        })
    }

    /// Greedy line-of-sight shortening: from each kept point, jump to the farthest visible one.
    fn shorten(&self, pts: &[PointNe], start: &PointNe, cfg: &GridConfig) -> Vec<PointNe> {
        let mut out = vec![pts[0]];
        let mut i = 0;
        while i + 1 < pts.len() {
            let mut j = pts.len() - 1;
            while j > i + 1 && !self.visible(&pts[i], &pts[j], start, cfg) {
                j -= 1;
            }
            out.push(pts[j]);
            i = j;
        }
        out
    }
}

/// Total length of a polyline, metres.
pub fn path_length_m(path: &[PointNe]) -> f64 {
    path.windows(2).map(|w| w[0].distance_m(&w[1])).sum()
}

/// A* planned once from the start, then followed: each decision steps `step_m` towards the
/// first path vertex not yet reached (vertices count as reached within half a step).
#[derive(Debug, Clone, PartialEq)]
pub struct MapPlanner {
    /// The planned path (`None`: no path exists; the planner then proposes nothing).
    pub path: Option<Vec<PointNe>>,
    next: usize,
    step_m: f64,
}

impl MapPlanner {
    /// Plans from `start` to `goal` on `map`.
    pub fn plan(map: &dyn KnownMap, start: PointNe, goal: PointNe, cfg: &GridConfig) -> MapPlanner {
        let grid = OccupancyGrid::around(map, start, goal, cfg);
        MapPlanner {
            path: grid.shortest_path(start, goal, cfg),
            next: 1,
            step_m: cfg.step_m,
        }
    }
}

impl Policy for MapPlanner {
    fn propose(&mut self, _scan: &Scan, pose: &Pose) -> Proposal {
        let here = PointNe::new(pose.pos_ned_m.x, pose.pos_ned_m.y);
        let Some(path) = &self.path else {
            return Proposal {
                state_id: 0,
                candidates: Vec::new(),
            };
        };
        while self.next + 1 < path.len() && here.distance_m(&path[self.next]) < self.step_m * 0.5 {
            self.next += 1;
        }
        let target = path[self.next.min(path.len() - 1)];
        Proposal {
            state_id: 0,
            candidates: vec![Candidate {
                action: ASTAR,
                next: step_towards(pose, &target, self.step_m),
            }],
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use qavoid_sitl::contract::geometry::Vec3;
    use qavoid_sitl::world::{Obstacle, Rect, World};

    #[test]
    fn a_cleared_square_is_free_again_and_one_off_the_grid_is_ignored() {
        let mut g = OccupancyGrid::empty((0.0, 10.0), (0.0, 10.0), 0.25);
        let p = PointNe::new(5.0, 5.0);
        g.add_point(&p, 1.0);
        let cell = g.cell_of(&p).unwrap();
        assert!(g.clearance_m(cell) < 0.25);
        // Squares beside, across an edge, and wholly off the grid: no panic, nothing lost.
        g.clear_around(&PointNe::new(-30.0, 5.0), 1.0);
        g.clear_around(&PointNe::new(5.0, 40.0), 1.0);
        assert!(g.clearance_m(cell) < 0.25);
        g.clear_around(&PointNe::new(5.0, 9.9), 1.0);
        g.clear_around(&p, 1.0);
        assert!(g.clearance_m(cell) > 1e6);
    }

    fn world(obstacles: Vec<Obstacle>) -> World {
        let bounds = Rect {
            north_min_m: -5.0,
            north_max_m: 30.0,
            east_min_m: -15.0,
            east_max_m: 15.0,
        };
        World::new("grid test", 2.0, bounds, bounds, obstacles)
    }

    fn wall(from: [f64; 2], to: [f64; 2]) -> Obstacle {
        Obstacle::Wall {
            from,
            to,
            thickness_m: 0.4,
            height_m: 10.0,
        }
    }

    #[test]
    fn open_field_path_is_the_straight_line() {
        let w = world(vec![]);
        let cfg = GridConfig::default();
        let g = OccupancyGrid::around(&w, PointNe::new(0.0, 0.0), PointNe::new(20.0, 5.0), &cfg);
        let p = g
            .shortest_path(PointNe::new(0.0, 0.0), PointNe::new(20.0, 5.0), &cfg)
            .unwrap();
        assert_eq!(p.len(), 2, "{p:?}");
        assert!((path_length_m(&p) - 425.0f64.sqrt()).abs() < 1e-9);
    }

    #[test]
    fn path_goes_through_the_gap_keeping_the_inflated_clearance() {
        // A wall across the field at north 10 with a 5 m gap at east 6..11.
        let w = world(vec![
            wall([10.0, -15.0], [10.0, 6.0]),
            wall([10.0, 11.0], [10.0, 15.0]),
        ]);
        let cfg = GridConfig::default();
        let (s, goal) = (PointNe::new(0.0, 0.0), PointNe::new(20.0, 0.0));
        let mut planner = MapPlanner::plan(&w, s, goal, &cfg);
        let path = planner.path.clone().expect("a path through the gap");
        let len = path_length_m(&path);
        assert!(len > 20.0 && len < 2.0 * 20.0, "length {len:.1}");
        // Follow it: every pose keeps the collision distance and the goal is reached.
        let mut p = Pose {
            pos_ned_m: Vec3::new(0.0, 0.0, -2.0),
            yaw_rad: 0.0,
        };
        let mut nearest = f64::INFINITY;
        for _ in 0..80 {
            p = planner.propose(&Scan::default(), &p).candidates[0].next;
            nearest = nearest.min(w.distance_to_obstacles(&p.pos_ned_m));
        }
        assert!(PointNe::new(p.pos_ned_m.x, p.pos_ned_m.y).distance_m(&goal) < 1e-6);
        assert!(nearest >= 1.2, "nearest {nearest:.2} m");
    }

    #[test]
    fn no_path_when_the_gap_is_narrower_than_the_inflation() {
        // Gap of 2 m: a 1.5 m clearance needs 3 m.
        let w = world(vec![
            wall([10.0, -15.0], [10.0, -1.0]),
            wall([10.0, 1.0], [10.0, 15.0]),
        ]);
        let cfg = GridConfig::default();
        let mut planner =
            MapPlanner::plan(&w, PointNe::new(0.0, 0.0), PointNe::new(20.0, 0.0), &cfg);
        assert!(planner.path.is_none());
        let p = Pose {
            pos_ned_m: Vec3::new(0.0, 0.0, -2.0),
            yaw_rad: 0.0,
        };
        assert!(planner.propose(&Scan::default(), &p).candidates.is_empty());
        // A goal inside the inflation is no path either.
        let g = OccupancyGrid::around(&w, PointNe::new(0.0, 0.0), PointNe::new(10.5, 5.0), &cfg);
        assert!(g
            .shortest_path(PointNe::new(0.0, 0.0), PointNe::new(10.5, 5.0), &cfg)
            .is_none());
    }

    #[test]
    fn a_start_closer_than_the_inflation_can_still_leave() {
        let post = Obstacle::Cylinder {
            north_m: 0.0,
            east_m: 1.8,
            radius_m: 0.5,
            height_m: 10.0,
        };
        let w = world(vec![post]);
        let cfg = GridConfig::default();
        // 1.3 m from the post: inside 1.5 m inflation, outside the 1.2 m collision distance.
        let p = GridConfig::default();
        let planner = MapPlanner::plan(&w, PointNe::new(0.0, 0.0), PointNe::new(15.0, 0.0), &p);
        assert!(planner.path.is_some(), "{cfg:?}");
    }
}
