//! The telemetry builders without a socket: each message from a hand-made snapshot.

use super::*;
use crate::contract::geometry::Quat;
use crate::contract::scan::Beam;
use mav::MavProtocolCapability as C;
use mavlink::Message;

fn snapshot() -> Snapshot {
    Snapshot {
        profile: Profile::Px4,
        home_geo: GeoPoint {
            lat_deg: 47.0,
            lon_deg: 8.0,
            alt_m: 500.0,
        },
        time_s: 12.5,
        estimate: Estimate {
            pos_ned_m: Vec3::new(10.0, 5.0, -3.0),
            vel_ned_mps: Vec3::new(1.0, 2.0, -0.5),
            // Heading east (90° clockwise from north).
            att: Quat::from_euler_angles(0.0, 0.0, std::f64::consts::FRAC_PI_2),
            rate_frd_radps: Vec3::new(0.1, 0.2, 0.3),
        },
        home_ned_m: Vec3::zeros(),
        heartbeat: (
            7,
            MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
            MavState::MAV_STATE_STANDBY,
        ),
        ekf_ready: true,
        prearm_ok: true,
        landed_state: MavLandedState::MAV_LANDED_STATE_IN_AIR,
        target: Setpoint::default(),
        mission: MissionStatus {
            seq: 1,
            total: 3,
            state: mav::MissionState::MISSION_STATE_ACTIVE,
            ids: [7, 0, 0],
        },
        unix_time_us: 1_700_000_000_000_000,
        armed: true,
    }
}

fn no_scan<'s>() -> &'s Scan {
    panic!("a non-scan stream cast a scan")
}

fn one(s: Stream, snap: &Snapshot) -> MavMessage {
    let mut ms = stream(s, snap, no_scan);
    assert_eq!(ms.len(), 1, "{s:?}");
    ms.remove(0)
}

#[test]
fn heartbeat_names_the_profiles_autopilot_and_carries_the_logics_mode() {
    for (p, want) in [
        (Profile::Px4, mav::MavAutopilot::MAV_AUTOPILOT_PX4),
        (
            Profile::ArduPilot,
            mav::MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
        ),
    ] {
        let snap = Snapshot {
            profile: p,
            ..snapshot()
        };
        let MavMessage::HEARTBEAT(h) = one(Stream::Heartbeat, &snap) else {
            panic!("not a heartbeat");
        };
        assert_eq!(h.autopilot, want);
        assert_eq!(h.mavtype, mav::MavType::MAV_TYPE_QUADROTOR);
        assert_eq!(h.custom_mode, 7);
        assert_eq!(h.system_status, MavState::MAV_STATE_STANDBY);
        assert_eq!(h.mavlink_version, 3);
    }
}

#[test]
#[allow(deprecated)] // PARAM_FLOAT: deprecated in the spec, advertised by ArduCopter.
fn autopilot_version_advertises_each_profiles_parameter_encoding() {
    let MavMessage::AUTOPILOT_VERSION(px4) = autopilot_version(Profile::Px4, 0) else {
        panic!("not AUTOPILOT_VERSION");
    };
    let MavMessage::AUTOPILOT_VERSION(apm) = autopilot_version(Profile::ArduPilot, 3) else {
        panic!("not AUTOPILOT_VERSION");
    };
    assert!(px4
        .capabilities
        .contains(C::MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE));
    assert!(!px4
        .capabilities
        .contains(C::MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST));
    // ArduCopter advertises PARAM_FLOAT and no encoding bit (GCS_MAVLink_Copter.cpp)
    assert!(!apm
        .capabilities
        .contains(C::MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST));
    assert!(apm
        .capabilities
        .contains(C::MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT));
    for v in [&px4, &apm] {
        assert!(v.capabilities.contains(C::MAV_PROTOCOL_CAPABILITY_MAVLINK2));
        // MAVSDK's mission plugin uploads only to an autopilot that says MISSION_INT
        assert!(v
            .capabilities
            .contains(C::MAV_PROTOCOL_CAPABILITY_MISSION_INT));
        assert!(v
            .capabilities
            .contains(C::MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED));
    }
    assert_eq!(px4.flight_sw_version, 0x010F_00FF);
    assert_eq!(apm.flight_sw_version, 0x0405_00FF);
    // One uid per instance: two SITLs on one machine are told apart.
    assert_eq!(apm.uid - px4.uid, 3);
}

