//! The mission's rules with a fake clock and a scripted vehicle (no sockets).

use super::*;
use crate::flight::policy::proposal::Policy;
use crate::flight::pose::Pose;
use crate::flight::safety::{check_shield_distance_m, shield_blocked, Fence};
use crate::offline::fixtures::{mission_config as cfg, open_scan, Scripted};
use qavoid_sitl::contract::geometry::{wrap_pi, Vec3};
use qavoid_sitl::contract::profile::Profile;
use qavoid_sitl::contract::scan::Scan;

/// A scripted vehicle: flies to setpoints at 4 m/s and 180°/s, obeys commands like the real
/// autopilots (PX4 OFFBOARD only while streamed; ArduPilot refuses take-off for a while).
struct Harness {
    m: Mission,
    v: VehicleStatus,
    pose: Pose,
    scan: Scan,
    t: f64,
    hb_t: f64,
    scan_t: f64,
    pose_t: f64,
    /// Telemetry on / off (to provoke the failsafes).
    heartbeats: bool,
    lidar: bool,
    interrupt: bool,
    /// ArduPilot refuses NAV_TAKEOFF before this time (EKF not ready).
    takeoff_ready_s: f64,
    setpoint: Option<Pose>,
    climbing_to: Option<f64>,
    landing: bool,
    log: Vec<(f64, Output)>,
    /// What decides (the scripted forward/left/right unless a test sets another).
    policy: Box<dyn Policy>,
}

impl Harness {
    fn new(c: MissionConfig) -> Self {
        Self {
            m: Mission::new(c),
            v: VehicleStatus {
                companion_mode: false,
                armed: false,
                mode_name: "POSCTL".into(),
            },
            pose: Pose {
                pos_ned_m: Vec3::zeros(),
                yaw_rad: 0.0,
            },
            scan: open_scan(),
            t: 0.0,
            hb_t: 0.0,
            scan_t: 0.0,
            pose_t: 0.0,
            heartbeats: true,
            lidar: true,
            interrupt: false,
            takeoff_ready_s: 0.0,
            setpoint: None,
            climbing_to: None,
            landing: false,
            log: Vec::new(),
            policy: Box::new(Scripted::default()),
        }
    }

    fn tick(&mut self, dt: f64) {
        self.t += dt;
        if self.heartbeats {
            self.hb_t = self.t;
        }
        if self.lidar {
            self.scan_t = self.t;
        }
        self.pose_t = self.t;
        self.fly(dt);
        let mut out = Vec::new();
        let inp = Inputs {
            now_s: self.t,
            heartbeat_age_s: Some(self.t - self.hb_t),
            vehicle: &self.v,
            pose: Some((self.pose, self.t - self.pose_t)),
            vel_ned_mps: None,
            tilt: None,
            scan: Some((&self.scan, self.t - self.scan_t)),
            interrupt: self.interrupt,
        };
        self.m.step(&inp, self.policy.as_mut(), &mut out);
        for o in out {
            self.apply(&o);
            self.log.push((self.t, o));
        }
    }

    fn run(&mut self, seconds: f64) {
        let n = (seconds / 0.01).round() as usize;
        for _ in 0..n {
            self.tick(0.01);
        }
    }

    fn fly(&mut self, dt: f64) {
        if let Some(alt) = self.climbing_to {
            let z = (-self.pose.pos_ned_m.z + 2.0 * dt).min(alt);
            self.pose.pos_ned_m.z = -z;
        }
        if self.landing {
            self.pose.pos_ned_m.z = (self.pose.pos_ned_m.z + 2.0 * dt).min(0.0);
            if self.pose.pos_ned_m.z >= 0.0 {
                self.v.armed = false;
                self.landing = false;
            }
            return;
        }
        let Some(sp) = self
            .setpoint
            .filter(|_| self.v.companion_mode && self.v.armed)
        else {
            return;
        };
        let d = sp.pos_ned_m - self.pose.pos_ned_m;
        let step = (4.0 * dt).min(d.norm());
        if d.norm() > 1e-12 {
            self.pose.pos_ned_m += d.normalize() * step;
        }
        let dy = wrap_pi(sp.yaw_rad - self.pose.yaw_rad);
        let ystep = std::f64::consts::PI * dt;
        self.pose.yaw_rad = wrap_pi(self.pose.yaw_rad + dy.clamp(-ystep, ystep));
    }

