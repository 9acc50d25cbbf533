//! The PX4 profile's protocol over loopback UDP, flown by the stand-in vehicle.

use std::time::Duration;

use mav::{MavCmd, MavMessage, MavResult};
use mavlink::dialects::ardupilotmega as mav;
use qavoid_sitl::autopilot::codec::{Encoder, Framer};
use qavoid_sitl::autopilot::Profile;
use tokio::time::Instant;

use crate::support::Client;

use super::point::*;

#[tokio::test]
async fn px4_heartbeat_encoding_and_ids() {
    // GIVEN a px4 server
    let (srv, mut c) = point_server(Profile::Px4, None, |_| {}).await;
    // WHEN the first HEARTBEAT arrives
    let h = c.heartbeat().await;
    // THEN it is a PX4 quadrotor in Hold, disarmed, from sysid 1 compid 1, MAVLink 2
    assert_eq!(h.autopilot, mav::MavAutopilot::MAV_AUTOPILOT_PX4);
    assert_eq!(h.mavtype, mav::MavType::MAV_TYPE_QUADROTOR);
    assert_eq!(h.custom_mode, 0x0304_0000);
    // custom mode + auto + guided + stabilize, as the real PX4 in Hold
    assert_eq!(h.base_mode.bits(), 1 | 4 | 8 | 16);
    assert_eq!(h.system_status, mav::MavState::MAV_STATE_STANDBY);
    let hb = c.seen.iter().find(|p| p.msg_id == 0).unwrap();
    assert_eq!((hb.system_id, hb.component_id), (1, 1));
    assert_eq!(hb.packet[0], 0xFD, "MAVLink 2");
    srv.stop().await;
}

#[tokio::test]
async fn px4_streams_every_default_message_at_its_simulated_rate() {
    let (srv, mut c) = point_server(Profile::Px4, None, |cfg| cfg.speedup = 10.0).await;
    // GIVEN 2 s of simulated time
    let t0 = c.position().await.time_boot_ms;
    let mut n_local = 0;
    c.until(
        "2 s of simulated time",
        Duration::from_secs(3),
        |m| match m {
            MavMessage::LOCAL_POSITION_NED(p) => {
                n_local += 1;
                (p.time_boot_ms >= t0 + 2000).then_some(())
            }
            _ => None,
        },
    )
    .await;
    // THEN LOCAL_POSITION_NED came at ~30 Hz of simulated time (the real PX4's offboard link)
    assert!((57..=64).contains(&n_local), "{n_local}");
    // AND every default stream was seen
    for id in [0u32, 1, 245, 32, 30, 31, 33, 24, 141, 330] {
        assert!(
            c.seen.iter().any(|p| p.msg_id == id),
            "message {id} never arrived"
        );
    }
    // AND SYS_STATUS marks GPS and PREARM present, GPS healthy once the estimator is ready
    let s = c
        .until("SYS_STATUS", Duration::from_secs(2), |m| match m {
            MavMessage::SYS_STATUS(s) => Some(s.clone()),
            _ => None,
        })
        .await;
    assert_ne!(s.onboard_control_sensors_present.bits() & 32, 0);
    assert_ne!(s.onboard_control_sensors_health.bits() & 32, 0);
    assert_ne!(s.onboard_control_sensors_health.bits() & 0x1000_0000, 0);
    let stats = srv.stop().await;
    assert!(
        stats.packets_sent > 100 && stats.bad_packets == 0,
        "{stats:?}"
    );
}

