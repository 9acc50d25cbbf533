//! Who may command, on the companion's side and end to end: `qavoid fly --signing-key` against
//! the signed built-in SITL, and rogue senders injecting telemetry into the companion's socket
//! (signed and unsigned links). The SITL's own rejections are in the simulator's tests
//! (`sitl/tests/it/signing.rs`).

use std::net::SocketAddr;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use mav::MavMessage;
use mavlink::dialects::ardupilotmega as mav;
use qavoid::flight::link::address::Address;
use qavoid::flight::link::connection::Link;
use qavoid::flight::link::pilot::fly;
use qavoid::flight::mission::settings::FlightSettings;
use qavoid::flight::mission::Outcome;
use qavoid::offline::train::paper::TrainOptions;
use qavoid_sitl::autopilot::codec::Framer;
use qavoid_sitl::autopilot::{Profile, Server};
use qavoid_sitl::contract::scan::{Beam, Scan};
use qavoid_sitl::contract::signing::{unix_now_us, Accepted, SigningKey, Verifier};
use qavoid_sitl::fixtures::FrameSender;
use tokio::net::UdpSocket;

use crate::support::{loopback_config, open_link, qavoid, start, trained, Running};

fn key() -> SigningKey {
    SigningKey::from_passphrase("qavoid companion test key")
}

/// A 360-beam scan with returns at `range_m` within 10° of straight ahead (none: all clear).
fn scan_ahead(range_m: Option<f64>) -> Scan {
    let beams = (0..360)
        .map(|i| {
            let a = qavoid_sitl::contract::geometry::wrap_180(i as f64);
            Beam {
                angle_deg: a,
                range_m: if a.abs() <= 10.0 { range_m } else { None },
            }
        })
        .collect();
    Scan {
        beams,
        max_range_m: 8.0,
    }
}

fn obstacle_distance(range_m: Option<f64>) -> MavMessage {
    MavMessage::OBSTACLE_DISTANCE(qavoid_sitl::autopilot::codec::obstacle_distance(
        &scan_ahead(range_m),
        0,
    ))
}

fn position(north_m: f32, east_m: f32) -> MavMessage {
    MavMessage::LOCAL_POSITION_NED(mav::LOCAL_POSITION_NED_DATA {
        x: north_m,
        y: east_m,
        z: -2.0,
        ..Default::default()
    })
}

/// A scripted PX4 (system 1, component 1) at rest at (0, 0, -2 m) with a clear lidar: 20 Hz
/// HEARTBEAT, LOCAL_POSITION_NED, ATTITUDE and OBSTACLE_DISTANCE to whoever talked to it last,
/// signed with `key` if given. Keeps every frame the companion sent.
struct Autopilot {
    addr: SocketAddr,
    companion: Arc<Mutex<Option<SocketAddr>>>,
    received: Arc<Mutex<Vec<Vec<u8>>>>,
    task: tokio::task::JoinHandle<()>,
}

impl Drop for Autopilot {
    fn drop(&mut self) {
        self.task.abort();
    }
}

impl Autopilot {
    async fn start(key: Option<SigningKey>) -> Autopilot {
        let sock = Arc::new(UdpSocket::bind("127.0.0.1:0").await.unwrap());
        let addr = sock.local_addr().unwrap();
        let companion = Arc::new(Mutex::new(None::<SocketAddr>));
        let received = Arc::new(Mutex::new(Vec::new()));
        let (c, r) = (companion.clone(), received.clone());
        let task = tokio::spawn(async move {
            let mut out = FrameSender::new(key.as_ref(), 0);
            let mut tick = tokio::time::interval(Duration::from_millis(50));
            let mut buf = vec![0u8; 65536];
            loop {
                tokio::select! {
                    _ = tick.tick() => {
                        let Some(to) = *c.lock().unwrap() else { continue };
                        let hb = MavMessage::HEARTBEAT(mav::HEARTBEAT_DATA {
                            custom_mode: 3 << 16, // POSCTL
                            mavtype: mav::MavType::MAV_TYPE_QUADROTOR,
                            autopilot: mav::MavAutopilot::MAV_AUTOPILOT_PX4,
                            mavlink_version: 3,
                            ..Default::default()
                        });
                        let att = MavMessage::ATTITUDE(mav::ATTITUDE_DATA::default());
                        for m in [hb, position(0.0, 0.0), att, obstacle_distance(None)] {
                            let f = out.frame(1, 1, &m);
                            let _ = sock.send_to(&f, to).await;
                        }
                    }
                    got = sock.recv_from(&mut buf) => {
                        if let Ok((n, from)) = got {
                            *c.lock().unwrap() = Some(from);
                            r.lock().unwrap().push(buf[..n].to_vec());
                        }
                    }
                }
            }
        });
        Autopilot {
            addr,
            companion,
            received,
            task,
        }
    }

    fn companion(&self) -> SocketAddr {
        self.companion
            .lock()
            .unwrap()
            .expect("the companion has spoken")
    }
}

