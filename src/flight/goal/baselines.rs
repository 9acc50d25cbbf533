//! Baseline policies for goal evaluation, each a [`Policy`] proposing next poses like the
//! Q-policy, so that evaluation flies them through the same safety rule as the learned table:
//! - [`StraightToGoal`]: one step straight at the goal. Flown with the shield **off** it is "no
//!   avoidance"; with the shield **on** it is "stop when blocked", PX4's collision prevention
//!   idea (`src/lib/collision_prevention/CollisionPrevention.cpp`: the setpoint towards an
//!   obstacle is cut, nothing steers around it): the safety rule skips the blocked move and
//!   turns in place, and the next decision aims at the goal again. One policy, two baselines:
//!   the difference is the safety rule, never a second copy of it.
//! - [`Vfh`]: a vector field histogram (Borenstein & Koren 1991), written small: the polar
//!   directions around the vehicle are blocked where a lidar return comes within the safety
//!   radius of the path `window_m` long in that direction; the free directions are proposed
//!   nearest the goal bearing first.
//!
//! The map-aware upper bound (A* on the known world) is in [`super::grid`].

use qavoid_sitl::contract::geometry::{wrap_180, wrap_pi, Vec3};
use qavoid_sitl::contract::scan::Scan;

use super::features::{goal_bearing_left_deg, goal_distance_m};
use super::geo::PointNe;
use crate::flight::policy::proposal::{ActionId, Candidate, Policy, Proposal};
use crate::flight::pose::Pose;

/// The baselines' moves in the decision log. They have no table, so the column is 0.
pub const STRAIGHT: ActionId = ActionId {
    index: 0,
    name: "straight",
};
/// See [`STRAIGHT`].
pub const VFH: ActionId = ActionId {
    index: 0,
    name: "vfh",
};

/// The pose reached by flying from `pose` along the left-positive relative bearing
/// `bearing_left_deg`, `length_m` far, facing the direction of travel.
pub fn step_along(pose: &Pose, bearing_left_deg: f64, length_m: f64) -> Pose {
    // Left positive relative bearing -> NED yaw (clockwise positive).
    let yaw = wrap_pi(pose.yaw_rad - bearing_left_deg.to_radians());
    let (s, c) = yaw.sin_cos();
    Pose {
        pos_ned_m: Vec3::new(
            pose.pos_ned_m.x + length_m * c,
            pose.pos_ned_m.y + length_m * s,
            pose.pos_ned_m.z,
        ),
        yaw_rad: yaw,
    }
}

/// One step of `step_m` towards `goal` (the remaining distance when the goal is nearer), facing
/// the goal; at the goal, the pose itself.
pub fn step_towards(pose: &Pose, goal: &PointNe, step_m: f64) -> Pose {
    let d = goal_distance_m(pose, goal);
    if d < 1e-9 {
        return *pose;
    }
    step_along(pose, goal_bearing_left_deg(pose, goal), step_m.min(d))
}

/// Straight to the goal (see the module doc for its two baselines).
#[derive(Debug, Clone, PartialEq)]
pub struct StraightToGoal {
    pub goal: PointNe,
    /// The step length, metres (the Q-policy's, 1.0 by default).
    pub step_m: f64,
}

impl Policy for StraightToGoal {
    fn propose(&mut self, _scan: &Scan, pose: &Pose) -> Proposal {
        Proposal {
            state_id: 0,
            candidates: vec![Candidate {
                action: STRAIGHT,
                next: step_towards(pose, &self.goal, self.step_m),
            }],
        }
    }
}

/// [`Vfh`]'s settings.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VfhConfig {
    /// Candidate directions over 360° (72: PX4's 5° OBSTACLE_DISTANCE sectors).
    pub sectors: u32,
    /// A direction is blocked when a return lies within this of its path, metres (the paper's
    /// collision distance 1.2 m plus a margin).
    pub safety_radius_m: f64,
    /// How far along each direction the path is checked, metres (at most the sensor range).
    pub window_m: f64,
    pub step_m: f64,
}

impl Default for VfhConfig {
    fn default() -> Self {
        Self {
            sectors: 72,
            safety_radius_m: 1.5,
            window_m: 3.0,
            step_m: 1.0,
        }
    }
}

/// Distance from point `p` to the segment from the origin to `d * len` (unit `d`), metres;
/// `None` for a point not ahead along `d` (moving that way does not bring it nearer: a post
/// 1.3 m to the side must not block the ways away from it).
fn dist_to_ray_segment(p: (f64, f64), d: (f64, f64), len: f64) -> Option<f64> {
    let along = p.0 * d.0 + p.1 * d.1;
    if along <= 0.0 {
        return None;
    }
    let t = along.min(len);
    Some((p.0 - t * d.0).hypot(p.1 - t * d.1))
}