    fn apply(&mut self, o: &Output) {
        let px4 = self.m.config().autopilot == Profile::Px4;
        match o {
            Output::Setpoint(p) => self.setpoint = Some(*p),
            Output::Cruise(sp) => {
                self.setpoint = Some(Pose {
                    pos_ned_m: sp.pos_ned_m,
                    yaw_rad: sp.yaw_rad,
                })
            }
            Output::Command(Command::Arm) => self.v.armed = true,
            Output::Command(Command::SetCompanionMode) => {
                // PX4 accepts OFFBOARD only with a setpoint stream.
                if !px4 || self.setpoint.is_some() {
                    self.v.companion_mode = true;
                    self.v.mode_name = if px4 { "OFFBOARD" } else { "GUIDED" }.into();
                }
            }
            Output::Command(Command::Takeoff { altitude_m }) => {
                if self.t >= self.takeoff_ready_s && self.v.armed {
                    self.climbing_to = Some(*altitude_m);
                }
            }
            Output::Command(Command::Hold) => {
                self.v.companion_mode = false;
                self.v.mode_name = "AUTO.LOITER".into();
            }
            Output::Command(Command::Land) => {
                self.v.companion_mode = false;
                self.v.mode_name = "LAND".into();
                self.landing = true;
                self.climbing_to = None;
            }
            Output::Event(_) => {}
        }
    }

    fn decisions(&self) -> Vec<&DecisionRecord> {
        self.log
            .iter()
            .filter_map(|(_, o)| match o {
                Output::Event(Event::Decision(d)) => Some(d.as_ref()),
                _ => None,
            })
            .collect()
    }

    fn commands(&self) -> Vec<(f64, Command)> {
        self.log
            .iter()
            .filter_map(|(t, o)| match o {
                Output::Command(c) => Some((*t, *c)),
                _ => None,
            })
            .collect()
    }

    fn outputs_after(&self, t: f64) -> Vec<&Output> {
        self.log
            .iter()
            .filter(|(ts, o)| *ts > t && !matches!(o, Output::Event(_)))
            .map(|(_, o)| o)
            .collect()
    }
}

#[test]
fn px4_streams_before_offboard_then_flies_and_holds() {
    // GIVEN a PX4 on the ground
    let mut h = Harness::new(cfg(Profile::Px4));
    // WHEN the mission runs
    h.run(30.0);
    // THEN it armed and switched to OFFBOARD only after streaming setpoints for 1 s
    let cmds = h.commands();
    let first_sp = h
        .log
        .iter()
        .find(|(_, o)| matches!(o, Output::Setpoint(_)))
        .unwrap()
        .0;
    let (t_arm, _) = cmds.iter().find(|(_, c)| *c == Command::Arm).unwrap();
    let (t_off, _) = cmds
        .iter()
        .find(|(_, c)| *c == Command::SetCompanionMode)
        .unwrap();
    assert!(t_arm - first_sp >= OFFBOARD_PRESTREAM_S - 1e-9);
    assert!(t_off >= t_arm);
    // and it made exactly 5 decisions, then handed over to Hold
    assert_eq!(h.decisions().len(), 5);
    assert_eq!(cmds.last().unwrap().1, Command::Hold);
    assert_eq!(
        h.m.outcome(),
        Some(&Outcome::Completed {
            interrupted: false,
            landed: false
        })
    );
    // and each decision began where the previous pose was reached
    let d = h.decisions();
    for w in d.windows(2) {
        assert!((w[1].pose.pos_ned_m - w[0].next.pos_ned_m).norm() < 0.15);
    }
    // (each pose counts as reached 0.15 m early, and the next leg starts there)
    let d_m = h.m.stats.distance_m;
    assert!((4.2..=5.1).contains(&d_m), "{d_m}");
    // and setpoints streamed at >= 10 Hz while flying
    let sps: Vec<f64> = h
        .log
        .iter()
        .filter(|(_, o)| matches!(o, Output::Setpoint(_)))
        .map(|(t, _)| *t)
        .collect();
    let t_end = cmds.last().unwrap().0;
    for w in sps.windows(2).filter(|w| w[1] <= t_end) {
        assert!(w[1] - w[0] <= 0.1 + 1e-9, "gap {w:?}");
    }
}