/// The companion connected to `ap` (optionally signing), once it has a pose and a scan.
async fn companion(ap: &Autopilot, key: Option<&SigningKey>) -> Arc<Link> {
    let addr: Address = format!("udpout:{}", ap.addr).parse().unwrap();
    let (link, hb, _) = open_link(&addr, 1, None, key, 5.0).await;
    // Detached: the task holds only a weak reference and ends with the link.
    drop(hb);
    let deadline = tokio::time::Instant::now() + Duration::from_secs(3);
    loop {
        {
            let mut t = link.shared.telemetry();
            let now = link.shared.now_s();
            if t.pos_ned_m.is_some() && t.refresh_scan(now) {
                break;
            }
        }
        assert!(
            tokio::time::Instant::now() < deadline,
            "no pose and scan within 3 s"
        );
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    link
}

/// Waits (up to 5 s of wall time: a loaded machine may be slow, never wrong) until `cond`.
async fn eventually(what: &str, mut cond: impl FnMut() -> bool) {
    let deadline = tokio::time::Instant::now() + Duration::from_secs(5);
    while !cond() {
        assert!(
            tokio::time::Instant::now() < deadline,
            "timed out waiting for {what}"
        );
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
}

/// The companion's view now: (north, east) and the nearest lidar return, metres.
fn view(link: &Link) -> ((f64, f64), Option<f64>) {
    let mut t = link.shared.telemetry();
    let now = link.shared.now_s();
    t.refresh_scan(now);
    let p = t.pos_ned_m.unwrap();
    let nearest = t
        .scan
        .beams
        .iter()
        .filter_map(|b| b.range_m)
        .fold(None, |m: Option<f64>, r| Some(m.map_or(r, |m| m.min(r))));
    ((p.x, p.y), nearest)
}

#[tokio::test]
async fn a_signed_companion_ignores_unsigned_and_wrongly_signed_telemetry_from_a_rogue() {
    // GIVEN a signed autopilot and a companion holding the key, at rest with a clear lidar
    let ap = Autopilot::start(Some(key())).await;
    let link = companion(&ap, Some(&key())).await;
    assert_eq!(view(&link), ((0.0, 0.0), None));
    // WHEN a rogue injects, with the autopilot's own ids, 5 unsigned OBSTACLE_DISTANCE (a wall
    // 0.5 m ahead), 5 unsigned LOCAL_POSITION_NED (10 m away) and 5 OBSTACLE_DISTANCE signed
    // with another key, into the companion's socket
    let rogue = UdpSocket::bind("127.0.0.1:0").await.unwrap();
    let mut unsigned = FrameSender::new(None, 0);
    let mut wrong = FrameSender::new(Some(&SigningKey::from_passphrase("not the key")), 0);
    for _ in 0..5 {
        for f in [
            unsigned.frame(1, 1, &obstacle_distance(Some(0.5))),
            unsigned.frame(1, 1, &position(10.0, 10.0)),
            wrong.frame(1, 1, &obstacle_distance(Some(0.5))),
        ] {
            rogue.send_to(&f, ap.companion()).await.unwrap();
        }
    }
    eventually(
        "the 15 rogue frames and 8 of the autopilot's counted",
        || {
            link.signing_counts()
                .is_some_and(|c| c.unsigned + c.bad_signature >= 15 && c.accepted_signed >= 8)
        },
    )
    .await;
    // THEN the companion still sees itself at rest with nothing ahead
    assert_eq!(view(&link), ((0.0, 0.0), None));
    // AND each rejection is counted by its reason, the autopilot's frames all accepted
    let c = link.signing_counts().expect("a signed link");
    assert_eq!((c.unsigned, c.bad_signature), (10, 5), "{c:?}");
    assert_eq!(c.replayed + c.stale + c.malformed, 0, "{c:?}");
    assert!(c.accepted_signed >= 8, "{c:?}");
    // AND everything the companion sent is signed with the key
    let mut v = Verifier::new(&key(), false);
    let sent = ap.received.lock().unwrap().clone();
    assert!(!sent.is_empty());
    for frame in &sent {
        let mut f = Framer::new();
        f.push(frame);
        while let Some(p) = f.next_packet() {
            assert!(
                matches!(
                    v.verify(&p.packet, unix_now_us()),
                    Ok(Accepted::Signed { .. })
                ),
                "the companion sent an unsigned or badly signed frame (message {})",
                p.msg_id
            );
        }
    }
}

#[tokio::test]
async fn on_an_unsigned_link_the_companion_listens_only_to_the_autopilots_system_and_component() {
    // GIVEN an unsigned autopilot (system 1) and the companion at rest with a clear lidar
    let ap = Autopilot::start(None).await;
    let link = companion(&ap, None).await;
    assert_eq!(view(&link), ((0.0, 0.0), None));
    // WHEN a rogue sends OBSTACLE_DISTANCE (a wall 0.5 m ahead) as component 2 of system 1 and
    // as system 42, and LOCAL_POSITION_NED as system 42 (5 each)
    let rogue = UdpSocket::bind("127.0.0.1:0").await.unwrap();
    let mut s = FrameSender::new(None, 0);
    for _ in 0..5 {
        for f in [
            s.frame(1, 2, &obstacle_distance(Some(0.5))),
            s.frame(42, 1, &obstacle_distance(Some(0.5))),
            s.frame(42, 1, &position(10.0, 10.0)),
        ] {
            rogue.send_to(&f, ap.companion()).await.unwrap();
        }
    }
    eventually("the 15 rogue frames counted", || {
        link.shared.telemetry().ignored_foreign >= 15
    })
    .await;
    // THEN the scan and the pose are unchanged, and all 15 are counted as foreign
    assert_eq!(view(&link), ((0.0, 0.0), None));
    assert_eq!(link.shared.telemetry().ignored_foreign, 15);
    assert_eq!(link.signing_counts(), None);
    // AND (what an unsigned link cannot stop, docs/RELIABILITY.md) a rogue that spoofs the
    // autopilot's own system and component is believed: only signing keeps it out
    let f = s.frame(1, 1, &obstacle_distance(Some(0.5)));
    rogue.send_to(&f, ap.companion()).await.unwrap();
    eventually("the spoofed wall believed", || {
        view(&link).1.is_some_and(|r| (r - 0.5).abs() < 0.05)
    })
    .await;
}

/// The built-in PX4 SITL at 4x with a signing key, on a free loopback port: (address, the
/// running server).
async fn signed_sitl(opts: &TrainOptions, key: SigningKey) -> (SocketAddr, Running) {
    let mut cfg = loopback_config(Profile::Px4, &["offboard"], 4.0);
    cfg.signing_key = Some(key);
    let server = Server::bind(cfg, opts.world.clone(), opts.sim.clone())
        .await
        .unwrap();
    let running = start(server);
    (running.local("offboard"), running)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_signed_companion_flies_a_signed_sitl_with_zero_rejections() {
    // GIVEN the paper world's table and the signed SITL
    let (opts, mut policy) = trained();
    let (addr, sitl) = signed_sitl(&opts, key()).await;
    // WHEN the companion, with the same key, takes off, flies 5 decisions and lands
    let address: Address = format!("udpout:{addr}").parse().unwrap();
    let (link, hb, id) = open_link(&address, 1, None, Some(&key()), 10.0).await;
    let missing = link.request_streams(Link::target_of(&id)).await.unwrap();
    assert!(missing.is_empty(), "{missing:?}");
    let cfg =
        qavoid::offline::env::mission_in(&FlightSettings::of(&opts.config), &opts.world, Some(5));
    let report = tokio::time::timeout(
        Duration::from_secs(90),
        fly(
            link.clone(),
            id,
            cfg,
            &mut policy,
            None,
            std::future::pending(),
        ),
    )
    .await
    .expect("the flight ends within 90 s")
    .unwrap();
    hb.abort();
    let stats = sitl.stop().await;
    // THEN it completes and lands
    assert_eq!(
        report.outcome,
        Outcome::Completed {
            interrupted: false,
            landed: true
        }
    );
    assert_eq!(report.stats.decisions, 5);
    assert_eq!(stats.collisions, 0);
    // AND neither side rejected a single frame, and both verified plenty
    let c = report.signing.expect("a signed link");
    assert_eq!(
        c.unsigned + c.bad_signature + c.replayed + c.stale + c.malformed,
        0,
        "companion: {c:?}"
    );
    assert!(c.accepted_signed > 100, "{c:?}");
    let s = stats.signing;
    assert_eq!(
        s.unsigned + s.bad_signature + s.replayed + s.stale + s.malformed,
        0,
        "SITL: {s:?}"
    );
    assert!(s.accepted_signed > 20, "{s:?}");
    assert_eq!(stats.misaddressed, 0);
    assert_eq!(report.ignored_foreign, 0);
}

#[test]
fn a_missing_or_empty_signing_key_file_exits_2_naming_the_file() {
    // GIVEN a missing key file and an empty one
    let d = tempfile::tempdir().unwrap();
    let missing = d.path().join("missing.key");
    let empty = d.path().join("empty.key");
    std::fs::write(&empty, "").unwrap();
    let qtable = d.path().join("no-table.json");
    for (args, file) in [
        (
            vec!["fly", "--signing-key", missing.to_str().unwrap()],
            &missing,
        ),
        (
            vec!["fly", "--signing-key", empty.to_str().unwrap()],
            &empty,
        ),
        (
            vec!["sitl", "--signing-key", empty.to_str().unwrap()],
            &empty,
        ),
    ] {
        let mut args = args;
        if args[0] == "fly" {
            args.extend(["--qtable", qtable.to_str().unwrap()]);
        }
        // WHEN `qavoid fly` / `qavoid sitl` is given it
        let o = qavoid(&args);
        // THEN it exits 2 before connecting or binding, naming the file
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(
            err.contains(file.to_str().unwrap()) && err.contains("--signing-key"),
            "{args:?}: {err}"
        );
    }
}
