//! Our types <-> MAVLink messages: setpoints, commands (per autopilot), mode decoding, stream
//! requests, our HEARTBEAT. Pure functions; the lidar side lives in [`super::lidar`].

use mavlink::dialects::ardupilotmega::{
    MavAutopilot, MavCmd, MavFrame, MavMessage, MavModeFlag, MavState, MavType,
    PositionTargetTypemask, HEARTBEAT_DATA, SET_POSITION_TARGET_LOCAL_NED_DATA,
};
use qavoid_sitl::contract::geometry::Vec3;
use qavoid_sitl::contract::profile::Profile;
use qavoid_sitl::contract::wire::command_long_data;

use crate::flight::mission::Command;
use crate::flight::policy::cruise::CruiseSetpoint;
use crate::flight::pose::Pose;

/// Our component id: MAV_COMP_ID_ONBOARD_COMPUTER.
pub const COMPANION_COMPONENT_ID: u8 = 191;
/// Our system id when not told otherwise (a companion shares the vehicle's system id).
pub const DEFAULT_SYSTEM_ID: u8 = 1;
/// The autopilot's component id (MAV_COMP_ID_AUTOPILOT1).
pub const AUTOPILOT_COMPONENT_ID: u8 = 1;

/// Position + yaw, everything else ignored: MAVSDK's `set_position_ned` mask (vx, vy, vz,
/// ax, ay, az and yaw rate ignored). PX4 and ArduPilot both take it in GUIDED/OFFBOARD.
pub const POSITION_YAW_TYPE_MASK: u16 = 0x09F8;
/// Position + velocity + yaw, acceleration and yaw rate ignored: cruise flight's target that
/// moves along the heading with its velocity as feed-forward (`mission::cruise`). PX4 OFFBOARD
/// and ArduPilot GUIDED both fly it (docs/FLYING.md, "Cruise setpoints").
pub const POSITION_VELOCITY_YAW_TYPE_MASK: u16 = 0x09C0;

/// The mode numbers are wire facts shared with the built-in SITL: one table for both sides.
/// PX4 main modes / AUTO sub-modes (`custom_mode = main << 16 | sub << 24`) and ArduCopter's.
pub use qavoid_sitl::contract::modes::{copter as ardupilot, px4};

/// The autopilot from a HEARTBEAT's `autopilot` field; `None` for anything else (a GCS,
/// another companion).
pub fn autopilot_kind(a: MavAutopilot) -> Option<Profile> {
    match a {
        MavAutopilot::MAV_AUTOPILOT_PX4 => Some(Profile::Px4),
        MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA => Some(Profile::ArduPilot),
        _ => None,
    }
}

/// Is `custom_mode` the mode a companion commands in (PX4 OFFBOARD, ArduPilot GUIDED)?
pub fn is_companion_mode(kind: Profile, custom_mode: u32) -> bool {
    match kind {
        Profile::Px4 => px4::main_of(custom_mode) == px4::MAIN_OFFBOARD,
        Profile::ArduPilot => custom_mode == ardupilot::GUIDED,
    }
}

/// A readable mode name ("OFFBOARD", "AUTO.LOITER", "GUIDED", "mode 42").
pub fn mode_name(kind: Profile, custom_mode: u32) -> String {
    match kind {
        Profile::Px4 => {
            let main = match px4::main_of(custom_mode) {
                px4::MAIN_MANUAL => "MANUAL",
                px4::MAIN_ALTCTL => "ALTCTL",
                px4::MAIN_POSCTL => "POSCTL",
                px4::MAIN_AUTO => "AUTO",
                px4::MAIN_ACRO => "ACRO",
                px4::MAIN_OFFBOARD => "OFFBOARD",
                px4::MAIN_STABILIZED => "STABILIZED",
                m => return format!("PX4 mode {m}/{}", px4::sub_of(custom_mode)),
            };
            if px4::main_of(custom_mode) != px4::MAIN_AUTO {
                return main.to_string();
            }
            let sub = match px4::sub_of(custom_mode) {
                px4::SUB_AUTO_READY => "READY",
                px4::SUB_AUTO_TAKEOFF => "TAKEOFF",
                px4::SUB_AUTO_LOITER => "LOITER",
                px4::SUB_AUTO_MISSION => "MISSION",
                px4::SUB_AUTO_RTL => "RTL",
                px4::SUB_AUTO_LAND => "LAND",
                s => return format!("AUTO.{s}"),
            };
            format!("AUTO.{sub}")
        }
        Profile::ArduPilot => match custom_mode {
            ardupilot::STABILIZE => "STABILIZE".into(),
            ardupilot::ALT_HOLD => "ALT_HOLD".into(),
            ardupilot::AUTO => "AUTO".into(),
            ardupilot::GUIDED => "GUIDED".into(),
            ardupilot::LOITER => "LOITER".into(),
            ardupilot::RTL => "RTL".into(),
            ardupilot::LAND => "LAND".into(),
            ardupilot::POSHOLD => "POSHOLD".into(),
            ardupilot::BRAKE => "BRAKE".into(),
            m => format!("mode {m}"),
        },
    }
}

