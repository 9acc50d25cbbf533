//! The mission microservice over real loopback MAVLink against the running server: upload,
//! download back identical, clear, set current, per profile; and an upload that completes
//! through the impairment proxy at 20% loss and 100 ms jitter (delay 100 ± 100 ms) (the re-requests complete it).

use std::net::SocketAddr;
use std::time::Duration;

use mav::{MavFrame, MavMessage, MavMissionResult, MavMissionType};
use mavlink::dialects::ardupilotmega as mav;
use qavoid_sitl::autopilot::codec::Framer;
use qavoid_sitl::autopilot::mission_items::MissionItem;
use qavoid_sitl::autopilot::{Profile, Server, ServerConfig};
use qavoid_sitl::netem::{Impairment, LinkProxy, ProxyConfig, RunningProxy};
use tokio::net::UdpSocket;
use tokio::time::{timeout, Instant};

use crate::support::{self, Client};

const MISSION: MavMissionType = MavMissionType::MAV_MISSION_TYPE_MISSION;

/// Three waypoints 3 m up around the default home, as MAVSDK sends them (yaw NaN).
#[allow(deprecated)] // MAV_FRAME_GLOBAL_RELATIVE_ALT_INT: what MAVSDK's mission plugin sends.
fn waypoints() -> Vec<MissionItem> {
    let home = ServerConfig::new(Profile::Px4, 0).home;
    [(5.0, 0.0), (5.0, 5.0), (0.0, 5.0)]
        .iter()
        .map(|(n, e)| {
            let (lat, lon, _) =
                home.offset(&qavoid_sitl::contract::geometry::Vec3::new(*n, *e, 0.0));
            MissionItem {
                command: mav::MavCmd::MAV_CMD_NAV_WAYPOINT,
                frame: MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                params: [0.0, 0.5, 0.0, f32::NAN],
                x: (lat * 1e7).round() as i32,
                y: (lon * 1e7).round() as i32,
                z: 3.0,
                autocontinue: true,
            }
        })
        .collect()
}

/// The result of the next MISSION_ACK within `wait` (the test fails without one).
async fn mission_ack(c: &mut Client, wait: Duration) -> MavMissionResult {
    c.until("MISSION_ACK", wait, |m| match m {
        MavMessage::MISSION_ACK(a) => Some(a.mavtype),
        _ => None,
    })
    .await
}

/// [`waypoints`] repeated to `n` items.
fn many_waypoints(n: usize) -> Vec<MissionItem> {
    waypoints().into_iter().cycle().take(n).collect()
}

/// Receives the next decodable message within `wait`, or `None`.
async fn recv(sock: &UdpSocket, framer: &mut Framer, wait: Duration) -> Option<MavMessage> {
    let deadline = Instant::now() + wait;
    let mut buf = vec![0u8; 65536];
    loop {
        while let Some(p) = framer.next_packet() {
            if let Some(m) = p.message {
                return Some(m);
            }
        }
        let left = deadline.saturating_duration_since(Instant::now());
        match timeout(left, sock.recv_from(&mut buf)).await {
            Ok(Ok((n, _))) => framer.push(&buf[..n]),
            _ => return None,
        }
    }
}

fn count(n: u16) -> MavMessage {
    MavMessage::MISSION_COUNT(mav::MISSION_COUNT_DATA {
        count: n,
        target_system: 1,
        target_component: 1,
        mission_type: MISSION,
        opaque_id: 0,
    })
}