#[test]
fn ardupilot_retries_takeoff_until_the_ekf_is_ready_and_lands() {
    // GIVEN an ArduPilot that refuses NAV_TAKEOFF for the first 4 s
    let mut c = cfg(Profile::ArduPilot);
    c.land_at_end = true;
    let mut h = Harness::new(c);
    h.v.mode_name = "STABILIZE".into();
    h.takeoff_ready_s = 4.0;
    // WHEN the mission runs
    h.run(40.0);
    // THEN it set GUIDED, armed, and retried NAV_TAKEOFF about once a second
    let cmds = h.commands();
    assert_eq!(cmds[0].1, Command::SetCompanionMode);
    assert_eq!(cmds[1].1, Command::Arm);
    let takeoffs = cmds
        .iter()
        .filter(|(_, c)| matches!(c, Command::Takeoff { .. }))
        .count();
    assert!((4..=7).contains(&takeoffs), "{takeoffs} take-offs");
    // and it flew 5 decisions and landed
    assert_eq!(h.decisions().len(), 5);
    assert_eq!(cmds.last().unwrap().1, Command::Land);
    assert_eq!(
        h.m.outcome(),
        Some(&Outcome::Completed {
            interrupted: false,
            landed: true
        })
    );
}

#[test]
fn a_companion_restarted_over_a_hovering_ardupilot_takes_it_over_without_a_take_off() {
    for hover_m in [2.0, 4.5] {
        // GIVEN an ArduPilot armed in GUIDED and hovering (the companion was killed and
        // restarted mid-flight), at the flight's altitude and above it
        let mut c = cfg(Profile::ArduPilot);
        c.land_at_end = true;
        let altitude_m = c.altitude_m;
        let mut h = Harness::new(c);
        h.v = VehicleStatus {
            companion_mode: true,
            armed: true,
            mode_name: "GUIDED".into(),
        };
        h.pose.pos_ned_m.z = -hover_m;
        // WHEN the mission runs
        h.run(40.0);
        // THEN it neither arms nor asks for a take-off (ArduCopter refuses it in the air), flies
        // its decisions at the flight's altitude and lands
        let cmds = h.commands();
        assert!(
            !cmds
                .iter()
                .any(|(_, c)| matches!(c, Command::Takeoff { .. } | Command::Arm)),
            "hovering at {hover_m} m: {cmds:?}"
        );
        let decisions = h.decisions();
        assert_eq!(decisions.len(), 5, "hovering at {hover_m} m");
        assert!(
            (-decisions[0].pose.pos_ned_m.z - altitude_m).abs() < 0.35,
            "hovering at {hover_m} m: first decision at {} m",
            -decisions[0].pose.pos_ned_m.z
        );
        assert_eq!(
            h.m.outcome(),
            Some(&Outcome::Completed {
                interrupted: false,
                landed: true
            })
        );
    }
}

