//! Mission items: the stored form of one MISSION_ITEM_INT (command, frame, params, coordinates),
//! the checks an autopilot makes before it stores one (and the MAV_MISSION_RESULT it answers),
//! and its position converted to the local NED frame. Pure.
//!
//! The checks follow the firmwares: PX4 `src/modules/mavlink/mavlink_mission.cpp`
//! (`parse_mavlink_mission_item`: global and MISSION frames only, else
//! MAV_MISSION_UNSUPPORTED_FRAME; unknown commands MAV_MISSION_UNSUPPORTED; fence / rally
//! commands in a mission refused) and ArduPilot `libraries/AP_Mission/AP_Mission.cpp`
//! (`mavlink_int_to_mission_cmd`: the same frames, latitude / longitude range checks answering
//! MAV_MISSION_INVALID_PARAM5_X / PARAM6_Y). Neither autopilot flies a mission item in a local
//! frame (MAV_FRAME_LOCAL_NED is refused with MAV_MISSION_UNSUPPORTED_FRAME by both), so
//! neither does this SITL.

// The legacy float messages (MISSION_ITEM, MISSION_REQUEST, MISSION_SET_CURRENT) and the
// *_INT frame names are deprecated in the spec but still sent and answered by both firmwares.
#![allow(deprecated)]

use super::codec::GeoPoint;
use crate::contract::geometry::Vec3;
use crate::contract::mav::{
    MavCmd, MavFrame, MavMissionResult, MavMissionType, MISSION_ITEM_DATA, MISSION_ITEM_INT_DATA,
};

/// One stored item, in its wire form (so a download returns exactly what was uploaded).
/// Equality is bitwise on the floats: a NaN param (MAVSDK's "unused") equals itself, so "the
/// download is identical to the upload" is checkable.
#[derive(Debug, Clone, Copy)]
pub struct MissionItem {
    pub command: MavCmd,
    pub frame: MavFrame,
    /// param1..param4 as sent (NaN = "use the default", as MAVSDK sends for unused ones).
    pub params: [f32; 4],
    /// Latitude in 1e-7 degrees (global frames), or param5 as an integer (MISSION frame).
    pub x: i32,
    /// Longitude in 1e-7 degrees (global frames), or param6 as an integer (MISSION frame).
    pub y: i32,
    /// Altitude in metres (meaning by frame: AMSL or above home), or param7.
    pub z: f32,
    pub autocontinue: bool,
}

impl PartialEq for MissionItem {
    fn eq(&self, o: &Self) -> bool {
        self.command == o.command
            && self.frame == o.frame
            && self.params.map(f32::to_bits) == o.params.map(f32::to_bits)
            && (self.x, self.y, self.autocontinue) == (o.x, o.y, o.autocontinue)
            && self.z.to_bits() == o.z.to_bits()
    }
}

/// How a frame gives the altitude.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Alt {
    AboveHome,
    Amsl,
}

fn global_alt(frame: MavFrame) -> Option<Alt> {
    #[allow(deprecated)]
    match frame {
        MavFrame::MAV_FRAME_GLOBAL | MavFrame::MAV_FRAME_GLOBAL_INT => Some(Alt::Amsl),
        MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT | MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT => {
            Some(Alt::AboveHome)
        }
        _ => None,
    }
}

