//! Where a failed flight failed (issue 21: "what the state needs, measured, not guessed"):
//! every eq. 12 event or contact of a suite flight is classified twice, on the true map.
//! - **When it became unavoidable**: the latest of the last decisions from whose pose the map
//!   lookahead ([`crate::offline::suite::lookahead::lookahead`], the same moves, depth 3) still had
//!   three clear decisions: the failing decision itself (the table chose a bad move where a good
//!   one was there: the state did not tell them apart, or the table never learnt it), one or
//!   two decisions before (an earlier move led into a trap), or none of the last three.
//! - **What was there**: the obstacles within [`NEAR_M`] of where it happened: two or more (a
//!   slot, a corner, a narrow passage), or one: a long one (a wall, 5 m or more) near its end
//!   or along it, or a short one.
//! - **What the table knew** (a table's failures): how often training tried the failing move
//!   in the row it was flown from.
//! - **A narrow gap** (counted beside the scene): between the two sides ([`GAP_SLACK_M`]) of
//!   a gap the vehicle can enter (at least twice the collision distance) but narrower than the targets'
//!   [`TARGET_GAP_M`], walls included ([`World::gaps_below`]): a corner pocket a wander flight
//!   must turn round in, or two trees of an orchard's row. A world whose gaps are all 4 m has
//!   none.

use qavoid_sitl::contract::geometry::Vec3;
use qavoid_sitl::world::{Footprint, Gap, Obstacle, World};

use crate::flight::policy::action_design::ActionDesign;
use crate::flight::pose::Pose;
use crate::offline::suite::lookahead::lookahead;

/// Obstacles nearer than this to a failure's point are its scene.
pub const NEAR_M: f64 = 2.0;
/// An obstacle at least this long is a wall.
pub const WALL_M: f64 = 5.0;
/// A wall's point within this of its end is its end.
pub const END_M: f64 = 1.0;
/// Worlds with gaps at least this wide are the ones the targets apply to, metres.
pub const TARGET_GAP_M: f64 = 4.0;
/// A failure is in a narrow gap when its distances to the gap's two sides add up to at most the
/// gap's width and this, metres: between the two surfaces, or at the gap's mouth.
pub const GAP_SLACK_M: f64 = 0.5;
/// The lookahead's depth when judging escapes.
const DEPTH: u32 = 3;

/// See the module doc.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
pub struct WhyCounts {
    /// A 3-decision escape existed from the failing decision's pose.
    #[serde(default)]
    pub avoidable_last: u32,
    /// ... not from it, but from the pose one decision before.
    #[serde(default)]
    pub trapped_1: u32,
    /// ... two decisions before.
    #[serde(default)]
    pub trapped_2: u32,
    /// ... from none of the last three.
    #[serde(default)]
    pub trapped_3: u32,
    /// Two or more obstacles within `NEAR_M`: a slot, a corner, a narrow passage.
    #[serde(default)]
    pub slot_or_corner: u32,
    /// One wall, at its end.
    #[serde(default)]
    pub wall_end: u32,
    /// One wall, along it.
    #[serde(default)]
    pub wall_side: u32,
    /// One short obstacle.
    #[serde(default)]
    pub small: u32,
    /// A table's failing move had never been tried in its row in training (its value the
    /// table's initial 0, which beats every tried move of negative value).
    #[serde(default)]
    pub move_untried: u32,
    /// ... tried 1-99 times.
    #[serde(default)]
    pub move_rare: u32,
    /// ... tried 100 times or more.
    #[serde(default)]
    pub move_common: u32,
    /// In a narrow gap (one it can enter, narrower than [`TARGET_GAP_M`]; [`GAP_SLACK_M`]).
    #[serde(default)]
    pub in_narrow_gap: u32,
}

/// One failure's classes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Why {
    /// 0: avoidable at the failing decision; k: trapped k decisions before (3: earlier).
    pub trapped_for: u8,
    pub scene: Scene,
    /// A table's failing move: how often training tried it in that row (`None`: no table).
    pub move_visits: Option<u64>,
    /// In a narrow gap ([`narrow_gaps`], [`GAP_SLACK_M`]).
    pub in_narrow_gap: bool,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Scene {
    SlotOrCorner,
    WallEnd,
    WallSide,
    Small,
}

