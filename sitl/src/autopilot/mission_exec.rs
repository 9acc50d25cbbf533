//! The mission sequencer of AUTO.MISSION (PX4) / AUTO (ArduPilot): given the stored items,
//! where the vehicle is and the simulated time, which item is current, what to fly next, and
//! which items were reached (MISSION_ITEM_REACHED). PURE: the flight logic turns the returned
//! [`Leg`] into guidance; this module never touches the vehicle.
//!
//! Flown: NAV_TAKEOFF (climb above the current point to the item's altitude), NAV_WAYPOINT
//! (param1 hold time, param2 acceptance radius), NAV_LAND (at the item's lat/lon, or here when
//! both are 0), NAV_RETURN_TO_LAUNCH. Every other stored item (DO_*, CONDITION_*, loiters) is
//! passed over as done at once, with its MISSION_ITEM_REACHED (both firmwares report a DO item
//! as it completes); both would run them, this SITL cannot.
//! After the last item the vehicle holds where it is (PX4 loiters, ArduPilot holds in AUTO).
//!
//! When an item counts as reached: PX4 `src/modules/navigator/mission_block.cpp`
//! (`is_mission_item_reached_or_completed`: horizontal distance within the acceptance radius,
//! altitude within NAV_MC_ALT_RAD, then the hold time; MISSION_ITEM_REACHED after the hold);
//! ArduPilot `ArduCopter/mode_auto.cpp` (`verify_nav_wp`: within WPNAV_RADIUS, then the
//! loiter time; MISSION_ITEM_REACHED on arrival when there is a hold, else on completion).

// The legacy float messages (MISSION_ITEM, MISSION_REQUEST, MISSION_SET_CURRENT) and the
// *_INT frame names are deprecated in the spec but still sent and answered by both firmwares.
#![allow(deprecated)]

use super::codec::GeoPoint;
use super::mission_items::{Flown, MissionItem};
use crate::contract::geometry::Vec3;
use crate::contract::Profile;

/// Acceptance radius when an item's param2 is 0 / NaN, metres (ArduPilot WPNAV_RADIUS 2 m;
/// PX4 NAV_ACC_RAD, which its multicopter missions cap near this).
pub const DEFAULT_ACCEPTANCE_RADIUS_M: f64 = 2.0;
/// Vertical acceptance, metres (PX4 NAV_MC_ALT_RAD 0.8 m).
pub const ALT_ACCEPTANCE_M: f64 = 0.8;
/// Within this of the take-off altitude counts as reached, metres.
pub const TAKEOFF_REACHED_M: f64 = 0.3;

/// What the vehicle should be doing for the current item.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Leg {
    /// Climb above `xy_ned_m` to `down_m` (NED, negative up).
    Takeoff { xy_ned_m: [f64; 2], down_m: f64 },
    /// Fly to a point and stay there.
    GoTo { pos_ned_m: Vec3 },
    /// Descend and land at `xy_ned_m`.
    Land { xy_ned_m: [f64; 2] },
    /// Return home and land (the flight logic's RTL).
    ReturnToLaunch,
    /// The mission is over (or empty): hold here.
    Hold,
}

/// What the vehicle is doing, as the sequencer needs it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ExecView {
    pub pos_ned_m: Vec3,
    pub on_ground: bool,
}

