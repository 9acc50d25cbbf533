//! The safety step of the data flow (scan -> state -> policy -> **safety** -> setpoint): the
//! shield (a return ahead blocks a move), the geofence, and the ONE decision rule that picks
//! the move to fly from the policy's proposal, [`choose`]. Flight (`Mission::decide`) and every
//! evaluation path call it, so evaluation flies exactly the rule that flight flies.
//!
//! Cruise tables (issue 19) decide on the move by [`choose_cruise`]: the same skeleton
//! ([`first_allowed`]) with a speed-aware shield, braking when the stopping distance plus a
//! margin reaches the nearest return in the way.
//!
//! Pure: no clock, no I/O; the scan and pose come in as arguments.

use qavoid_sitl::contract::geometry::{wrap_180, wrap_pi, Vec3};
use qavoid_sitl::contract::scan::Scan;

use crate::flight::policy::cruise::{
    Brake, CruiseCandidate, CruiseCommand, CruiseProposal, Motion, Seen,
};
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
fn first_allowed<C>(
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

/// What [`choose_cruise`] obeys: the speed-aware brake (its model, or off) and the geofence.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CruiseRules {
    /// The shield: `None` flies the policy's first command whatever is ahead.
    pub brake: Option<Brake>,
    /// No command may stop outside it; `None`: no fence.
    pub fence: Option<Fence>,
}

impl CruiseRules {
    /// These rules with their brake (when on) replaced by `brake`: the policy's brake fitted
    /// to the vehicle flown (`CruisePolicy::fit_vehicle`).
    pub fn braking_as(&self, brake: Brake) -> CruiseRules {
        CruiseRules {
            brake: self.brake.map(|_| brake),
            ..*self
        }
    }
}

/// The outcome of one cruise decision.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CruiseDecision {
    /// The column flown; `None`: the rules braked ([`brake_command`]).
    pub action: Option<ActionId>,
    /// What is flown until the next decision.
    pub command: CruiseCommand,
    /// The policy's first candidate.
    pub greedy: Option<ActionId>,
    /// Candidates skipped because the brake found their corridor too short at their speed.
    pub shield_skipped: u32,
    /// Candidates skipped because their stopping point lies outside the fence.
    pub fence_skipped: u32,
    /// The way the vehicle is already moving is blocked at its speed: it brakes, whatever
    /// was proposed.
    pub braking: bool,
}

impl CruiseDecision {
    /// The rules changed what the policy wanted (a skipped candidate or a brake).
    pub fn overridden(&self) -> bool {
        self.shield_skipped > 0 || self.fence_skipped > 0 || self.action.is_none()
    }
    /// The flown command's name in the decision log: the column's, or "brake".
    pub fn action_name(&self) -> &'static str {
        self.action.map_or("brake", |a| a.name)
    }
}

/// What the rules fly when no candidate may be flown: speed 0 (the setpoint holds where the
/// decision was taken, so the vehicle brakes at its acceleration limit) along the current
/// heading; once hovering, with the heading turned 90° left so the view changes.
pub fn brake_command(motion: &Motion) -> CruiseCommand {
    let hovering = motion.travel_left_deg().is_none();
    CruiseCommand {
        heading_rad: if hovering {
            turn_in_place(&motion.pose).yaw_rad
        } else {
            motion.pose.yaw_rad
        },
        speed_mps: 0.0,
    }
}

