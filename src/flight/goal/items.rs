//! Mission items (MAV_CMD) as the companion meets them, in a QGroundControl `.plan` file or
//! downloaded from the autopilot: what each kind becomes ([`classify`]: flown, skipped with a
//! warning, or refused, and why) and the [`Route`] a list of items makes ([`route_of_items`]),
//! one rule for both sources.
//!
//! qavoid flies a route in OFFBOARD/GUIDED at ONE altitude (its lidar is planar, SPEC "Lidar"),
//! going around what is in the way. So:
//! - **flown**: NAV_WAYPOINT (param1 hold s, param2 acceptance radius m), NAV_LOITER_TIME (a
//!   waypoint held param1 s), NAV_SPLINE_WAYPOINT (flown as a plain waypoint, with a warning:
//!   avoidance decides the path anyway), NAV_TAKEOFF (its altitude is the take-off altitude;
//!   the vehicle takes off where it stands), NAV_LAND (fly to it when it has a position, then
//!   land: the route ends), NAV_RETURN_TO_LAUNCH (the route ends with a flight home, with
//!   avoidance, and a landing there), NAV_LOITER_UNLIM
//!   (fly to it and hold: the route ends there, later items are never reached);
//! - **skipped with a warning**: what changes neither where the vehicle goes nor how high:
//!   speed (DO_CHANGE_SPEED: the step length sets the speed), camera, gimbal, ROI, servo,
//!   relay, gripper and parachute commands, delays, DO_SET_HOME and DO_LAND_START markers;
//! - **refused** (the route is not flown, the message says what to change): what qavoid
//!   cannot fly as asked, so that flying something else silently would surprise the pilot:
//!   NAV_LOITER_TURNS (circles of a given radius: the avoidance does not keep to a circle),
//!   climbs and descents (NAV_LOITER_TO_ALT, CONDITION_CHANGE_ALT, PAYLOAD_PLACE: one
//!   altitude), DO_JUMP (repeats legs: unroll the loop in the planner), VTOL commands, and
//!   any command not listed here.
//!
//! Positions: both PX4 (`mavlink_mission.cpp`) and ArduPilot (`AP_Mission.cpp`) store mission
//! items in global frames only; a local frame is refused here as there.

use super::geo::{LatLon, MapProjection, PointNe};
use super::route::{EndAction, Route, Waypoint};

/// One mission item as both sources give it.
#[derive(Debug, Clone, PartialEq)]
pub struct RawItem {
    /// MAV_CMD number.
    pub command: u32,
    /// MAV_FRAME number.
    pub frame: u32,
    /// param1..param7; NaN for "unset" (QGC writes `null`, MAVSDK sends NaN). In a global frame
    /// param5 / param6 are latitude / longitude in degrees and param7 the altitude in metres.
    pub params: [f64; 7],
    pub autocontinue: bool,
    /// Where the item came from, for messages: `mission.items[3]`, `mission item seq 4`.
    pub label: String,
}

