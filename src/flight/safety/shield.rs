//! The stop-and-go rule ([`choose`]): the shield's cone and side rule, the geofence, and the
//! skeleton both decision rules share ([`first_allowed`]). Pure.

use qavoid_sitl::contract::geometry::{wrap_180, wrap_pi, Vec3};
use qavoid_sitl::contract::scan::Scan;

use crate::flight::policy::proposal::{ActionId, Proposal};
use crate::flight::pose::Pose;

/// The shield looks this far either side of the direction of travel, degrees.
pub const SHIELD_CONE_HALF_DEG: f64 = 30.0;
/// A target nearer than this is a turn in place (no direction of travel), metres.
const IN_PLACE_M: f64 = 0.05;

/// A rectangle the setpoints must stay in (local NED), metres.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Fence {
    pub north_min_m: f64,
    pub north_max_m: f64,
    pub east_min_m: f64,
    pub east_max_m: f64,
}

impl Fence {
    pub fn contains(&self, p: &Vec3) -> bool {
        p.x >= self.north_min_m
            && p.x <= self.north_max_m
            && p.y >= self.east_min_m
            && p.y <= self.east_max_m
    }
    pub fn clamp(&self, p: &Vec3) -> Vec3 {
        Vec3::new(
            p.x.clamp(self.north_min_m, self.north_max_m),
            p.y.clamp(self.east_min_m, self.east_max_m),
            p.z,
        )
    }
}

/// The direction of travel from `pose` to `target` in the body frame (left positive,
/// degrees), `None` for a turn in place.
pub fn travel_deg(pose: &Pose, target: &Pose) -> Option<f64> {
    let d = target.pos_ned_m - pose.pos_ned_m;
    if d.xy().norm() < IN_PLACE_M {
        return None;
    }
    let bearing_ned = d.y.atan2(d.x);
    // NED yaw grows clockwise; left-positive body angle = -(bearing - yaw).
    Some(wrap_180(-(bearing_ned - pose.yaw_rad).to_degrees()))
}

/// The shield's rule, the one function flight and `qavoid eval` both use: the nearest return
/// `(range_m, angle_deg)` nearer than `collision_distance_m` (the shield's threshold,
/// [`crate::flight::mission::MissionConfig::shield_distance_m`] in flight) within [`SHIELD_CONE_HALF_DEG`] of
/// the direction of travel from `pose` to `target`, or `None` when the way is clear (or the
/// move is a turn in place). Beams with no return (nothing in range, or unknown and so left
/// out of the scan) never block: the shield trusts only what the lidar saw.
pub fn shield_blocked(
    scan: &Scan,
    pose: &Pose,
    target: &Pose,
    collision_distance_m: f64,
) -> Option<(f64, f64)> {
    let travel = travel_deg(pose, target)?;
    scan.beams
        .iter()
        .filter(|b| wrap_180(b.angle_deg - travel).abs() <= SHIELD_CONE_HALF_DEG)
        .filter_map(|b| b.range_m.map(|r| (r, b.angle_deg)))
        .filter(|(r, _)| *r < collision_distance_m)
        .min_by(|a, b| a.0.total_cmp(&b.0))
}

/// The shield's side rule (`--shield-side-m`): the return `(range_m, angle_deg)`, in any
/// direction, that the straight way from `pose` to `target` passes nearest, when it passes
/// it nearer than `clearance_m` **and nearer than the nearest return is now**; else `None`.
/// The cone of [`shield_blocked`] sees only ahead, so a post beside the track is the table's
/// to avoid; an autopilot that strays from the line between its setpoints (PX4 on SIH: up to
/// 0.6-1.0 m, docs/SITL.md) then passes it nearer than planned. A vehicle already nearer than
/// `clearance_m` to something may still fly any way that comes no nearer to anything (along a
/// wall, or away from it), so the rule never traps it.
pub fn side_blocked(
    scan: &Scan,
    pose: &Pose,
    target: &Pose,
    clearance_m: f64,
) -> Option<(f64, f64)> {
    let travel_rad = travel_deg(pose, target)?.to_radians();
    let length_m = (target.pos_ned_m - pose.pos_ned_m).xy().norm();
    // body frame, left positive: the way is (length cos t, length sin t)
    let (wx, wy) = (length_m * travel_rad.cos(), length_m * travel_rad.sin());
    let mut now_m = f64::INFINITY;
    let mut nearest: Option<(f64, (f64, f64))> = None;
    for (r, g) in scan
        .beams
        .iter()
        .filter_map(|b| b.range_m.map(|r| (r, b.angle_deg)))
    {
        now_m = now_m.min(r);
        let (px, py) = (r * g.to_radians().cos(), r * g.to_radians().sin());
        let along = ((px * wx + py * wy) / (length_m * length_m)).clamp(0.0, 1.0);
        let pass_m = (px - along * wx).hypot(py - along * wy);
        if nearest.is_none_or(|(m, _)| pass_m < m) {
            nearest = Some((pass_m, (r, g)));
        }
    }
    nearest
        .filter(|&(pass_m, _)| pass_m < clearance_m && pass_m < now_m - 1e-6)
        .map(|(_, hit)| hit)
}