/// A client's upload as MAVSDK runs it: MISSION_COUNT (resent until the first request), each
/// requested item, the last one resent if its ACK does not come; gives up after `limit`.
async fn upload(c: &mut Client, items: &[MissionItem], limit: Duration) -> MavMissionResult {
    let mut framer = Framer::new();
    let end = Instant::now() + limit;
    let mut last_sent: MavMessage = count(items.len() as u16);
    c.send(&last_sent).await;
    while Instant::now() < end {
        // A second without a mission answer (telemetry does not count: it streams all the
        // time) and the last message is sent again: a lost request or a lost final ACK.
        let Some(answer) = next_request_or_ack(c, &mut framer, Duration::from_millis(1000)).await
        else {
            c.send(&last_sent).await;
            continue;
        };
        let seq = match answer {
            Ok(seq) => seq,
            Err(result) => return result,
        };
        let it = items[usize::from(seq)].to_int(seq, false, MISSION, (1, 1));
        last_sent = MavMessage::MISSION_ITEM_INT(it);
        c.send(&last_sent).await;
    }
    panic!("upload did not finish within {limit:?}");
}

/// Downloads the mission with MISSION_REQUEST_INT, retrying each request.
async fn download(c: &mut Client) -> Vec<MissionItem> {
    let mut framer = Framer::new();
    c.send(&MavMessage::MISSION_REQUEST_LIST(
        mav::MISSION_REQUEST_LIST_DATA {
            target_system: 1,
            target_component: 1,
            mission_type: MISSION,
        },
    ))
    .await;
    let n = loop {
        match recv(&c.sock, &mut framer, Duration::from_secs(2)).await {
            Some(MavMessage::MISSION_COUNT(m)) => break m.count,
            Some(_) => {}
            None => panic!("no MISSION_COUNT"),
        }
    };
    let mut got = Vec::new();
    for seq in 0..n {
        c.send(&MavMessage::MISSION_REQUEST_INT(
            mav::MISSION_REQUEST_INT_DATA {
                seq,
                target_system: 1,
                target_component: 1,
                mission_type: MISSION,
            },
        ))
        .await;
        loop {
            match recv(&c.sock, &mut framer, Duration::from_secs(2)).await {
                Some(MavMessage::MISSION_ITEM_INT(i)) if i.seq == seq => {
                    got.push(MissionItem::from_int(&i));
                    break;
                }
                Some(_) => {}
                None => panic!("no MISSION_ITEM_INT {seq}"),
            }
        }
    }
    c.send(&MavMessage::MISSION_ACK(mav::MISSION_ACK_DATA {
        target_system: 1,
        target_component: 1,
        mavtype: MavMissionResult::MAV_MISSION_ACCEPTED,
        mission_type: MISSION,
        opaque_id: 0,
    }))
    .await;
    got
}

async fn server(profile: Profile) -> (support::Running, Client) {
    let sock = UdpSocket::bind("127.0.0.1:0").await.unwrap();
    let cfg = ServerConfig::loopback_udp(profile, sock.local_addr().unwrap());
    let world = support::square_world("mission", "obstacles = []");
    let s = Server::bind(cfg, world, qavoid_sitl::sim::SimConfig::default())
        .await
        .unwrap();
    let running = support::start(s).await;
    let c = Client::new(sock, running.offboard());
    (running, c)
}

#[tokio::test]
async fn px4_upload_download_identical_set_current_and_clear() {
    let (srv, mut c) = server(Profile::Px4).await;
    let items = waypoints();
    // WHEN three waypoints are uploaded THEN ACCEPTED and the download is bit-identical
    assert_eq!(
        upload(&mut c, &items, Duration::from_secs(10)).await,
        MavMissionResult::MAV_MISSION_ACCEPTED
    );
    assert_eq!(download(&mut c).await, items);
    // WHEN the current item is set to 2 THEN MISSION_CURRENT says so (total 3)
    #[allow(deprecated)]
    c.send(&MavMessage::MISSION_SET_CURRENT(
        mav::MISSION_SET_CURRENT_DATA {
            seq: 2,
            target_system: 1,
            target_component: 1,
        },
    ))
    .await;
    let cur = c
        .until("MISSION_CURRENT", Duration::from_secs(2), |m| match m {
            MavMessage::MISSION_CURRENT(m) => Some((m.seq, m.total)),
            _ => None,
        })
        .await;
    assert_eq!(cur, (2, 3));
    // WHEN cleared THEN ACCEPTED and the download is empty
    c.send(&MavMessage::MISSION_CLEAR_ALL(
        mav::MISSION_CLEAR_ALL_DATA {
            target_system: 1,
            target_component: 1,
            mission_type: MISSION,
        },
    ))
    .await;
    let r = mission_ack(&mut c, Duration::from_secs(2)).await;
    assert_eq!(r, MavMissionResult::MAV_MISSION_ACCEPTED);
    assert!(download(&mut c).await.is_empty());
    srv.stop().await;
}

