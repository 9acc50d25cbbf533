//! Flying a route: [`RouteFollower`] is the policy `qavoid fly --goal / --waypoints /
//! --mission` flies. It keeps which waypoint is next, says when one is reached (within its
//! acceptance radius), holds at a waypoint as long as the item asks, ends the flight at the last
//! waypoint with the route's end (land or hold), and gives up with a hold when the progress
//! watchdog sees no progress for its window. The moves themselves come from a goal-aware
//! [`Seeker`] (the reactive planner, or a goal-conditioned table) aimed at the next waypoint; the
//! mission passes them through the one decision rule (`safety::choose`), like any policy.
//!
//! Pure: time comes in as `now_s` from the mission ([`Policy::report`]).

use qavoid_sitl::contract::scan::Scan;

use super::baselines::{StraightToGoal, Vfh};
use super::features::goal_distance_m;
use super::geo::PointNe;
use super::progress::{Progress, ProgressWatchdog};
use super::route::{EndAction, Route};
use crate::flight::mission::cruise::{CruiseDecision, CruiseSpec, CruiseView};
use crate::flight::policy::cruise_flight::CruiseFlyer;
use crate::flight::policy::proposal::{Policy, PolicyEnd, PolicyReport, Proposal};
use crate::flight::pose::Pose;

/// A policy that can be aimed at a point: what [`RouteFollower`] steers with.
pub trait Seeker: Policy {
    fn aim(&mut self, goal: PointNe);
}

impl Seeker for Vfh {
    fn aim(&mut self, goal: PointNe) {
        self.goal = goal;
    }
}

impl Seeker for crate::flight::policy::design_policy::DesignPolicy {
    fn aim(&mut self, goal: PointNe) {
        self.set_goal(Some(goal));
    }
}

impl Seeker for crate::flight::policy::cruise_flight::CruiseFlyer {
    fn aim(&mut self, goal: PointNe) {
        CruiseFlyer::aim(self, goal);
    }
}

impl Seeker for StraightToGoal {
    fn aim(&mut self, goal: PointNe) {
        self.goal = goal;
    }
}

/// A seeker chosen at run time (the planner or a goal-conditioned table), boxed.
pub trait SeekerSend: Seeker + Send {}
impl<T: Seeker + Send> SeekerSend for T {}

impl Policy for Box<dyn SeekerSend> {
    fn propose(&mut self, scan: &Scan, pose: &Pose) -> Proposal {
        (**self).propose(scan, pose)
    }
    fn check_scan(&self, scan: &Scan) -> Result<(), String> {
        (**self).check_scan(scan)
    }
    fn scan_warning(&self, scan: &Scan) -> Option<String> {
        (**self).scan_warning(scan)
    }
    fn cruise_spec(&self) -> Option<CruiseSpec> {
        (**self).cruise_spec()
    }
    fn cruise(&mut self, view: &CruiseView) -> Option<CruiseDecision> {
        (**self).cruise(view)
    }
}

impl Seeker for Box<dyn SeekerSend> {
    fn aim(&mut self, goal: PointNe) {
        (**self).aim(goal)
    }
}

/// How a route is followed (validated by the command).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FollowConfig {
    /// A waypoint without its own radius is reached within this, metres.
    pub default_acceptance_m: f64,
    /// No gain of `min_gain_m` on the best distance to the next waypoint for this long: the
    /// goal is unreachable, hold and say so, seconds.
    pub unreachable_after_s: f64,
    /// What counts as progress, metres.
    pub min_gain_m: f64,
}

impl Default for FollowConfig {
    fn default() -> Self {
        Self {
            default_acceptance_m: 1.0,
            unreachable_after_s: 30.0,
            min_gain_m: 0.5,
        }
    }
}

/// Where the follower is on its route.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Leg {
    /// Flying to waypoint `i` (the watchdog starts at the first report).
    To(usize),
    /// At waypoint `i`, holding until `until_s`.
    Holding { i: usize, until_s: f64 },
    /// The route is over (arrived or gave up).
    Over,
}

/// See the module doc.
#[derive(Debug, Clone)]
pub struct RouteFollower<S: Seeker> {
    route: Route,
    cfg: FollowConfig,
    seeker: S,
    leg: Leg,
    watchdog: Option<ProgressWatchdog>,
    /// Waypoints reached so far, in order.
    pub reached: usize,
    /// When each waypoint was reached (the mission's clock), seconds.
    pub reached_at_s: Vec<f64>,
    /// The route was given up as unreachable (the message said why).
    pub unreachable: Option<String>,
}

