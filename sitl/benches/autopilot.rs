//! The MAVLink autopilot's throughput and cost, on the real simulator, one core.
//!
//! `cargo bench -p qavoid-sitl --bench autopilot` prints:
//! - the speedup reachable with every telemetry stream and the lidar streaming (OBSTACLE_DISTANCE
//!   10 Hz and eight DISTANCE_SENSOR sectors 10 Hz added to the PX4 defaults), the vehicle
//!   armed and hovering among obstacles, a client draining the UDP link;
//! - the CPU share of real-time mode (speedup 1) over 10 s.
//!
//! The server runs on a tokio current-thread runtime (one core); the client is a plain thread.
//! CPU time is the process's utime + stime from /proc/self/stat (Linux), so it includes the
//! client's receive loop: an upper bound for the server alone.

use std::net::UdpSocket;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use qavoid_sitl::autopilot::codec::Encoder;
use qavoid_sitl::autopilot::mav::{MavCmd, MavMessage, COMMAND_LONG_DATA};
use qavoid_sitl::autopilot::{Profile, RunStats, Server, ServerConfig, Spawn};
use qavoid_sitl::sim::SimConfig;

const WORLD: &str = r#"
name = "bench"
altitude_m = 2.5
bounds = { north_min_m = -10.0, north_max_m = 10.0, east_min_m = -10.0, east_max_m = 10.0 }
spawn = { north_min_m = -1.0, north_max_m = 1.0, east_min_m = -1.0, east_max_m = 1.0 }
[[obstacles]]
type = "cylinder"
north_m = 3.0
east_m = 2.0
radius_m = 0.4
height_m = 4.0
[[obstacles]]
type = "cylinder"
north_m = -3.0
east_m = -2.5
radius_m = 0.5
height_m = 4.0
[[obstacles]]
type = "box"
north_m = 0.0
east_m = 5.0
half_length_m = 1.0
half_width_m = 0.5
yaw_deg = 30.0
height_m = 3.0
[[obstacles]]
type = "wall"
from = [-10.1, -10.1]
to = [-10.1, 10.1]
thickness_m = 0.2
height_m = 4.0
[[obstacles]]
type = "wall"
from = [-10.1, 10.1]
to = [10.1, 10.1]
thickness_m = 0.2
height_m = 4.0
[[obstacles]]
type = "wall"
from = [10.1, 10.1]
to = [10.1, -10.1]
thickness_m = 0.2
height_m = 4.0
[[obstacles]]
type = "wall"
from = [10.1, -10.1]
to = [-10.1, -10.1]
thickness_m = 0.2
height_m = 4.0
"#;

fn cpu_s() -> f64 {
    let s = std::fs::read_to_string("/proc/self/stat").unwrap_or_default();
    // Fields after the command name (which may contain spaces) start after the last ')'.
    let rest = s.rsplit(')').next().unwrap_or("");
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks = |i: usize| f.get(i).and_then(|x| x.parse::<f64>().ok()).unwrap_or(0.0);
    // utime and stime are fields 14 and 15 of the whole line: 11 and 12 after the ')'.
    (ticks(11) + ticks(12)) / 100.0
}

/// Runs the server at `speedup` for `wall` seconds; returns its stats, the process CPU seconds
/// used and the packets the client received.
fn run(speedup: f64, wall: Duration) -> (RunStats, f64, u64) {
    let w = qavoid_sitl::fixtures::world_from_toml("bench", WORLD);
    let sink = UdpSocket::bind("127.0.0.1:0").unwrap();
    sink.set_read_timeout(Some(Duration::from_millis(50)))
        .unwrap();
    let mut cfg = ServerConfig::loopback_udp(Profile::Px4, sink.local_addr().unwrap());
    cfg.speedup = speedup;
    cfg.spawn = Some(Spawn {
        north_m: 0.0,
        east_m: 0.0,
        yaw_deg: 0.0,
    });
    cfg.behaviour.distance_sensor = true;
    cfg.stream_rates_hz.insert("DISTANCE_SENSOR".into(), 10.0);
    cfg.stream_rates_hz.insert("HOME_POSITION".into(), 1.0);
    let done = Arc::new(AtomicBool::new(false));
    let got = Arc::new(AtomicU64::new(0));
    let client = {
        let (done, got) = (done.clone(), got.clone());
        std::thread::spawn(move || {
            // Drains the link; every 0.5 s asks to arm and take off, so the vehicle flies
            // (hovering at MIS_TAKEOFF_ALT) for most of the run.
            let mut buf = [0u8; 65536];
            let mut enc = Encoder::new();
            let mut last_cmd = Instant::now() - Duration::from_secs(1);
            while !done.load(Ordering::Relaxed) {
                if let Ok((_, from)) = sink.recv_from(&mut buf) {
                    got.fetch_add(1, Ordering::Relaxed);
                    if last_cmd.elapsed() >= Duration::from_millis(500) {
                        last_cmd = Instant::now();
                        for (cmd, p1) in [
                            (MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, 1.0),
                            (MavCmd::MAV_CMD_NAV_TAKEOFF, f32::NAN),
                        ] {
                            let mut out = Vec::new();
                            enc.encode(
                                &MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
                                    command: cmd,
                                    param1: p1,
                                    param7: f32::NAN,
                                    target_system: 1,
                                    target_component: 1,
                                    ..Default::default()
                                }),
                                &mut out,
                            );
                            let _ = sink.send_to(&out, from);
                        }
                    }
                }
            }
        })
    };
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap();
    let cpu0 = cpu_s();
    let stats = rt.block_on(async {
        let server = Server::bind(cfg, w, SimConfig::default()).await.unwrap();
        server.run(tokio::time::sleep(wall)).await.unwrap()
    });
    let cpu = cpu_s() - cpu0;
    done.store(true, Ordering::Relaxed);
    client.join().unwrap();
    (stats, cpu, got.load(Ordering::Relaxed))
}

fn main() {
    // `cargo bench` passes --bench; `cargo test --benches` runs it briefly.
    let quick = !std::env::args().any(|a| a == "--bench");
    let secs = if quick { 1 } else { 10 };
    println!("autopilot bench ({secs} s per run, one core, real simulator, all streams + lidar)");
    for speedup in [1.0, 1000.0] {
        let t = Instant::now();
        let (s, cpu, got) = run(speedup, Duration::from_secs(secs));
        let wall = t.elapsed().as_secs_f64();
        println!(
            "speedup asked {speedup:>6}: achieved {:>7.1}x, {:.1} s simulated, CPU {:>5.1}% of a core, \
             {} packets sent ({:.0}/s), {} received, {} drops, {} scans, {} physics steps",
            s.achieved_speedup,
            s.sim_time_s,
            100.0 * cpu / wall,
            s.packets_sent,
            s.packets_sent as f64 / wall,
            got,
            s.send_drops,
            s.scans,
            s.physics_steps
        );
    }
}