#[test]
fn stale_lidar_holds_position_until_it_returns() {
    let mut c = cfg(Profile::Px4);
    c.max_decisions = Some(50);
    let mut h = Harness::new(c);
    h.run(6.0);
    assert!(!h.decisions().is_empty());
    // WHEN the lidar stops
    h.lidar = false;
    let t_stop = h.t;
    h.run(3.0);
    // THEN within 0.5 s (+ one tick) it holds the current position and decides nothing more
    let stale_t = h
        .log
        .iter()
        .find(|(_, o)| matches!(o, Output::Event(Event::LidarStale { .. })))
        .unwrap()
        .0;
    assert!(stale_t - t_stop <= LIDAR_STALE_TIMEOUT_S + 0.011);
    let n_dec = h.decisions().len();
    let held: Vec<Pose> = h
        .log
        .iter()
        .filter(|(t, _)| *t > stale_t + 1e-9)
        .filter_map(|(_, o)| match o {
            Output::Setpoint(p) => Some(*p),
            _ => None,
        })
        .collect();
    assert!(held.len() > 20, "keeps streaming the hold");
    assert!(
        held.windows(2).all(|w| w[0] == w[1]),
        "the hold does not move"
    );
    assert_eq!(h.m.phase_name(), "lidar_wait");
    // WHEN it returns, decisions resume
    h.lidar = true;
    h.run(2.0);
    assert!(h.decisions().len() > n_dec);
    assert_eq!(h.m.stats.lidar_stale_events, 1);
}

#[test]
fn lost_heartbeat_stops_commanding_and_resumes_only_in_offboard_armed() {
    let mut c = cfg(Profile::Px4);
    c.max_decisions = Some(100);
    let mut h = Harness::new(c.clone());
    h.run(6.0);
    // WHEN the heartbeat stops for 5 s
    h.heartbeats = false;
    let t_cut = h.t;
    h.run(5.0);
    // THEN nothing is sent after 3 s without heartbeat
    let after = h.outputs_after(t_cut + HEARTBEAT_LOST_TIMEOUT_S + 0.011);
    assert!(after.is_empty(), "{after:?}");
    assert_eq!(h.m.stats.link_losses, 1);
    // WHEN it returns still in OFFBOARD and armed: resume
    h.heartbeats = true;
    let n = h.decisions().len();
    h.run(3.0);
    assert!(h.decisions().len() > n);
    assert!(h.m.outcome().is_none());

    // GIVEN another flight WHEN the link returns with the vehicle in Hold (its failsafe)
    let mut h = Harness::new(c);
    h.run(6.0);
    h.heartbeats = false;
    h.run(4.0);
    h.v.companion_mode = false;
    h.v.mode_name = "AUTO.LOITER".into();
    h.heartbeats = true;
    let t_back = h.t;
    h.run(2.0);
    // THEN it yields and sends nothing
    assert!(
        matches!(h.m.outcome(), Some(Outcome::Yielded { reason }) if reason.contains("AUTO.LOITER"))
    );
    assert!(h.outputs_after(t_back).is_empty());
}

#[test]
fn a_mode_change_by_the_pilot_is_yielded_to_at_once() {
    let mut c = cfg(Profile::ArduPilot);
    c.max_decisions = Some(100);
    let mut h = Harness::new(c);
    h.run(8.0);
    assert!(h.m.in_control());
    // WHEN the pilot switches to LOITER
    h.v.companion_mode = false;
    h.v.mode_name = "LOITER".into();
    let t = h.t;
    h.run(3.0);
    // THEN the mission stops at once and never sends GUIDED again
    assert!(
        matches!(h.m.outcome(), Some(Outcome::Yielded { reason }) if reason.contains("LOITER"))
    );
    assert!(h.outputs_after(t).is_empty());
}

#[test]
fn the_shield_skips_a_blocked_forward_move_and_can_be_turned_off() {
    // GIVEN an obstacle 1.0 m dead ahead (nearer than 1.2 m)
    let blocked = |shield: bool| {
        let mut c = cfg(Profile::Px4);
        c.shield = shield;
        c.max_decisions = Some(1);
        let mut h = Harness::new(c);
        for b in h.scan.beams.iter_mut() {
            if b.angle_deg.abs() <= 10.0 {
                b.range_m = Some(1.0);
            }
        }
        h.run(12.0);
        h
    };
    // WHEN the shield is on THEN the table's forward is replaced by a diagonal
    let h = blocked(true);
    let d = h.decisions();
    assert_eq!(d[0].greedy_action, "forward");
    assert_ne!(d[0].action, "forward");
    assert!(d[0].shield_override);
    assert!(h.m.stats.shield_interventions >= 1);
    // WHEN it is off THEN the table is flown as it is
    let h = blocked(false);
    assert_eq!(h.decisions()[0].action, "forward");
    assert_eq!(h.m.stats.shield_interventions, 0);
}