/// Checks a shield threshold given on the command line as `flag`: finite, above 0 and below
/// the lidar's range `lidar_range_m` (at or past the range every return ahead would block,
/// so the shield would stop at anything the lidar sees). The error names the flag.
pub fn check_shield_distance_m(
    flag: &str,
    shield_distance_m: f64,
    lidar_range_m: f64,
) -> Result<(), String> {
    if shield_distance_m.is_finite() && shield_distance_m > 0.0 && shield_distance_m < lidar_range_m
    {
        Ok(())
    } else {
        Err(format!(
            "{flag} {shield_distance_m} m: must be a finite distance in (0, {lidar_range_m}) m \
             (above 0 and below the lidar's range)"
        ))
    }
}

/// What the shield flies when every proposed move is blocked: a 90° turn left in place, so
/// the view changes.
pub fn turn_in_place(pose: &Pose) -> Pose {
    Pose {
        pos_ned_m: pose.pos_ned_m,
        yaw_rad: wrap_pi(pose.yaw_rad - std::f64::consts::FRAC_PI_2),
    }
}

/// What [`choose`] obeys: the shield (its threshold, or off) and the geofence (or none).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SafetyRules {
    /// The shield's threshold, metres ([`shield_blocked`]); `None`: the shield is off.
    pub shield_distance_m: Option<f64>,
    /// No move may end outside it; `None`: no fence.
    pub fence: Option<Fence>,
    /// The shield's side rule ([`side_blocked`]): no move's way may pass a return nearer than
    /// this, in any direction, unless it is that near already; `None`: off (the paper's shield
    /// looks ahead only).
    pub side_clearance_m: Option<f64>,
}

impl SafetyRules {
    /// No shield, no fence: the policy's first candidate is flown.
    pub const NONE: SafetyRules = SafetyRules {
        shield_distance_m: None,
        fence: None,
        side_clearance_m: None,
    };

    /// Whether the shield refuses the way from `pose` to `target` at a decision: blocked
    /// ahead ([`shield_blocked`]) or passing a return beside it ([`side_blocked`]).
    pub fn refuses(&self, scan: &Scan, pose: &Pose, target: &Pose) -> bool {
        self.stop_during_move(scan, pose, target).is_some()
            || self
                .side_clearance_m
                .is_some_and(|m| side_blocked(scan, pose, target, m).is_some())
    }

    /// The shield during a move: the nearest return `(range_m, angle_deg)` that blocks the way
    /// from `pose` to `target`, or `None` (also when the shield is off).
    pub fn stop_during_move(&self, scan: &Scan, pose: &Pose, target: &Pose) -> Option<(f64, f64)> {
        shield_blocked(scan, pose, target, self.shield_distance_m?)
    }
}

/// The outcome of one decision: what is flown, what the policy wanted, what the rules skipped.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Decision {
    /// The action flown; `None`: every candidate was skipped and the move is [`turn_in_place`].
    pub action: Option<ActionId>,
    /// The pose the move leads to.
    pub next: Pose,
    /// The policy's first (greedy) candidate; `None` when it proposed nothing.
    pub greedy: Option<ActionId>,
    /// Candidates skipped because the shield blocked their way.
    pub shield_skipped: u32,
    /// Candidates skipped because they end outside the fence.
    pub fence_skipped: u32,
}

impl Decision {
    /// The shield overrode the policy (skipped at least one of its moves).
    pub fn shield_override(&self) -> bool {
        self.shield_skipped > 0
    }
    /// The fence overrode the policy.
    pub fn fence_override(&self) -> bool {
        self.fence_skipped > 0
    }
    /// The flown move's name in the decision log: the action's, or "turn_in_place".
    pub fn action_name(&self) -> &'static str {
        self.action.map_or("turn_in_place", |a| a.name)
    }
    /// The greedy move's name in the decision log: the action's, or "none".
    pub fn greedy_name(&self) -> &'static str {
        self.greedy.map_or("none", |a| a.name)
    }
}