/// What an item becomes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ItemKind {
    Waypoint,
    /// Flown as a plain waypoint, with a warning.
    SplineWaypoint,
    LoiterTime,
    LoiterUnlimited,
    Takeoff,
    Land,
    ReturnToLaunch,
    /// Nothing is flown for it; the text says why.
    Skip(&'static str),
    /// The route is not flown; the text says why.
    Refuse(&'static str),
}

/// MAV_CMD numbers (common.xml); a test checks them against the `mavlink` crate's enum.
pub mod cmd {
    pub const NAV_WAYPOINT: u32 = 16;
    pub const NAV_LOITER_UNLIM: u32 = 17;
    pub const NAV_LOITER_TURNS: u32 = 18;
    pub const NAV_LOITER_TIME: u32 = 19;
    pub const NAV_RETURN_TO_LAUNCH: u32 = 20;
    pub const NAV_LAND: u32 = 21;
    pub const NAV_TAKEOFF: u32 = 22;
    pub const NAV_LOITER_TO_ALT: u32 = 31;
    pub const NAV_SPLINE_WAYPOINT: u32 = 82;
    pub const NAV_VTOL_TAKEOFF: u32 = 84;
    pub const NAV_VTOL_LAND: u32 = 85;
    pub const NAV_DELAY: u32 = 93;
    pub const NAV_PAYLOAD_PLACE: u32 = 94;
    pub const CONDITION_DELAY: u32 = 112;
    pub const CONDITION_CHANGE_ALT: u32 = 113;
    pub const CONDITION_DISTANCE: u32 = 114;
    pub const CONDITION_YAW: u32 = 115;
    pub const DO_JUMP: u32 = 177;
    pub const DO_CHANGE_SPEED: u32 = 178;
    pub const DO_SET_HOME: u32 = 179;
    pub const DO_SET_RELAY: u32 = 181;
    pub const DO_SET_SERVO: u32 = 183;
    pub const DO_LAND_START: u32 = 189;
    pub const DO_SET_ROI_LOCATION: u32 = 195;
    pub const DO_SET_ROI_WPNEXT_OFFSET: u32 = 196;
    pub const DO_SET_ROI_NONE: u32 = 197;
    pub const DO_SET_ROI: u32 = 201;
    pub const DO_DIGICAM_CONFIGURE: u32 = 202;
    pub const DO_DIGICAM_CONTROL: u32 = 203;
    pub const DO_MOUNT_CONFIGURE: u32 = 204;
    pub const DO_MOUNT_CONTROL: u32 = 205;
    pub const DO_SET_CAM_TRIGG_DIST: u32 = 206;
    pub const DO_PARACHUTE: u32 = 208;
    pub const DO_GRIPPER: u32 = 211;
    pub const DO_SET_CAM_TRIGG_INTERVAL: u32 = 214;
    pub const DO_GIMBAL_MANAGER_PITCHYAW: u32 = 1000;
    pub const DO_GIMBAL_MANAGER_CONFIGURE: u32 = 1001;
    pub const IMAGE_START_CAPTURE: u32 = 2000;
    pub const IMAGE_STOP_CAPTURE: u32 = 2001;
    pub const VIDEO_START_CAPTURE: u32 = 2500;
    pub const VIDEO_STOP_CAPTURE: u32 = 2501;
    pub const DO_VTOL_TRANSITION: u32 = 3000;
}

/// What the companion does with a MAV_CMD (the table in the module doc).
pub fn classify(command: u32) -> ItemKind {
    use cmd::*;
    match command {
        NAV_WAYPOINT => ItemKind::Waypoint,
        NAV_SPLINE_WAYPOINT => ItemKind::SplineWaypoint,
        NAV_LOITER_TIME => ItemKind::LoiterTime,
        NAV_LOITER_UNLIM => ItemKind::LoiterUnlimited,
        NAV_TAKEOFF => ItemKind::Takeoff,
        NAV_LAND => ItemKind::Land,
        NAV_RETURN_TO_LAUNCH => ItemKind::ReturnToLaunch,
        DO_CHANGE_SPEED => ItemKind::Skip("speed changes are not flown: the step length and the autopilot's limits set the speed"),
        DO_SET_ROI | DO_SET_ROI_LOCATION | DO_SET_ROI_WPNEXT_OFFSET | DO_SET_ROI_NONE
        | CONDITION_YAW => ItemKind::Skip("the heading follows the avoidance: regions of interest and yaw commands are not flown"),
        DO_DIGICAM_CONFIGURE | DO_DIGICAM_CONTROL | DO_SET_CAM_TRIGG_DIST
        | DO_SET_CAM_TRIGG_INTERVAL | IMAGE_START_CAPTURE | IMAGE_STOP_CAPTURE
        | VIDEO_START_CAPTURE | VIDEO_STOP_CAPTURE => {
            ItemKind::Skip("camera commands are not sent: trigger the camera from the ground station")
        }
        DO_MOUNT_CONFIGURE | DO_MOUNT_CONTROL | DO_GIMBAL_MANAGER_PITCHYAW
        | DO_GIMBAL_MANAGER_CONFIGURE => ItemKind::Skip("gimbal commands are not sent"),
        DO_SET_SERVO | DO_SET_RELAY | DO_GRIPPER | DO_PARACHUTE => {
            ItemKind::Skip("servo, relay, gripper and parachute commands are not sent")
        }
        NAV_DELAY | CONDITION_DELAY | CONDITION_DISTANCE => {
            ItemKind::Skip("delays and conditions are not waited for: use a waypoint's hold time")
        }
        DO_SET_HOME => ItemKind::Skip("the home stays the autopilot's: RTL returns to it"),
        DO_LAND_START => ItemKind::Skip("a landing-sequence marker: nothing to fly"),
        NAV_LOITER_TURNS => ItemKind::Refuse("circles of a given radius are not flown (the avoidance does not keep to a circle): replace it by waypoints, or a waypoint with a hold time"),
        NAV_LOITER_TO_ALT | CONDITION_CHANGE_ALT | NAV_PAYLOAD_PLACE => ItemKind::Refuse("qavoid flies one altitude (its lidar is planar): remove the climb or descent"),
        DO_JUMP => ItemKind::Refuse("jumps repeat legs, which qavoid does not: unroll the loop into waypoints in the planner"),
        NAV_VTOL_TAKEOFF | NAV_VTOL_LAND | DO_VTOL_TRANSITION => {
            ItemKind::Refuse("VTOL commands are for fixed-wing hybrids; qavoid flies a multicopter")
        }
        _ => ItemKind::Refuse("a command qavoid does not know: remove it, or fly the mission in the autopilot's own AUTO mode"),
    }
}

/// A list of items that does not make a route: which item, what is wrong, what to do.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{place}: {label} (MAV_CMD {command}): {problem}")]
pub struct ItemError {
    /// The file, or "the autopilot's mission".
    pub place: String,
    pub label: String,
    pub command: u32,
    pub problem: String,
}

/// MAV_FRAME numbers with a latitude / longitude, and whether their altitude is above home.
fn global_frame(frame: u32) -> Option<bool> {
    match frame {
        0 | 5 => Some(false),   // GLOBAL, GLOBAL_INT: AMSL
        3 | 6 => Some(true),    // GLOBAL_RELATIVE_ALT(_INT): above home
        10 | 11 => Some(false), // GLOBAL_TERRAIN_ALT(_INT): above terrain
        _ => None,
    }
}
/// MAV_FRAME_MISSION: an item with no position (DO_ / CONDITION_ commands).
const FRAME_MISSION: u32 = 2;

/// The route a list of mission items makes. `origin` is the projection about the local NED
/// origin (the autopilot's home); `default_acceptance_m` fills waypoints without their own
/// radius (`None`: the flight's default decides later).
pub fn route_of_items(
    items: &[RawItem],
    origin: &MapProjection,
    place: &str,
    default_acceptance_m: Option<f64>,
) -> Result<Route, ItemError> {
    let mut route = Route {
        waypoints: Vec::new(),
        end: EndAction::Hold,
        takeoff_altitude_m: None,
        warnings: Vec::new(),
    };
    let mut ended_by: Option<&str> = None;
    for it in items {
        let err = |problem: String| ItemError {
            place: place.to_string(),
            label: it.label.clone(),
            command: it.command,
            problem,
        };
        let kind = classify(it.command);
        if let ItemKind::Refuse(why) = kind {
            return Err(err(why.to_string()));
        }
        if let Some(by) = ended_by {
            route.warnings.push(format!(
                "{}: never reached: the route ends at {by}",
                it.label
            ));
            continue;
        }
        if let ItemKind::Skip(why) = kind {
            route.warnings.push(format!(
                "{} (MAV_CMD {}): skipped: {why}",
                it.label, it.command
            ));
            continue;
        }
        if !it.autocontinue {
            route.warnings.push(format!(
                "{}: autoContinue is off; qavoid continues to the next item anyway",
                it.label
            ));
        }
        let position = item_position(it, origin).map_err(err)?;
        let p = |i: usize| Some(it.params[i]).filter(|v| v.is_finite());
        match kind {
            ItemKind::Takeoff => match global_frame(it.frame) {
                Some(true) => route.takeoff_altitude_m = p(6).filter(|a| *a > 0.0),
                _ => route.warnings.push(format!(
                    "{}: take-off altitude not in a relative frame: the flight's altitude is used",
                    it.label
                )),
            },
            ItemKind::Waypoint
            | ItemKind::SplineWaypoint
            | ItemKind::LoiterTime
            | ItemKind::LoiterUnlimited => {
                let wp = waypoint_of(it, kind, position, default_acceptance_m, &mut route)
                    .map_err(err)?;
                route.waypoints.push(wp);
                if kind == ItemKind::LoiterUnlimited {
                    route.end = EndAction::Hold;
                    ended_by = Some("an unlimited loiter");
                }
            }
            ItemKind::Land => {
                if let Some(at) = position {
                    route.waypoints.push(Waypoint {
                        at,
                        acceptance_radius_m: default_acceptance_m,
                        hold_s: 0.0,
                        label: it.label.clone(),
                    });
                }
                route.end = EndAction::Land;
                ended_by = Some("a landing");
            }
            ItemKind::ReturnToLaunch => {
                route.end = EndAction::Rtl;
                ended_by = Some("a return to launch");
            }
            ItemKind::Skip(_) | ItemKind::Refuse(_) => unreachable!("handled above"),
        }
    }
    Ok(route)
}

/// The waypoint a waypoint or loiter item becomes (its hold time and acceptance radius from its
/// parameters); a spline is flown as a plain waypoint (said in the route's warnings).
fn waypoint_of(
    it: &RawItem,
    kind: ItemKind,
    position: Option<PointNe>,
    default_acceptance_m: Option<f64>,
    route: &mut Route,
) -> Result<Waypoint, String> {
    let p = |i: usize| Some(it.params[i]).filter(|v| v.is_finite());
    let Some(at) = position else {
        return Err("has no position (latitude and longitude 0 or unset): give it one".into());
    };
    if kind == ItemKind::SplineWaypoint {
        route.warnings.push(format!(
            "{}: a spline waypoint is flown as a plain waypoint",
            it.label
        ));
    }
    let hold_s = match kind {
        ItemKind::Waypoint | ItemKind::LoiterTime => p(0).unwrap_or(0.0),
        _ => 0.0,
    };
    if hold_s < 0.0 {
        return Err(format!("hold time param1 = {hold_s} s: must be >= 0"));
    }
    let acceptance_radius_m = match kind {
        ItemKind::Waypoint => p(1).filter(|r| *r > 0.0).or(default_acceptance_m),
        _ => default_acceptance_m,
    };
    Ok(Waypoint {
        at,
        acceptance_radius_m,
        hold_s,
        label: it.label.clone(),
    })
}

/// The local position of an item, `None` when it has none (lat and lon both 0 or unset: "here"
/// for take-off, land and RTL). A local frame or an impossible coordinate is an error.
fn item_position(it: &RawItem, origin: &MapProjection) -> Result<Option<PointNe>, String> {
    let (lat, lon) = (it.params[4], it.params[5]);
    let unset = |v: f64| v.is_nan() || v == 0.0;
    if matches!(classify(it.command), ItemKind::ReturnToLaunch) || (unset(lat) && unset(lon)) {
        return Ok(None);
    }
    if it.frame == FRAME_MISSION {
        return Ok(None);
    }
    if global_frame(it.frame).is_none() {
        return Err(format!(
            "frame {} is not a global frame; PX4 and ArduPilot store mission positions in \
             global frames only (GLOBAL, GLOBAL_RELATIVE_ALT, GLOBAL_TERRAIN_ALT): re-plan it \
             with latitude and longitude",
            it.frame
        ));
    }
    let ll = LatLon {
        lat_deg: lat,
        lon_deg: lon,
    };
    if let Some(problem) = ll.problem() {
        return Err(format!("{problem} (param5 / param6)"));
    }
    Ok(Some(origin.project(&ll)))
}

#[cfg(test)]
mod tests {
    use super::*;
    use mavlink::dialects::ardupilotmega::MavCmd;

    const HOME: LatLon = LatLon {
        lat_deg: 47.397742,
        lon_deg: 8.545594,
    };

    fn item(command: u32, frame: u32, p: [f64; 7], seq: usize) -> RawItem {
        RawItem {
            command,
            frame,
            params: p,
            autocontinue: true,
            label: format!("item {seq}"),
        }
    }

    fn at(m: &MapProjection, n: f64, e: f64) -> (f64, f64) {
        let g = m.reproject(&PointNe::new(n, e));
        (g.lat_deg, g.lon_deg)
    }

    #[test]
    #[allow(deprecated)] // the superseded commands are still sent by planners, so still classified
    fn command_numbers_are_the_mavlink_ones() {
        use cmd::*;
        for (ours, theirs) in [
            (NAV_WAYPOINT, MavCmd::MAV_CMD_NAV_WAYPOINT),
            (NAV_LOITER_UNLIM, MavCmd::MAV_CMD_NAV_LOITER_UNLIM),
            (NAV_LOITER_TURNS, MavCmd::MAV_CMD_NAV_LOITER_TURNS),
            (NAV_LOITER_TIME, MavCmd::MAV_CMD_NAV_LOITER_TIME),
            (NAV_RETURN_TO_LAUNCH, MavCmd::MAV_CMD_NAV_RETURN_TO_LAUNCH),
            (NAV_LAND, MavCmd::MAV_CMD_NAV_LAND),
            (NAV_TAKEOFF, MavCmd::MAV_CMD_NAV_TAKEOFF),
            (NAV_LOITER_TO_ALT, MavCmd::MAV_CMD_NAV_LOITER_TO_ALT),
            (NAV_SPLINE_WAYPOINT, MavCmd::MAV_CMD_NAV_SPLINE_WAYPOINT),
            (NAV_VTOL_TAKEOFF, MavCmd::MAV_CMD_NAV_VTOL_TAKEOFF),
            (NAV_VTOL_LAND, MavCmd::MAV_CMD_NAV_VTOL_LAND),
            (NAV_DELAY, MavCmd::MAV_CMD_NAV_DELAY),
            (NAV_PAYLOAD_PLACE, MavCmd::MAV_CMD_NAV_PAYLOAD_PLACE),
            (CONDITION_DELAY, MavCmd::MAV_CMD_CONDITION_DELAY),
            (CONDITION_CHANGE_ALT, MavCmd::MAV_CMD_CONDITION_CHANGE_ALT),
            (CONDITION_DISTANCE, MavCmd::MAV_CMD_CONDITION_DISTANCE),
            (CONDITION_YAW, MavCmd::MAV_CMD_CONDITION_YAW),
            (DO_JUMP, MavCmd::MAV_CMD_DO_JUMP),
            (DO_CHANGE_SPEED, MavCmd::MAV_CMD_DO_CHANGE_SPEED),
            (DO_SET_HOME, MavCmd::MAV_CMD_DO_SET_HOME),
            (DO_SET_RELAY, MavCmd::MAV_CMD_DO_SET_RELAY),
            (DO_SET_SERVO, MavCmd::MAV_CMD_DO_SET_SERVO),
            (DO_LAND_START, MavCmd::MAV_CMD_DO_LAND_START),
            (DO_SET_ROI_LOCATION, MavCmd::MAV_CMD_DO_SET_ROI_LOCATION),
            (
                DO_SET_ROI_WPNEXT_OFFSET,
                MavCmd::MAV_CMD_DO_SET_ROI_WPNEXT_OFFSET,
            ),
            (DO_SET_ROI_NONE, MavCmd::MAV_CMD_DO_SET_ROI_NONE),
            (DO_SET_ROI, MavCmd::MAV_CMD_DO_SET_ROI),
            (DO_DIGICAM_CONFIGURE, MavCmd::MAV_CMD_DO_DIGICAM_CONFIGURE),
            (DO_DIGICAM_CONTROL, MavCmd::MAV_CMD_DO_DIGICAM_CONTROL),
            (DO_MOUNT_CONFIGURE, MavCmd::MAV_CMD_DO_MOUNT_CONFIGURE),
            (DO_MOUNT_CONTROL, MavCmd::MAV_CMD_DO_MOUNT_CONTROL),
            (DO_SET_CAM_TRIGG_DIST, MavCmd::MAV_CMD_DO_SET_CAM_TRIGG_DIST),
            (DO_PARACHUTE, MavCmd::MAV_CMD_DO_PARACHUTE),
            (DO_GRIPPER, MavCmd::MAV_CMD_DO_GRIPPER),
            (
                DO_SET_CAM_TRIGG_INTERVAL,
                MavCmd::MAV_CMD_DO_SET_CAM_TRIGG_INTERVAL,
            ),
            (
                DO_GIMBAL_MANAGER_PITCHYAW,
                MavCmd::MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW,
            ),
            (
                DO_GIMBAL_MANAGER_CONFIGURE,
                MavCmd::MAV_CMD_DO_GIMBAL_MANAGER_CONFIGURE,
            ),
            (IMAGE_START_CAPTURE, MavCmd::MAV_CMD_IMAGE_START_CAPTURE),
            (IMAGE_STOP_CAPTURE, MavCmd::MAV_CMD_IMAGE_STOP_CAPTURE),
            (VIDEO_START_CAPTURE, MavCmd::MAV_CMD_VIDEO_START_CAPTURE),
            (VIDEO_STOP_CAPTURE, MavCmd::MAV_CMD_VIDEO_STOP_CAPTURE),
            (DO_VTOL_TRANSITION, MavCmd::MAV_CMD_DO_VTOL_TRANSITION),
        ] {
            assert_eq!(ours, theirs as u32, "{theirs:?}");
        }
    }

    #[test]
    fn each_kind_is_flown_skipped_or_refused() {
        assert_eq!(classify(cmd::NAV_WAYPOINT), ItemKind::Waypoint);
        assert_eq!(
            classify(cmd::NAV_RETURN_TO_LAUNCH),
            ItemKind::ReturnToLaunch
        );
        assert!(matches!(classify(cmd::DO_CHANGE_SPEED), ItemKind::Skip(_)));
        assert!(matches!(
            classify(cmd::IMAGE_START_CAPTURE),
            ItemKind::Skip(_)
        ));
        assert!(
            matches!(classify(cmd::NAV_LOITER_TURNS), ItemKind::Refuse(w) if w.contains("circle"))
        );
        assert!(matches!(classify(cmd::DO_JUMP), ItemKind::Refuse(w) if w.contains("unroll")));
        assert!(matches!(classify(54321), ItemKind::Refuse(w) if w.contains("does not know")));
    }

    #[test]
    fn a_mission_becomes_waypoints_in_order_with_radii_holds_and_its_end() {
        let m = MapProjection::new(HOME);
        let (la, lo) = at(&m, 10.0, 0.0);
        let (lb, lob) = at(&m, 10.0, 10.0);
        let items = vec![
            item(
                cmd::NAV_TAKEOFF,
                3,
                [0.0, 0.0, 0.0, f64::NAN, 0.0, 0.0, 2.5],
                0,
            ),
            item(
                cmd::DO_CHANGE_SPEED,
                2,
                [1.0, 3.0, -1.0, 0.0, 0.0, 0.0, 0.0],
                1,
            ),
            item(
                cmd::NAV_WAYPOINT,
                3,
                [2.0, 0.8, 0.0, f64::NAN, la, lo, 2.5],
                2,
            ),
            item(
                cmd::NAV_WAYPOINT,
                3,
                [0.0, 0.0, 0.0, f64::NAN, lb, lob, 2.5],
                3,
            ),
            item(cmd::NAV_RETURN_TO_LAUNCH, 2, [0.0; 7], 4),
            item(cmd::NAV_WAYPOINT, 3, [0.0, 0.0, 0.0, 0.0, la, lo, 2.5], 5),
        ];
        let r = route_of_items(&items, &m, "x.plan", Some(1.5)).unwrap();
        assert_eq!(r.takeoff_altitude_m, Some(2.5));
        assert_eq!(r.end, EndAction::Rtl);
        assert_eq!(r.waypoints.len(), 2);
        assert!(r.waypoints[0].at.distance_m(&PointNe::new(10.0, 0.0)) < 1e-6);
        assert_eq!(r.waypoints[0].acceptance_radius_m, Some(0.8));
        assert_eq!(r.waypoints[0].hold_s, 2.0);
        assert_eq!(r.waypoints[1].acceptance_radius_m, Some(1.5));
        assert!(r
            .warnings
            .iter()
            .any(|w| w.contains("item 1") && w.contains("skipped")));
        assert!(r
            .warnings
            .iter()
            .any(|w| w.contains("item 5") && w.contains("never reached")));
    }

    #[test]
    fn a_land_with_a_position_is_flown_to_then_landed() {
        let m = MapProjection::new(HOME);
        let (la, lo) = at(&m, 0.0, -8.0);
        let r = route_of_items(
            &[item(
                cmd::NAV_LAND,
                3,
                [0.0, 0.0, 0.0, f64::NAN, la, lo, 0.0],
                0,
            )],
            &m,
            "x",
            None,
        )
        .unwrap();
        assert_eq!(r.end, EndAction::Land);
        assert_eq!(r.waypoints.len(), 1);
        let here = route_of_items(&[item(cmd::NAV_LAND, 3, [0.0; 7], 0)], &m, "x", None).unwrap();
        assert!(here.waypoints.is_empty());
        assert_eq!(here.end, EndAction::Land);
    }

    #[test]
    fn bad_items_name_the_item_and_the_fix() {
        let m = MapProjection::new(HOME);
        let e = route_of_items(
            &[
                item(
                    cmd::NAV_WAYPOINT,
                    3,
                    [0.0, 0.0, 0.0, 0.0, 47.3, 8.5, 2.0],
                    0,
                ),
                item(
                    cmd::NAV_LOITER_TURNS,
                    3,
                    [2.0, 0.0, 5.0, 0.0, 47.3, 8.5, 2.0],
                    1,
                ),
            ],
            &m,
            "survey.plan",
            None,
        )
        .unwrap_err();
        assert_eq!(e.label, "item 1");
        assert!(
            e.to_string()
                .starts_with("survey.plan: item 1 (MAV_CMD 18)"),
            "{e}"
        );
        let one_wp = |frame: u32, lat: f64, lon: f64| {
            let p = [0.0, 0.0, 0.0, 0.0, lat, lon, 2.0];
            route_of_items(&[item(cmd::NAV_WAYPOINT, frame, p, 0)], &m, "x", None).unwrap_err()
        };
        for (e, needle) in [
            (one_wp(1, 5.0, 5.0), "global frames only"),
            (one_wp(3, 95.0, 8.0), "latitude 95"),
            (one_wp(3, 0.0, 0.0), "no position"),
        ] {
            assert!(e.problem.contains(needle), "{e}");
        }
    }
}
