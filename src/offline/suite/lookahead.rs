//! The map lookahead (the suite's upper bound, the `lookahead` pilot of `suite::eval`,
//! and the judge of where a failure became unavoidable, [`crate::offline::suite::why`]): the
//! design's own moves searched on the true map, which no scan shows.

use qavoid_sitl::contract::geometry::Vec3;
use qavoid_sitl::world::World;

use crate::flight::policy::action_design::ActionDesign;

/// The map-aware upper bound: from the pose, search `depth` decisions ahead with the design's
/// moves and take the first column of the longest run of poses that all keep more than
/// `clearance_m` from every obstacle (the map distance standing in for eq. 12's nearest return);
/// ties in column order. With the column, the length of its run (`depth`: a clear way on for as
/// far as it looks; 0: every move ends too near).
pub fn lookahead(
    world: &World,
    actions: &ActionDesign,
    pos_ned_m: Vec3,
    yaw_rad: f64,
    depth: u32,
    clearance_m: f64,
) -> (usize, u32) {
    fn survive(w: &World, a: &ActionDesign, p: Vec3, yaw: f64, depth: u32, clear: f64) -> u32 {
        if depth == 0 {
            return 0;
        }
        let mut best = 0;
        for col in 0..a.count() {
            let (q, y) = a.next_pose(col, p, yaw);
            if w.distance_to_obstacles(&q) > clear {
                best = best.max(1 + survive(w, a, q, y, depth - 1, clear));
                if best == depth {
                    break;
                }
            }
        }
        best
    }
    let p = Vec3::new(pos_ned_m.x, pos_ned_m.y, -world.altitude_m);
    let mut pick = (0, 0);
    for col in 0..actions.count() {
        let (q, y) = actions.next_pose(col, p, yaw_rad);
        let n = if world.distance_to_obstacles(&q) > clearance_m {
            1 + survive(world, actions, q, y, depth.saturating_sub(1), clearance_m)
        } else {
            0
        };
        if n > pick.1 {
            pick = (col, n);
        }
    }
    pick
}
