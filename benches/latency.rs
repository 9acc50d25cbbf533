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
//! - `sense_to_act_with_10_monitor_clients`: the same, with the monitor serving 10 clients
//!   that read the event stream (plain HTTP) and one that never reads: the companion's own
//!   sense-to-act quantiles, and what the monitor dropped or skipped.
//! - `long_flight_memory` / `long_flight_memory_monitored`: 100,000 decisions as fast as the
//!   peer can answer, the decision log streamed to a file, the resident memory every 10,000
//!   (run each alone: `cargo bench --bench latency -- long_flight_memory`).
//!
//! The companion runs on its own thread with a current-thread runtime, as `qavoid fly` does;
//! the peer on the bench's thread.
//!
//! Run: `cargo bench --bench latency` (all), or name one (`-- sense_to_act_with`).

use std::net::SocketAddr;
use std::sync::atomic::{AtomicU32, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use criterion::{criterion_group, criterion_main, Criterion};
use mavlink::dialects::ardupilotmega::*;
use mavlink::{MavHeader, MavlinkReader};
use qavoid::flight::link::address::Address;
use qavoid::flight::link::connection::Link;
use qavoid::flight::link::pilot::FlightReport;
use qavoid::flight::mission::MissionConfig;
use qavoid::flight::policy::actions::Action;
use qavoid::flight::policy::proposal::{Candidate, Policy, Proposal};
use qavoid::flight::pose::Pose;
use qavoid::offline::fixtures::{mission_config, sitl_obstacle_distance};
use qavoid_sitl::contract::profile::Profile;
use qavoid_sitl::contract::scan::Scan;
use tokio::net::UdpSocket;

/// Proposes staying where it is: every step is a decision point. Counts its decisions.
struct Stay(Arc<AtomicU64>);
impl Policy for Stay {
    fn propose(&mut self, scan: &Scan, pose: &Pose) -> Proposal {
        self.0.fetch_add(1, Ordering::Relaxed);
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
    /// Decisions made so far.
    decisions: Arc<AtomicU64>,
    /// The monitor's address and counters, when one is attached.
    monitor: Option<(SocketAddr, Arc<qavoid::flight::feed::publish::Counters>)>,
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
    start_with(false, None).await
}

/// [`start`], with a monitor on a free loopback port and / or a decision log.
async fn start_with(monitor: bool, log: Option<std::path::PathBuf>) -> Flight {
    let decisions = Arc::new(AtomicU64::new(0));
    let counted = decisions.clone();
    let (mon_tx, mon_rx) = std::sync::mpsc::channel();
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
            // `qavoid fly`'s default ground rule: every scan pays for it, as in flight.
            link.shared.telemetry().ground = Some(qavoid::flight::ground::GroundFilter::default());
            let _hb = link.start_heartbeat();
            let id = link.wait_autopilot(30.0).await.unwrap();
            let cfg = MissionConfig {
                max_decisions: None,
                ..mission_config(Profile::Px4)
            };
            let mut policy = Stay(counted);
            let stopped = async {
                let _ = stop_rx.await;
            };
            let mut served = monitor.then(|| {
                let scene = qavoid::monitor::Scene::new(qavoid::monitor::Source::Fly, "bench");
                qavoid::monitor::Monitor::start(
                    "127.0.0.1:0".parse().unwrap(),
                    &scene,
                    qavoid::monitor::Decoder::new(None),
                )
                .unwrap()
            });
            let _ = mon_tx.send(
                served
                    .as_ref()
                    .map(|(m, _)| (m.addr(), m.counters().clone())),
            );
            if let Ok(r) = qavoid::flight::link::pilot::fly_monitored(
                link,
                id,
                cfg,
                &mut policy,
                log.as_deref(),
                served.as_mut().map(|(_, p)| p),
                stopped,
            )
            .await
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
        decisions,
        monitor: mon_rx.recv().unwrap(),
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
    if !wanted("sense_to_act_udp_round_trip") {
        return;
    }
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap();
    let flight = rt.block_on(start());
    let (peer, to) = (flight.peer.clone(), flight.companion);
    let mut buf = vec![0u8; 2048];
    let mut seq = 200u8;
    let mut k = 1_000_000u64;
    let mut samples = round_trips(&rt, &flight, &mut k);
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
    print_companion_latency(rt.block_on(flight.finish()), "");
}

/// Waits until the companion streams setpoints (it is in the avoidance loop), then times
/// 2000 round trips, 2 ms apart, microseconds.
fn round_trips(rt: &tokio::runtime::Runtime, flight: &Flight, k: &mut u64) -> Vec<f64> {
    let (peer, to) = (flight.peer.clone(), flight.companion);
    let mut buf = vec![0u8; 2048];
    let mut seq = 100u8;
    rt.block_on(async {
        let mut s = 150u8;
        for i in 0..20 {
            let _ = peer.send_to(&enc(&mut s, &scan_msg(1000 + i)), to).await;
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
        let mut samples = Vec::with_capacity(2000);
        for _ in 0..2000 {
            // Space the samples so the setpoints of the previous one are drained.
            tokio::time::sleep(Duration::from_millis(2)).await;
            drain(&peer, &mut buf);
            *k += 10_000;
            samples.push(
                one_sample(&peer, to, &mut seq, *k, &mut buf)
                    .await
                    .as_secs_f64()
                    * 1e6,
            );
        }
        samples
    })
}

fn print_companion_latency(r: Option<FlightReport>, with: &str) {
    match r {
        Some(r) if r.sense_to_act_us.count > 0 => {
            let h = &r.sense_to_act_us;
            let q = |q: f64| h.quantile_us(q).unwrap_or(f64::NAN);
            println!(
                "sense_to_act in the companion{with} (lidar frame read -> setpoint handed to the socket): p50 {:.1} us, p99 {:.1} us, max {:.1} us ({} decisions; quantiles to a 12 % bin)",
                q(0.5),
                q(0.99),
                q(1.0),
                h.count
            );
        }
        _ => println!("sense_to_act in the companion{with}: no report (the flight did not end)"),
    }
}

/// Is this bench asked for (`cargo bench --bench latency -- NAME`; none named: all)?
fn wanted(name: &str) -> bool {
    let filters: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| !a.starts_with('-'))
        .collect();
    filters.is_empty() || filters.iter().any(|f| name.contains(f.as_str()))
}

/// Reads the monitor's event stream (plain HTTP) until `stop`; returns the bytes read.
fn sse_client(addr: SocketAddr, read: bool, stop: Arc<AtomicU32>) -> u64 {
    use std::io::{Read, Write};
    let mut s = std::net::TcpStream::connect(addr).unwrap();
    write!(s, "GET /events HTTP/1.1\r\nHost: {addr}\r\n\r\n").unwrap();
    s.set_read_timeout(Some(Duration::from_millis(100)))
        .unwrap();
    let mut buf = vec![0u8; 65536];
    let mut total = 0u64;
    while stop.load(Ordering::Relaxed) == 0 {
        if read {
            if let Ok(n) = s.read(&mut buf) {
                total += n as u64;
            }
        } else {
            std::thread::sleep(Duration::from_millis(100));
        }
    }
    total
}

fn sense_to_act_with_10_monitor_clients(_c: &mut Criterion) {
    if !wanted("sense_to_act_with_10_monitor_clients") {
        return;
    }
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap();
    let flight = rt.block_on(start_with(true, None));
    let (addr, counters) = flight.monitor.clone().expect("a monitor");
    let stop = Arc::new(AtomicU32::new(0));
    let clients: Vec<_> = (0..11)
        .map(|i| {
            let stop = stop.clone();
            // Client 10 never reads: its socket fills and it must not slow anyone.
            std::thread::spawn(move || sse_client(addr, i < 10, stop))
        })
        .collect();
    let mut k = 1_000_000u64;
    let mut samples = round_trips(&rt, &flight, &mut k);
    let (p50, p99, max) = quantiles_us(&mut samples);
    println!(
        "with 10 monitor clients reading and 1 stuck: round trip over loopback UDP p50 {p50:.1} us, p99 {p99:.1} us, max {max:.1} us ({} samples)",
        samples.len()
    );
    print_companion_latency(rt.block_on(flight.finish()), " with 10 monitor clients");
    stop.store(1, Ordering::Relaxed);
    let bytes: Vec<u64> = clients.into_iter().map(|c| c.join().unwrap()).collect();
    let get = qavoid::flight::feed::publish::Counters::get;
    println!(
        "monitor: {} samples published, {} dropped at the queue, {} frames sent to {} clients, {} skipped by lagging clients; bytes read per reading client: min {} max {}",
        get(&counters.published),
        get(&counters.dropped_queue),
        get(&counters.frames),
        get(&counters.clients_total),
        get(&counters.skipped_lag),
        bytes[..10].iter().min().unwrap(),
        bytes[..10].iter().max().unwrap()
    );
}

fn long_flight_memory(_c: &mut Criterion) {
    long_flight("long_flight_memory", false);
}

fn long_flight_memory_monitored(_c: &mut Criterion) {
    long_flight("long_flight_memory_monitored", true);
}

/// 100,000 decisions as fast as the peer answers, the decision log streamed to a temporary
/// file; the process's resident memory every 10,000 decisions.
fn long_flight(name: &str, monitor: bool) {
    // Only when named: two long flights in one process would share one allocator's memory.
    if !std::env::args().skip(1).any(|a| a == name) {
        return;
    }
    const DECISIONS: u64 = 100_000;
    const EVERY: u64 = 10_000;
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap();
    let dir = std::env::temp_dir().join(format!("qavoid-bench-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let log = dir.join("decisions.jsonl");
    let flight = rt.block_on(start_with(monitor, Some(log.clone())));
    let stop = Arc::new(AtomicU32::new(0));
    let client = flight.monitor.clone().map(|(addr, _)| {
        let stop = stop.clone();
        std::thread::spawn(move || sse_client(addr, true, stop))
    });
    let (peer, to) = (flight.peer.clone(), flight.companion);
    let decisions = flight.decisions.clone();
    let t0 = Instant::now();
    let mut rss = vec![(decisions.load(Ordering::Relaxed), rss_mb())];
    rt.block_on(async {
        let mut buf = vec![0u8; 2048];
        let mut seq = 0u8;
        let mut k = 10_000_000u64;
        let mut next = EVERY;
        while decisions.load(Ordering::Relaxed) < DECISIONS {
            k += 1_000;
            // A lost datagram must not stall the flight: wait at most 50 ms for the setpoint.
            let _ = tokio::time::timeout(
                Duration::from_millis(50),
                one_sample(&peer, to, &mut seq, k, &mut buf),
            )
            .await;
            let n = decisions.load(Ordering::Relaxed);
            if n >= next {
                rss.push((n, rss_mb()));
                next += EVERY;
            }
        }
    });
    let wall = t0.elapsed().as_secs_f64();
    let r = rt.block_on(flight.finish());
    stop.store(1, Ordering::Relaxed);
    if let Some(c) = client {
        let _ = c.join();
    }
    let log_mb = std::fs::metadata(&log).map_or(0.0, |m| m.len() as f64 / 1e6);
    let _ = std::fs::remove_dir_all(&dir);
    println!(
        "{name}: {} decisions in {wall:.1} s, decision log {log_mb:.1} MB; resident memory (MB) by decisions:",
        decisions.load(Ordering::Relaxed)
    );
    for (n, mb) in &rss {
        println!("  {n:>7}  {mb:6.2}");
    }
    let after_warmup: Vec<f64> = rss.iter().skip(2).map(|r| r.1).collect();
    let (lo, hi) = after_warmup
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
            (a.min(*v), b.max(*v))
        });
    println!(
        "  after warm-up (from {} decisions): {lo:.2} .. {hi:.2} MB, spread {:.2} MB",
        rss.get(2).map_or(0, |r| r.0),
        hi - lo
    );
    print_companion_latency(r, if monitor { " (monitored)" } else { "" });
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
    if !wanted("flight_cpu") {
        return;
    }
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
    targets = sense_to_act, flight_cpu, sense_to_act_with_10_monitor_clients, long_flight_memory, long_flight_memory_monitored
}
criterion_main!(benches);
