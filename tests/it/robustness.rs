//! Bad input never panics (issue 6), companion side: random bytes, truncated and garbled
//! frames and CRC-valid frames with absurd fields into the companion's UDP receive path over
//! loopback; afterwards it still accepts a good autopilot HEARTBEAT and OBSTACLE_DISTANCE.
//! (The OBSTACLE_DISTANCE converter's own property tests live in `src/flight/link/lidar.rs`.)

use std::time::Duration;

use mavlink::dialects::ardupilotmega::{
    self as mav, MavAutopilot, MavMessage, MavModeFlag, MavState, MavType,
};
use mavlink::{MAVLinkV2MessageRaw, MavHeader};
use qavoid::flight::link::address::Address;
use qavoid::flight::link::connection::Link;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use tokio::net::UdpSocket;
use tokio::time::{timeout, Instant};

use qavoid::offline::fixtures::sitl_obstacle_distance;
use qavoid_sitl::fixtures::bad_datagram;

fn frame(seq: u8, msg: &MavMessage) -> Vec<u8> {
    let mut raw = MAVLinkV2MessageRaw::new();
    raw.serialize_message(
        MavHeader {
            system_id: 1,
            component_id: 1,
            sequence: seq,
        },
        msg,
    );
    raw.raw_bytes().to_vec()
}

fn heartbeat() -> MavMessage {
    MavMessage::HEARTBEAT(mav::HEARTBEAT_DATA {
        custom_mode: 0,
        mavtype: MavType::MAV_TYPE_QUADROTOR,
        autopilot: MavAutopilot::MAV_AUTOPILOT_PX4,
        base_mode: MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
        system_status: MavState::MAV_STATE_STANDBY,
        mavlink_version: 3,
    })
}

/// Our SITL's OBSTACLE_DISTANCE layout with one return 2 m dead ahead.
fn good_obstacle_distance(time_usec: u64) -> MavMessage {
    let mut distances = [801u16; 72];
    distances[0] = 200;
    MavMessage::OBSTACLE_DISTANCE(sitl_obstacle_distance(time_usec, distances))
}

/// CRC-valid frames whose fields are garbage: the converter and telemetry must refuse them.
fn absurd_frames() -> Vec<Vec<u8>> {
    let MavMessage::OBSTACLE_DISTANCE(od) = good_obstacle_distance(1) else {
        unreachable!("built as OBSTACLE_DISTANCE just above")
    };
    let mut no_inc = od.clone();
    no_inc.increment = 0;
    no_inc.increment_f = 0.0;
    let mut nan_inc = od.clone();
    nan_inc.increment_f = f32::NAN;
    let mut huge_offset = od.clone();
    huge_offset.angle_offset = 1e30;
    let mut min_gt_max = od.clone();
    min_gt_max.min_distance = 900;
    let nan_pos = MavMessage::LOCAL_POSITION_NED(mav::LOCAL_POSITION_NED_DATA {
        x: f32::NAN,
        y: f32::INFINITY,
        z: 1e30,
        ..Default::default()
    });
    let nan_yaw = MavMessage::ATTITUDE(mav::ATTITUDE_DATA {
        yaw: f32::NAN,
        ..Default::default()
    });
    [no_inc, nan_inc, huge_offset, min_gt_max]
        .into_iter()
        .map(MavMessage::OBSTACLE_DISTANCE)
        .chain([nan_pos, nan_yaw])
        .map(|m| frame(0, &m))
        .collect()
}

#[tokio::test]
async fn random_and_garbled_datagrams_never_stop_the_companion_from_accepting_a_good_scan() {
    // GIVEN a companion link sending to a socket we own (our stand-in autopilot)
    let ap = UdpSocket::bind("127.0.0.1:0").await.unwrap();
    let addr: Address = format!("udpout:{}", ap.local_addr().unwrap())
        .parse()
        .unwrap();
    let link = Link::open(&addr, 1, None, None).await.unwrap();
    let hb_task = link.start_heartbeat();
    let mut buf = vec![0u8; 65_536];
    let (_, companion) = timeout(Duration::from_secs(3), ap.recv_from(&mut buf))
        .await
        .expect("the companion's first HEARTBEAT")
        .unwrap();
    // and the autopilot identified (the companion ignores lidar from an unidentified one)
    ap.send_to(&frame(0, &heartbeat()), companion)
        .await
        .unwrap();
    // WHEN 400 bad datagrams arrive (seeded), and an empty and a maximal one
    let real = vec![
        frame(0, &heartbeat()),
        frame(1, &good_obstacle_distance(10)),
        frame(
            2,
            &MavMessage::LOCAL_POSITION_NED(mav::LOCAL_POSITION_NED_DATA {
                x: 1.0,
                z: -2.0,
                ..Default::default()
            }),
        ),
    ];
    let absurd = absurd_frames();
    let mut rng = ChaCha8Rng::seed_from_u64(6);
    for k in 0..400 {
        let d = bad_datagram(&mut rng, &real, &absurd);
        ap.send_to(&d, companion).await.unwrap();
        if k % 50 == 0 {
            tokio::time::sleep(Duration::from_millis(5)).await;
        }
    }
    ap.send_to(&[], companion).await.unwrap();
    ap.send_to(&vec![0xFD; 65_000], companion).await.unwrap();
    tokio::time::sleep(Duration::from_millis(100)).await;
    // THEN nothing absurd made it into the telemetry
    {
        let t = link.shared.telemetry();
        assert!(t.pos_ned_m.is_none_or(|p| p.iter().all(|c| c.is_finite())));
        assert!(t.yaw_rad.is_none_or(f64::is_finite));
        assert!(
            t.lidar.rejected >= 1,
            "absurd OBSTACLE_DISTANCE frames were counted"
        );
    }
    // and good frames right after are accepted within a second
    let accepted_before = link.shared.telemetry().lidar.accepted;
    let deadline = Instant::now() + Duration::from_secs(3);
    let mut t_us = 1_000_000_000u64;
    loop {
        t_us += 100_000;
        ap.send_to(&frame(3, &heartbeat()), companion)
            .await
            .unwrap();
        ap.send_to(&frame(4, &good_obstacle_distance(t_us)), companion)
            .await
            .unwrap();
        tokio::time::sleep(Duration::from_millis(50)).await;
        let now = link.shared.now_s();
        let mut t = link.shared.telemetry();
        if t.lidar.accepted > accepted_before && t.autopilot.is_some() {
            assert!(t.refresh_scan(now));
            let ahead = t
                .scan
                .beams
                .iter()
                .find(|b| b.angle_deg.abs() < 5.0 && b.range_m == Some(2.0));
            assert!(ahead.is_some(), "{:?}", t.scan.beams);
            break;
        }
        assert!(
            Instant::now() < deadline,
            "the companion no longer accepts good frames after the barrage"
        );
    }
    // and its own HEARTBEAT task still runs
    let (n, _) = timeout(Duration::from_secs(3), ap.recv_from(&mut buf))
        .await
        .expect("the companion still sends HEARTBEATs")
        .unwrap();
    assert!(n > 0);
    hb_task.abort();
}
