//! The companion's sense-to-act latency over loopback UDP, and its CPU and memory while flying.
//!
//! A minimal peer (a vehicle hovering in OFFBOARD, armed, at 2 m) sends LOCAL_POSITION_NED,
//! ATTITUDE and OBSTACLE_DISTANCE; the companion runs exactly as in flight (`Link` +
//! `pilot::fly` + the mission + a policy). The policy proposes the current pose, so every pose
//! is "reached" and every arriving scan is a decision point.
//!
//! - `sense_to_act`: the peer sends a scan and waits for the setpoint it causes. Reported as
//!   p50 / p99 over 2000 samples (printed), plus criterion's estimate. A 40 Hz tick can also
//!   emit a setpoint inside the window (probability about 0.3 %): it can only make a sample
//!   shorter, never longer.
//! - `flight_cpu`: 10 Hz lidar, 50 Hz pose for 10 s: CPU time of the process (companion and the
//!   tiny peer together, an upper bound for the companion) and resident memory.
//!
//! The companion runs on its own thread with a current-thread runtime, as `qavoid fly` does;
//! the peer on the bench's thread.
//!
//! Run: `cargo bench --bench latency`.

use std::net::SocketAddr;
use std::sync::atomic::{AtomicU32, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use criterion::{criterion_group, criterion_main, Criterion};
use mavlink::dialects::ardupilotmega::*;
use mavlink::{MavHeader, MavlinkReader};
use qavoid::agent::policy::{Candidate, Policy, Proposal};
use qavoid::agent::Action;
use qavoid::fixtures::{mission_config, sitl_obstacle_distance};
use qavoid::link::address::Address;
use qavoid::link::connection::Link;
use qavoid::link::pilot::FlightReport;
use qavoid::mission::{AutopilotKind, MissionConfig};
use qavoid::pose::Pose;
use qavoid_sitl::contract::scan::Scan;
use tokio::net::UdpSocket;

/// Proposes staying where it is: every step is a decision point.
struct Stay;
impl Policy for Stay {
    fn propose(&mut self, scan: &Scan, pose: &Pose) -> Proposal {
        // Touch the scan as perception would (nearest in the field of view).
        let nearest = scan
            .beams
            .iter()
            .filter(|b| b.angle_deg.abs() <= 75.0)
            .filter_map(|b| b.range_m)
            .fold(f64::INFINITY, f64::min);
        Proposal {
            state_id: if nearest < 3.0 { 0 } else { 2233 },
            candidates: vec![Candidate {
                action: Action::Forward.into(),
                next: *pose,
            }],
        }
    }
}

fn enc(seq: &mut u8, m: &MavMessage) -> Vec<u8> {
    let mut b = Vec::new();
    let h = MavHeader {
        system_id: 1,
        component_id: 1,
        sequence: *seq,
    };
    *seq = seq.wrapping_add(1);
    mavlink::write_v2_msg(&mut b, h, m).unwrap();
    b
}

/// PX4's OFFBOARD (main mode 6) and AUTO_LOITER (main 4, sub 3) in HEARTBEAT.custom_mode.
const PX4_OFFBOARD: u32 = 6 << 16;
const PX4_HOLD: u32 = (4 << 16) | (3 << 24);

fn heartbeat(custom_mode: u32) -> MavMessage {
    MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode,
        mavtype: MavType::MAV_TYPE_QUADROTOR,
        autopilot: MavAutopilot::MAV_AUTOPILOT_PX4,
        base_mode: MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
            | MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED,
        system_status: MavState::MAV_STATE_ACTIVE,
        mavlink_version: 3,
    })
}

fn pose_msgs(ms: u32) -> [MavMessage; 2] {
    [
        MavMessage::LOCAL_POSITION_NED(LOCAL_POSITION_NED_DATA {
            time_boot_ms: ms,
            z: -2.0,
            ..Default::default()
        }),
        MavMessage::ATTITUDE(ATTITUDE_DATA {
            time_boot_ms: ms,
            ..Default::default()
        }),
    ]
}

fn scan_msg(us: u64) -> MavMessage {
    let mut d = [801u16; 72];
    for (i, x) in d.iter_mut().enumerate() {
        if i % 7 == 0 {
            *x = 250 + i as u16;
        }
    }
    MavMessage::OBSTACLE_DISTANCE(sitl_obstacle_distance(us, d))
}

/// The companion flying against the bench's peer socket.
struct Flight {
    peer: Arc<UdpSocket>,
    companion: SocketAddr,
    stop: Option<tokio::sync::oneshot::Sender<()>>,
    /// The custom mode the peer's HEARTBEAT reports.
    mode: Arc<AtomicU32>,
    report: std::sync::mpsc::Receiver<FlightReport>,
    tasks: Vec<tokio::task::JoinHandle<()>>,
}