/// Armed, from HEARTBEAT.base_mode.
pub fn is_armed(hb: &HEARTBEAT_DATA) -> bool {
    hb.base_mode
        .contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED)
}

/// Our HEARTBEAT: an onboard controller, not an autopilot.
pub fn companion_heartbeat() -> MavMessage {
    MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode: 0,
        mavtype: MavType::MAV_TYPE_ONBOARD_CONTROLLER,
        autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
        base_mode: MavModeFlag::empty(),
        system_status: MavState::MAV_STATE_ACTIVE,
        mavlink_version: 3,
    })
}

/// Where commands go.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Target {
    pub system: u8,
    pub component: u8,
}

/// A STATUSTEXT for the ground station (severity INFO), cut to the 50-byte field at a
/// character boundary.
pub fn status_text(text: &str) -> MavMessage {
    let mut bytes = [0u8; 50];
    let mut n = text.len().min(50);
    while !text.is_char_boundary(n) {
        n -= 1;
    }
    bytes[..n].copy_from_slice(&text.as_bytes()[..n]);
    MavMessage::STATUSTEXT(mavlink::dialects::ardupilotmega::STATUSTEXT_DATA {
        severity: mavlink::dialects::ardupilotmega::MavSeverity::MAV_SEVERITY_INFO,
        text: bytes.into(),
        id: 0,
        chunk_seq: 0,
    })
}

/// A position + yaw setpoint in LOCAL_NED (frame 1), mask [`POSITION_YAW_TYPE_MASK`].
pub fn position_target(pose: &Pose, time_boot_ms: u32, target: Target) -> MavMessage {
    let nan = Vec3::new(f64::NAN, f64::NAN, f64::NAN);
    local_ned_target(
        (&pose.pos_ned_m, &nan, pose.yaw_rad),
        POSITION_YAW_TYPE_MASK,
        time_boot_ms,
        target,
    )
}

/// A cruise setpoint in LOCAL_NED (frame 1): position, velocity feed-forward and yaw, mask
/// [`POSITION_VELOCITY_YAW_TYPE_MASK`].
pub fn position_velocity_target(
    sp: &CruiseSetpoint,
    time_boot_ms: u32,
    target: Target,
) -> MavMessage {
    local_ned_target(
        (&sp.pos_ned_m, &sp.vel_ned_mps, sp.yaw_rad),
        POSITION_VELOCITY_YAW_TYPE_MASK,
        time_boot_ms,
        target,
    )
}

/// SET_POSITION_TARGET_LOCAL_NED of (position, velocity, yaw) under `type_mask`; the
/// acceleration and yaw rate fields NaN (ignored by both autopilots under these masks).
fn local_ned_target(
    (pos_ned_m, vel_ned_mps, yaw_rad): (&Vec3, &Vec3, f64),
    type_mask: u16,
    time_boot_ms: u32,
    target: Target,
) -> MavMessage {
    let nan = f32::NAN;
    MavMessage::SET_POSITION_TARGET_LOCAL_NED(SET_POSITION_TARGET_LOCAL_NED_DATA {
        time_boot_ms,
        x: pos_ned_m.x as f32,
        y: pos_ned_m.y as f32,
        z: pos_ned_m.z as f32,
        vx: vel_ned_mps.x as f32,
        vy: vel_ned_mps.y as f32,
        vz: vel_ned_mps.z as f32,
        afx: nan,
        afy: nan,
        afz: nan,
        yaw: yaw_rad as f32,
        yaw_rate: nan,
        type_mask: PositionTargetTypemask::from_bits_truncate(type_mask),
        target_system: target.system,
        target_component: target.component,
        coordinate_frame: MavFrame::MAV_FRAME_LOCAL_NED,
    })
}