impl WhyCounts {
    pub fn add(&mut self, w: &Why) {
        match w.trapped_for {
            0 => self.avoidable_last += 1,
            1 => self.trapped_1 += 1,
            2 => self.trapped_2 += 1,
            _ => self.trapped_3 += 1,
        }
        match w.scene {
            Scene::SlotOrCorner => self.slot_or_corner += 1,
            Scene::WallEnd => self.wall_end += 1,
            Scene::WallSide => self.wall_side += 1,
            Scene::Small => self.small += 1,
        }
        match w.move_visits {
            Some(0) => self.move_untried += 1,
            Some(1..=99) => self.move_rare += 1,
            Some(_) => self.move_common += 1,
            None => {}
        }
        self.in_narrow_gap += w.in_narrow_gap as u32;
    }
}

/// The world's narrow gaps: free gaps at least `2 x d_collision_m` wide (narrower ones cannot be
/// entered) and narrower than [`TARGET_GAP_M`], walls included.
pub fn narrow_gaps(world: &World, d_collision_m: f64) -> Vec<Gap> {
    world
        .gaps_below(TARGET_GAP_M)
        .into_iter()
        .filter(|g| g.width_m >= 2.0 * d_collision_m)
        .collect()
}

/// Classifies a failure at `at` (where eq. 12 or the contact happened), `recent` the poses of
/// the last decisions, the failing one last; `clearance_m` the lookahead's; `narrow` the
/// world's narrow gaps ([`narrow_gaps`]).
pub fn classify(
    world: &World,
    actions: &ActionDesign,
    clearance_m: f64,
    recent: &[Pose],
    at: Vec3,
    narrow: &[Gap],
) -> Why {
    let trapped_for = recent
        .iter()
        .rev()
        .take(DEPTH as usize)
        .position(|p| {
            lookahead(world, actions, p.pos_ned_m, p.yaw_rad, DEPTH, clearance_m).1 >= DEPTH
        })
        .unwrap_or(DEPTH as usize) as u8;
    let p = Vec3::new(at.x, at.y, -world.altitude_m);
    let in_narrow_gap = narrow.iter().any(|g| {
        let [a, b] = g.between.map(|i| world.obstacles[i].distance_to(&p));
        a + b <= g.width_m + GAP_SLACK_M
    });
    Why {
        trapped_for,
        scene: scene(world, at),
        move_visits: None,
        in_narrow_gap,
    }
}

/// The obstacles near `at` (see [`Scene`]).
fn scene(world: &World, at: Vec3) -> Scene {
    let p = Vec3::new(at.x, at.y, -world.altitude_m);
    let near: Vec<&Obstacle> = world
        .obstacles
        .iter()
        .filter(|o| o.distance_to(&p) < NEAR_M)
        .collect();
    match near.as_slice() {
        [one] => match wall_axis(one) {
            Some((a, b)) => {
                let (vn, ve) = (b[0] - a[0], b[1] - a[1]);
                let len = (vn * vn + ve * ve).sqrt();
                let t = ((p.x - a[0]) * vn + (p.y - a[1]) * ve) / len;
                if t < END_M || t > len - END_M {
                    Scene::WallEnd
                } else {
                    Scene::WallSide
                }
            }
            None => Scene::Small,
        },
        [] => Scene::Small,
        _ => Scene::SlotOrCorner,
    }
}

/// A long obstacle's axis (its two ends), `None` for a short one.
fn wall_axis(o: &Obstacle) -> Option<([f64; 2], [f64; 2])> {
    let (a, b) = match o.footprint() {
        Footprint::Circle { .. } => return None,
        Footprint::Stadium { from, to, .. } => (from, to),
        Footprint::Rect(r) => {
            let (s, c) = r.yaw_rad.sin_cos();
            let [n, e] = r.centre_ne_m;
            let (dn, de) = (c * r.half_length_m, s * r.half_length_m);
            ([n - dn, e - de], [n + dn, e + de])
        }
    };
    let len = ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2)).sqrt();
    (len >= WALL_M).then_some((a, b))
}

#[cfg(test)]
mod tests {
    use super::*;
    use qavoid_sitl::world::Rect;