/// Commands a mission (mission_type 0) may hold: the four this SITL flies plus the ones both
/// firmwares store and this SITL skips in flight (see [`MissionItem::flown`]). Anything else is
/// MAV_MISSION_UNSUPPORTED at upload, as both firmwares answer an unknown command.
const MISSION_COMMANDS: &[MavCmd] = &[
    MavCmd::MAV_CMD_NAV_WAYPOINT,
    MavCmd::MAV_CMD_NAV_TAKEOFF,
    MavCmd::MAV_CMD_NAV_LAND,
    MavCmd::MAV_CMD_NAV_RETURN_TO_LAUNCH,
    MavCmd::MAV_CMD_NAV_LOITER_UNLIM,
    MavCmd::MAV_CMD_NAV_LOITER_TIME,
    MavCmd::MAV_CMD_NAV_DELAY,
    MavCmd::MAV_CMD_DO_JUMP,
    MavCmd::MAV_CMD_DO_CHANGE_SPEED,
    MavCmd::MAV_CMD_DO_SET_HOME,
    MavCmd::MAV_CMD_DO_LAND_START,
    MavCmd::MAV_CMD_DO_SET_ROI,
    MavCmd::MAV_CMD_DO_SET_ROI_LOCATION,
    MavCmd::MAV_CMD_DO_SET_ROI_NONE,
    MavCmd::MAV_CMD_DO_DIGICAM_CONTROL,
    MavCmd::MAV_CMD_DO_MOUNT_CONTROL,
    MavCmd::MAV_CMD_DO_SET_CAM_TRIGG_DIST,
    MavCmd::MAV_CMD_CONDITION_DELAY,
    MavCmd::MAV_CMD_CONDITION_DISTANCE,
    MavCmd::MAV_CMD_IMAGE_START_CAPTURE,
    MavCmd::MAV_CMD_IMAGE_STOP_CAPTURE,
];

/// Fence commands (mission_type 1).
const FENCE_COMMANDS: &[MavCmd] = &[
    MavCmd::MAV_CMD_NAV_FENCE_RETURN_POINT,
    MavCmd::MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
    MavCmd::MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION,
    MavCmd::MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION,
    MavCmd::MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION,
];

/// What the executor does with an item.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Flown {
    Takeoff,
    Waypoint,
    Land,
    ReturnToLaunch,
    /// Stored, acknowledged at upload, passed over in flight (DO_* / CONDITION_* / loiters).
    Skipped,
}

impl MissionItem {
    /// From a MISSION_ITEM_INT.
    pub fn from_int(m: &MISSION_ITEM_INT_DATA) -> MissionItem {
        MissionItem {
            command: m.command,
            frame: m.frame,
            params: [m.param1, m.param2, m.param3, m.param4],
            x: m.x,
            y: m.y,
            z: m.z,
            autocontinue: m.autocontinue != 0,
        }
    }

    /// From a legacy float MISSION_ITEM: degrees become 1e-7 degrees in global frames (a
    /// non-finite or out-of-range coordinate becomes an out-of-range integer, refused by
    /// [`MissionItem::check`] as MAV_MISSION_INVALID_PARAM5_X / PARAM6_Y).
    pub fn from_float(m: &MISSION_ITEM_DATA) -> MissionItem {
        let scale = if global_alt(m.frame).is_some() {
            1e7
        } else {
            1.0
        };
        let to_int = |v: f32| {
            let s = f64::from(v) * scale;
            if s.is_finite() && s.abs() < f64::from(i32::MAX) {
                s.round() as i32
            } else {
                i32::MAX
            }
        };
        MissionItem {
            command: m.command,
            frame: m.frame,
            params: [m.param1, m.param2, m.param3, m.param4],
            x: to_int(m.x),
            y: to_int(m.y),
            z: m.z,
            autocontinue: m.autocontinue != 0,
        }
    }

    /// As a MISSION_ITEM_INT numbered `seq`, for `target` (sysid, compid).
    pub fn to_int(
        &self,
        seq: u16,
        current: bool,
        mission_type: MavMissionType,
        target: (u8, u8),
    ) -> MISSION_ITEM_INT_DATA {
        MISSION_ITEM_INT_DATA {
            param1: self.params[0],
            param2: self.params[1],
            param3: self.params[2],
            param4: self.params[3],
            x: self.x,
            y: self.y,
            z: self.z,
            seq,
            command: self.command,
            target_system: target.0,
            target_component: target.1,
            frame: self.frame,
            current: u8::from(current),
            autocontinue: u8::from(self.autocontinue),
            mission_type,
        }
    }