/// One step's answer.
#[derive(Debug, Clone, PartialEq)]
pub struct ExecStep {
    pub leg: Leg,
    /// The current item (MISSION_CURRENT.seq).
    pub current_seq: u16,
    /// Items reached this step, in order (one MISSION_ITEM_REACHED each).
    pub reached: Vec<u16>,
    /// True once the last item is done.
    pub finished: bool,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Phase {
    /// The current item has not been started.
    Start,
    /// Flying the current item; `leg` fixed when it started (take-off / land points).
    Flying {
        leg: Leg,
    },
    /// PX4, landed, a waypoint current: climbing above `xy_ned_m` to its altitude `down_m`
    /// first; the waypoint itself starts once up there.
    TakingOffFirst {
        xy_ned_m: [f64; 2],
        down_m: f64,
    },
    /// Arrived at a waypoint at `since_s`, holding.
    Holding {
        leg: Leg,
        since_s: f64,
    },
    Finished,
}

/// The sequencer's state.
#[derive(Debug, Clone)]
pub struct MissionExec {
    profile: Profile,
    seq: u16,
    phase: Phase,
    /// Whether the current item's MISSION_ITEM_REACHED has gone out (ArduPilot sends it on
    /// arrival when it holds).
    reached_sent: bool,
}

impl MissionExec {
    /// Starts (or restarts) the mission at `seq`.
    pub fn new(profile: Profile, seq: u16) -> MissionExec {
        MissionExec {
            profile,
            seq,
            phase: Phase::Start,
            reached_sent: false,
        }
    }

    pub fn current_seq(&self) -> u16 {
        self.seq
    }

    /// The last item is done (MISSION_CURRENT then says MISSION_STATE_COMPLETE).
    pub fn finished(&self) -> bool {
        self.phase == Phase::Finished
    }

    fn advance(&mut self) {
        self.seq = self.seq.saturating_add(1);
        self.phase = Phase::Start;
        self.reached_sent = false;
    }

    /// Where the vehicle should go for `item`, starting from `v` (None: nothing to fly).
    fn leg_of(
        item: &MissionItem,
        origin: &GeoPoint,
        home_ned_m: Vec3,
        v: &ExecView,
    ) -> Option<Leg> {
        let here = [v.pos_ned_m.x, v.pos_ned_m.y];
        let target = item.target_ned_m(origin, home_ned_m);
        match item.flown() {
            Flown::Takeoff => Some(Leg::Takeoff {
                xy_ned_m: here,
                down_m: target.map_or(home_ned_m.z - 2.5, |t| t.z),
            }),
            Flown::Waypoint => target.map(|t| Leg::GoTo { pos_ned_m: t }),
            Flown::Land => Some(Leg::Land {
                xy_ned_m: match target {
                    Some(t) if !item.no_latlon() => [t.x, t.y],
                    _ => here,
                },
            }),
            Flown::ReturnToLaunch => Some(Leg::ReturnToLaunch),
            Flown::Skipped => None,
        }
    }

    /// Whether `leg` of the current `item` is complete with the vehicle at `v`.
    fn leg_done(leg: Leg, item: &MissionItem, v: &ExecView) -> bool {
        match leg {
            Leg::Takeoff { down_m, .. } => (v.pos_ned_m.z - down_m).abs() < TAKEOFF_REACHED_M,
            Leg::GoTo { pos_ned_m } => {
                let d = v.pos_ned_m - pos_ned_m;
                let r = item.acceptance_radius_m(DEFAULT_ACCEPTANCE_RADIUS_M);
                d.xy().norm() <= r && d.z.abs() <= ALT_ACCEPTANCE_M
            }
            Leg::Land { .. } | Leg::ReturnToLaunch => v.on_ground,
            Leg::Hold => false,
        }
    }

    /// The current item is being flown: on arrival hold (a waypoint with a hold time) or move
    /// on, pushing what was reached. True when this step is over (still flying, holding, or
    /// the mission finished); false to go on to the next item at once.
    fn fly(
        &mut self,
        leg: Leg,
        item: &MissionItem,
        v: &ExecView,
        now_s: f64,
        reached: &mut Vec<u16>,
    ) -> bool {
        if !Self::leg_done(leg, item, v) {
            return true;
        }
        if matches!(leg, Leg::GoTo { .. }) && item.hold_s() > 0.0 {
            self.phase = Phase::Holding {
                leg,
                since_s: now_s,
            };
            if self.profile == Profile::ArduPilot {
                reached.push(self.seq);
                self.reached_sent = true;
            }
            return true;
        }
        reached.push(self.seq);
        let last = matches!(leg, Leg::Land { .. } | Leg::ReturnToLaunch);
        self.advance();
        if last {
            self.phase = Phase::Finished;
            return true;
        }
        false
    }