    fn rect() -> Rect {
        Rect {
            north_min_m: 0.0,
            north_max_m: 40.0,
            east_min_m: 0.0,
            east_max_m: 40.0,
        }
    }

    fn pose(n: f64, e: f64, yaw_deg: f64) -> Pose {
        Pose {
            pos_ned_m: Vec3::new(n, e, -2.0),
            yaw_rad: yaw_deg.to_radians(),
        }
    }

    #[test]
    fn scenes_and_traps_are_told_apart() {
        // GIVEN a 10 m wall from (20, 10) to (20, 20) and a post at (17, 25)
        let wall = Obstacle::Box {
            north_m: 20.0,
            east_m: 15.0,
            half_length_m: 5.0,
            half_width_m: 0.1,
            yaw_deg: 90.0,
            height_m: 4.0,
        };
        let post = Obstacle::Cylinder {
            north_m: 17.0,
            east_m: 25.0,
            radius_m: 0.3,
            height_m: 4.0,
        };
        let w = World::new("t", 2.0, rect(), rect(), vec![wall, post]);
        let a = ActionDesign {
            headings_deg: vec![0.0, 45.0, -45.0, 90.0, -90.0],
            ..ActionDesign::default()
        };
        let at = |n, e| Vec3::new(n, e, -2.0);
        assert_eq!(scene(&w, at(19.0, 15.0)), Scene::WallSide);
        assert_eq!(scene(&w, at(19.0, 10.5)), Scene::WallEnd);
        assert_eq!(scene(&w, at(16.0, 25.0)), Scene::Small);
        // WHEN facing the wall 1.5 m before it: a turn still escapes (the last move was bad)
        let none = narrow_gaps(&w, 1.2);
        assert!(
            none.is_empty(),
            "the wall's end and the post are 5.4 m apart: {none:?}"
        );
        let why = classify(
            &w,
            &a,
            1.25,
            &[pose(18.5, 15.0, 0.0)],
            at(19.0, 15.0),
            &none,
        );
        assert_eq!(why.trapped_for, 0);
        let mut c = WhyCounts::default();
        c.add(&why);
        assert_eq!((c.avoidable_last, c.wall_side, c.in_narrow_gap), (1, 1, 0));
    }

    #[test]
    fn a_failure_by_a_narrow_corner_pocket_is_counted_in_it() {
        // GIVEN the north and east walls of a corner and a desk 1 m off the north wall whose
        // east end lies 3.7 m from the east wall, and a post 1 m from a wall (a slot, 1 m)
        let wall = |from, to| Obstacle::Wall {
            from,
            to,
            thickness_m: 0.2,
            height_m: 4.0,
        };
        let desk = Obstacle::Box {
            north_m: 38.6,
            east_m: 35.5,
            half_length_m: 0.4,
            half_width_m: 0.8,
            yaw_deg: 0.0,
            height_m: 4.0,
        };
        let post = Obstacle::Cylinder {
            north_m: 20.0,
            east_m: 38.7,
            radius_m: 0.3,
            height_m: 4.0,
        };
        let w = World::new(
            "t",
            2.0,
            rect(),
            rect(),
            vec![
                wall([40.1, 0.0], [40.1, 40.1]),
                wall([40.1, 40.1], [0.0, 40.1]),
                desk,
                post,
            ],
        );
        // THEN the pocket is the 3.7 m one; the 1 m slots cannot be entered and are none
        let p = narrow_gaps(&w, 1.2);
        assert_eq!(p.len(), 1, "{p:?}");
        assert!((p[0].width_m - 3.7).abs() < 1e-6);
        let a = ActionDesign::default();
        let at = |n, e| Vec3::new(n, e, -2.0);
        let mut c = WhyCounts::default();
        c.add(&classify(
            &w,
            &a,
            1.25,
            &[pose(37.0, 38.0, 0.0)],
            at(38.0, 38.5),
            &p,
        ));
        c.add(&classify(
            &w,
            &a,
            1.25,
            &[pose(20.0, 36.0, 90.0)],
            at(20.0, 37.0),
            &p,
        ));
        assert_eq!(c.in_narrow_gap, 1, "{c:?}");
    }
}