#[tokio::test]
async fn ardupilot_download_returns_home_as_item_zero() {
    let (srv, mut c) = server(Profile::ArduPilot).await;
    // GIVEN nothing uploaded: the mission is home alone, at the configured home
    let before = download(&mut c).await;
    assert_eq!(before.len(), 1);
    let home = ServerConfig::new(Profile::ArduPilot, 0).home;
    assert!((f64::from(before[0].x) * 1e-7 - home.lat_deg).abs() < 1e-6);
    // WHEN home + three waypoints are uploaded (ArduPilot asks with MISSION_REQUEST)
    let mut items = waypoints();
    items.insert(0, items[0]);
    assert_eq!(
        upload(&mut c, &items, Duration::from_secs(10)).await,
        MavMissionResult::MAV_MISSION_ACCEPTED
    );
    // THEN item 0 reads back as home, the waypoints as sent, in the float frame names
    // (AP_Mission::mission_cmd_to_mavlink_int, as ArduCopter answers)
    let got = download(&mut c).await;
    assert_eq!(got[0], before[0]);
    #[allow(deprecated)]
    let sent: Vec<MissionItem> = items[1..]
        .iter()
        .map(|i| MissionItem {
            frame: MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT,
            ..*i
        })
        .collect();
    assert_eq!(&got[1..], &sent[..]);
    srv.stop().await;
}

/// A PX4 server whose offboard link goes through the impairment proxy both ways (20% loss,
/// delay 100 ± 100 ms, the proxy's randomness seeded with `seed`), and a client of the proxy.
async fn behind_lossy_proxy(name: &str, seed: u64) -> (support::Running, RunningProxy, Client) {
    let probe = UdpSocket::bind("127.0.0.1:0").await.unwrap();
    let proxy_addr: SocketAddr = probe.local_addr().unwrap();
    drop(probe);
    let client = UdpSocket::bind("127.0.0.1:0").await.unwrap();
    let cfg = ServerConfig::loopback_udp(Profile::Px4, proxy_addr);
    let world = support::square_world(name, "obstacles = []");
    let s = Server::bind(cfg, world, qavoid_sitl::sim::SimConfig::default())
        .await
        .unwrap();
    let srv = support::start(s).await;
    let imp = Impairment {
        loss: 0.2,
        delay_ms: 100.0,
        jitter_ms: 100.0,
        ..Impairment::default()
    };
    let mut pcfg = ProxyConfig::new(proxy_addr, srv.offboard()).with_both(imp);
    pcfg.seed = seed;
    let proxy = LinkProxy::bind(pcfg).await.unwrap().spawn();
    (srv, proxy, Client::new(client, proxy_addr))
}

#[tokio::test]
async fn upload_completes_through_20_percent_loss_and_100ms_jitter() {
    // GIVEN the server behind the impairment proxy both ways: 20% loss, 100 ± 100 ms delay
    let (srv, proxy, mut c) = behind_lossy_proxy("mission-lossy", 13).await;
    // WHEN a 12-item mission is uploaded
    let items = many_waypoints(12);
    let r = upload(&mut c, &items, Duration::from_secs(60)).await;
    let stats = proxy.stop().await;
    // THEN it is ACCEPTED although the proxy dropped packets both ways
    assert_eq!(r, MavMissionResult::MAV_MISSION_ACCEPTED, "{stats}");
    assert!(
        stats.a_to_b.dropped_loss + stats.b_to_a.dropped_loss > 0,
        "{stats}"
    );
    srv.stop().await;
}

