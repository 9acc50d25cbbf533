//! `qavoid fly` as a process against `qavoid sitl` as a process, over loopback UDP on free
//! ports: how a flight ends on SIGTERM and SIGHUP (as on Ctrl-C), the altitude it holds, and
//! what it says before arming a paper table on ArduPilot's 8 proximity sectors.

use std::io::{BufRead, BufReader, Read};
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStderr, Command, Stdio};
use std::time::{Duration, Instant};

use crate::support::trained;

/// A child process killed when dropped (a failed test leaves nothing running).
struct Proc(Child);

impl Drop for Proc {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// A free loopback UDP port (bound, read, released).
fn free_udp_port() -> u16 {
    std::net::UdpSocket::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// A free loopback TCP port.
fn free_tcp_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// `qavoid sitl ARGS` at 4x speed without a GCS link, once it says it is serving.
fn sitl(args: &[&str]) -> Proc {
    let mut child = Command::new(env!("CARGO_BIN_EXE_qavoid"))
        .arg("sitl")
        .args(["--speedup", "4", "--no-gcs"])
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .expect("qavoid sitl starts");
    let mut out = BufReader::new(child.stdout.take().unwrap());
    let mut seen = String::new();
    loop {
        let mut line = String::new();
        if out.read_line(&mut line).unwrap() == 0 {
            panic!("qavoid sitl ended before serving:\n{seen}");
        }
        seen.push_str(&line);
        if line.contains("to stop.") {
            break;
        }
    }
    // Keep draining its stdout so the pipe never fills.
    std::thread::spawn(move || {
        let _ = std::io::copy(&mut out, &mut std::io::sink());
    });
    Proc(child)
}

/// The PX4-profile SITL sending its offboard link to a free port; the address `fly` listens on.
fn px4_sitl() -> (Proc, String) {
    let port = free_udp_port();
    let send = format!("127.0.0.1:{port}");
    let p = sitl(&[
        "--profile",
        "px4",
        "--offboard-bind",
        "127.0.0.1:0",
        "--offboard-send",
        &send,
    ]);
    (p, format!("udpin:127.0.0.1:{port}"))
}

/// The paper's table (the demo's recipe), saved into `dir`.
fn paper_table(dir: &Path) -> PathBuf {
    let (_, policy) = trained();
    let p = dir.join("qtable.json");
    policy.table.save(&p).unwrap();
    p
}

/// Starts `qavoid fly` with `args`, stdout and stderr piped.
fn fly(args: &[&str]) -> Child {
    Command::new(env!("CARGO_BIN_EXE_qavoid"))
        .arg("fly")
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("qavoid fly starts")
}

/// Reads `err` up to the first line containing `needle`, returning everything read; panics
/// after `within`.
fn read_until(err: &mut BufReader<ChildStderr>, needle: &str, within: Duration) -> String {
    let t0 = Instant::now();
    let mut seen = String::new();
    loop {
        let mut line = String::new();
        if err.read_line(&mut line).unwrap() == 0 {
            panic!("the flight's stderr ended before `{needle}`:\n{seen}");
        }
        seen.push_str(&line);
        if line.contains(needle) {
            return seen;
        }
        assert!(
            t0.elapsed() < within,
            "no `{needle}` within {within:?}:\n{seen}"
        );
    }
}

/// The decision lines of a decision log.
fn decisions(log: &Path) -> Vec<serde_json::Value> {
    std::fs::read_to_string(log)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .filter(|v: &serde_json::Value| v["event"] == "decision")
        .collect()
}

#[test]
fn sigterm_and_sighup_end_a_flight_as_ctrl_c_does() {
    let d = tempfile::tempdir().unwrap();
    let table = paper_table(d.path());
    for signal in ["TERM", "HUP"] {
        // GIVEN a flight far too long to end by itself, against `qavoid sitl`
        let (_sitl, connect) = px4_sitl();
        let (log, tlog) = (
            d.path().join(format!("{signal}.jsonl")),
            d.path().join(format!("{signal}.tlog")),
        );
        let mut child = fly(&[
            "--connect",
            &connect,
            "--qtable",
            table.to_str().unwrap(),
            "--steps",
            "100000",
            "--log",
            log.to_str().unwrap(),
            "--tlog",
            tlog.to_str().unwrap(),
            "-v",
        ]);
        let mut err = BufReader::new(child.stderr.take().unwrap());
        let before = read_until(&mut err, "decision   3", Duration::from_secs(90));
        // WHEN it gets SIGTERM (systemd, `timeout`, a container stop) or SIGHUP (a closed
        // terminal)
        let k = Command::new("kill")
            .args([&format!("-{signal}"), &child.id().to_string()])
            .status()
            .unwrap();
        assert!(k.success());
        let mut rest = String::new();
        err.read_to_string(&mut rest).unwrap();
        let out = child.wait_with_output().unwrap();
        let stdout = String::from_utf8_lossy(&out.stdout);
        // THEN it holds, flushes both logs, prints the summary and exits 0
        assert!(out.status.success(), "SIG{signal}: {stdout}\n{rest}");
        assert!(rest.contains("interrupted: ending the flight"), "{rest}");
        assert!(
            stdout.contains("flight completed (interrupted), holding"),
            "{stdout}"
        );
        assert!(stdout.contains("closest return "), "{stdout}");
        assert!(decisions(&log).len() >= 3, "SIG{signal}: the decision log");
        assert!(!qavoid_sitl::contract::tlog::read_checked(&tlog)
            .unwrap()
            .is_empty());
        // AND a log written to a pipe holds no colour codes
        assert!(!before.contains('\u{1b}') && !rest.contains('\u{1b}'));
    }
}

#[test]
fn a_companion_killed_with_sigkill_keeps_every_decision_it_logged() {
    // GIVEN a long flight against `qavoid sitl`, logging its decisions
    let d = tempfile::tempdir().unwrap();
    let table = paper_table(d.path());
    let (_sitl, connect) = px4_sitl();
    let log = d.path().join("killed.jsonl");
    let mut child = fly(&[
        "--connect",
        &connect,
        "--qtable",
        table.to_str().unwrap(),
        "--steps",
        "100000",
        "--log",
        log.to_str().unwrap(),
        "-v",
    ]);
    let mut err = BufReader::new(child.stderr.take().unwrap());
    // (decision 3 is logged before decision 4 is printed)
    read_until(&mut err, "decision   4", Duration::from_secs(90));
    // WHEN it is killed outright (kill -9, the OOM killer, a power cut of the computer alone)
    child.kill().unwrap();
    let _ = child.wait();
    // THEN the decision log holds every decision it printed, each line whole JSON (nothing
    // was left in a buffer)
    let n = decisions(&log).len();
    assert!(n >= 3, "{n} decisions in the log of a killed companion");
}

#[test]
fn the_asked_altitude_is_held_within_the_autopilots_tolerance() {
    // GIVEN the paper's table and `qavoid sitl`
    let d = tempfile::tempdir().unwrap();
    let table = paper_table(d.path());
    for altitude_m in [2.0, 3.0] {
        let (_sitl, connect) = px4_sitl();
        let log = d.path().join(format!("alt-{altitude_m}.jsonl"));
        // WHEN `qavoid fly --altitude A` flies 12 decisions
        let out = fly(&[
            "--connect",
            &connect,
            "--qtable",
            table.to_str().unwrap(),
            "--altitude",
            &altitude_m.to_string(),
            "--steps",
            "12",
            "--log",
            log.to_str().unwrap(),
        ])
        .wait_with_output()
        .unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        // THEN every move is set at A, and from the second decision on the vehicle decides
        // within 0.15 m of it (take-off ends within 0.3 m: the first decision may be below)
        let ds = decisions(&log);
        assert_eq!(ds.len(), 12);
        for (i, dec) in ds.iter().enumerate() {
            let next_alt_m = -dec["next"]["pos_ned_m"][2].as_f64().unwrap();
            assert!(
                (next_alt_m - altitude_m).abs() < 1e-9,
                "setpoint {next_alt_m}"
            );
            let alt_m = -dec["pose"]["pos_ned_m"][2].as_f64().unwrap();
            if i >= 1 {
                assert!(
                    (alt_m - altitude_m).abs() <= 0.15,
                    "decision {}: at {alt_m:.2} m, asked {altitude_m} m",
                    i + 1
                );
            }
        }
    }
}

#[test]
fn a_paper_table_on_ardupilots_8_proximity_sectors_is_warned_about_before_arming() {
    // GIVEN the paper's table (trained on 1° beams) and the ArduPilot-profile SITL, whose
    // proximity comes as 8 DISTANCE_SENSOR sectors
    let d = tempfile::tempdir().unwrap();
    let table = paper_table(d.path());
    let port = free_tcp_port();
    let tcp = format!("127.0.0.1:{port}");
    let _sitl = sitl(&["--profile", "ardupilot", "--tcp", &tcp]);
    // WHEN flown
    let mut child = fly(&[
        "--connect",
        &format!("tcpout:{tcp}"),
        "--qtable",
        table.to_str().unwrap(),
        "--steps",
        "1",
        "--land-at-end",
    ]);
    let mut err = BufReader::new(child.stderr.take().unwrap());
    let seen = read_until(
        &mut err,
        "pre-flight: the paper's table",
        Duration::from_secs(60),
    );
    let mut rest = String::new();
    err.read_to_string(&mut rest).unwrap();
    let _ = child.wait();
    // THEN the warning says what it loses and what to train, before the vehicle is armed
    assert!(
        !seen.contains(", armed"),
        "armed before the warning:\n{seen}"
    );
    let warning = seen.lines().last().unwrap();
    assert!(
        warning.contains("beams 45° apart")
            && warning.contains("seen late or not at all")
            && warning.contains("--sensor distance_sensor8"),
        "{warning}"
    );
    assert_eq!(
        (seen.clone() + &rest)
            .matches("pre-flight: the paper's")
            .count(),
        1
    );
}

#[test]
fn a_goal_table_for_other_sectors_is_refused_once_naming_the_command_that_trains_the_right_one() {
    // GIVEN a goal table trained on 72 OBSTACLE_DISTANCE sectors (briefly: only its kind
    // matters) and the ArduPilot-profile SITL, which sends 8 proximity sectors
    let d = tempfile::tempdir().unwrap();
    let config = Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/goal.toml");
    let mut o = qavoid::offline::train::design::DesignTrainOptions::from_file(&config, 1).unwrap();
    o.episodes = Some(50);
    let table = d.path().join("goal.json");
    qavoid::offline::train::design::train(&o, &mut |_| {})
        .unwrap()
        .table
        .save(&table)
        .unwrap();
    let tcp = format!("127.0.0.1:{}", free_tcp_port());
    let _sitl = sitl(&["--profile", "ardupilot", "--tcp", &tcp]);
    // WHEN flown to a goal there
    let out = fly(&[
        "--connect",
        &format!("tcpout:{tcp}"),
        "--qtable",
        table.to_str().unwrap(),
        "--goal",
        "5,0",
    ])
    .wait_with_output()
    .unwrap();
    // THEN it is refused on the ground, the command that trains the right table said once
    let all = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(out.status.code(), Some(1), "{all}");
    let cmd = "`qavoid train --config configs/goal.toml --sensor distance_sensor8`";
    assert_eq!(all.matches(cmd).count(), 1, "{all}");
    assert!(!all.contains("design.sensor"), "{all}");
}