    /// One step at simulated time `now_s`: the items (as stored: for ArduPilot item 0 is home
    /// and is never flown), the local frame's geodetic `origin`, home and the vehicle.
    pub fn step(
        &mut self,
        items: &[MissionItem],
        origin: &GeoPoint,
        home_ned_m: Vec3,
        v: &ExecView,
        now_s: f64,
    ) -> ExecStep {
        let mut reached = Vec::new();
        if self.profile == Profile::ArduPilot && self.seq == 0 {
            self.seq = 1;
        }
        // Bounded: at most one pass over the list per step (skipped items chain).
        for _ in 0..=items.len() {
            let Some(item) = items.get(usize::from(self.seq)) else {
                self.phase = Phase::Finished;
                break;
            };
            match self.phase {
                Phase::Finished => break,
                Phase::Start => match Self::leg_of(item, origin, home_ned_m, v) {
                    // PX4 takes off vertically before a first waypoint flown from the ground
                    // (navigator `mission.cpp`, `do_need_vertical_takeoff`): a mission of
                    // waypoints alone, as MAVSDK's mission plugin uploads, starts with a climb.
                    Some(Leg::GoTo { pos_ned_m })
                        if self.profile == Profile::Px4 && v.on_ground =>
                    {
                        self.phase = Phase::TakingOffFirst {
                            xy_ned_m: [v.pos_ned_m.x, v.pos_ned_m.y],
                            down_m: pos_ned_m.z,
                        };
                        break;
                    }
                    Some(leg) => {
                        self.phase = Phase::Flying { leg };
                        break;
                    }
                    // Done at once, and reported: both firmwares send MISSION_ITEM_REACHED for
                    // a DO item as it completes (PX4 `mission_block.cpp` reached-or-completed,
                    // ArduCopter `verify_command_callback`), and MAVSDK's is_mission_finished
                    // counts on the last one.
                    None => {
                        reached.push(self.seq);
                        self.advance();
                    }
                },
                Phase::TakingOffFirst { down_m, .. } => {
                    if (v.pos_ned_m.z - down_m).abs() >= TAKEOFF_REACHED_M {
                        break;
                    }
                    // Up: the waypoint itself now (no MISSION_ITEM_REACHED for the climb).
                    self.phase = Phase::Start;
                }
                Phase::Flying { leg } => {
                    if self.fly(leg, item, v, now_s, &mut reached) {
                        break;
                    }
                }
                Phase::Holding { since_s, .. } => {
                    if now_s - since_s < item.hold_s() {
                        break;
                    }
                    if !self.reached_sent {
                        reached.push(self.seq);
                    }
                    self.advance();
                }
            }
        }
        let leg = match self.phase {
            Phase::Flying { leg } | Phase::Holding { leg, .. } => leg,
            Phase::TakingOffFirst { xy_ned_m, down_m } => Leg::Takeoff { xy_ned_m, down_m },
            Phase::Start | Phase::Finished => Leg::Hold,
        };
        ExecStep {
            leg,
            current_seq: self.seq.min(items.len().saturating_sub(1) as u16),
            reached,
            finished: self.phase == Phase::Finished,
        }
    }
}

/// The mission being flown (the server keeps one while in AUTO): the sequencer, the stored
/// mission's revision it flies (a new upload restarts it), the leg the flight logic was last
/// given (a leg is handed over only when it changes).
#[derive(Debug, Clone)]
pub struct MissionRun {
    pub exec: MissionExec,
    pub revision: u64,
    pub leg: Option<Leg>,
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::autopilot::codec::deg_e7;
    use crate::contract::mav::{MavCmd, MavFrame};

    /// The default home, as every SITL flight starts.
    const ORIGIN: GeoPoint = crate::autopilot::config::DEFAULT_HOME;

