//! The safety step of the data flow (scan -> state -> policy -> **safety** -> setpoint): the
//! shield (a return ahead blocks a move), the geofence, and the ONE decision rule that picks
//! the move to fly from the policy's proposal, [`choose`]. Flight (`Mission::decide`) and every
//! evaluation path call it, so evaluation flies exactly the rule that flight flies.
//!
//! Pure: no clock, no I/O; the scan and pose come in as arguments.

use qavoid_sitl::contract::geometry::{wrap_180, wrap_pi, Vec3};
use qavoid_sitl::contract::scan::Scan;

use crate::agent::policy::{ActionId, Proposal};
use crate::pose::Pose;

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
/// [`crate::mission::MissionConfig::shield_distance_m`] in flight) within [`SHIELD_CONE_HALF_DEG`] of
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
}

impl SafetyRules {
    /// No shield, no fence: the policy's first candidate is flown.
    pub const NONE: SafetyRules = SafetyRules {
        shield_distance_m: None,
        fence: None,
    };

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
    let mut shield_skipped = 0u32;
    let mut fence_skipped = 0u32;
    let mut chosen = None;
    for c in &proposal.candidates {
        if let Some(f) = rules.fence {
            if !f.contains(&c.next.pos_ned_m) {
                fence_skipped += 1;
                continue;
            }
        }
        if rules.stop_during_move(scan, pose, &c.next).is_some() {
            shield_skipped += 1;
            continue;
        }
        chosen = Some(c);
        break;
    }
    Decision {
        action: chosen.map(|c| c.action),
        next: chosen.map_or_else(|| turn_in_place(pose), |c| c.next),
        greedy: proposal.candidates.first().map(|c| c.action),
        shield_skipped,
        fence_skipped,
    }
}
