//! Sense-to-act at the cruise decision rate (issue 19), measured in a real flight: the
//! `qavoid sitl` ArduPilot profile (8 DISTANCE_SENSOR sectors at 10 Hz, LOCAL_POSITION_NED and
//! ATTITUDE streamed) in ArduPilot's post field (`tests/peers/posts_world.toml`), and `qavoid
//! fly --waypoints` flying the first BendyRuler leg (40 m north and back) in cruise mode, five
//! decisions per second of the vehicle's clock. The companion times itself from the moment a
//! lidar frame is read off the link to the moment the setpoint of the decision that used it is
//! handed to the socket, and prints the quantiles at the end of the flight; this bench runs
//! the flight and prints them, for two tables of the same design:
//!
//! - `configs/cruise-arducopter.toml` as shipped: trained on 72 sectors, reading ArduPilot's 8
//!   through its sector map (the map's carving and its 72 x 6 rays are in every decision);
//! - the same design trained on the 8 sectors themselves (`--sensor distance_sensor8`): no map.
//!
//! The difference is what the sector map costs a decision. The SITL runs at speed-up 2 (the
//! companion keeps the vehicle's clock, so the flight is the same as at 1x, in half the time).
//!
//! Run: `cargo bench --bench cruise_latency` (about a minute: two trainings and two flights).

use std::io::Write;
use std::net::TcpListener;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn bin() -> &'static str {
    env!("CARGO_BIN_EXE_qavoid")
}

/// One seed of `configs/cruise-arducopter.toml` for `sensor` (`None`: as shipped) into `dir`.
fn train(dir: &Path, sensor: Option<&str>) -> PathBuf {
    let mut cmd = Command::new(bin());
    cmd.current_dir(root())
        .args([
            "train",
            "--config",
            "configs/cruise-arducopter.toml",
            "--seeds",
            "1",
        ])
        .arg("--out")
        .arg(dir);
    if let Some(s) = sensor {
        cmd.args(["--sensor", s]);
    }
    let out = cmd.output().expect("qavoid train runs");
    assert!(
        out.status.success(),
        "qavoid train: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    dir.join("seed-1/qtable.json")
}

/// A SITL instance whose TCP port (5760 + 10 N) is free now.
fn free_instance() -> u32 {
    (30..90)
        .find(|n| TcpListener::bind(("127.0.0.1", 5760 + 10 * *n as u16)).is_ok())
        .expect("a free SITL instance between 30 and 89")
}

struct Sitl(Child);

impl Drop for Sitl {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// The figures of one flight: the companion's sense-to-act line and its summary.
fn fly(table: &Path, legs: &Path) -> String {
    let n = free_instance();
    let _sitl = Sitl(
        Command::new(bin())
            .current_dir(root())
            .args([
                "sitl",
                "--profile",
                "ardupilot",
                "--world",
                "tests/peers/posts_world.toml",
            ])
            .args([
                "--vehicle",
                "tests/peers/cruise_vehicle.toml",
                "--speedup",
                "2",
            ])
            .args(["--instance", &n.to_string()])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("qavoid sitl starts"),
    );
    std::thread::sleep(std::time::Duration::from_secs(1));
    let out = Command::new(bin())
        .current_dir(root())
        .args([
            "fly",
            "--connect",
            &format!("tcpout:127.0.0.1:{}", 5760 + 10 * n),
        ])
        .arg("--qtable")
        .arg(table)
        .args([
            "--altitude",
            "3",
            "--unreachable-after-s",
            "30",
            "--waypoints",
        ])
        .arg(legs)
        .output()
        .expect("qavoid fly runs");
    let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(
        out.status.success(),
        "qavoid fly: {stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    stdout
        .lines()
        .filter(|l| l.contains("sense-to-act") || l.contains("waypoints reached"))
        .map(str::trim)
        .collect::<Vec<_>>()
        .join("\n    ")
}

fn main() {
    if std::env::args().any(|a| a == "--list") {
        return;
    }
    let dir = tempfile::tempdir().expect("a temporary directory");
    let legs = dir.path().join("first-leg.toml");
    std::fs::File::create(&legs)
        .and_then(|mut f| {
            f.write_all(
                b"acceptance_radius_m = 1.0\nend = \"land\"\n\
                  [[waypoint]]\nnorth_m = 40.0\neast_m = 0.0\n\
                  [[waypoint]]\nnorth_m = 0.0\neast_m = 0.0\n",
            )
        })
        .expect("the legs file is written");
    let load = std::fs::read_to_string("/proc/loadavg").unwrap_or_default();
    println!(
        "machine load (1, 5, 15 min): {}",
        load.split_whitespace()
            .take(3)
            .collect::<Vec<_>>()
            .join(" ")
    );
    for (name, sensor) in [
        (
            "configs/cruise-arducopter.toml (72 sectors through the sector map)",
            None,
        ),
        (
            "the same design on the 8 sectors (--sensor distance_sensor8, no map)",
            Some("distance_sensor8"),
        ),
    ] {
        let table = train(&dir.path().join(sensor.unwrap_or("map")), sensor);
        println!("cruise_sense_to_act, {name}:\n    {}", fly(&table, &legs));
    }
}