#[tokio::test]
async fn px4_auto_mission_takes_off_reaches_three_waypoints_and_lands() {
    // GIVEN the real simulator (speedup 5) and take-off, three waypoints, land uploaded
    let (srv, mut c) = support::sim_server(
        Profile::Px4,
        support::square_world("mission-flight", "obstacles = []"),
        |cfg| cfg.speedup = 5.0,
    )
    .await;
    let mut items = waypoints();
    let takeoff = MissionItem {
        command: mav::MavCmd::MAV_CMD_NAV_TAKEOFF,
        x: 0,
        y: 0,
        ..items[0]
    };
    let land = MissionItem {
        command: mav::MavCmd::MAV_CMD_NAV_LAND,
        x: 0,
        y: 0,
        z: 0.0,
        ..items[0]
    };
    items.insert(0, takeoff);
    items.push(land);
    assert_eq!(
        upload(&mut c, &items, Duration::from_secs(10)).await,
        MavMissionResult::MAV_MISSION_ACCEPTED
    );
    c.until("PREARM healthy", Duration::from_secs(5), |m| match m {
        MavMessage::SYS_STATUS(s) if s.onboard_control_sensors_health.bits() & 0x1000_0000 != 0 => {
            Some(())
        }
        _ => None,
    })
    .await;
    // WHEN armed and MISSION_START is sent
    let p = |a: f32| [a, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];
    assert_eq!(
        c.command(mav::MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, p(1.0))
            .await,
        mav::MavResult::MAV_RESULT_ACCEPTED
    );
    assert_eq!(
        c.command(mav::MavCmd::MAV_CMD_MISSION_START, p(0.0)).await,
        mav::MavResult::MAV_RESULT_ACCEPTED
    );
    // THEN every item is reached in order, each waypoint within its 0.5 m radius
    let targets = [(5.0, 0.0), (5.0, 5.0), (0.0, 5.0)];
    let mut reached = Vec::new();
    while reached.len() < items.len() {
        let seq = c
            .until(
                "MISSION_ITEM_REACHED",
                Duration::from_secs(30),
                |m| match m {
                    MavMessage::MISSION_ITEM_REACHED(r) => Some(r.seq),
                    _ => None,
                },
            )
            .await;
        if (1..=3).contains(&seq) {
            let (n, e) = targets[usize::from(seq) - 1];
            let at = c.position().await;
            let d = (f64::from(at.x) - n).hypot(f64::from(at.y) - e);
            assert!(d < 1.0, "item {seq} reached {d:.2} m from ({n}, {e})");
            assert!((at.z + 3.0).abs() < 0.8, "item {seq} at altitude {}", -at.z);
        }
        reached.push(seq);
    }
    assert_eq!(reached, (0..items.len() as u16).collect::<Vec<_>>());
    // AND it lands and disarms
    c.until(
        "disarmed on the ground",
        Duration::from_secs(20),
        |m| match m {
            MavMessage::HEARTBEAT(h) if h.base_mode.bits() & 128 == 0 => Some(()),
            _ => None,
        },
    )
    .await;
    let pos = c.position().await;
    assert!(pos.z.abs() < 0.3, "on the ground: {pos:?}");
    let stats = srv.stop().await;
    assert_eq!(stats.collisions, 0);
}

/// The next MISSION_REQUEST(_INT) seq or MISSION_ACK result within `wait` (other traffic is
/// skipped); `None` if neither came.
#[allow(deprecated)] // MISSION_REQUEST: ArduPilot asks with it.
async fn next_request_or_ack(
    c: &Client,
    framer: &mut Framer,
    wait: Duration,
) -> Option<Result<u16, MavMissionResult>> {
    let end = Instant::now() + wait;
    loop {
        let left = end.saturating_duration_since(Instant::now());
        match recv(&c.sock, framer, left).await? {
            MavMessage::MISSION_REQUEST_INT(r) => return Some(Ok(r.seq)),
            MavMessage::MISSION_REQUEST(r) => return Some(Ok(r.seq)),
            MavMessage::MISSION_ACK(a) => return Some(Err(a.mavtype)),
            _ => {}
        }
    }
}