    /// As a legacy float MISSION_ITEM (the answer to a legacy MISSION_REQUEST, as both
    /// firmwares give it: degrees as float in global frames).
    pub fn to_float(
        &self,
        seq: u16,
        current: bool,
        mission_type: MavMissionType,
        target: (u8, u8),
    ) -> MISSION_ITEM_DATA {
        let scale = if global_alt(self.frame).is_some() {
            1e-7
        } else {
            1.0
        };
        MISSION_ITEM_DATA {
            param1: self.params[0],
            param2: self.params[1],
            param3: self.params[2],
            param4: self.params[3],
            x: (f64::from(self.x) * scale) as f32,
            y: (f64::from(self.y) * scale) as f32,
            z: self.z,
            seq,
            command: self.command,
            target_system: target.0,
            target_component: target.1,
            frame: self.frame,
            current: u8::from(current),
            autocontinue: u8::from(self.autocontinue),
            mission_type,
        }
    }

    /// Whether an autopilot stores this item in a list of `mission_type`; `Err` is the
    /// MAV_MISSION_RESULT it answers. NaN params are allowed ("default", MAVSDK sends them);
    /// infinite ones are not.
    pub fn check(&self, mission_type: MavMissionType) -> Result<(), MavMissionResult> {
        let allowed = match mission_type {
            MavMissionType::MAV_MISSION_TYPE_MISSION => MISSION_COMMANDS,
            MavMissionType::MAV_MISSION_TYPE_FENCE => FENCE_COMMANDS,
            MavMissionType::MAV_MISSION_TYPE_RALLY => &[MavCmd::MAV_CMD_NAV_RALLY_POINT][..],
            MavMissionType::MAV_MISSION_TYPE_ALL => {
                return Err(MavMissionResult::MAV_MISSION_INVALID)
            }
        };
        if !allowed.contains(&self.command) {
            // PX4 answers ERROR for a fence / rally command inside a mission, UNSUPPORTED for
            // an unknown one; ArduPilot UNSUPPORTED for both. UNSUPPORTED is the common answer.
            return Err(MavMissionResult::MAV_MISSION_UNSUPPORTED);
        }
        const PARAM_ERR: [MavMissionResult; 4] = [
            MavMissionResult::MAV_MISSION_INVALID_PARAM1,
            MavMissionResult::MAV_MISSION_INVALID_PARAM2,
            MavMissionResult::MAV_MISSION_INVALID_PARAM3,
            MavMissionResult::MAV_MISSION_INVALID_PARAM4,
        ];
        for (p, err) in self.params.iter().zip(PARAM_ERR) {
            if p.is_infinite() {
                return Err(err);
            }
        }
        if self.command == MavCmd::MAV_CMD_NAV_WAYPOINT
            && (self.params[0] < 0.0 || self.params[1] < 0.0)
        {
            // A negative hold time or acceptance radius is garbage.
            return Err(if self.params[0] < 0.0 {
                MavMissionResult::MAV_MISSION_INVALID_PARAM1
            } else {
                MavMissionResult::MAV_MISSION_INVALID_PARAM2
            });
        }
        if global_alt(self.frame).is_some() {
            if !(-900_000_000..=900_000_000).contains(&self.x) {
                return Err(MavMissionResult::MAV_MISSION_INVALID_PARAM5_X);
            }
            if !(-1_800_000_000..=1_800_000_000).contains(&self.y) {
                return Err(MavMissionResult::MAV_MISSION_INVALID_PARAM6_Y);
            }
            if !self.z.is_finite() {
                return Err(MavMissionResult::MAV_MISSION_INVALID_PARAM7);
            }
            Ok(())
        } else if self.frame == MavFrame::MAV_FRAME_MISSION && self.position_free() {
            Ok(())
        } else {
            Err(MavMissionResult::MAV_MISSION_UNSUPPORTED_FRAME)
        }
    }

    /// Items that carry no position may use MAV_FRAME_MISSION (PX4: DO_* and NAV_RTL).
    fn position_free(&self) -> bool {
        !matches!(
            self.command,
            MavCmd::MAV_CMD_NAV_WAYPOINT
                | MavCmd::MAV_CMD_NAV_TAKEOFF
                | MavCmd::MAV_CMD_NAV_LAND
                | MavCmd::MAV_CMD_NAV_LOITER_UNLIM
                | MavCmd::MAV_CMD_NAV_LOITER_TIME
        )
    }