/// The decision rule: the first candidate of `proposal` (best first) whose pose is inside the
/// fence and whose way from `pose` the shield does not block on `scan`; if every candidate is
/// skipped, a [`turn_in_place`] so the view changes. Counts what each rule skipped.
pub fn choose(proposal: &Proposal, scan: &Scan, pose: &Pose, rules: &SafetyRules) -> Decision {
    let (chosen, shield_skipped, fence_skipped) = first_allowed(
        &proposal.candidates,
        |c| rules.fence.is_some_and(|f| !f.contains(&c.next.pos_ned_m)),
        |c| rules.refuses(scan, pose, &c.next),
    );
    Decision {
        action: chosen.map(|c| c.action),
        next: chosen.map_or_else(|| turn_in_place(pose), |c| c.next),
        greedy: proposal.candidates.first().map(|c| c.action),
        shield_skipped,
        fence_skipped,
    }
}

/// The skeleton of both decision rules: the first of `candidates` (best first) that is neither
/// outside the fence nor blocked by the shield (the fence is asked first), with the counts of
/// what each skipped.
pub(super) fn first_allowed<C>(
    candidates: &[C],
    mut outside_fence: impl FnMut(&C) -> bool,
    mut shield_blocks: impl FnMut(&C) -> bool,
) -> (Option<&C>, u32, u32) {
    let (mut shield_skipped, mut fence_skipped) = (0u32, 0u32);
    for c in candidates {
        if outside_fence(c) {
            fence_skipped += 1;
        } else if shield_blocks(c) {
            shield_skipped += 1;
        } else {
            return (Some(c), shield_skipped, fence_skipped);
        }
    }
    (None, shield_skipped, fence_skipped)
}

#[cfg(test)]
mod tests {
    use super::*;
    use qavoid_sitl::contract::scan::Beam;

    fn scan(returns: &[(f64, f64)]) -> Scan {
        Scan {
            beams: returns
                .iter()
                .map(|&(g, r)| Beam {
                    angle_deg: g,
                    range_m: Some(r),
                })
                .collect(),
            max_range_m: 8.0,
        }
    }

    #[test]
    fn the_side_rule_refuses_a_way_that_passes_a_return_nearer_than_it_is() {
        use qavoid_sitl::contract::geometry::Vec3;
        // GIVEN a vehicle facing north, a post 1.5 m ahead-left at 60° (outside the 30° cone)
        let pose = Pose {
            pos_ned_m: Vec3::new(0.0, 0.0, -2.0),
            yaw_rad: 0.0,
        };
        let to = |n: f64, e: f64| Pose {
            pos_ned_m: Vec3::new(n, e, -2.0),
            yaw_rad: 0.0,
        };
        let post = scan(&[(60.0, 1.5)]);
        let ahead = to(1.0, 0.0);
        // THEN the cone lets the move 1 m north pass, the side rule at 1.5 m does not: the way
        // passes the post at 1.5 sin 60° = 1.30 m
        assert_eq!(shield_blocked(&post, &pose, &ahead, 1.2), None);
        assert_eq!(side_blocked(&post, &pose, &ahead, 1.5), Some((1.5, 60.0)));
        assert_eq!(side_blocked(&post, &pose, &ahead, 1.2), None);
        // moving away (east, to the right) or turning in place is never refused
        assert_eq!(side_blocked(&post, &pose, &to(0.0, 1.0), 1.5), None);
        assert_eq!(side_blocked(&post, &pose, &turn_in_place(&pose), 1.5), None);
        // a wall 1.0 m to the left, already nearer than the rule: along it (no nearer to it)
        // is allowed, into it is not, and neither is passing a post on the way nearer than
        // the wall is
        let wall: Vec<(f64, f64)> = (-4..=4)
            .map(|k| {
                let north_m = k as f64 * 0.5;
                (1f64.atan2(north_m).to_degrees(), north_m.hypot(1.0))
            })
            .collect();
        let along = scan(&wall);
        assert_eq!(side_blocked(&along, &pose, &ahead, 1.5), None);
        assert!(side_blocked(&along, &pose, &to(0.7, -0.7), 1.5).is_some());
        let mut with_post = wall.clone();
        with_post.push((-30.0, 1.6));
        assert_eq!(
            side_blocked(&scan(&with_post), &pose, &ahead, 1.5),
            Some((1.6, -30.0))
        );
        // and the decision rule skips the refused move for the next one
        let rules = SafetyRules {
            shield_distance_m: Some(1.2),
            side_clearance_m: Some(1.5),
            fence: None,
        };
        assert!(rules.refuses(&post, &pose, &ahead));
        assert!(!SafetyRules {
            side_clearance_m: None,
            ..rules
        }
        .refuses(&post, &pose, &ahead));
    }
}