#[tokio::test]
async fn every_command_is_acked_unsupported_ones_too() {
    let (srv, mut c) = point_server(Profile::Px4, None, |_| {}).await;
    c.heartbeat().await;
    // GIVEN a command PX4 dropped
    assert_eq!(
        c.command(MavCmd::MAV_CMD_NAV_GUIDED_ENABLE, p(1.0, 0.0, 0.0))
            .await,
        MavResult::MAV_RESULT_UNSUPPORTED
    );
    // AND a command number our dialect does not even know (31999): patched COMMAND_LONG
    let mut buf = Vec::new();
    let mut enc = Encoder::new();
    enc.encode(
        &MavMessage::COMMAND_LONG(mav::COMMAND_LONG_DATA {
            command: MavCmd::MAV_CMD_NAV_WAYPOINT,
            param1: 1.0,
            target_system: 1,
            target_component: 1,
            ..Default::default()
        }),
        &mut buf,
    );
    let payload_at = 10;
    let cmd = 31999u16.to_le_bytes();
    buf[payload_at + 28] = cmd[0];
    buf[payload_at + 29] = cmd[1];
    let n = buf.len();
    let crc = mavlink::calculate_crc(
        &buf[1..n - 2],
        <MavMessage as mavlink::Message>::extra_crc(76),
    );
    buf[n - 2..].copy_from_slice(&crc.to_le_bytes());
    c.send_raw(&buf).await;
    // THEN a COMMAND_ACK (77) comes back for command 31999 with result UNSUPPORTED (3)
    let (cmd, result) = c
        .until_packet("raw ACK for 31999", Duration::from_millis(500), |p| {
            (p.msg_id == 77 && p.message.is_none()).then(|| {
                (
                    u16::from_le_bytes([p.payload[0], p.payload[1]]),
                    p.payload[2],
                )
            })
        })
        .await;
    assert_eq!((cmd, result), (31999, 3));
    srv.stop().await;
}

#[tokio::test]
async fn arming_denied_until_armable_and_disarm_in_air_needs_force() {
    // GIVEN a px4 whose estimator takes 3 s of simulated time (real time)
    let (srv, mut c) = point_server(Profile::Px4, None, |cfg| {
        cfg.speedup = 1.0;
        cfg.behaviour.ekf_ready_s = 3.0;
    })
    .await;
    c.heartbeat().await;
    // WHEN arming at once: DENIED with a STATUSTEXT
    assert_eq!(
        c.command(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, p(1.0, 0.0, 0.0))
            .await,
        MavResult::MAV_RESULT_DENIED
    );
    c.wait_text("Arming denied", Duration::from_secs(1)).await;
    srv.stop().await;

    // GIVEN a flying px4
    let (srv, mut c) = point_server(Profile::Px4, None, |_| {}).await;
    takeoff_px4(&mut c).await;
    // WHEN disarming in the air: DENIED; with 21196: ACCEPTED and it falls
    assert_eq!(
        c.command(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, p(0.0, 0.0, 0.0))
            .await,
        MavResult::MAV_RESULT_DENIED
    );
    assert_eq!(
        c.command(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, p(0.0, 21196.0, 0.0))
            .await,
        MavResult::MAV_RESULT_ACCEPTED
    );
    let h = c.heartbeat().await;
    assert_eq!(h.base_mode.bits() & 128, 0);
    c.until("fall to the ground", Duration::from_secs(3), |m| match m {
        MavMessage::LOCAL_POSITION_NED(p) if p.z > -0.05 => Some(()),
        _ => None,
    })
    .await;
    srv.stop().await;
}

#[tokio::test]
async fn takeoff_nan_uses_mis_takeoff_alt_set_by_param() {
    let (srv, mut c) = point_server(Profile::Px4, None, |_| {}).await;
    c.heartbeat().await;
    // GIVEN MIS_TAKEOFF_ALT set to 4 m over the parameter protocol
    let mut id = [0u8; 16];
    id[..15].copy_from_slice(b"MIS_TAKEOFF_ALT");
    c.send(&MavMessage::PARAM_SET(mav::PARAM_SET_DATA {
        param_value: 4.0,
        target_system: 1,
        target_component: 1,
        param_id: id.into(),
        param_type: mav::MavParamType::MAV_PARAM_TYPE_REAL32,
    }))
    .await;
    let v = c
        .until("PARAM_VALUE", Duration::from_millis(500), |m| match m {
            MavMessage::PARAM_VALUE(v)
                if v.param_id
                    .to_str()
                    .unwrap_or("")
                    .starts_with("MIS_TAKEOFF_ALT") =>
            {
                Some(v.param_value)
            }
            _ => None,
        })
        .await;
    assert_eq!(v, 4.0);
    // AND read back (persisted for the session)
    c.send(&MavMessage::PARAM_REQUEST_READ(
        mav::PARAM_REQUEST_READ_DATA {
            param_index: -1,
            target_system: 1,
            target_component: 1,
            param_id: id.into(),
        },
    ))
    .await;
    let v = c
        .until(
            "PARAM_VALUE read",
            Duration::from_millis(500),
            |m| match m {
                MavMessage::PARAM_VALUE(v)
                    if v.param_id
                        .to_str()
                        .unwrap_or("")
                        .starts_with("MIS_TAKEOFF_ALT") =>
                {
                    Some(v.clone())
                }
                _ => None,
            },
        )
        .await;
    assert_eq!(v.param_value, 4.0);
    assert!(v.param_count >= 10);
    wait_armable(&mut c).await;
    // WHEN armed and NAV_TAKEOFF comes with NaN altitude (MAVSDK)
    assert_eq!(
        c.command(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, p(1.0, 0.0, 0.0))
            .await,
        MavResult::MAV_RESULT_ACCEPTED
    );
    assert_eq!(
        c.command(MavCmd::MAV_CMD_NAV_TAKEOFF, NAN7).await,
        MavResult::MAV_RESULT_ACCEPTED
    );
    let h = c.heartbeat().await;
    assert_eq!(h.custom_mode, 0x0204_0000, "AUTO.TAKEOFF");
    assert_eq!(h.base_mode.bits(), 128 | 1 | 4 | 8 | 16);
    assert_eq!(h.system_status, mav::MavState::MAV_STATE_ACTIVE);
    // THEN it climbs to 4 m and switches to Hold
    c.until("4 m", Duration::from_secs(5), |m| match m {
        MavMessage::LOCAL_POSITION_NED(p) if (p.z + 4.0).abs() < 0.1 => Some(()),
        _ => None,
    })
    .await;
    c.until("Hold after take-off", Duration::from_secs(3), |m| match m {
        MavMessage::HEARTBEAT(h) if h.custom_mode == 0x0304_0000 => Some(()),
        _ => None,
    })
    .await;
    srv.stop().await;
}