#[test]
fn positions_report_the_estimate_in_each_messages_units() {
    let snap = snapshot();
    let MavMessage::GLOBAL_POSITION_INT(g) = one(Stream::GlobalPositionInt, &snap) else {
        panic!("not GLOBAL_POSITION_INT");
    };
    assert_eq!(g.time_boot_ms, 12_500);
    // 3 m above home (NED z -3), millimetres; AMSL adds the origin's 500 m.
    assert_eq!(g.relative_alt, 3_000);
    assert_eq!(g.alt, 503_000);
    // North and east of the origin: larger latitude and longitude.
    assert!(g.lat > 470_000_000 && g.lon > 80_000_000, "{g:?}");
    // cm/s, heading east = 90.00°.
    assert_eq!((g.vx, g.vy, g.vz), (100, 200, -50));
    assert_eq!(g.hdg, 9_000);
    let MavMessage::LOCAL_POSITION_NED(l) = one(Stream::LocalPositionNed, &snap) else {
        panic!("not LOCAL_POSITION_NED");
    };
    assert_eq!((l.x, l.y, l.z), (10.0, 5.0, -3.0));
    let MavMessage::ATTITUDE(a) = one(Stream::Attitude, &snap) else {
        panic!("not ATTITUDE");
    };
    assert!((a.yaw - std::f32::consts::FRAC_PI_2).abs() < 1e-6);
    assert_eq!(a.yawspeed, 0.3);
    let MavMessage::ALTITUDE(alt) = one(Stream::Altitude, &snap) else {
        panic!("not ALTITUDE");
    };
    assert_eq!((alt.altitude_relative, alt.bottom_clearance), (3.0, 3.0));
}

#[test]
fn gps_fix_ekf_flags_and_prearm_health_follow_the_logic() {
    for ready in [false, true] {
        let snap = Snapshot {
            ekf_ready: ready,
            prearm_ok: ready,
            ..snapshot()
        };
        let MavMessage::GPS_RAW_INT(g) = one(Stream::GpsRawInt, &snap) else {
            panic!("not GPS_RAW_INT");
        };
        let fix = if ready {
            mav::GpsFixType::GPS_FIX_TYPE_3D_FIX
        } else {
            mav::GpsFixType::GPS_FIX_TYPE_NO_FIX
        };
        assert_eq!(g.fix_type, fix);
        assert_eq!(g.satellites_visible, if ready { 12 } else { 3 });
        let MavMessage::SYS_STATUS(s) = one(Stream::SysStatus, &snap) else {
            panic!("not SYS_STATUS");
        };
        use mav::MavSysStatusSensor as S;
        assert!(s
            .onboard_control_sensors_present
            .contains(S::MAV_SYS_STATUS_SENSOR_GPS));
        assert_eq!(
            s.onboard_control_sensors_health
                .contains(S::MAV_SYS_STATUS_SENSOR_GPS),
            ready
        );
        assert_eq!(
            s.onboard_control_sensors_health
                .contains(S::MAV_SYS_STATUS_PREARM_CHECK),
            ready
        );
        let MavMessage::EKF_STATUS_REPORT(e) = one(Stream::EkfStatusReport, &snap) else {
            panic!("not EKF_STATUS_REPORT");
        };
        assert_eq!(
            e.flags.contains(mav::EkfStatusFlags::EKF_POS_HORIZ_ABS),
            ready
        );
        assert_eq!(
            e.flags.contains(mav::EkfStatusFlags::EKF_CONST_POS_MODE),
            !ready
        );
    }
    // Standing still: no course over ground.
    let still = Snapshot {
        estimate: Estimate {
            vel_ned_mps: Vec3::zeros(),
            ..snapshot().estimate
        },
        ..snapshot()
    };
    let MavMessage::GPS_RAW_INT(g) = one(Stream::GpsRawInt, &still) else {
        panic!("not GPS_RAW_INT");
    };
    assert_eq!((g.cog, g.vel), (u16::MAX, 0));
}

