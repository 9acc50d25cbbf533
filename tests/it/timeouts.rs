//! The link's timeouts on tokio's paused clock: the stale-lidar hold and the lost link, each
//! provoked by a scripted PX4-like peer over real loopback UDP and timed to the tick against
//! the companion's own clock. Seconds of flight run in milliseconds: the clock only moves
//! when every task waits, straight to the next timer.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use mavlink::dialects::ardupilotmega::*;
use mavlink::{MavHeader, MavlinkReader};
use qavoid::flight::link::address::Address;
use qavoid::flight::link::pilot::{fly, FlightReport, TICK_PERIOD_S};
use qavoid::flight::mission::{
    MissionConfig, Outcome, HEARTBEAT_LOST_TIMEOUT_S, LIDAR_STALE_TIMEOUT_S,
};
use qavoid::offline::fixtures::{mission_config, sitl_obstacle_distance, Scripted};
use qavoid_sitl::contract::profile::Profile;
use tokio::net::UdpSocket;
use tokio::time::{sleep, Instant};

use crate::support::open_link;

/// PX4's OFFBOARD in HEARTBEAT.custom_mode (main mode 6).
const PX4_OFFBOARD: u32 = 6 << 16;
/// How often the peer sends position and attitude, seconds.
const POSE_PERIOD_S: f64 = 0.05;
/// How often the peer sends a lidar frame, seconds.
const LIDAR_PERIOD_S: f64 = 0.1;
/// How often the peer sends its HEARTBEAT, seconds.
const HEARTBEAT_PERIOD_S: f64 = 0.5;

/// What the test switches and reads on the peer: when it last sent each kind of message.
#[derive(Default)]
struct Peer {
    /// Send lidar frames.
    lidar_on: AtomicBool,
    /// Send anything at all (off: a cut link).
    link_on: AtomicBool,
    last_lidar: Mutex<Option<Instant>>,
    last_heartbeat: Mutex<Option<Instant>>,
}

/// A PX4-like vehicle already flying in OFFBOARD, armed, 2 m up, that is wherever the last
/// setpoint put it; all-clear lidar. Sends HEARTBEAT, LOCAL_POSITION_NED + ATTITUDE and
/// OBSTACLE_DISTANCE to whoever spoke to it last, as `peer` allows.
async fn run_peer(sock: UdpSocket, peer: Arc<Peer>) {
    let mut companion = None;
    let mut pose = ([0.0f32, 0.0, -2.0], 0.0f32);
    let mut buf = vec![0u8; 2048];
    let (mut seq, mut n) = (0u8, 0u64);
    let mut tick = tokio::time::interval(Duration::from_secs_f64(POSE_PERIOD_S));
    let every = |period_s: f64| (period_s / POSE_PERIOD_S).round() as u64;
    loop {
        tokio::select! {
            r = sock.recv_from(&mut buf) => {
                let Ok((len, from)) = r else { continue };
                companion = Some(from);
                let mut rd = MavlinkReader::new(&buf[..len]);
                while let Ok((_, msg)) = rd.read_any_message::<MavMessage>() {
                    if let MavMessage::SET_POSITION_TARGET_LOCAL_NED(sp) = msg {
                        pose = ([sp.x, sp.y, sp.z], sp.yaw);
                    }
                }
            }
            _ = tick.tick() => {
                n += 1;
                let (Some(to), true) = (companion, peer.link_on.load(Ordering::SeqCst)) else {
                    continue;
                };
                let mut out = vec![
                    MavMessage::LOCAL_POSITION_NED(LOCAL_POSITION_NED_DATA {
                        x: pose.0[0],
                        y: pose.0[1],
                        z: pose.0[2],
                        ..Default::default()
                    }),
                    MavMessage::ATTITUDE(ATTITUDE_DATA {
                        yaw: pose.1,
                        ..Default::default()
                    }),
                ];
                if n.is_multiple_of(every(HEARTBEAT_PERIOD_S)) {
                    out.push(MavMessage::HEARTBEAT(HEARTBEAT_DATA {
                        custom_mode: PX4_OFFBOARD,
                        mavtype: MavType::MAV_TYPE_QUADROTOR,
                        autopilot: MavAutopilot::MAV_AUTOPILOT_PX4,
                        base_mode: MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED
                            | MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                        system_status: MavState::MAV_STATE_ACTIVE,
                        mavlink_version: 3,
                    }));
                    *peer.last_heartbeat.lock().unwrap() = Some(Instant::now());
                }
                if n.is_multiple_of(every(LIDAR_PERIOD_S)) && peer.lidar_on.load(Ordering::SeqCst) {
                    let ms = (n as f64 * POSE_PERIOD_S * 1e6) as u64;
                    out.push(MavMessage::OBSTACLE_DISTANCE(sitl_obstacle_distance(ms, [801; 72])));
                    *peer.last_lidar.lock().unwrap() = Some(Instant::now());
                }
                for m in &out {
                    let mut b = Vec::new();
                    let h = MavHeader { system_id: 1, component_id: 1, sequence: seq };
                    seq = seq.wrapping_add(1);
                    mavlink::write_v2_msg(&mut b, h, m).unwrap();
                    let _ = sock.send_to(&b, to).await;
                }
            }
        }
    }
}