#[tokio::test]
async fn the_autopilots_re_requests_complete_an_upload_through_loss_and_jitter() {
    // GIVEN the PX4 server behind the impairment proxy both ways: 20% loss, 100 ± 100 ms delay
    let (srv, proxy, mut c) = behind_lossy_proxy("mission-rerequest", 29).await;
    let items = many_waypoints(15);
    // WHEN a client that never repeats an item on its own (it only answers requests; the count
    // is repeated until the first request, the last item until the ACK) uploads 15 items
    let mut framer = Framer::new();
    let mut requests = Vec::new();
    let mut result = None;
    let mut count_answered = false;
    let end = Instant::now() + Duration::from_secs(60);
    c.send(&count(items.len() as u16)).await;
    while result.is_none() && Instant::now() < end {
        match next_request_or_ack(&c, &mut framer, Duration::from_millis(1500)).await {
            Some(Ok(seq)) => {
                count_answered = true;
                requests.push(seq);
                let it = items[usize::from(seq)].to_int(seq, false, MISSION, (1, 1));
                c.send(&MavMessage::MISSION_ITEM_INT(it)).await;
            }
            Some(Err(r)) => result = Some(r),
            None if !count_answered => c.send(&count(items.len() as u16)).await,
            None => {
                let last = (items.len() - 1) as u16;
                let it = items[usize::from(last)].to_int(last, false, MISSION, (1, 1));
                c.send(&MavMessage::MISSION_ITEM_INT(it)).await;
            }
        }
    }
    let stats = proxy.stop().await;
    // THEN it is ACCEPTED, packets were lost both ways, and the autopilot asked for some item
    // again (its 250 ms re-request, PX4 mavlink_mission.cpp) instead of waiting for the client
    assert_eq!(
        result,
        Some(MavMissionResult::MAV_MISSION_ACCEPTED),
        "{stats}"
    );
    assert!(
        stats.a_to_b.dropped_loss > 0 && stats.b_to_a.dropped_loss > 0,
        "{stats}"
    );
    let mut seen = std::collections::BTreeSet::new();
    let repeats = requests.iter().filter(|s| !seen.insert(**s)).count();
    assert!(repeats > 0, "no re-request in {requests:?} ({stats})");
    assert_eq!(
        seen.len(),
        items.len(),
        "every item was asked for: {requests:?}"
    );
    srv.stop().await;
}

/// MISSION_COUNT `n`, then the items `send(seq)` returns for each request until it returns
/// `None`; the answer that ends it (an ACK result), or `None` if nothing came within `wait`.
async fn scripted_upload(
    c: &mut Client,
    n: u16,
    mut send: impl FnMut(u16) -> Option<MavMessage>,
    wait: Duration,
) -> Option<MavMissionResult> {
    let mut framer = Framer::new();
    c.send(&count(n)).await;
    loop {
        match next_request_or_ack(c, &mut framer, wait).await? {
            Ok(seq) => match send(seq) {
                Some(m) => c.send(&m).await,
                None => return None,
            },
            Err(r) => return Some(r),
        }
    }
}

