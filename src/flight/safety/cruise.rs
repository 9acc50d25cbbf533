//! The cruise decision rule (issue 19), [`choose_cruise`]: the stop-and-go rule's skeleton
//! (`first_allowed`) with the speed-aware brake ([`Brake`]) and the fence. Flight and
//! every cruise evaluation call it. Pure: no clock, no I/O.

use qavoid_sitl::contract::geometry::wrap_180;

use super::shield::{first_allowed, turn_in_place, Fence};
use crate::flight::policy::cruise::{
    Brake, CruiseCandidate, CruiseCommand, CruiseProposal, Motion, Seen,
};
use crate::flight::policy::proposal::ActionId;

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
    use crate::flight::pose::Pose;
    use qavoid_sitl::contract::geometry::Vec3;
    use qavoid_sitl::contract::scan::{Beam, Scan};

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