    fn item(cmd: MavCmd, north_m: f64, east_m: f64, alt_m: f32, hold_s: f32) -> MissionItem {
        let (lat, lon, _) = ORIGIN.offset(&Vec3::new(north_m, east_m, 0.0));
        MissionItem {
            command: cmd,
            frame: MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
            params: [hold_s, 0.5, 0.0, f32::NAN],
            x: if north_m == 0.0 && east_m == 0.0 {
                0
            } else {
                deg_e7(lat)
            },
            y: if north_m == 0.0 && east_m == 0.0 {
                0
            } else {
                deg_e7(lon)
            },
            z: alt_m,
            autocontinue: true,
        }
    }

    fn mission() -> Vec<MissionItem> {
        vec![
            item(MavCmd::MAV_CMD_NAV_TAKEOFF, 0.0, 0.0, 3.0, 0.0),
            item(MavCmd::MAV_CMD_NAV_WAYPOINT, 5.0, 0.0, 3.0, 0.0),
            item(MavCmd::MAV_CMD_DO_CHANGE_SPEED, 0.0, 0.0, 0.0, 0.0),
            item(MavCmd::MAV_CMD_NAV_WAYPOINT, 5.0, 5.0, 3.0, 2.0),
            item(MavCmd::MAV_CMD_NAV_LAND, 0.0, 0.0, 0.0, 0.0),
        ]
    }

    /// Flies the legs ideally (teleports to each leg's target) and records what happens.
    fn fly(profile: Profile, items: &[MissionItem]) -> (Vec<u16>, Vec<(f64, u16)>) {
        let mut ex = MissionExec::new(profile, 0);
        let mut v = ExecView {
            pos_ned_m: Vec3::zeros(),
            on_ground: true,
        };
        let (mut reached, mut log) = (Vec::new(), Vec::new());
        for k in 0..400 {
            let now_s = 0.1 * k as f64;
            let s = ex.step(items, &ORIGIN, Vec3::zeros(), &v, now_s);
            for r in &s.reached {
                log.push((now_s, *r));
            }
            reached.extend(s.reached);
            if s.finished {
                return (reached, log);
            }
            match s.leg {
                Leg::Takeoff { xy_ned_m, down_m } => {
                    v.pos_ned_m = Vec3::new(xy_ned_m[0], xy_ned_m[1], down_m);
                    v.on_ground = false;
                }
                Leg::GoTo { pos_ned_m } => v.pos_ned_m = pos_ned_m,
                Leg::Land { xy_ned_m } => {
                    v.pos_ned_m = Vec3::new(xy_ned_m[0], xy_ned_m[1], 0.0);
                    v.on_ground = true;
                }
                Leg::ReturnToLaunch => {
                    v.pos_ned_m = Vec3::zeros();
                    v.on_ground = true;
                }
                Leg::Hold => {}
            }
        }
        panic!("mission did not finish: reached {reached:?}");
    }

    #[test]
    fn px4_flies_takeoff_waypoints_and_land_skipping_do_items() {
        let (reached, log) = fly(Profile::Px4, &mission());
        // THEN every item is reached once, in order; the DO_CHANGE_SPEED is passed over at once
        assert_eq!(reached, vec![0, 1, 2, 3, 4]);
        // AND the 2 s hold at item 3 delays its MISSION_ITEM_REACHED (PX4: after the hold)
        let t1 = log.iter().find(|(_, s)| *s == 1).unwrap().0;
        let t3 = log.iter().find(|(_, s)| *s == 3).unwrap().0;
        assert!(t3 - t1 >= 2.0 - 1e-9, "{log:?}");
    }

    #[test]
    fn ardupilot_skips_home_and_reports_a_held_waypoint_on_arrival() {
        let mut items = mission();
        items.insert(0, MissionItem::home(&ORIGIN, Vec3::zeros()));
        let (reached, log) = fly(Profile::ArduPilot, &items);
        assert_eq!(reached, vec![1, 2, 3, 4, 5]);
        let t2 = log.iter().find(|(_, s)| *s == 2).unwrap().0;
        let t4 = log.iter().find(|(_, s)| *s == 4).unwrap().0;
        assert!(
            t4 - t2 < 1.0,
            "reached on arrival, before the 2 s hold: {log:?}"
        );
    }