/// The cruise decision rule, the one flight and every evaluation fly for a cruise table: the
/// first command of `proposal` (best first) whose stopping point lies inside the fence and
/// whose corridor is clear on what is `seen` (the scan, and the looks remembered past a
/// tilted lidar's sight) for the stopping distance at its speed (or at the speed
/// flown now, if faster) plus the margin ([`Brake::blocking`]). When the way the vehicle is
/// moving is itself blocked at its current speed, or every command is skipped, it brakes
/// ([`brake_command`]). So no command the table allows can carry the vehicle into a return the
/// lidar sees, at any speed, as long as the vehicle brakes as the model says.
pub fn choose_cruise(
    proposal: &CruiseProposal,
    seen: Seen,
    motion: &Motion,
    rules: &CruiseRules,
) -> CruiseDecision {
    // the speed the brake counts from: flown now, or gained by the time a brake bites
    let v_now = rules.brake.map_or(motion.ground_speed_mps(), |b| {
        b.onset_mps(motion.ground_speed_mps(), motion.commanded_mps)
    });
    let greedy = proposal.candidates.first().map(|c| c.action);
    let braking = rules.brake.is_some_and(|b| {
        motion.travel_left_deg().is_some_and(|t| {
            let need_m = b.stopping_m(v_now) + b.margin_m;
            b.blocking_seen(seen, motion, t, need_m).is_some()
        })
    });
    let stop_m = |c: &CruiseCandidate| {
        rules
            .brake
            .map_or(0.0, |b| b.stopping_m(c.command.speed_mps.max(v_now)))
    };
    let mut asked: Vec<((i64, u64), bool)> = Vec::new();
    let (chosen, shield_skipped, fence_skipped) = if braking {
        (None, proposal.candidates.len() as u32, 0)
    } else {
        first_allowed(
            &proposal.candidates,
            |c| {
                let end = motion.pose.pos_ned_m + c.command.direction_ned() * stop_m(c);
                rules.fence.is_some_and(|f| !f.contains(&end))
            },
            |c| {
                rules.brake.is_some_and(|b| {
                    let rel = wrap_180(-(c.command.heading_rad - motion.pose.yaw_rad).to_degrees());
                    let need_m = b.need_m(c.command.speed_mps, v_now);
                    // columns whose bends overlap ask for the same heading at the same level
                    // again: the same answer, looked up (headings equal to 1e-6°)
                    let key = ((rel * 1e6).round() as i64, need_m.to_bits());
                    if let Some(&(_, blocked)) = asked.iter().find(|(k, _)| *k == key) {
                        return blocked;
                    }
                    let blocked = b.blocking_turn(seen, motion, rel, need_m).is_some();
                    asked.push((key, blocked));
                    blocked
                })
            },
        )
    };
    CruiseDecision {
        action: chosen.map(|c| c.action),
        command: chosen.map_or_else(|| brake_command(motion), |c| c.command),
        greedy,
        shield_skipped,
        fence_skipped,
        braking,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use qavoid_sitl::contract::scan::Beam;

    fn brake() -> Brake {
        Brake {
            decel_mps2: 2.5,
            latency_s: 0.35,
            margin_m: 0.8,
            half_width_m: 0.7,
            turn_step_deg: 0.0,
            lookahead_s: 0.0,
            sight_memory_s: 0.0,
            vehicle_decel_fraction: 0.0,
            latency_accel_mps2: 0.0,
        }
    }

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

    fn candidate(index: usize, heading_deg: f64, speed_mps: f64) -> CruiseCandidate {
        CruiseCandidate {
            action: ActionId { index, name: "c" },
            command: CruiseCommand {
                heading_rad: heading_deg.to_radians(),
                speed_mps,
            },
        }
    }

    /// Heading north at `v` m/s from the origin.
    fn moving(v: f64) -> Motion {
        Motion {
            pose: Pose {
                pos_ned_m: Vec3::new(0.0, 0.0, -2.0),
                yaw_rad: 0.0,
            },
            vel_ned_mps: Vec3::new(v, 0.0, 0.0),
            tilt: None,
            commanded_mps: v,
        }
    }

    fn rules() -> CruiseRules {
        CruiseRules {
            brake: Some(brake()),
            fence: None,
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

    #[test]
    fn a_clear_way_flies_the_first_command() {
        let p = CruiseProposal {
            state_id: 0,
            candidates: vec![candidate(0, 0.0, 4.0), candidate(1, 30.0, 4.0)],
        };
        let d = choose_cruise(&p, Seen::now(&scan(&[(0.0, 7.0)])), &moving(4.0), &rules());
        assert_eq!(d.action.map(|a| a.index), Some(0));
        assert!(!d.overridden() && !d.braking);
    }

    #[test]
    fn a_return_within_the_stopping_distance_skips_to_a_clear_heading_or_a_slower_speed() {
        // a post 4 m ahead: at 4 m/s the vehicle needs 4.6 + 0.8 m, at 1.5 m/s 1.0 + 0.8 m
        let ahead = scan(&[(0.0, 4.0)]);
        let p = CruiseProposal {
            state_id: 0,
            // NED heading +30° is to the right (east of north)
            candidates: vec![
                candidate(0, 0.0, 4.0),
                candidate(1, 0.0, 1.5),
                candidate(2, 30.0, 4.0),
            ],
        };
        // hovering: the slow command straight ahead is the first one allowed
        let d = choose_cruise(&p, Seen::now(&ahead), &moving(0.0), &rules());
        assert_eq!(d.action.map(|a| a.index), Some(1));
        assert_eq!(d.shield_skipped, 1);
        // at 4 m/s the way it moves is blocked already: it brakes whatever was proposed
        let d = choose_cruise(&p, Seen::now(&ahead), &moving(4.0), &rules());
        assert!(d.braking && d.action.is_none());
        assert_eq!(d.command.speed_mps, 0.0);
        assert_eq!(d.action_name(), "brake");
        // the shield off flies the first command
        let off = CruiseRules {
            brake: None,
            fence: None,
        };
        let d = choose_cruise(&p, Seen::now(&ahead), &moving(4.0), &off);
        assert_eq!(d.action.map(|a| a.index), Some(0));
    }

    #[test]
    fn a_post_off_to_the_side_does_not_brake_and_a_fence_skips_a_stop_outside() {
        // 2.5 m away at 40° right: outside the corridor straight ahead
        let p = CruiseProposal {
            state_id: 0,
            candidates: vec![candidate(0, 0.0, 4.0)],
        };
        let d = choose_cruise(
            &p,
            Seen::now(&scan(&[(-40.0, 2.5)])),
            &moving(4.0),
            &rules(),
        );
        assert_eq!(d.action.map(|a| a.index), Some(0));
        let fenced = CruiseRules {
            fence: Some(Fence {
                north_min_m: -10.0,
                north_max_m: 3.0,
                east_min_m: -10.0,
                east_max_m: 10.0,
            }),
            ..rules()
        };
        let d = choose_cruise(&p, Seen::now(&scan(&[])), &moving(4.0), &fenced);
        assert_eq!((d.action, d.fence_skipped), (None, 1));
    }

    #[test]
    fn a_vehicle_still_speeding_up_brakes_from_the_speed_it_will_have_gained() {
        // GIVEN a post 5.5 m ahead of a vehicle at 3.5 m/s that was asked for 5 m/s, and a
        // slow command proposed
        let ahead = scan(&[(0.0, 5.5)]);
        let p = CruiseProposal {
            state_id: 0,
            candidates: vec![candidate(0, 0.0, 2.0)],
        };
        let m = Motion {
            commanded_mps: 5.0,
            ..moving(3.5)
        };
        // WHEN the brake counts from the speed flown now (3.5 m/s: 3.7 m + 0.8 m)
        // THEN the slow command flies
        let d = choose_cruise(&p, Seen::now(&ahead), &m, &rules());
        assert!(!d.braking && d.action.is_some());
        // WHEN it counts the 0.9 m/s the vehicle can gain during its 0.35 s latency at
        // 2.5 m/s² (4.4 m/s: 5.4 m + 0.8 m) THEN it brakes
        let gains = CruiseRules {
            brake: Some(Brake {
                latency_accel_mps2: 2.5,
                ..brake()
            }),
            fence: None,
        };
        let d = choose_cruise(&p, Seen::now(&ahead), &m, &gains);
        assert!(d.braking && d.action.is_none());
        // AND a vehicle asked for no more than it flies is counted as it flies
        let b = gains.brake.unwrap();
        assert_eq!(b.onset_mps(3.5, 3.0), 3.5);
        assert!((b.onset_mps(3.5, 5.0) - 4.375).abs() < 1e-12);
        assert_eq!(b.onset_mps(3.5, 3.9), 3.9);
    }

    #[test]
    fn hovering_with_nothing_allowed_turns_the_view_left() {
        let p = CruiseProposal {
            state_id: 0,
            candidates: vec![candidate(0, 0.0, 1.5)],
        };
        let d = choose_cruise(&p, Seen::now(&scan(&[(0.0, 0.6)])), &moving(0.0), &rules());
        assert_eq!(d.action, None);
        assert!(!d.braking);
        assert!((d.command.heading_rad + std::f64::consts::FRAC_PI_2).abs() < 1e-12);
    }

    #[test]
    fn no_command_allowed_can_reach_a_seen_return_before_the_brake_stops_it() {
        // Property over a grid of speeds, headings and post positions: a command allowed at
        // speed v along h leaves at least the stopping distance at v plus the margin to every
        // return in its corridor.
        let b = brake();
        for v in [0.0, 1.0, 2.5, 4.0, 6.0] {
            for h in [-60.0, -20.0, 0.0, 20.0, 60.0] {
                for g in (-180..180).step_by(15) {
                    for r in [0.5, 1.5, 3.0, 5.0, 7.5] {
                        let s = scan(&[(g as f64, r)]);
                        let p = CruiseProposal {
                            state_id: 0,
                            candidates: vec![candidate(0, -h, v)],
                        };
                        let m = Motion {
                            vel_ned_mps: Vec3::zeros(),
                            ..moving(0.0)
                        };
                        if choose_cruise(&p, Seen::now(&s), &m, &rules())
                            .action
                            .is_some()
                        {
                            let rel = (g as f64 - h).to_radians();
                            let (ahead, side) = (r * rel.cos(), (r * rel.sin()).abs());
                            assert!(
                                ahead <= 1e-6
                                    || side >= b.half_width_m
                                    || ahead >= b.stopping_m(v) + b.margin_m,
                                "v {v} h {h} g {g} r {r}"
                            );
                        }
                    }
                }
            }
        }
    }
}