impl<S: Seeker> RouteFollower<S> {
    /// `route` must have at least one waypoint (the command checks it).
    pub fn new(route: Route, cfg: FollowConfig, mut seeker: S) -> Self {
        if let Some(w) = route.waypoints.first() {
            seeker.aim(w.at);
        }
        Self {
            route,
            cfg,
            seeker,
            leg: Leg::To(0),
            watchdog: None,
            reached: 0,
            reached_at_s: Vec::new(),
            unreachable: None,
        }
    }

    pub fn route(&self) -> &Route {
        &self.route
    }

    fn n(&self) -> usize {
        self.route.waypoints.len()
    }

    fn finish(&mut self, reason: String, land: bool, out: &mut PolicyReport) {
        self.leg = Leg::Over;
        out.end = Some(PolicyEnd { reason, land });
    }

    /// Moves on from waypoint `i` (reached, its hold done): the next one, or the route's end.
    fn next_after(&mut self, i: usize, now_s: f64, out: &mut PolicyReport) {
        if i + 1 < self.n() {
            self.leg = Leg::To(i + 1);
            let w = &self.route.waypoints[i + 1];
            self.seeker.aim(w.at);
            self.watchdog = Some(self.fresh_watchdog(now_s));
            return;
        }
        let (what, land) = match self.route.end {
            EndAction::Land => ("landing", true),
            // The route ends with a return home (the command appended it): land there.
            EndAction::Rtl => ("home reached, landing", true),
            EndAction::Hold => ("holding", false),
        };
        self.finish(
            format!(
                "route done: {}/{} waypoints, {what}",
                self.reached,
                self.n()
            ),
            land,
            out,
        );
    }

    fn fresh_watchdog(&self, now_s: f64) -> ProgressWatchdog {
        ProgressWatchdog::new(self.cfg.unreachable_after_s, self.cfg.min_gain_m, now_s)
    }
}

impl<S: Seeker + Send> Policy for RouteFollower<S> {
    fn propose(&mut self, scan: &Scan, pose: &Pose) -> Proposal {
        match self.leg {
            // Holding (or over: the mission ends before asking): stay where we are.
            Leg::Holding { .. } | Leg::Over => Proposal {
                state_id: 0,
                candidates: vec![crate::flight::policy::proposal::Candidate {
                    action: HOLD,
                    next: *pose,
                }],
            },
            Leg::To(_) => self.seeker.propose(scan, pose),
        }
    }

    /// The seeker's own check (a table's sensor layout), asked before take-off.
    fn check_scan(&self, scan: &Scan) -> Result<(), String> {
        self.seeker.check_scan(scan)
    }

    /// The seeker's own pre-flight note (what it loses, or how it reads, such scans).
    fn scan_warning(&self, scan: &Scan) -> Option<String> {
        self.seeker.scan_warning(scan)
    }

    /// A cruise seeker cruises the route.
    fn cruise_spec(&self) -> Option<CruiseSpec> {
        self.seeker.cruise_spec()
    }

    /// The seeker's cruise command toward the waypoint; holding at a waypoint (or over): stop.
    fn cruise(&mut self, view: &CruiseView) -> Option<CruiseDecision> {
        match self.leg {
            Leg::Holding { .. } | Leg::Over => Some(CruiseDecision {
                heading_rad: view.pose.yaw_rad,
                speed_mps: 0.0,
                state_id: 0,
                greedy_action: HOLD.name,
                action: HOLD.name,
                shield_override: false,
                fence_override: false,
                yaw_sweep: Default::default(),
            }),
            Leg::To(_) => self.seeker.cruise(view),
        }
    }

    fn report(&mut self, pose: &Pose, now_s: f64) -> PolicyReport {
        let mut out = PolicyReport::default();
        match self.leg {
            Leg::Over => {}
            Leg::Holding { i, until_s } => {
                if now_s >= until_s {
                    self.next_after(i, now_s, &mut out);
                }
            }
            Leg::To(i) => {
                let w = self.route.waypoints[i].clone();
                let d = goal_distance_m(pose, &w.at);
                if d <= self.route.acceptance_m(i, self.cfg.default_acceptance_m) {
                    self.reached += 1;
                    self.reached_at_s.push(now_s);
                    out.messages.push(format!(
                        "waypoint {}/{} reached ({}), {d:.1} m off",
                        i + 1,
                        self.n(),
                        w.label
                    ));
                    if w.hold_s > 0.0 {
                        self.leg = Leg::Holding {
                            i,
                            until_s: now_s + w.hold_s,
                        };
                    } else {
                        self.next_after(i, now_s, &mut out);
                    }
                    return out;
                }
                if self.watchdog.is_none() {
                    self.watchdog = Some(self.fresh_watchdog(now_s));
                }
                let dog = self.watchdog.as_mut().expect("set just above");
                if let Progress::Stalled { best_m, .. } = dog.update(now_s, d) {
                    let why = format!(
                        "waypoint {}/{} ({}) unreachable: no {:.1} m of progress in {:.0} s \
                         (best {best_m:.1} m away), holding",
                        i + 1,
                        self.n(),
                        w.label,
                        self.cfg.min_gain_m,
                        self.cfg.unreachable_after_s
                    );
                    self.unreachable = Some(why.clone());
                    self.finish(why, false, &mut out);
                }
            }
        }
        out
    }
}