#[tokio::test]
async fn offboard_needs_a_fresh_setpoint_flies_and_falls_back_on_loss() {
    let (srv, mut c) = point_server(Profile::Px4, None, |_| {}).await;
    takeoff_px4(&mut c).await;
    // GIVEN no setpoint yet: OFFBOARD is DENIED (PX4 offboardCheck.cpp)
    assert_eq!(
        c.command(MavCmd::MAV_CMD_DO_SET_MODE, p(1.0, 6.0, 0.0))
            .await,
        MavResult::MAV_RESULT_DENIED
    );
    // AND one setpoint older than COM_OF_LOSS_T (1 s wall) is not enough either
    c.send(&Client::setpoint(
        5.0,
        2.0,
        -3.0,
        mav::MavFrame::MAV_FRAME_LOCAL_NED,
        0x09F8,
    ))
    .await;
    tokio::time::sleep(Duration::from_millis(1200)).await;
    assert_eq!(
        c.command(MavCmd::MAV_CMD_DO_SET_MODE, p(129.0, 6.0, 0.0))
            .await,
        MavResult::MAV_RESULT_DENIED
    );
    // WHEN a single fresh setpoint arrives (MAVSDK's canonical sequence, no priming)
    c.send(&Client::setpoint(
        5.0,
        2.0,
        -3.0,
        mav::MavFrame::MAV_FRAME_LOCAL_NED,
        0x09F8,
    ))
    .await;
    // THEN OFFBOARD is ACCEPTED at once and the heartbeat says so
    assert_eq!(
        c.command(MavCmd::MAV_CMD_DO_SET_MODE, p(129.0, 6.0, 0.0))
            .await,
        MavResult::MAV_RESULT_ACCEPTED
    );
    c.until("OFFBOARD heartbeat", Duration::from_secs(1), |m| match m {
        MavMessage::HEARTBEAT(h) if h.custom_mode == 0x0006_0000 => Some(()),
        _ => None,
    })
    .await;
    // AND it flies to the setpoint while the stream goes on
    c.stream(5.0, 2.0, -3.0, 1.0).await;
    c.until(
        "converge on (5, 2, -3)",
        Duration::from_secs(2),
        |m| match m {
            MavMessage::LOCAL_POSITION_NED(p)
                if (p.x - 5.0).abs() < 0.1
                    && (p.y - 2.0).abs() < 0.1
                    && (p.z + 3.0).abs() < 0.1 =>
            {
                Some(())
            }
            _ => None,
        },
    )
    .await;
    // WHEN the stream stops for more than COM_OF_LOSS_T (1 s wall)
    // THEN a failsafe STATUSTEXT and Return (COM_OBL_RC_ACT = 0 asks for Position, which needs
    // RC: without one PX4 falls back to AUTO.RTL, as its SITL does)
    c.wait_text("offboard signal lost", Duration::from_secs(3))
        .await;
    c.until("AUTO.RTL heartbeat", Duration::from_secs(2), |m| match m {
        MavMessage::HEARTBEAT(h) if h.custom_mode == 0x0504_0000 => Some(h.system_status),
        _ => None,
    })
    .await;
    let stats = srv.stop().await;
    assert_eq!(stats.failsafes, 1);
    // the stale one, the fresh one, then 1 s at 20 Hz
    assert_eq!(stats.setpoints_accepted, 2 + 20);
}