/// The binary polar histogram: `blocked[k]` for the direction `k * 360 / sectors` degrees left
/// of the heading, checked `look_m` far against every return of `scan` (body frame, so the
/// heading does not matter).
pub fn blocked_directions(scan: &Scan, cfg: &VfhConfig, look_m: f64) -> Vec<bool> {
    let n = cfg.sectors.max(1) as usize;
    let points: Vec<(f64, f64)> = scan
        .beams
        .iter()
        .filter_map(|b| {
            let r = b.range_m?;
            let a = b.angle_deg.to_radians();
            // A return farther than the window plus the radius can block nothing.
            (r <= look_m + cfg.safety_radius_m).then(|| (r * a.cos(), r * a.sin()))
        })
        .collect();
    (0..n)
        .map(|k| {
            let a = (k as f64 * 360.0 / n as f64).to_radians();
            let d = (a.cos(), a.sin());
            points.iter().any(|&p| {
                dist_to_ray_segment(p, d, look_m).is_some_and(|x| x < cfg.safety_radius_m)
            })
        })
        .collect()
}

/// The vector field histogram towards a goal.
#[derive(Debug, Clone, PartialEq)]
pub struct Vfh {
    pub goal: PointNe,
    pub cfg: VfhConfig,
}

impl Policy for Vfh {
    fn propose(&mut self, scan: &Scan, pose: &Pose) -> Proposal {
        let dist = goal_distance_m(pose, &self.goal);
        let goal_left_deg = goal_bearing_left_deg(pose, &self.goal);
        // Never look past the goal: a wall behind it must not block the last step.
        let look = self.cfg.window_m.min(dist.max(self.cfg.step_m));
        let blocked = blocked_directions(scan, &self.cfg, look);
        let n = blocked.len();
        let mut free: Vec<(f64, f64)> = (0..n)
            .filter(|&k| !blocked[k])
            .map(|k| {
                let dir = wrap_180(k as f64 * 360.0 / n as f64);
                (dir, wrap_180(dir - goal_left_deg).abs())
            })
            .collect();
        // Nearest the goal first; on ties, the smaller turn from the heading.
        free.sort_by(|a, b| a.1.total_cmp(&b.1).then(a.0.abs().total_cmp(&b.0.abs())));
        let step = self.cfg.step_m.min(dist);
        let mut candidates = Vec::with_capacity(free.len() + 1);
        // The goal's own bearing first when its path is free (the sectors are 5° apart).
        if free.first().is_some_and(|f| f.1 <= 180.0 / n as f64) {
            candidates.push(Candidate {
                action: VFH,
                next: step_towards(pose, &self.goal, self.cfg.step_m),
            });
        }
        candidates.extend(free.iter().map(|(dir, _)| Candidate {
            action: VFH,
            next: step_along(pose, *dir, step),
        }));
        Proposal {
            state_id: 0,
            candidates,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::flight::goal::features::tests::pose;
    use qavoid_sitl::contract::geometry::quat_from_rpy;
    use qavoid_sitl::contract::scan::{Beam, Scan};
    use qavoid_sitl::lidar::{Lidar, LidarConfig};
    use qavoid_sitl::world::{Obstacle, Rect, World};
    use rand::SeedableRng;

    fn post_world(posts: &[(f64, f64, f64)]) -> World {
        let bounds = Rect {
            north_min_m: -30.0,
            north_max_m: 30.0,
            east_min_m: -30.0,
            east_max_m: 30.0,
        };
        let obstacles = posts
            .iter()
            .map(|&(n, e, r)| Obstacle::Cylinder {
                north_m: n,
                east_m: e,
                radius_m: r,
                height_m: 10.0,
            })
            .collect();
        World::new("posts", 2.0, bounds, bounds, obstacles)
    }

    /// The simulator's 360-beam lidar at `p` (noise-free, seeded).
    fn scan_at(world: &World, p: &Pose) -> Scan {
        let lidar = Lidar::new(LidarConfig::default());
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let mut out = Scan::default();
        lidar.scan_into(
            world,
            &p.pos_ned_m,
            &quat_from_rpy(0.0, 0.0, p.yaw_rad),
            &mut rng,
            &mut out,
        );
        out
    }

    #[test]
    fn a_post_nearer_than_the_radius_blocks_only_the_ways_towards_it() {
        // GIVEN a post whose surface is 1.3 m north of the vehicle (inside VFH's 1.5 m radius)
        let w = post_world(&[(1.6, 0.0, 0.3)]);
        let here = pose(0.0, 0.0, 0.0);
        let cfg = VfhConfig::default();
        let blocked = blocked_directions(&scan_at(&w, &here), &cfg, cfg.window_m);
        let at = |deg: f64| blocked[(deg / 5.0).round() as usize % 72];
        // THEN ahead and the sides that graze it are blocked, the ways away from it are not (an
        // earlier version blocked every direction here: the vehicle turned in place until it
        // gave up)
        assert!(at(0.0) && at(90.0) && at(270.0));
        assert!(!at(180.0) && !at(135.0) && !at(225.0), "{blocked:?}");
    }

    #[test]
    fn straight_steps_at_the_goal_and_stops_on_it() {
        let mut s = StraightToGoal {
            goal: PointNe::new(0.0, 10.0),
            step_m: 1.0,
        };
        let p = pose(0.0, 0.0, 0.0);
        let next = s.propose(&Scan::default(), &p).candidates[0].next;
        assert!((next.pos_ned_m - Vec3::new(0.0, 1.0, -2.0)).norm() < 1e-9);
        assert!(
            (next.yaw_rad - std::f64::consts::FRAC_PI_2).abs() < 1e-9,
            "faces east"
        );
        let near = pose(0.0, 9.6, 90.0);
        let last = s.propose(&Scan::default(), &near).candidates[0].next;
        assert!((last.pos_ned_m - Vec3::new(0.0, 10.0, -2.0)).norm() < 1e-9);
    }

    #[test]
    fn a_return_blocks_the_directions_whose_path_passes_near_it() {
        let cfg = VfhConfig::default();
        // One return 2 m straight ahead.
        let scan = Scan {
            beams: vec![Beam {
                angle_deg: 0.0,
                range_m: Some(2.0),
            }],
            max_range_m: 8.0,
        };
        let b = blocked_directions(&scan, &cfg, 3.0);
        assert!(b[0], "straight at it");
        assert!(b[4] && b[68], "20° either side passes within 0.7 m");
        assert!(!b[18] && !b[54] && !b[36], "left, right and back are free");
    }

    #[test]
    fn vfh_goes_around_a_post_on_the_straight_line_and_reaches_the_goal() {
        let world = post_world(&[(6.0, 0.0, 1.0)]);
        let goal = PointNe::new(12.0, 0.0);
        let mut vfh = Vfh {
            goal,
            cfg: VfhConfig::default(),
        };
        let mut straight = StraightToGoal { goal, step_m: 1.0 };
        let mut p = pose(0.0, 0.0, 0.0);
        let mut nearest = f64::INFINITY;
        let mut steps = 0;
        while goal_distance_m(&p, &goal) > 0.5 && steps < 60 {
            let scan = scan_at(&world, &p);
            let proposal = vfh.propose(&scan, &p);
            p = proposal.candidates.first().expect("a free direction").next;
            nearest = nearest.min(world.distance_to_obstacles(&p.pos_ned_m));
            steps += 1;
        }
        assert!(
            goal_distance_m(&p, &goal) <= 0.5,
            "reached in {steps} steps, at {p:?}"
        );
        assert!(
            nearest > 1.2,
            "kept the collision distance: nearest {nearest:.2} m"
        );
        // Straight to the goal would have flown through the post.
        let mut q = pose(0.0, 0.0, 0.0);
        let mut hit = false;
        for _ in 0..12 {
            q = straight.propose(&Scan::default(), &q).candidates[0].next;
            hit |= world.distance_to_obstacles(&q.pos_ned_m) < 0.25;
        }
        assert!(hit, "the no-avoidance baseline flies into it");
    }

    #[test]
    fn vfh_boxed_in_proposes_nothing() {
        let ring: Vec<(f64, f64, f64)> = (0..24)
            .map(|k| {
                let a = (k as f64 * 15.0).to_radians();
                (1.8 * a.cos(), 1.8 * a.sin(), 0.3)
            })
            .collect();
        let world = post_world(&ring);
        let p = pose(0.0, 0.0, 0.0);
        let mut vfh = Vfh {
            goal: PointNe::new(10.0, 0.0),
            cfg: VfhConfig::default(),
        };
        assert!(vfh.propose(&scan_at(&world, &p), &p).candidates.is_empty());
    }
}