/// A flight against the peer, on the paused clock: `script` runs beside it (switching the
/// peer, answering what it saw), then Ctrl-C ends the flight. Returns the report, the decision
/// log's events, the instant the companion's clock started from, and the script's answer.
async fn flight_with<F, Fut, T>(script: F) -> (FlightReport, Vec<serde_json::Value>, Instant, T)
where
    F: FnOnce(Arc<Peer>) -> Fut,
    Fut: std::future::Future<Output = T>,
{
    let sock = UdpSocket::bind("127.0.0.1:0").await.unwrap();
    let addr: Address = format!("udpout:{}", sock.local_addr().unwrap())
        .parse()
        .unwrap();
    let peer = Arc::new(Peer::default());
    peer.lidar_on.store(true, Ordering::SeqCst);
    peer.link_on.store(true, Ordering::SeqCst);
    let peer_task = tokio::spawn(run_peer(sock, peer.clone()));
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("decisions.jsonl");
    let (link, hb, id) = open_link(&addr, 1, None, None, 5.0).await;
    // Where the companion's clock started (on a paused clock nothing moves between the reads).
    let t0 = Instant::now() - Duration::from_secs_f64(link.shared.now_s());
    assert_eq!(id.kind, Profile::Px4);
    let cfg = MissionConfig {
        max_decisions: None,
        ..mission_config(Profile::Px4)
    };
    let (stop_tx, stop_rx) = tokio::sync::oneshot::channel::<()>();
    let shutdown = async {
        let _ = stop_rx.await;
    };
    let mut policy = Scripted::default();
    let flight = fly(link, id, cfg, &mut policy, Some(&log), shutdown);
    let script = async {
        let answer = script(peer.clone()).await;
        let _ = stop_tx.send(());
        answer
    };
    let (r, answer) = tokio::join!(flight, script);
    hb.abort();
    peer_task.abort();
    let events = std::fs::read_to_string(&log)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    (r.unwrap(), events, t0, answer)
}

/// The companion-clock times (seconds) of the events named `name`.
fn times_of(events: &[serde_json::Value], name: &str) -> Vec<f64> {
    events
        .iter()
        .filter(|e| e["event"] == name)
        .map(|e| e["t_s"].as_f64().unwrap())
        .collect()
}

/// Seconds from the companion clock's start to `at`.
fn since(t0: Instant, at: Option<Instant>) -> f64 {
    at.expect("the peer sent it")
        .duration_since(t0)
        .as_secs_f64()
}