#[tokio::test]
#[allow(deprecated)] // MISSION_ITEM (float): still sent by older ground stations.
async fn malformed_uploads_get_the_right_result_and_leave_the_stored_mission_unchanged() {
    for profile in [Profile::Px4, Profile::ArduPilot] {
        // GIVEN a stored mission (ArduPilot: home first)
        let (srv, mut c) = server(profile).await;
        let mut good = waypoints();
        if profile == Profile::ArduPilot {
            good.insert(0, good[0]);
        }
        assert_eq!(
            upload(&mut c, &good, Duration::from_secs(10)).await,
            MavMissionResult::MAV_MISSION_ACCEPTED
        );
        let stored = download(&mut c).await;
        let int_item = |it: &MissionItem, seq: u16| {
            MavMessage::MISSION_ITEM_INT(it.to_int(seq, false, MISSION, (1, 1)))
        };
        // The bad item goes at seq 1: ArduPilot never checks item 0 (home).
        let bad_at = |bad: MavMessage| {
            let good = good.clone();
            move |seq: u16| {
                if seq == 1 {
                    Some(bad.clone())
                } else {
                    Some(int_item(&good[usize::from(seq)], seq))
                }
            }
        };
        let short = Duration::from_secs(2);

        // WHEN an item comes with NaN altitude THEN INVALID_PARAM7
        let nan_alt = MissionItem {
            z: f32::NAN,
            ..good[1]
        };
        let r = scripted_upload(&mut c, 3, bad_at(int_item(&nan_alt, 1)), short).await;
        assert_eq!(
            r,
            Some(MavMissionResult::MAV_MISSION_INVALID_PARAM7),
            "{profile}"
        );
        // WHEN a float MISSION_ITEM comes with a NaN latitude THEN INVALID_PARAM5_X
        let mut float = good[1].to_float(1, false, MISSION, (1, 1));
        float.x = f32::NAN;
        let r = scripted_upload(&mut c, 3, bad_at(MavMessage::MISSION_ITEM(float)), short).await;
        assert_eq!(
            r,
            Some(MavMissionResult::MAV_MISSION_INVALID_PARAM5_X),
            "{profile}"
        );
        // WHEN the count is more than the autopilot stores THEN NO_SPACE at once
        let r = scripted_upload(&mut c, 1001, |_| None, short).await;
        assert_eq!(r, Some(MavMissionResult::MAV_MISSION_NO_SPACE), "{profile}");
        // WHEN item 2 is sent when 1 is asked for THEN ArduPilot answers INVALID_SEQUENCE; PX4
        // ignores it and asks for 1 again (mavlink_mission.cpp); the client then cancels
        let wrong_seq = int_item(&good[2], 2);
        let mut asked = Vec::new();
        let r = scripted_upload(
            &mut c,
            3,
            |seq| {
                asked.push(seq);
                match (seq, asked.len()) {
                    (1, n) if n <= 3 => Some(wrong_seq.clone()),
                    (1, _) => None,
                    (s, _) => Some(int_item(&good[usize::from(s)], s)),
                }
            },
            short,
        )
        .await;
        match profile {
            Profile::ArduPilot => {
                assert_eq!(r, Some(MavMissionResult::MAV_MISSION_INVALID_SEQUENCE))
            }
            Profile::Px4 => {
                assert_eq!(r, None, "PX4 never acks an out-of-order item");
                assert!(asked.iter().filter(|s| **s == 1).count() > 1, "{asked:?}");
                c.send(&MavMessage::MISSION_ACK(mav::MISSION_ACK_DATA {
                    target_system: 1,
                    target_component: 1,
                    mavtype: MavMissionResult::MAV_MISSION_OPERATION_CANCELLED,
                    mission_type: MISSION,
                    opaque_id: 0,
                }))
                .await;
            }
        }
        // WHEN the client sends fewer items than it counted and goes quiet THEN the autopilot
        // gives up: PX4 after 5 s ("Operation timeout"), ArduPilot after 8 s (CANCELLED)
        let r = scripted_upload(
            &mut c,
            3,
            |seq| (seq < 2).then(|| int_item(&good[usize::from(seq)], seq)),
            short,
        )
        .await;
        assert_eq!(r, None);
        match profile {
            Profile::Px4 => {
                c.wait_text("Operation timeout", Duration::from_secs(8))
                    .await;
            }
            Profile::ArduPilot => {
                let r = mission_ack(&mut c, Duration::from_secs(11)).await;
                assert_eq!(r, MavMissionResult::MAV_MISSION_OPERATION_CANCELLED);
            }
        }
        // THEN after all of it the stored mission is exactly what it was
        assert_eq!(download(&mut c).await, stored, "{profile}");
        srv.stop().await;
    }
}