fn command_long(target: Target, command: MavCmd, p: [f32; 7]) -> MavMessage {
    MavMessage::COMMAND_LONG(command_long_data(
        command,
        p,
        target.system,
        target.component,
    ))
}

/// DO_SET_MODE with a custom mode: p1 = CUSTOM_MODE_ENABLED (| SAFETY_ARMED when armed).
fn set_mode(target: Target, armed: bool, p2: f32, p3: f32) -> MavMessage {
    let base = 1.0 + if armed { 128.0 } else { 0.0 };
    command_long(
        target,
        MavCmd::MAV_CMD_DO_SET_MODE,
        [base, p2, p3, 0.0, 0.0, 0.0, 0.0],
    )
}

/// A mission command as the autopilot on the other end wants it.
pub fn encode_command(c: &Command, kind: Profile, armed: bool, target: Target) -> MavMessage {
    use Profile::*;
    match (c, kind) {
        (Command::Arm, _) => command_long(
            target,
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        ),
        (Command::SetCompanionMode, Px4) => set_mode(target, armed, px4::MAIN_OFFBOARD as f32, 0.0),
        (Command::SetCompanionMode, ArduPilot) => {
            set_mode(target, armed, ardupilot::GUIDED as f32, 0.0)
        }
        (Command::Takeoff { altitude_m }, _) => command_long(
            target,
            MavCmd::MAV_CMD_NAV_TAKEOFF,
            [
                0.0,
                0.0,
                0.0,
                f32::NAN,
                f32::NAN,
                f32::NAN,
                *altitude_m as f32,
            ],
        ),
        (Command::Hold, Px4) => set_mode(
            target,
            armed,
            px4::MAIN_AUTO as f32,
            px4::SUB_AUTO_LOITER as f32,
        ),
        (Command::Hold, ArduPilot) => set_mode(target, armed, ardupilot::BRAKE as f32, 0.0),
        (Command::Land, Px4) => set_mode(
            target,
            armed,
            px4::MAIN_AUTO as f32,
            px4::SUB_AUTO_LAND as f32,
        ),
        (Command::Land, ArduPilot) => set_mode(target, armed, ardupilot::LAND as f32, 0.0),
    }
}

/// SET_MESSAGE_INTERVAL for a message id: `interval_us` > 0 a rate, -1 stop, 0 default.
pub fn set_message_interval(target: Target, message_id: u32, interval_us: f32) -> MavMessage {
    command_long(
        target,
        MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
        [message_id as f32, interval_us, 0.0, 0.0, 0.0, 0.0, 0.0],
    )
}