/// The one time the event `name` was logged, checked to be after `timeout_s` from `last_s`
/// (when the peer last sent what stopped) and within one pilot tick of it.
fn noticed_once(events: &[serde_json::Value], name: &str, last_s: f64, timeout_s: f64) -> f64 {
    let at = times_of(events, name);
    assert_eq!(at.len(), 1, "{name}: {at:?}");
    let late_s = at[0] - last_s;
    assert!(
        late_s > timeout_s && late_s <= timeout_s + TICK_PERIOD_S + 1e-6,
        "{name} {late_s} s after the peer last sent (timeout {timeout_s} s)"
    );
    at[0]
}

/// The flight ended as Ctrl-C ends it: completed, interrupted, holding.
fn ended_by_ctrl_c(r: &FlightReport) {
    let held = Outcome::Completed {
        interrupted: true,
        landed: false,
    };
    assert_eq!(r.outcome, held);
}

#[tokio::test(start_paused = true)]
async fn stale_lidar_is_noticed_within_one_tick_of_its_timeout_and_the_flight_resumes() {
    // GIVEN a flight in the avoidance loop
    let (r, events, t0, stopped_at) = flight_with(|peer| async move {
        sleep(Duration::from_secs(3)).await;
        // WHEN the lidar stops for 2 s (position and heartbeats go on)
        peer.lidar_on.store(false, Ordering::SeqCst);
        sleep(Duration::from_secs(2)).await;
        let stopped_at = *peer.last_lidar.lock().unwrap();
        peer.lidar_on.store(true, Ordering::SeqCst);
        sleep(Duration::from_secs(2)).await;
        stopped_at
    })
    .await;
    // THEN the companion held once, noticing it after the timeout and within one pilot tick
    let last_lidar_s = since(t0, stopped_at);
    noticed_once(&events, "lidar_stale", last_lidar_s, LIDAR_STALE_TIMEOUT_S);
    assert_eq!(r.stats.lidar_stale_events, 1);
    // and when the lidar came back it decided again, before the end
    let back = times_of(&events, "lidar_back");
    assert_eq!(back.len(), 1, "{back:?}");
    let decided_after = times_of(&events, "decision")
        .into_iter()
        .filter(|t| *t > back[0])
        .count();
    assert!(decided_after > 0, "no decision after the lidar came back");
    ended_by_ctrl_c(&r);
}

#[tokio::test(start_paused = true)]
async fn a_lost_link_is_noticed_within_one_tick_of_its_timeout_and_commanding_resumes() {
    // GIVEN a flight in the avoidance loop
    let (r, events, t0, cut_after) = flight_with(|peer| async move {
        sleep(Duration::from_secs(3)).await;
        // WHEN the peer goes silent for 5 s, then comes back in OFFBOARD, armed
        peer.link_on.store(false, Ordering::SeqCst);
        sleep(Duration::from_secs(5)).await;
        let cut_after = *peer.last_heartbeat.lock().unwrap();
        peer.link_on.store(true, Ordering::SeqCst);
        sleep(Duration::from_secs(2)).await;
        cut_after
    })
    .await;
    // THEN the link was lost once, noticed after the timeout and within one pilot tick of it
    let last_heartbeat_s = since(t0, cut_after);
    let lost = noticed_once(
        &events,
        "link_lost",
        last_heartbeat_s,
        HEARTBEAT_LOST_TIMEOUT_S,
    );
    assert_eq!(r.stats.link_losses, 1);
    // and while it was lost nothing was decided; once back, it commanded and decided again
    let back = times_of(&events, "link_back");
    assert_eq!(back.len(), 1, "{back:?}");
    let decisions = times_of(&events, "decision");
    assert!(decisions.iter().all(|t| *t <= lost || *t > back[0]));
    assert!(
        decisions.iter().any(|t| *t > back[0]),
        "no decision after the link came back"
    );
    ended_by_ctrl_c(&r);
}
