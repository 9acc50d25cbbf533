//! Many clients at once: a companion, a ground station and observers on one SITL.
//!
//! The rates are checked in simulated time (each client reads the sim clock from the
//! LOCAL_POSITION_NED `time_boot_ms` it receives), so a busy test machine slows the run down
//! but cannot make the check pass or fail by itself: only messages the SITL failed to send (or
//! sent late, outside their simulated slot) can.

use std::collections::BTreeMap;
use std::net::SocketAddr;
use std::sync::Arc;
use std::time::Duration;

use mav::{MavCmd, MavMessage};
use mavlink::dialects::ardupilotmega as mav;
use mavlink::Message;
use qavoid_sitl::autopilot::codec::{Encoder, Framer};
use qavoid_sitl::autopilot::config::UdpLinkConfig;
use qavoid_sitl::autopilot::{Profile, Server, ServerConfig};
use tokio::io::AsyncReadExt;
use tokio::net::{TcpStream, UdpSocket};
use tokio::time::{timeout, Instant};

use crate::support::start;

/// Simulated milliseconds measured per client (after one second of settling).
const WINDOW_MS: u32 = 10_000;
const SETTLE_MS: u32 = 1_000;
/// The promise: no stream misses its rate by more than this fraction...
const RATE_TOLERANCE: f64 = 0.05;
/// ...or by more than one message at the window's two edges (a 1 Hz stream over 10 s).
const EDGE_MESSAGES: f64 = 1.0;

const HEARTBEAT_ID: u32 = 0;
/// The state changes the pilot causes (armed; the take-off mode) and at most one more (the
/// vehicle holding after the take-off).
const STATE_CHANGES: f64 = 3.0;

/// One client's view: messages per id inside its window, and whether it saw the vehicle armed.
#[derive(Debug, Default)]
struct Counted {
    per_id: BTreeMap<u32, u64>,
    window_ms: u32,
    saw_armed_in_air: bool,
}

/// Counts messages between the first LOCAL_POSITION_NED at or after `start` and the first at
/// or after `start + WINDOW_MS` (both in the SITL's simulated time).
#[derive(Default)]
struct Counter {
    t0_ms: Option<u32>,
    start_ms: Option<u32>,
    out: Counted,
    done: bool,
}

impl Counter {
    fn take(&mut self, m: &MavMessage) {
        if self.done {
            return;
        }
        if let MavMessage::LOCAL_POSITION_NED(p) = m {
            let t0 = *self.t0_ms.get_or_insert(p.time_boot_ms);
            match self.start_ms {
                None if p.time_boot_ms >= t0 + SETTLE_MS => self.start_ms = Some(p.time_boot_ms),
                Some(s) if p.time_boot_ms >= s + WINDOW_MS => {
                    self.out.window_ms = p.time_boot_ms - s;
                    self.done = true;
                    return;
                }
                _ => {}
            }
            if p.z < -1.0 {
                self.out.saw_armed_in_air = true;
            }
        }
        if self.start_ms.is_some() {
            *self.out.per_id.entry(m.message_id()).or_default() += 1;
        }
    }
}

fn wall_limit() -> Duration {
    // At 2x, 11 simulated seconds take 5.5 s of wall time; allow a loaded machine 8x that.
    Duration::from_secs(45)
}

async fn tcp_observer(addr: SocketAddr) -> Counted {
    let mut s = TcpStream::connect(addr).await.unwrap();
    let mut framer = Framer::new();
    let mut c = Counter::default();
    let mut buf = vec![0u8; 16384];
    let end = Instant::now() + wall_limit();
    while !c.done {
        let n = match timeout(
            end.saturating_duration_since(Instant::now()),
            s.read(&mut buf),
        )
        .await
        {
            Ok(Ok(n)) if n > 0 => n,
            other => panic!("tcp observer: stream ended or timed out: {other:?}"),
        };
        framer.push(&buf[..n]);
        while let Some(p) = framer.next_packet() {
            if let Some(m) = &p.message {
                c.take(m);
            }
        }
    }
    c.out
}