/// The follower's move while it holds at a waypoint (no table: column 0).
pub const HOLD: crate::flight::policy::proposal::ActionId =
    crate::flight::policy::proposal::ActionId {
        index: 0,
        name: "hold",
    };

#[cfg(test)]
mod tests {
    use super::*;
    use crate::flight::goal::features::tests::pose;
    use crate::flight::goal::route::Waypoint;

    fn route(points: &[(f64, f64)], end: EndAction, hold_s: f64) -> Route {
        Route {
            waypoints: points
                .iter()
                .enumerate()
                .map(|(i, &(n, e))| Waypoint {
                    at: PointNe::new(n, e),
                    acceptance_radius_m: (i == 0).then_some(2.0),
                    hold_s,
                    label: format!("wp{i}"),
                })
                .collect(),
            end,
            takeoff_altitude_m: None,
            warnings: Vec::new(),
        }
    }

    fn follower(r: Route) -> RouteFollower<StraightToGoal> {
        let seeker = StraightToGoal {
            goal: PointNe::new(0.0, 0.0),
            step_m: 1.0,
        };
        RouteFollower::new(r, FollowConfig::default(), seeker)
    }

    #[test]
    fn waypoints_are_reached_in_order_with_their_radius_then_the_end_says_land_or_hold() {
        for (end, land) in [(EndAction::Land, true), (EndAction::Hold, false)] {
            let mut f = follower(route(&[(10.0, 0.0), (10.0, 10.0)], end, 0.0));
            // 1.9 m from wp0: inside its own 2 m radius.
            let r = f.report(&pose(8.1, 0.0, 0.0), 1.0);
            assert_eq!(f.reached, 1);
            assert!(r.messages[0].contains("waypoint 1/2 reached"), "{r:?}");
            assert!(r.end.is_none());
            // Aimed at wp1 now: the straight step goes east.
            let p = f.propose(&Scan::default(), &pose(10.0, 0.0, 0.0));
            assert!(p.candidates[0].next.pos_ned_m.y > 0.9);
            // 1.5 m from wp1: outside the default 1 m radius, then inside.
            assert!(f.report(&pose(10.0, 8.5, 0.0), 2.0).end.is_none());
            let r = f.report(&pose(10.0, 9.5, 0.0), 3.0);
            let e = r.end.expect("the route is over");
            assert_eq!(e.land, land);
            assert!(e.reason.contains("2/2 waypoints"), "{}", e.reason);
            assert_eq!(f.reached_at_s, vec![1.0, 3.0]);
        }
    }

    #[test]
    fn a_hold_keeps_the_vehicle_at_the_waypoint_for_its_time() {
        let mut f = follower(route(&[(0.5, 0.0), (5.0, 0.0)], EndAction::Hold, 4.0));
        f.report(&pose(0.0, 0.0, 0.0), 10.0);
        assert_eq!(f.reached, 1);
        let p = f.propose(&Scan::default(), &pose(0.0, 0.0, 0.0));
        assert_eq!(p.candidates[0].action, HOLD);
        assert_eq!(
            p.candidates[0].next.pos_ned_m,
            pose(0.0, 0.0, 0.0).pos_ned_m
        );
        f.report(&pose(0.0, 0.0, 0.0), 13.9);
        assert!(matches!(f.leg, Leg::Holding { .. }));
        f.report(&pose(0.0, 0.0, 0.0), 14.0);
        assert_eq!(f.leg, Leg::To(1));
    }

    #[test]
    fn no_progress_for_the_window_ends_in_a_hold_with_a_message() {
        let mut f = follower(route(&[(20.0, 0.0)], EndAction::Land, 0.0));
        let mut t = 0.0f64;
        let mut end = None;
        while t < 100.0 && end.is_none() {
            // Stuck 10 m short, wobbling 0.1 m.
            let n = 10.0 + 0.1 * t.sin();
            end = f.report(&pose(n, 0.0, 0.0), t).end;
            t += 1.0;
        }
        let e = end.expect("the watchdog fires");
        assert!(!e.land, "unreachable holds, whatever the route's end");
        assert!(e.reason.contains("unreachable"), "{}", e.reason);
        assert!((29.0..=32.0).contains(&t), "fired after {t} s");
        assert!(f.unreachable.is_some());
    }
}
