//! The offboard rules' unit tests: frames, masks, rejections per profile, and the stream
//! monitor's entry and loss rule.

use super::*;
use mavlink::dialects::ardupilotmega::MavFrame;

fn msg(
    frame: MavFrame,
    mask: u16,
    xyz: [f32; 3],
    v: [f32; 3],
    yaw: f32,
) -> SET_POSITION_TARGET_LOCAL_NED_DATA {
    SET_POSITION_TARGET_LOCAL_NED_DATA {
        x: xyz[0],
        y: xyz[1],
        z: xyz[2],
        vx: v[0],
        vy: v[1],
        vz: v[2],
        yaw,
        type_mask: PositionTargetTypemask::from_bits_retain(mask),
        coordinate_frame: frame,
        target_system: 1,
        target_component: 1,
        ..Default::default()
    }
}

const POSE: Pose = Pose {
    pos_ned_m: Vec3::new(1.0, 2.0, -3.0),
    yaw_rad: std::f64::consts::FRAC_PI_2,
};

#[test]
fn mavsdk_position_setpoint_is_position_and_yaw() {
    // GIVEN MAVSDK's set_position_ned: frame 1, type_mask 0x09F8
    let m = msg(
        MavFrame::MAV_FRAME_LOCAL_NED,
        0x09F8,
        [5.0, 0.0, -2.0],
        [0.0; 3],
        0.5,
    );
    // WHEN PX4 reads it
    let p = parse_setpoint(Profile::Px4, &m, &POSE).unwrap();
    // THEN position and yaw, nothing else
    assert_eq!(p.setpoint.pos_ned_m, Some(Vec3::new(5.0, 0.0, -2.0)));
    assert_eq!(p.setpoint.vel_ned_mps, None);
    assert_eq!(p.setpoint.yaw_rad, Some(0.5));
    assert_eq!(p.setpoint.yaw_rate_radps, None);
    assert!(!p.velocity_only);
}

#[test]
#[allow(deprecated)]
fn px4_body_ned_uses_velocity_only_rotated_by_yaw() {
    // GIVEN a body-frame setpoint with a position and a forward velocity, vehicle facing east
    let m = msg(
        MavFrame::MAV_FRAME_BODY_NED,
        0x0DC0,
        [9.0, 9.0, 9.0],
        [1.0, 0.0, 0.0],
        0.0,
    );
    let p = parse_setpoint(Profile::Px4, &m, &POSE).unwrap();
    // THEN the position is forced unused and forward becomes east
    assert_eq!(p.setpoint.pos_ned_m, None);
    let v = p.setpoint.vel_ned_mps.unwrap();
    assert!((v - Vec3::new(0.0, 1.0, 0.0)).norm() < 1e-9, "{v:?}");
    assert!(p.velocity_only);
}

#[test]
#[allow(deprecated)]
fn px4_drops_offset_frames_ardupilot_honours_them() {
    let m = msg(
        MavFrame::MAV_FRAME_BODY_OFFSET_NED,
        0x0DF8,
        [1.0, 0.0, 0.0],
        [0.0; 3],
        0.0,
    );
    assert_eq!(
        parse_setpoint(Profile::Px4, &m, &POSE),
        Err(SetpointReject::Frame(9))
    );
    // ArduPilot: 1 m forward of a vehicle facing east at (1, 2) = (1, 3)
    let p = parse_setpoint(Profile::ArduPilot, &m, &POSE).unwrap();
    let pos = p.setpoint.pos_ned_m.unwrap();
    assert!((pos - Vec3::new(1.0, 3.0, -3.0)).norm() < 1e-9, "{pos:?}");
    let m7 = msg(
        MavFrame::MAV_FRAME_LOCAL_OFFSET_NED,
        0x0DF8,
        [1.0, 0.0, 0.0],
        [0.0; 3],
        0.0,
    );
    assert_eq!(
        parse_setpoint(Profile::Px4, &m7, &POSE),
        Err(SetpointReject::Frame(7))
    );
    let pos7 = parse_setpoint(Profile::ArduPilot, &m7, &POSE)
        .unwrap()
        .setpoint
        .pos_ned_m
        .unwrap();
    assert!((pos7 - Vec3::new(2.0, 2.0, -3.0)).norm() < 1e-9);
    let m12 = msg(
        MavFrame::MAV_FRAME_BODY_FRD,
        0x0DF8,
        [1.0, 0.0, 0.0],
        [0.0; 3],
        0.0,
    );
    assert!(parse_setpoint(Profile::ArduPilot, &m12, &POSE).is_err());
}