#[test]
fn the_shield_threshold_is_the_missions_shield_distance_not_the_collision_distance() {
    // GIVEN an obstacle 1.4 m dead ahead: farther than the paper's 1.2 m collision distance
    let decide = |shield_distance_m: f64| {
        let mut c = cfg(Profile::Px4);
        c.shield_distance_m = shield_distance_m;
        c.max_decisions = Some(1);
        let mut h = Harness::new(c);
        for b in h.scan.beams.iter_mut() {
            if b.angle_deg.abs() <= 10.0 {
                b.range_m = Some(1.4);
            }
        }
        h.run(12.0);
        h
    };
    // WHEN the shield's threshold is 1.5 m THEN forward is skipped
    let h = decide(1.5);
    let d = h.decisions();
    assert_eq!(d[0].greedy_action, "forward");
    assert_ne!(d[0].action, "forward");
    assert!(d[0].shield_override);
    assert!(h.m.stats.shield_interventions >= 1);
    // WHEN it is the collision distance, 1.2 m THEN forward is flown
    let h = decide(1.2);
    assert_eq!(h.decisions()[0].action, "forward");
    assert_eq!(h.m.stats.shield_interventions, 0);
}

#[test]
fn shield_blocked_compares_against_the_threshold_it_is_given() {
    // GIVEN a return 1.4 m ahead and a forward move
    let mut scan = open_scan();
    scan.beams[0].range_m = Some(1.4);
    let pose = Pose {
        pos_ned_m: Vec3::zeros(),
        yaw_rad: 0.0,
    };
    let ahead = Pose {
        pos_ned_m: Vec3::new(1.0, 0.0, 0.0),
        yaw_rad: 0.0,
    };
    // WHEN / THEN it blocks at 1.5 m, not at 1.2 m (nor at exactly 1.4 m: strictly nearer)
    assert_eq!(shield_blocked(&scan, &pose, &ahead, 1.5), Some((1.4, 0.0)));
    assert_eq!(shield_blocked(&scan, &pose, &ahead, 1.2), None);
    assert_eq!(shield_blocked(&scan, &pose, &ahead, 1.4), None);
}

#[test]
fn a_shield_distance_must_be_finite_positive_and_inside_the_lidar_range() {
    for bad in [0.0, -1.0, 8.0, 9.0, f64::NAN, f64::INFINITY] {
        let e = check_shield_distance_m("--shield-distance-m", bad, 8.0).unwrap_err();
        assert!(e.contains("--shield-distance-m"), "{e}");
    }
    assert!(check_shield_distance_m("--shield-distance-m", 1.5, 8.0).is_ok());
}

#[test]
fn the_shield_stops_a_move_when_something_appears_ahead() {
    let mut c = cfg(Profile::Px4);
    c.max_decisions = Some(100);
    let mut h = Harness::new(c);
    h.run(5.5);
    // WHEN an obstacle appears 0.8 m ahead in the middle of a move
    let mut moving = false;
    for _ in 0..200 {
        h.tick(0.01);
        let d = h.decisions();
        let last = d.last().unwrap();
        if (h.pose.pos_ned_m - last.next.pos_ned_m).norm() > 0.5 {
            moving = true;
            break;
        }
    }
    assert!(moving);
    for b in h.scan.beams.iter_mut() {
        b.range_m = if b.angle_deg.abs() <= 10.0 {
            Some(0.8)
        } else {
            None
        };
    }
    let t = h.t;
    h.tick(0.01);
    // THEN the next setpoint is a hold where the vehicle is
    assert!(h
        .log
        .iter()
        .any(|(ts, o)| *ts > t && matches!(o, Output::Event(Event::ShieldStop { .. }))));
    let hold = h
        .log
        .iter()
        .rev()
        .find_map(|(_, o)| match o {
            Output::Setpoint(p) => Some(*p),
            _ => None,
        })
        .unwrap();
    assert!((hold.pos_ned_m - h.pose.pos_ned_m).norm() < 0.1);
}