    /// What the executor does with this item.
    pub fn flown(&self) -> Flown {
        match self.command {
            MavCmd::MAV_CMD_NAV_TAKEOFF => Flown::Takeoff,
            MavCmd::MAV_CMD_NAV_WAYPOINT => Flown::Waypoint,
            MavCmd::MAV_CMD_NAV_LAND => Flown::Land,
            MavCmd::MAV_CMD_NAV_RETURN_TO_LAUNCH => Flown::ReturnToLaunch,
            _ => Flown::Skipped,
        }
    }

    /// NAV_WAYPOINT param1: hold time at the waypoint, seconds (NaN / absent = 0).
    pub fn hold_s(&self) -> f64 {
        let h = f64::from(self.params[0]);
        if h.is_finite() && h > 0.0 {
            h
        } else {
            0.0
        }
    }

    /// NAV_WAYPOINT param2: acceptance radius, metres; `default_m` when 0 or NaN (PX4 then uses
    /// NAV_ACC_RAD, ArduPilot WPNAV_RADIUS).
    pub fn acceptance_radius_m(&self, default_m: f64) -> f64 {
        let r = f64::from(self.params[1]);
        if r.is_finite() && r > 0.0 {
            r
        } else {
            default_m
        }
    }

    /// Whether latitude and longitude are both 0: both firmwares read that as "here" for
    /// NAV_TAKEOFF / NAV_LAND (no horizontal target).
    pub fn no_latlon(&self) -> bool {
        self.x == 0 && self.y == 0
    }

    /// The item's position in the local NED frame, metres, given the geodetic `origin` of that
    /// frame and `home_ned_m` (altitudes "above home" are measured from it). `None` for items
    /// without a global position.
    pub fn target_ned_m(&self, origin: &GeoPoint, home_ned_m: Vec3) -> Option<Vec3> {
        let alt = global_alt(self.frame)?;
        let (north_m, east_m) =
            origin.north_east_of(f64::from(self.x) * 1e-7, f64::from(self.y) * 1e-7);
        let down_m = match alt {
            Alt::AboveHome => home_ned_m.z - f64::from(self.z),
            Alt::Amsl => origin.alt_m - f64::from(self.z),
        };
        Some(Vec3::new(north_m, east_m, down_m))
    }