#[test]
#[allow(deprecated)]
fn a_global_int_target_is_the_local_point_it_names() {
    let origin = GeoPoint {
        lat_deg: 47.0,
        lon_deg: 8.0,
        alt_m: 500.0,
    };
    let (lat, lon, _) = origin.offset(&Vec3::new(10.0, -4.0, 0.0));
    let mut g = SET_POSITION_TARGET_GLOBAL_INT_DATA {
        lat_int: (lat * 1e7).round() as i32,
        lon_int: (lon * 1e7).round() as i32,
        alt: 3.0,
        type_mask: PositionTargetTypemask::from_bits_retain(0x0DF8),
        coordinate_frame: MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
        ..Default::default()
    };
    // GIVEN home 1 m above the origin: 3 m above home is 4 m up
    let l = global_to_local(&g, &origin, Vec3::new(0.0, 0.0, -1.0)).unwrap();
    assert!(
        (l.x - 10.0).abs() < 0.02 && (l.y + 4.0).abs() < 0.02,
        "{l:?}"
    );
    assert!((l.z + 4.0).abs() < 1e-4, "{l:?}");
    assert_eq!(l.coordinate_frame, MavFrame::MAV_FRAME_LOCAL_NED);
    // AND AMSL 503 m is 3 m above the origin
    g.coordinate_frame = MavFrame::MAV_FRAME_GLOBAL_INT;
    g.alt = 503.0;
    let l = global_to_local(&g, &origin, Vec3::zeros()).unwrap();
    assert!((l.z + 3.0).abs() < 1e-4, "{l:?}");
    // AND a local frame in the global message is refused
    g.coordinate_frame = MavFrame::MAV_FRAME_LOCAL_NED;
    assert_eq!(
        global_to_local(&g, &origin, Vec3::zeros()),
        Err(SetpointReject::Frame(1))
    );
}

#[test]
fn force_nan_and_empty_are_rejected() {
    let f = msg(
        MavFrame::MAV_FRAME_LOCAL_NED,
        0x09F8 | FORCE_BIT,
        [1.0; 3],
        [0.0; 3],
        0.0,
    );
    assert_eq!(
        parse_setpoint(Profile::Px4, &f, &POSE),
        Err(SetpointReject::Force)
    );
    // ArduCopter ignores the bit and flies the position
    let p = parse_setpoint(Profile::ArduPilot, &f, &POSE).expect("ArduPilot flies it");
    assert_eq!(p.setpoint.pos_ned_m, Some(Vec3::new(1.0, 1.0, 1.0)));
    let n = msg(
        MavFrame::MAV_FRAME_LOCAL_NED,
        0x09F8,
        [f32::NAN, 0.0, -1.0],
        [0.0; 3],
        0.0,
    );
    assert_eq!(
        parse_setpoint(Profile::Px4, &n, &POSE),
        Err(SetpointReject::NonFinite)
    );
    let y = msg(
        MavFrame::MAV_FRAME_LOCAL_NED,
        0x09F8,
        [0.0, 0.0, -1.0],
        [0.0; 3],
        f32::INFINITY,
    );
    assert_eq!(
        parse_setpoint(Profile::Px4, &y, &POSE),
        Err(SetpointReject::NonFinite)
    );
    // A NaN in an *ignored* field is fine (MAVSDK sends NaN for unused fields).
    let ok = msg(
        MavFrame::MAV_FRAME_LOCAL_NED,
        0x09F8,
        [0.0, 0.0, -1.0],
        [f32::NAN; 3],
        0.0,
    );
    assert!(parse_setpoint(Profile::Px4, &ok, &POSE).is_ok());
    let e = msg(
        MavFrame::MAV_FRAME_LOCAL_NED,
        0x0FFF & !FORCE_BIT,
        [0.0; 3],
        [0.0; 3],
        0.0,
    );
    assert_eq!(
        parse_setpoint(Profile::Px4, &e, &POSE),
        Err(SetpointReject::Empty)
    );
}

#[test]
fn partial_position_holds_the_other_axes() {
    // x, y used; z ignored -> current altitude held
    let m = msg(
        MavFrame::MAV_FRAME_LOCAL_NED,
        0x0DFC,
        [5.0, 6.0, 99.0],
        [0.0; 3],
        0.0,
    );
    let p = parse_setpoint(Profile::Px4, &m, &POSE).unwrap();
    assert_eq!(p.setpoint.pos_ned_m, Some(Vec3::new(5.0, 6.0, -3.0)));
}

#[test]
fn type_mask_round_trips() {
    let sp = Setpoint {
        pos_ned_m: Some(Vec3::new(1.0, 2.0, -3.0)),
        yaw_rad: Some(0.0),
        ..Default::default()
    };
    assert_eq!(type_mask_for(&sp).bits(), 0x09F8);
}

#[test]
fn a_single_setpoint_is_enough_for_offboard() {
    // GIVEN no setpoint yet: OFFBOARD is not available
    let mut s = StreamMonitor::new();
    assert!(!s.fresh(10.0, 1.0));
    // WHEN one setpoint arrives (MAVSDK's canonical sequence)
    s.record(10.0);
    // THEN OFFBOARD may be entered at once, with no priming period
    assert!(s.fresh(10.0, 1.0));
    assert!(s.fresh(10.9, 1.0));
}

#[test]
fn a_setpoint_older_than_com_of_loss_t_is_not_enough() {
    let mut s = StreamMonitor::new();
    s.record(10.0);
    // COM_OF_LOSS_T = 1 s: at exactly 1 s PX4's `now < t + T` is false
    assert!(!s.fresh(11.0, 1.0));
    assert!(!s.fresh(12.5, 1.0));
    // AND a longer COM_OF_LOSS_T (set over the parameter protocol) keeps it fresh
    assert!(s.fresh(12.5, 3.0));
    // AND the loss failsafe is unchanged: lost after more than the timeout
    assert!(!s.lost(10.9, 1.0));
    assert!(s.lost(11.1, 1.0));
}