#[test]
fn no_setpoint_ever_leaves_the_fence() {
    // GIVEN a fence 2.5 m ahead of the start
    let mut c = cfg(Profile::Px4);
    c.max_decisions = Some(20);
    c.fence = Some(Fence {
        north_min_m: -3.0,
        north_max_m: 2.5,
        east_min_m: -3.0,
        east_max_m: 3.0,
    });
    let fence = c.fence.unwrap();
    let mut h = Harness::new(c);
    h.run(60.0);
    // THEN every setpoint is inside it and the fence intervened
    assert_eq!(h.decisions().len(), 20);
    for (_, o) in &h.log {
        if let Output::Setpoint(p) = o {
            assert!(fence.contains(&p.pos_ned_m), "{p:?}");
        }
    }
    assert!(h.m.stats.fence_interventions > 0);
}

#[test]
fn ctrl_c_holds_or_lands() {
    for land in [false, true] {
        let mut c = cfg(Profile::Px4);
        c.max_decisions = None;
        c.land_at_end = land;
        let mut h = Harness::new(c);
        h.run(6.0);
        h.interrupt = true;
        h.run(15.0);
        assert_eq!(
            h.m.outcome(),
            Some(&Outcome::Completed {
                interrupted: true,
                landed: land
            })
        );
        let last = h.commands().last().unwrap().1;
        assert_eq!(last, if land { Command::Land } else { Command::Hold });
    }
}

#[test]
fn preflight_fails_clearly_without_lidar() {
    let mut h = Harness::new(cfg(Profile::Px4));
    h.lidar = false;
    h.scan_t = -100.0;
    h.run(PREFLIGHT_TIMEOUT_S + 1.0);
    assert!(
        matches!(h.m.outcome(), Some(Outcome::Failed { reason }) if reason.contains("no lidar"))
    );
    assert!(h.commands().is_empty());
}

/// A route follower flying straight (no obstacles here) to the waypoints given.
fn follower(points: &[(f64, f64)], end: crate::flight::goal::route::EndAction) -> Box<dyn Policy> {
    use crate::flight::goal::baselines::StraightToGoal;
    use crate::flight::goal::follow::{FollowConfig, RouteFollower};
    use crate::flight::goal::geo::PointNe;
    use crate::flight::goal::route::{Route, Waypoint};
    let route = Route {
        waypoints: points
            .iter()
            .map(|&(n, e)| Waypoint {
                at: PointNe::new(n, e),
                acceptance_radius_m: None,
                hold_s: 0.0,
                label: format!("({n}, {e})"),
            })
            .collect(),
        end,
        takeoff_altitude_m: None,
        warnings: Vec::new(),
    };
    let seeker = StraightToGoal {
        goal: PointNe::new(0.0, 0.0),
        step_m: 1.0,
    };
    let cfg = FollowConfig {
        unreachable_after_s: 5.0,
        ..FollowConfig::default()
    };
    Box::new(RouteFollower::new(route, cfg, seeker))
}

/// The last command was `last` and the flight completed, uninterrupted, `landed` or not.
fn assert_ended(h: &Harness, last: Command, landed: bool) {
    assert_eq!(h.commands().last().unwrap().1, last);
    let done = Outcome::Completed {
        interrupted: false,
        landed,
    };
    assert_eq!(h.m.outcome(), Some(&done));
}

fn progress(h: &Harness) -> Vec<String> {
    h.log
        .iter()
        .filter_map(|(_, o)| match o {
            Output::Event(Event::Progress { message }) => Some(message.clone()),
            _ => None,
        })
        .collect()
}