/// MAV_CMD_REQUEST_MESSAGE: send message `message_id` once (HOME_POSITION for goals).
pub fn request_message(target: Target, message_id: u32) -> MavMessage {
    command_long(
        target,
        MavCmd::MAV_CMD_REQUEST_MESSAGE,
        [message_id as f32, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    )
}

/// The streams the companion needs, with their intervals in µs (ArduPilot sends nothing but
/// HEARTBEAT until asked; PX4 takes the request too).
pub const STREAMS: [(u32, &str, f32); 4] = [
    (32, "LOCAL_POSITION_NED", 20_000.0),
    (30, "ATTITUDE", 20_000.0),
    (330, "OBSTACLE_DISTANCE", 100_000.0),
    (132, "DISTANCE_SENSOR", 100_000.0),
];

#[cfg(test)]
mod tests {
    use super::*;
    use qavoid_sitl::contract::geometry::Vec3;

    #[test]
    fn px4_modes_round_trip() {
        let offboard = px4::custom_mode(px4::MAIN_OFFBOARD, 0);
        assert_eq!(offboard, 0x60000);
        assert_eq!(
            px4::custom_mode(px4::MAIN_AUTO, px4::SUB_AUTO_LOITER),
            0x0304_0000
        );
        assert_eq!(
            px4::custom_mode(px4::MAIN_AUTO, px4::SUB_AUTO_LAND),
            0x0604_0000
        );
        assert!(is_companion_mode(Profile::Px4, offboard));
        assert!(!is_companion_mode(Profile::Px4, 0x0304_0000));
        assert_eq!(mode_name(Profile::Px4, 0x0304_0000), "AUTO.LOITER");
        assert_eq!(mode_name(Profile::Px4, offboard), "OFFBOARD");
        assert!(is_companion_mode(Profile::ArduPilot, 4));
        assert_eq!(mode_name(Profile::ArduPilot, 9), "LAND");
    }

    #[test]
    fn setpoint_is_local_ned_position_and_yaw() {
        let t = Target {
            system: 1,
            component: 1,
        };
        let pose = Pose {
            pos_ned_m: Vec3::new(1.0, -2.0, -3.0),
            yaw_rad: 0.5,
        };
        let MavMessage::SET_POSITION_TARGET_LOCAL_NED(d) = position_target(&pose, 7, t) else {
            panic!()
        };
        assert_eq!(d.coordinate_frame, MavFrame::MAV_FRAME_LOCAL_NED);
        assert_eq!(d.type_mask.bits(), 0x09F8);
        assert_eq!((d.x, d.y, d.z, d.yaw), (1.0, -2.0, -3.0, 0.5));
        assert!(d.vx.is_nan() && d.yaw_rate.is_nan());
    }

    #[test]
    fn a_cruise_setpoint_is_local_ned_position_velocity_and_yaw() {
        let t = Target {
            system: 1,
            component: 1,
        };
        let sp = CruiseSetpoint {
            pos_ned_m: Vec3::new(1.0, 2.0, -2.5),
            vel_ned_mps: Vec3::new(3.0, -1.0, 0.0),
            yaw_rad: -0.3,
        };
        let MavMessage::SET_POSITION_TARGET_LOCAL_NED(d) = position_velocity_target(&sp, 9, t)
        else {
            panic!()
        };
        assert_eq!(d.coordinate_frame, MavFrame::MAV_FRAME_LOCAL_NED);
        // Bits 0-5 (position, velocity) and 10 (yaw) used; 6-8 (acceleration), 11 ignored.
        assert_eq!(d.type_mask.bits(), 0b1001_1100_0000);
        assert_eq!(
            (d.x, d.y, d.z, d.vx, d.vy, d.vz),
            (1.0, 2.0, -2.5, 3.0, -1.0, 0.0)
        );
        assert_eq!((d.yaw, d.time_boot_ms), (-0.3, 9));
        assert!(d.afx.is_nan() && d.yaw_rate.is_nan());
    }

    #[test]
    fn mode_commands_follow_each_autopilot() {
        let t = Target {
            system: 1,
            component: 1,
        };
        let MavMessage::COMMAND_LONG(c) =
            encode_command(&Command::SetCompanionMode, Profile::Px4, true, t)
        else {
            panic!()
        };
        assert_eq!(c.command, MavCmd::MAV_CMD_DO_SET_MODE);
        assert_eq!((c.param1, c.param2, c.param3), (129.0, 6.0, 0.0));
        let MavMessage::COMMAND_LONG(c) = encode_command(&Command::Land, Profile::Px4, true, t)
        else {
            panic!()
        };
        assert_eq!((c.param2, c.param3), (4.0, 6.0));
        let MavMessage::COMMAND_LONG(c) =
            encode_command(&Command::SetCompanionMode, Profile::ArduPilot, false, t)
        else {
            panic!()
        };
        assert_eq!((c.param1, c.param2), (1.0, 4.0));
        let MavMessage::COMMAND_LONG(c) = encode_command(
            &Command::Takeoff { altitude_m: 2.5 },
            Profile::ArduPilot,
            true,
            t,
        ) else {
            panic!()
        };
        assert_eq!(c.command, MavCmd::MAV_CMD_NAV_TAKEOFF);
        assert_eq!(c.param7, 2.5);
    }
}