#[tokio::test]
#[allow(deprecated)]
async fn px4_drops_frames_it_does_not_honour_and_force_setpoints() {
    let (srv, mut c) = point_server(Profile::Px4, None, |_| {}).await;
    c.heartbeat().await;
    c.send(&Client::setpoint(
        1.0,
        0.0,
        -2.0,
        mav::MavFrame::MAV_FRAME_LOCAL_OFFSET_NED,
        0x09F8,
    ))
    .await;
    c.wait_text("Setpoint rejected: frame 7", Duration::from_secs(1))
        .await;
    // (rejection notices are rate-limited to one per wall second)
    tokio::time::sleep(Duration::from_millis(1050)).await;
    c.send(&Client::setpoint(
        1.0,
        0.0,
        -2.0,
        mav::MavFrame::MAV_FRAME_LOCAL_NED,
        0x09F8 | 0x200,
    ))
    .await;
    c.wait_text("force", Duration::from_secs(1)).await;
    let stats = srv.stop().await;
    assert_eq!(stats.setpoints_rejected, 2);
    assert_eq!(stats.setpoints_accepted, 0);
}

#[tokio::test]
async fn set_message_interval_and_request_message() {
    let (srv, mut c) = point_server(Profile::Px4, None, |cfg| cfg.speedup = 10.0).await;
    c.heartbeat().await;
    // GIVEN LOCAL_POSITION_NED slowed to 5 Hz
    assert_eq!(
        c.command(
            MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
            p(32.0, 200_000.0, 0.0)
        )
        .await,
        MavResult::MAV_RESULT_ACCEPTED
    );
    let t0 = c.position().await.time_boot_ms;
    let mut n = 0;
    c.until("2 s simulated", Duration::from_secs(3), |m| match m {
        MavMessage::LOCAL_POSITION_NED(p) => {
            n += 1;
            (p.time_boot_ms >= t0 + 2000).then_some(())
        }
        _ => None,
    })
    .await;
    assert!((9..=11).contains(&n), "{n}");
    // AND a message we do not stream: FAILED, as the real PX4 answers
    assert_eq!(
        c.command(MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL, p(9999.0, 1e5, 0.0))
            .await,
        MavResult::MAV_RESULT_FAILED
    );
    // WHEN HOME_POSITION and AUTOPILOT_VERSION are requested
    assert_eq!(
        c.command(MavCmd::MAV_CMD_REQUEST_MESSAGE, p(242.0, 0.0, 0.0))
            .await,
        MavResult::MAV_RESULT_ACCEPTED
    );
    let home = c
        .until("HOME_POSITION", Duration::from_millis(500), |m| match m {
            MavMessage::HOME_POSITION(h) => Some(h.clone()),
            _ => None,
        })
        .await;
    assert_eq!(home.latitude, 473_977_420);
    assert_eq!(home.altitude, 488_000);
    assert_eq!(
        c.command(MavCmd::MAV_CMD_REQUEST_MESSAGE, p(148.0, 0.0, 0.0))
            .await,
        MavResult::MAV_RESULT_ACCEPTED
    );
    let v = c
        .until(
            "AUTOPILOT_VERSION",
            Duration::from_millis(500),
            |m| match m {
                MavMessage::AUTOPILOT_VERSION(v) => Some(v.clone()),
                _ => None,
            },
        )
        .await;
    assert_ne!(v.capabilities.bits() & 8192, 0, "MAVLINK2");
    assert_ne!(v.capabilities.bits() & 16, 0, "PARAM_ENCODE_BYTEWISE");
    srv.stop().await;
}