#[test]
fn a_goal_policy_ends_the_flight_at_its_last_waypoint_with_the_routes_end() {
    // GIVEN a PX4, no decision budget, and a route of two waypoints ending in a landing
    let mut c = cfg(Profile::Px4);
    c.max_decisions = None;
    let mut h = Harness::new(c);
    h.policy = follower(
        &[(3.0, 0.0), (3.0, 3.0)],
        crate::flight::goal::route::EndAction::Land,
    );
    // WHEN the mission runs
    h.run(40.0);
    // THEN both arrivals and the end were reported, in order, and it landed
    let p = progress(&h);
    assert_eq!(p.len(), 3, "{p:?}");
    assert!(p[0].starts_with("waypoint 1/2 reached"), "{p:?}");
    assert!(p[1].starts_with("waypoint 2/2 reached"), "{p:?}");
    assert!(p[2].contains("route done: 2/2 waypoints, landing"), "{p:?}");
    assert_ended(&h, Command::Land, true);
}

#[test]
fn a_goal_policy_that_gives_up_holds_even_when_asked_to_land() {
    // GIVEN land-at-end, and a waypoint outside the fence (every step towards it is skipped)
    let mut c = cfg(Profile::Px4);
    c.max_decisions = None;
    c.land_at_end = true;
    c.fence = Some(Fence {
        north_min_m: -1.0,
        north_max_m: 1.0,
        east_min_m: -1.0,
        east_max_m: 1.0,
    });
    let mut h = Harness::new(c);
    h.policy = follower(&[(10.0, 0.0)], crate::flight::goal::route::EndAction::Land);
    // WHEN the mission runs past the 5 s give-up window
    h.run(30.0);
    // THEN it says why and holds instead of landing
    let p = progress(&h);
    assert!(p.last().unwrap().contains("unreachable"), "{p:?}");
    assert_ended(&h, Command::Hold, false);
}

/// A cruise rule for the machine's tests: north at `speed_mps`.
struct CruiseNorth {
    speed_mps: f64,
}

impl Policy for CruiseNorth {
    fn propose(&mut self, _scan: &Scan, _pose: &Pose) -> crate::flight::policy::proposal::Proposal {
        crate::flight::policy::proposal::Proposal {
            state_id: 0,
            candidates: vec![],
        }
    }
    fn cruise(&mut self, _view: &cruise::CruiseView) -> Option<cruise::CruiseDecision> {
        Some(cruise::CruiseDecision {
            heading_rad: 0.0,
            speed_mps: self.speed_mps,
            state_id: 7,
            greedy_action: "north",
            action: "north",
            shield_override: false,
            fence_override: false,
            yaw_sweep: Default::default(),
        })
    }
}

fn cruising(decisions: u32) -> MissionConfig {
    MissionConfig {
        max_decisions: Some(decisions),
        shield: false,
        cruise: Some(cruise::CruiseSettings {
            decision_period_s: 0.1,
            vehicle_max_mps: 10.0,
            vehicle_accel_mps2: 100.0,
            ramp_mps2: 0.0,
        }),
        ..cfg(Profile::Px4)
    }
}

fn cruise_setpoints(h: &Harness) -> Vec<(f64, crate::flight::policy::cruise::CruiseSetpoint)> {
    h.log
        .iter()
        .filter_map(|(t, o)| match o {
            Output::Cruise(sp) => Some((*t, *sp)),
            _ => None,
        })
        .collect()
}