    #[test]
    fn a_waypoint_outside_its_acceptance_radius_is_not_reached() {
        let items = [item(MavCmd::MAV_CMD_NAV_WAYPOINT, 10.0, 0.0, 3.0, 0.0)];
        let mut ex = MissionExec::new(Profile::Px4, 0);
        let v = ExecView {
            pos_ned_m: Vec3::new(9.0, 0.0, -3.0),
            on_ground: false,
        };
        for k in 0..5 {
            let s = ex.step(&items, &ORIGIN, Vec3::zeros(), &v, f64::from(k));
            assert!(s.reached.is_empty());
            assert!(matches!(s.leg, Leg::GoTo { .. }));
        }
        // AND an empty mission just holds and is finished
        let s = MissionExec::new(Profile::Px4, 0).step(&[], &ORIGIN, Vec3::zeros(), &v, 0.0);
        assert_eq!(s.leg, Leg::Hold);
        assert!(s.finished);
    }

    #[test]
    fn px4_climbs_first_when_a_mission_of_waypoints_starts_on_the_ground() {
        // GIVEN waypoints only (no NAV_TAKEOFF), as MAVSDK's mission plugin uploads them
        let items = [
            item(MavCmd::MAV_CMD_NAV_WAYPOINT, 5.0, 0.0, 3.0, 0.0),
            item(MavCmd::MAV_CMD_NAV_WAYPOINT, 5.0, 5.0, 3.0, 0.0),
        ];
        let ground = ExecView {
            pos_ned_m: Vec3::new(1.0, 2.0, 0.0),
            on_ground: true,
        };
        // WHEN PX4 starts it on the ground THEN it climbs where it stands to the first altitude
        let mut ex = MissionExec::new(Profile::Px4, 0);
        let s = ex.step(&items, &ORIGIN, Vec3::zeros(), &ground, 0.0);
        assert_eq!(
            s.leg,
            Leg::Takeoff {
                xy_ned_m: [1.0, 2.0],
                down_m: -3.0
            }
        );
        assert!(s.reached.is_empty() && s.current_seq == 0);
        // AND once up there it flies the waypoint, and every waypoint is reached once
        let up = ExecView {
            pos_ned_m: Vec3::new(1.0, 2.0, -3.0),
            on_ground: false,
        };
        let s = ex.step(&items, &ORIGIN, Vec3::zeros(), &up, 1.0);
        assert!(matches!(s.leg, Leg::GoTo { .. }), "{s:?}");
        assert_eq!(fly(Profile::Px4, &items).0, vec![0, 1]);
        // AND ArduPilot inserts no climb (AUTO needs a NAV_TAKEOFF first, mode_auto.cpp)
        let mut ex = MissionExec::new(Profile::ArduPilot, 0);
        let mut ap_items = vec![MissionItem::home(&ORIGIN, Vec3::zeros())];
        ap_items.extend(items);
        let s = ex.step(&ap_items, &ORIGIN, Vec3::zeros(), &ground, 0.0);
        assert!(matches!(s.leg, Leg::GoTo { .. }), "{s:?}");
    }

    #[test]
    fn rtl_item_ends_the_mission_on_the_ground() {
        let items = [
            item(MavCmd::MAV_CMD_NAV_TAKEOFF, 0.0, 0.0, 3.0, 0.0),
            MissionItem {
                frame: MavFrame::MAV_FRAME_MISSION,
                ..item(MavCmd::MAV_CMD_NAV_RETURN_TO_LAUNCH, 0.0, 0.0, 0.0, 0.0)
            },
            item(MavCmd::MAV_CMD_NAV_WAYPOINT, 5.0, 0.0, 3.0, 0.0),
        ];
        let (reached, _) = fly(Profile::Px4, &items);
        assert_eq!(reached, vec![0, 1]);
    }
}