    /// ArduPilot's item 0: home as a NAV_WAYPOINT in MAV_FRAME_GLOBAL (AMSL), what
    /// `AP_Mission::read_cmd_from_storage(0)` returns.
    pub fn home(origin: &GeoPoint, home_ned_m: Vec3) -> MissionItem {
        let (lat, lon, alt) = origin.offset(&home_ned_m);
        #[allow(deprecated)]
        MissionItem {
            command: MavCmd::MAV_CMD_NAV_WAYPOINT,
            frame: MavFrame::MAV_FRAME_GLOBAL,
            params: [0.0; 4],
            x: super::codec::deg_e7(lat),
            y: super::codec::deg_e7(lon),
            z: alt as f32,
            autocontinue: true,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The default home, as every SITL flight starts.
    const ORIGIN: GeoPoint = crate::autopilot::config::DEFAULT_HOME;

    fn wp(frame: MavFrame, ned: Vec3, alt: f32) -> MissionItem {
        let (lat, lon, _) = ORIGIN.offset(&ned);
        MissionItem {
            command: MavCmd::MAV_CMD_NAV_WAYPOINT,
            frame,
            params: [0.0, 0.5, 0.0, f32::NAN],
            x: super::super::codec::deg_e7(lat),
            y: super::super::codec::deg_e7(lon),
            z: alt,
            autocontinue: true,
        }
    }

    #[test]
    fn relative_alt_waypoint_converts_to_local_ned_above_home() {
        // GIVEN home 1 m below the origin's level and a waypoint 10 m north, 5 m east, 3 m up
        let home = Vec3::new(0.0, 0.0, 1.0);
        let item = wp(
            MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
            Vec3::new(10.0, 5.0, 0.0),
            3.0,
        );
        assert_eq!(item.check(MavMissionType::MAV_MISSION_TYPE_MISSION), Ok(()));
        let t = item.target_ned_m(&ORIGIN, home).unwrap();
        // THEN north / east within the 1e-7 degree quantum (~1 cm), down = home - 3 m
        assert!(
            (t.x - 10.0).abs() < 0.02 && (t.y - 5.0).abs() < 0.02,
            "{t:?}"
        );
        assert!((t.z - -2.0).abs() < 1e-6, "{t:?}");
        // AND an AMSL altitude is measured from the origin's
        let amsl = wp(MavFrame::MAV_FRAME_GLOBAL_INT, Vec3::zeros(), 491.0);
        assert!((amsl.target_ned_m(&ORIGIN, home).unwrap().z - -3.0).abs() < 1e-4);
    }

    #[test]
    fn local_frames_nan_and_out_of_range_coordinates_are_refused() {
        let ok = wp(
            MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
            Vec3::zeros(),
            3.0,
        );
        let mission = MavMissionType::MAV_MISSION_TYPE_MISSION;
        let local = MissionItem {
            frame: MavFrame::MAV_FRAME_LOCAL_NED,
            ..ok
        };
        assert_eq!(
            local.check(mission),
            Err(MavMissionResult::MAV_MISSION_UNSUPPORTED_FRAME)
        );
        let nan_alt = MissionItem { z: f32::NAN, ..ok };
        assert_eq!(
            nan_alt.check(mission),
            Err(MavMissionResult::MAV_MISSION_INVALID_PARAM7)
        );
        let bad_lat = MissionItem {
            x: 900_000_001,
            ..ok
        };
        assert_eq!(
            bad_lat.check(mission),
            Err(MavMissionResult::MAV_MISSION_INVALID_PARAM5_X)
        );
        // A legacy float item with NaN latitude becomes an out-of-range one.
        let f = ok.to_float(1, false, mission, (1, 1));
        let nan_lat = MissionItem::from_float(&MISSION_ITEM_DATA { x: f32::NAN, ..f });
        assert_eq!(
            nan_lat.check(mission),
            Err(MavMissionResult::MAV_MISSION_INVALID_PARAM5_X)
        );
        let inf_hold = MissionItem {
            params: [f32::INFINITY, 0.0, 0.0, 0.0],
            ..ok
        };
        assert_eq!(
            inf_hold.check(mission),
            Err(MavMissionResult::MAV_MISSION_INVALID_PARAM1)
        );
    }

    #[test]
    fn commands_are_checked_against_the_mission_type() {
        let ok = wp(
            MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
            Vec3::zeros(),
            3.0,
        );
        assert_eq!(
            ok.check(MavMissionType::MAV_MISSION_TYPE_FENCE),
            Err(MavMissionResult::MAV_MISSION_UNSUPPORTED)
        );
        let fence = MissionItem {
            command: MavCmd::MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION,
            ..ok
        };
        assert_eq!(fence.check(MavMissionType::MAV_MISSION_TYPE_FENCE), Ok(()));
        assert_eq!(
            fence.check(MavMissionType::MAV_MISSION_TYPE_MISSION),
            Err(MavMissionResult::MAV_MISSION_UNSUPPORTED)
        );
        let rtl = MissionItem {
            command: MavCmd::MAV_CMD_NAV_RETURN_TO_LAUNCH,
            frame: MavFrame::MAV_FRAME_MISSION,
            x: 0,
            y: 0,
            ..ok
        };
        assert_eq!(rtl.check(MavMissionType::MAV_MISSION_TYPE_MISSION), Ok(()));
        assert_eq!(rtl.flown(), Flown::ReturnToLaunch);
    }

    #[test]
    fn int_and_float_forms_round_trip() {
        let item = wp(
            MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
            Vec3::new(3.0, -4.0, 0.0),
            2.5,
        );
        let t = MavMissionType::MAV_MISSION_TYPE_MISSION;
        assert_eq!(
            MissionItem::from_int(&item.to_int(3, true, t, (1, 1))),
            item
        );
        let back = MissionItem::from_float(&item.to_float(3, true, t, (1, 1)));
        // float32 degrees lose precision (~1 m): the reason the _INT messages exist
        assert!((back.x - item.x).abs() < 100 && (back.y - item.y).abs() < 100);
        assert_eq!(item.hold_s(), 0.0);
        assert_eq!(item.acceptance_radius_m(2.0), 0.5);
    }
}