#[test]
fn position_target_reports_unset_fields_as_nan_with_their_type_mask() {
    let target = Setpoint {
        pos_ned_m: Some(Vec3::new(1.0, 2.0, -3.0)),
        yaw_rad: Some(0.5),
        ..Setpoint::default()
    };
    let snap = Snapshot {
        target,
        ..snapshot()
    };
    let MavMessage::POSITION_TARGET_LOCAL_NED(t) = one(Stream::PositionTargetLocalNed, &snap)
    else {
        panic!("not POSITION_TARGET_LOCAL_NED");
    };
    assert_eq!((t.x, t.y, t.z, t.yaw), (1.0, 2.0, -3.0, 0.5));
    assert!(t.vx.is_nan() && t.afz.is_nan() && t.yaw_rate.is_nan());
    assert_eq!(t.type_mask, type_mask_for(&target));
    assert_eq!(t.coordinate_frame, mav::MavFrame::MAV_FRAME_LOCAL_NED);
}

#[test]
fn home_position_is_the_home_point_local_and_geodetic() {
    let home = GeoPoint {
        lat_deg: 47.0,
        lon_deg: 8.0,
        alt_m: 500.0,
    };
    let MavMessage::HOME_POSITION(h) = home_position(&home, &Vec3::new(0.0, 0.0, -2.0), 1.5) else {
        panic!("not HOME_POSITION");
    };
    assert_eq!((h.x, h.y, h.z), (0.0, 0.0, -2.0));
    assert_eq!((h.latitude, h.longitude), (470_000_000, 80_000_000));
    assert_eq!(h.altitude, 502_000);
    assert_eq!(h.time_usec, 1_500_000);
    // The stream sends the same message.
    let snap = Snapshot {
        home_geo: home,
        home_ned_m: Vec3::new(0.0, 0.0, -2.0),
        time_s: 1.5,
        ..snapshot()
    };
    // (Compared as text: the approach fields are NaN, and NaN != NaN.)
    assert_eq!(
        format!("{:?}", one(Stream::HomePosition, &snap)),
        format!(
            "{:?}",
            home_position(&home, &Vec3::new(0.0, 0.0, -2.0), 1.5)
        )
    );
}

#[test]
fn only_the_scan_streams_cast_a_scan() {
    let scan = Scan {
        beams: (0..360)
            .map(|i| Beam {
                angle_deg: crate::contract::geometry::wrap_180(i as f64),
                range_m: if i == 90 { Some(2.0) } else { None },
            })
            .collect(),
        max_range_m: 8.0,
    };
    let snap = snapshot();
    for s in Stream::ALL {
        let mut casts = 0;
        let ms = stream(s, &snap, || {
            casts += 1;
            &scan
        });
        let is_scan = matches!(s, Stream::ObstacleDistance | Stream::DistanceSensor);
        assert_eq!(casts, usize::from(is_scan), "{s:?}");
        assert!(!ms.is_empty(), "{s:?}");
        assert_eq!(
            ms[0].message_id(),
            s.msg_id(),
            "{s:?} sends its own message"
        );
    }
}

#[test]
fn param_value_names_the_parameter_and_the_table() {
    let params = Params::defaults(Profile::Px4);
    let MavMessage::PARAM_VALUE(v) = param_value(&params, 1) else {
        panic!("not PARAM_VALUE");
    };
    let p = params.by_index(1).expect("two parameters at least");
    assert_eq!(v.param_index, 1);
    assert_eq!(v.param_count as usize, params.len());
    assert_eq!(&v.param_id[..p.name.len()], p.name.as_bytes());
    assert_eq!(v.param_value, params.encode(p));
}

#[test]
fn a_timesync_request_carries_our_time_and_asks_everyone() {
    let MavMessage::TIMESYNC(t) = timesync_request(12.5) else {
        panic!("not TIMESYNC");
    };
    // tc1 = 0 is what makes it a request (the peer answers with its own clock in tc1)
    assert_eq!((t.tc1, t.ts1), (0, 12_500_000_000));
    assert_eq!((t.target_system, t.target_component), (0, 0));
}