#[test]
fn cruise_decides_at_a_fixed_rate_while_moving_and_streams_position_and_velocity() {
    // GIVEN a cruise mission of 30 decisions at 10 Hz and a rule flying north at 3 m/s
    let mut h = Harness::new(cruising(30));
    h.policy = Box::new(CruiseNorth { speed_mps: 3.0 });
    // WHEN the mission runs
    h.run(20.0);
    // THEN it made 30 decisions 0.1 s apart (the vehicle never stopped to reach a pose)
    let d = h.decisions();
    assert_eq!(d.len(), 30);
    for w in d.windows(2) {
        assert!(
            (w[1].t_s - w[0].t_s - 0.1).abs() < 0.011,
            "{} -> {}",
            w[0].t_s,
            w[1].t_s
        );
    }
    assert!(d.iter().all(|r| r.speed_mps == Some(3.0)));
    // AND the setpoints streamed at 20 Hz with a 3 m/s northward feed-forward, yaw north
    let sp = cruise_setpoints(&h);
    let moving: Vec<_> = sp.iter().filter(|(_, s)| s.vel_ned_mps.x > 0.0).collect();
    assert!(moving.len() >= 55, "{} moving setpoints", moving.len());
    for w in moving.windows(2) {
        assert!(
            w[1].0 - w[0].0 <= 0.05 + 0.011,
            "gap {} -> {}",
            w[0].0,
            w[1].0
        );
    }
    assert!(moving
        .iter()
        .all(|(_, s)| (s.vel_ned_mps.x - 3.0).abs() < 1e-9 && s.yaw_rad == 0.0));
    // AND the vehicle covered about 3 m/s x 3 s (this scripted vehicle chases the target's
    // position at up to 4 m/s, the target LEAD_S ahead of it), then held (PX4: Hold)
    let d_m = h.m.stats.distance_m;
    assert!((8.0..=12.5).contains(&d_m), "{d_m} m");
    let v = h.m.stats.mean_speed_mps().unwrap();
    assert!((2.5..=4.0).contains(&v), "{v} m/s");
    assert_eq!(h.commands().last().unwrap().1, Command::Hold);
}

#[test]
fn cruise_never_asks_more_than_the_vehicle_allows() {
    // GIVEN a vehicle limited to 1.5 m/s and a rule asking 3 m/s
    let mut c = cruising(10);
    c.cruise.as_mut().unwrap().vehicle_max_mps = 1.5;
    let mut h = Harness::new(c);
    h.policy = Box::new(CruiseNorth { speed_mps: 3.0 });
    h.run(10.0);
    // THEN every setpoint's feed-forward and every logged speed is 1.5 m/s at most
    assert!(cruise_setpoints(&h)
        .iter()
        .all(|(_, s)| s.vel_ned_mps.norm() <= 1.5 + 1e-9));
    assert!(h.decisions().iter().all(|r| r.speed_mps == Some(1.5)));
}

#[test]
fn stale_lidar_in_cruise_holds_where_the_vehicle_is_and_cruises_on_when_it_returns() {
    // GIVEN a cruise flight in progress
    let mut h = Harness::new(cruising(200));
    h.policy = Box::new(CruiseNorth { speed_mps: 3.0 });
    h.run(8.0);
    let before = h.decisions().len();
    assert!(before > 5);
    // WHEN the lidar stops for 2 s
    h.lidar = false;
    let t_stop = h.t;
    h.run(2.0);
    // THEN a hold at the vehicle's position streamed and no decision was made
    assert_eq!(h.m.stats.lidar_stale_events, 1);
    let after_stop: Vec<_> = h
        .log
        .iter()
        .filter(|(t, _)| *t > t_stop + LIDAR_STALE_TIMEOUT_S + 0.05)
        .collect();
    assert!(after_stop
        .iter()
        .all(|(_, o)| !matches!(o, Output::Event(Event::Decision(_)) | Output::Cruise(_))));
    assert!(after_stop
        .iter()
        .any(|(_, o)| matches!(o, Output::Setpoint(_))));
    // WHEN it returns THEN the cruise goes on
    h.lidar = true;
    h.run(1.0);
    assert!(h.decisions().len() > before + 5);
}

#[test]
fn a_cruise_mission_with_a_stop_and_go_policy_fails_and_says_what_to_fly() {
    let mut h = Harness::new(cruising(10));
    h.run(10.0);
    match h.m.outcome() {
        Some(Outcome::Failed { reason }) => assert!(reason.contains("cruise table"), "{reason}"),
        o => panic!("{o:?}"),
    }
}