impl Flight {
    /// Ends the flight as Ctrl-C does (the peer then reports Hold, as PX4 would after the
    /// companion's Hold command) and returns the companion's own report.
    async fn finish(mut self) -> Option<FlightReport> {
        if let Some(s) = self.stop.take() {
            let _ = s.send(());
        }
        self.mode.store(PX4_HOLD, Ordering::Relaxed);
        // The peer's tasks run on this runtime: wait without blocking it.
        let mut report = None;
        for _ in 0..300 {
            if let Ok(r) = self.report.try_recv() {
                report = Some(r);
                break;
            }
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
        for t in self.tasks {
            t.abort();
        }
        report
    }
}

/// Starts the companion flying against a peer socket, in its own thread with a
/// current-thread runtime (as `qavoid fly` runs: receive, decide and send on one thread, no
/// cross-thread wake-ups).
async fn start() -> Flight {
    let (stop_tx, stop_rx) = tokio::sync::oneshot::channel::<()>();
    let (report_tx, report_rx) = std::sync::mpsc::channel::<FlightReport>();
    let peer = Arc::new(UdpSocket::bind("127.0.0.1:0").await.unwrap());
    let addr: Address = format!("udpout:{}", peer.local_addr().unwrap())
        .parse()
        .unwrap();
    std::thread::spawn(move || {
        let rt = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()
            .unwrap();
        rt.block_on(async move {
            let link = Link::open(&addr, 1, None, None).await.unwrap();
            let _hb = link.start_heartbeat();
            let id = link.wait_autopilot(30.0).await.unwrap();
            let cfg = MissionConfig {
                max_decisions: None,
                ..mission_config(AutopilotKind::Px4)
            };
            let mut policy = Stay;
            let stopped = async {
                let _ = stop_rx.await;
            };
            if let Ok(r) = qavoid::link::pilot::fly(link, id, cfg, &mut policy, None, stopped).await
            {
                let _ = report_tx.send(r);
            }
        });
    });
    // Learn the companion's address from its first heartbeat.
    let mut buf = vec![0u8; 2048];
    let (_, companion) = peer.recv_from(&mut buf).await.unwrap();
    let mode = Arc::new(AtomicU32::new(PX4_OFFBOARD));
    let mut seq = 0u8;
    let t0 = Instant::now();
    for m in std::iter::once(heartbeat(PX4_OFFBOARD))
        .chain(pose_msgs(0))
        .chain(std::iter::once(scan_msg(0)))
    {
        peer.send_to(&enc(&mut seq, &m), companion).await.unwrap();
    }
    // Keep heartbeats and pose flowing in the background (2 Hz / 50 Hz).
    let p2 = peer.clone();
    let m2 = mode.clone();
    let tasks = vec![tokio::spawn(async move {
        let mut seq = 100u8;
        let mut tick = tokio::time::interval(Duration::from_millis(20));
        let mut n = 0u64;
        loop {
            tick.tick().await;
            n += 1;
            let ms = t0.elapsed().as_millis() as u32;
            if n.is_multiple_of(25) {
                let hb = heartbeat(m2.load(Ordering::Relaxed));
                let _ = p2.send_to(&enc(&mut seq, &hb), companion).await;
            }
            for m in pose_msgs(ms) {
                let _ = p2.send_to(&enc(&mut seq, &m), companion).await;
            }
        }
    })];
    Flight {
        peer,
        companion,
        stop: Some(stop_tx),
        mode,
        report: report_rx,
        tasks,
    }
}

fn quantiles_us(v: &mut [f64]) -> (f64, f64, f64) {
    v.sort_by(f64::total_cmp);
    let q = |q: f64| v[((v.len() as f64 - 1.0) * q).round() as usize];
    (q(0.5), q(0.99), q(1.0))
}

/// Sends one scan and waits for the next SET_POSITION_TARGET_LOCAL_NED.
async fn one_sample(
    peer: &UdpSocket,
    to: SocketAddr,
    seq: &mut u8,
    k: u64,
    buf: &mut [u8],
) -> Duration {
    let pkt = enc(seq, &scan_msg(k));
    let t = Instant::now();
    peer.send_to(&pkt, to).await.unwrap();
    loop {
        let (n, _) = peer.recv_from(buf).await.unwrap();
        let mut rd = MavlinkReader::new(&buf[..n]);
        if let Ok((_, MavMessage::SET_POSITION_TARGET_LOCAL_NED(_))) =
            rd.read_any_message::<MavMessage>()
        {
            return t.elapsed();
        }
    }
}

fn drain(peer: &UdpSocket, buf: &mut [u8]) {
    while peer.try_recv_from(buf).is_ok() {}
}

fn sense_to_act(c: &mut Criterion) {
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap();
    let flight = rt.block_on(start());
    let (peer, to) = (flight.peer.clone(), flight.companion);
    let mut buf = vec![0u8; 2048];
    let mut seq = 200u8;
    let mut k = 1_000_000u64;
    // Wait until the companion streams setpoints (it is in the avoidance loop).
    rt.block_on(async {
        let mut s = 150u8;
        for i in 0..20 {
            let _ = peer.send_to(&enc(&mut s, &scan_msg(1000 + i)), to).await;
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
    });
    let mut samples = Vec::with_capacity(2000);
    rt.block_on(async {
        for _ in 0..2000 {
            // Space the samples so the setpoints of the previous one are drained.
            tokio::time::sleep(Duration::from_millis(2)).await;
            drain(&peer, &mut buf);
            k += 10_000;
            samples.push(
                one_sample(&peer, to, &mut seq, k, &mut buf)
                    .await
                    .as_secs_f64()
                    * 1e6,
            );
        }
    });
    let (p50, p99, max) = quantiles_us(&mut samples);
    println!(
        "round trip over loopback UDP (peer sends a scan -> peer has the setpoint): p50 {p50:.1} us, p99 {p99:.1} us, max {max:.1} us ({} samples)",
        samples.len()
    );
    c.bench_function("sense_to_act_udp_round_trip", |b| {
        b.iter_custom(|iters| {
            rt.block_on(async {
                let mut total = Duration::ZERO;
                for _ in 0..iters {
                    tokio::time::sleep(Duration::from_millis(1)).await;
                    drain(&peer, &mut buf);
                    k += 10_000;
                    total += one_sample(&peer, to, &mut seq, k, &mut buf).await;
                }
                total
            })
        })
    });
    match rt.block_on(flight.finish()) {
        Some(mut r) if !r.sense_to_act_us.is_empty() => {
            let (p50, p99, max) = quantiles_us(&mut r.sense_to_act_us);
            println!(
                "sense_to_act in the companion (lidar frame read -> setpoint handed to the socket): p50 {p50:.1} us, p99 {p99:.1} us, max {max:.1} us ({} decisions)",
                r.sense_to_act_us.len()
            );
        }
        _ => println!("sense_to_act in the companion: no report (the flight did not end)"),
    }
}

fn proc_cpu_s() -> f64 {
    // utime + stime, fields 14 and 15 of /proc/self/stat, in clock ticks (100 Hz on Linux).
    let s = std::fs::read_to_string("/proc/self/stat").unwrap_or_default();
    let after = s.rsplit(')').next().unwrap_or("");
    let f: Vec<&str> = after.split_whitespace().collect();
    let t = |i: usize| f.get(i).and_then(|v| v.parse::<f64>().ok()).unwrap_or(0.0);
    (t(11) + t(12)) / 100.0
}

fn rss_mb() -> f64 {
    let s = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    s.lines()
        .find(|l| l.starts_with("VmRSS:"))
        .and_then(|l| l.split_whitespace().nth(1))
        .and_then(|v| v.parse::<f64>().ok())
        .map_or(f64::NAN, |kb| kb / 1024.0)
}

fn flight_cpu(_c: &mut Criterion) {
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap();
    let flight = rt.block_on(start());
    let (peer, to) = (flight.peer.clone(), flight.companion);
    let seconds = 10.0;
    let (cpu0, wall0) = (proc_cpu_s(), Instant::now());
    rt.block_on(async {
        let mut seq = 50u8;
        let mut tick = tokio::time::interval(Duration::from_millis(100));
        let mut buf = vec![0u8; 2048];
        let mut k = 0u64;
        while wall0.elapsed().as_secs_f64() < seconds {
            tick.tick().await;
            k += 100_000;
            let _ = peer.send_to(&enc(&mut seq, &scan_msg(k)), to).await;
            drain(&peer, &mut buf);
        }
    });
    let cpu = proc_cpu_s() - cpu0;
    let wall = wall0.elapsed().as_secs_f64();
    println!(
        "flight at 10 Hz lidar, 50 Hz pose, 20 Hz setpoints for {wall:.1} s: CPU {:.2} % of one core (companion + peer), resident memory {:.1} MB",
        100.0 * cpu / wall,
        rss_mb()
    );
    let _ = rt.block_on(flight.finish());
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(50).measurement_time(Duration::from_secs(5));
    targets = sense_to_act, flight_cpu
}
criterion_main!(benches);