#[tokio::test]
async fn obstacle_on_the_left_appears_in_the_clockwise_270_sectors() {
    // GIVEN a cylinder of radius 0.5 m, 3.5 m to the left of a vehicle facing north (i.e. west)
    let (srv, mut c) = point_server(Profile::Px4, Some((0.0, -3.5, 0.5)), |_| {}).await;
    let od = c
        .until("OBSTACLE_DISTANCE", Duration::from_secs(2), |m| match m {
            MavMessage::OBSTACLE_DISTANCE(o) => Some(o.clone()),
            _ => None,
        })
        .await;
    // THEN the nearest return, 3.0 m, is in sectors 53/54 (clockwise 265-275°)
    let (imin, dmin) = od
        .distances
        .iter()
        .enumerate()
        .min_by_key(|(_, d)| **d)
        .unwrap();
    assert!((53..=54).contains(&imin), "nearest in sector {imin}");
    assert_eq!(*dmin, 300);
    // AND the right side is free
    assert_eq!(od.distances[18], od.max_distance + 1);
    assert_eq!(od.frame, mav::MavFrame::MAV_FRAME_BODY_FRD);
    assert_eq!(
        (
            od.increment_f,
            od.angle_offset,
            od.min_distance,
            od.max_distance
        ),
        (5.0, 2.5, 10, 800)
    );
    srv.stop().await;
}

#[tokio::test]
async fn collision_crashes_disarms_and_says_so() {
    // GIVEN a cylinder 3 m north
    let (srv, mut c) = point_server(Profile::Px4, Some((3.0, 0.0, 0.5)), |_| {}).await;
    takeoff_px4(&mut c).await;
    c.stream(6.0, 0.0, -2.5, 1.1).await;
    assert_eq!(
        c.command(MavCmd::MAV_CMD_DO_SET_MODE, p(1.0, 6.0, 0.0))
            .await,
        MavResult::MAV_RESULT_ACCEPTED
    );
    // WHEN it flies into the obstacle
    c.stream(6.0, 0.0, -2.5, 0.5).await;
    // THEN a crash STATUSTEXT, disarmed, CRITICAL, counted
    c.wait_text("Collision", Duration::from_secs(3)).await;
    let h = c.heartbeat().await;
    assert_eq!(h.base_mode.bits() & 128, 0);
    assert_eq!(h.system_status, mav::MavState::MAV_STATE_CRITICAL);
    assert_eq!(
        c.command(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, p(1.0, 0.0, 0.0))
            .await,
        MavResult::MAV_RESULT_DENIED
    );
    let stats = srv.stop().await;
    assert_eq!(stats.collisions, 1);
}

#[tokio::test]
async fn speedup_runs_simulated_time_faster() {
    // GIVEN a 20x server (what it reaches is a benchmark figure; here: it runs faster at all)
    let (srv, mut c) = point_server(Profile::Px4, None, |cfg| cfg.speedup = 20.0).await;
    let t0 = c.position().await.time_boot_ms;
    let wall0 = Instant::now();
    tokio::time::sleep(Duration::from_millis(500)).await;
    c.drain();
    let t1 = c.position().await.time_boot_ms;
    let wall_ms = wall0.elapsed().as_millis() as u32;
    let stats = srv.stop().await;
    // THEN simulated time ran well ahead of the wall clock
    assert!(
        t1 - t0 > 2 * wall_ms,
        "{} ms simulated in {wall_ms} ms",
        t1 - t0
    );
    assert!(stats.achieved_speedup > 2.0, "{stats:?}");
}

#[tokio::test]
async fn tlog_holds_every_packet_readable_back() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("run.tlog");
    let p2 = path.clone();
    let (srv, mut c) = point_server(Profile::Px4, None, move |cfg| cfg.tlog = Some(p2)).await;
    c.heartbeat().await;
    c.command(MavCmd::MAV_CMD_REQUEST_MESSAGE, p(148.0, 0.0, 0.0))
        .await;
    tokio::time::sleep(Duration::from_millis(300)).await;
    let stats = srv.stop().await;
    let mut framer = Framer::new();
    let mut n = 0u64;
    let mut last_ts = 0;
    for r in qavoid_sitl::contract::tlog::TlogReader::open(&path).unwrap() {
        let r = r.unwrap();
        assert!(r.timestamp_us >= last_ts, "timestamps in order");
        last_ts = r.timestamp_us;
        framer.push(&r.packet);
        let pk = framer
            .next_packet()
            .expect("each record is one valid packet");
        assert!(pk.message.is_some());
        n += 1;
    }
    assert_eq!(framer.bad_packets, 0);
    assert_eq!(n, stats.tlog_records);
    assert!(n > 20);
}