/// A UDP client; the `pilot` one arms and takes off while it counts (the companion's role).
async fn udp_client(sock: UdpSocket, server: SocketAddr, pilot: bool) -> Counted {
    let mut framer = Framer::new();
    let mut enc = Encoder::new();
    let mut c = Counter::default();
    let mut buf = vec![0u8; 65536];
    let end = Instant::now() + wall_limit();
    let mut armed = false;
    let mut took_off = false;
    let mut next_cmd = Instant::now();
    while !c.done {
        if pilot && Instant::now() >= next_cmd && !took_off {
            next_cmd = Instant::now() + Duration::from_millis(300);
            let (command, param1, param7) = if armed {
                (MavCmd::MAV_CMD_NAV_TAKEOFF, f32::NAN, 3.0)
            } else {
                (MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, 1.0, 0.0)
            };
            let m = MavMessage::COMMAND_LONG(mav::COMMAND_LONG_DATA {
                command,
                param1,
                param7,
                target_system: 1,
                target_component: 1,
                ..Default::default()
            });
            let mut out = Vec::new();
            enc.encode(&m, &mut out);
            sock.send_to(&out, server).await.unwrap();
        }
        let wait = Duration::from_millis(50).min(end.saturating_duration_since(Instant::now()));
        match timeout(wait, sock.recv_from(&mut buf)).await {
            Ok(Ok((n, _))) => framer.push(&buf[..n]),
            Ok(Err(e)) => panic!("udp client: {e}"),
            Err(_) if Instant::now() >= end => panic!("udp client: timed out (pilot {pilot})"),
            Err(_) => continue,
        }
        while let Some(p) = framer.next_packet() {
            let Some(m) = &p.message else { continue };
            match m {
                MavMessage::HEARTBEAT(h) => {
                    armed = h
                        .base_mode
                        .contains(mav::MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED);
                }
                MavMessage::COMMAND_ACK(a)
                    if a.command == MavCmd::MAV_CMD_NAV_TAKEOFF
                        && a.result == mav::MavResult::MAV_RESULT_ACCEPTED =>
                {
                    took_off = true;
                }
                _ => {}
            }
            c.take(m);
        }
    }
    c.out
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn ten_clients_get_every_stream_within_five_percent_of_its_rate() {
    // GIVEN the PX4 SITL at 2x on the paper world, with its two UDP links (the companion's
    // offboard link and a ground station's) and a TCP server for eight observers
    let world = qavoid_sitl::world::World::load(
        &std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs/worlds/paper.toml"),
    )
    .unwrap();
    let pilot_sock = UdpSocket::bind("127.0.0.1:0").await.unwrap();
    let gcs_sock = UdpSocket::bind("127.0.0.1:0").await.unwrap();
    let mut cfg = ServerConfig::new(Profile::Px4, 0);
    cfg.udp_links = vec![
        UdpLinkConfig {
            name: "offboard".into(),
            bind: "127.0.0.1:0".parse().unwrap(),
            send_to: Some(pilot_sock.local_addr().unwrap()),
        },
        UdpLinkConfig {
            name: "gcs".into(),
            bind: "127.0.0.1:0".parse().unwrap(),
            send_to: Some(gcs_sock.local_addr().unwrap()),
        },
    ];
    cfg.tcp_listen = Some("127.0.0.1:0".parse().unwrap());
    cfg.speedup = 2.0;
    let rates: BTreeMap<u32, (String, f64)> = cfg
        .stream_rates_hz
        .iter()
        .filter(|(_, hz)| **hz > 0.0)
        .map(|(name, hz)| {
            let id = MavMessage::message_id_from_name(name)
                .unwrap_or_else(|| panic!("stream {name} is not a message of the dialect"));
            (id, (name.clone(), *hz))
        })
        .collect();
    let server = Server::bind(cfg, Arc::new(world), qavoid_sitl::sim::SimConfig::default())
        .await
        .unwrap();
    let srv = start(server).await;
    let ep = &srv.endpoints;
    let (offboard, gcs, tcp) = (
        ep.local("offboard").unwrap(),
        ep.local("gcs").unwrap(),
        ep.local("tcp").unwrap(),
    );

    // WHEN the companion arms and takes off over its link, a ground station watches over its
    // own, and eight observers watch over TCP, all at once
    let mut clients = tokio::task::JoinSet::new();
    clients.spawn(udp_client(pilot_sock, offboard, true));
    clients.spawn(udp_client(gcs_sock, gcs, false));
    for _ in 0..8 {
        clients.spawn(tcp_observer(tcp));
    }
    let mut views = Vec::new();
    while let Some(r) = clients.join_next().await {
        views.push(r.expect("a client panicked"));
    }
    let stats = srv.stop().await;

    // THEN every client got every stream at its simulated rate, within 5 % (or one message)
    assert_eq!(views.len(), 10);
    let mut worst = 0.0f64;
    let mut misses = Vec::new();
    for (k, v) in views.iter().enumerate() {
        let secs = f64::from(v.window_ms) / 1000.0;
        for (id, (name, hz)) in &rates {
            let expected = hz * secs;
            let got = *v.per_id.get(id).unwrap_or(&0) as f64;
            let allowed = (RATE_TOLERANCE * expected).max(EDGE_MESSAGES);
            // A mode or arming change also sends a HEARTBEAT at once (as PX4 does): extra
            // ones, one per change the pilot caused (armed, then the take-off mode).
            let extra = if *id == HEARTBEAT_ID {
                STATE_CHANGES
            } else {
                0.0
            };
            worst = worst.max((expected - got).max(0.0) / expected);
            if got < expected - allowed || got > expected + allowed + extra {
                misses.push(format!(
                    "client {k}: {name} {got} in {secs:.2} s, expected {expected:.1} ± {allowed:.1}"
                ));
            }
        }
    }
    assert!(misses.is_empty(), "{}", misses.join("\n"));
    // AND the flight the companion commanded was seen by everyone (the same vehicle)
    assert!(
        views.iter().all(|v| v.saw_armed_in_air),
        "not every client saw the vehicle climb: {:?}",
        views.iter().map(|v| v.saw_armed_in_air).collect::<Vec<_>>()
    );
    // AND the SITL's own send drops (a full socket buffer on a loaded machine) stayed rare:
    // the rates above are the promise, this only says where a miss would come from
    assert!(
        stats.send_drops * 1000 <= stats.packets_sent,
        "{} of {} packets dropped by the SITL",
        stats.send_drops,
        stats.packets_sent
    );
    eprintln!(
        "10 clients, {} streams each: worst shortfall {:.2} %, {} packets sent, {} dropped",
        rates.len(),
        100.0 * worst,
        stats.packets_sent,
        stats.send_drops
    );
}
