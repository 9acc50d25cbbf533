//! `qavoid lidar-sim` as the built binary: its errors (before anything is sent), and the lidar
//! it plays against the built-in SITL over loopback: the scan it sends, cast from the pose the
//! SITL reports, is the SITL's own scan.

use std::net::UdpSocket;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::Duration;

use mavlink::dialects::ardupilotmega::{self as mav, MavMessage};
use qavoid_sitl::autopilot::{Profile, Server, Spawn};
use qavoid_sitl::sim::SimConfig;

use crate::support::{loopback_config, qavoid, start, stderr};

/// Two posts and a wall around a spawn at (-6, 6), in the 30 x 30 m test square.
fn world_file(dir: &Path) -> (std::sync::Arc<qavoid_sitl::world::World>, String) {
    let w = qavoid_sitl::fixtures::square_world(
        "lidar-sim-posts",
        r#"
[[obstacles]]
type = "cylinder"
north_m = -3.0
east_m = 6.5
radius_m = 0.8
height_m = 6.0

[[obstacles]]
type = "cylinder"
north_m = -7.0
east_m = 2.0
radius_m = 1.0
height_m = 6.0

[[obstacles]]
type = "wall"
from = [-12.0, 9.0]
to = [0.0, 9.0]
thickness_m = 0.3
height_m = 6.0
"#,
    );
    let p = dir.join("posts.toml");
    std::fs::write(&p, w.to_toml()).unwrap();
    (w, p.to_str().unwrap().to_string())
}

/// A loopback socket standing in for an autopilot, and the `udpout:` address to reach it.
fn fake_autopilot() -> (UdpSocket, String) {
    let s = UdpSocket::bind("127.0.0.1:0").unwrap();
    s.set_read_timeout(Some(Duration::from_millis(200)))
        .unwrap();
    let a = format!("udpout:{}", s.local_addr().unwrap());
    (s, a)
}

fn received_anything(s: &UdpSocket) -> bool {
    let mut buf = [0u8; 512];
    s.recv_from(&mut buf).is_ok()
}

#[test]
fn bad_world_or_spawn_is_refused_with_exit_2_before_anything_is_sent() {
    let d = tempfile::tempdir().unwrap();
    let (_, world) = world_file(d.path());
    let bad = d.path().join("bad.toml");
    std::fs::write(&bad, "name = \"x\"\n[bounds\n").unwrap();
    let (sock, addr) = fake_autopilot();
    for (args, says) in [
        (
            vec!["--world", bad.to_str().unwrap(), "--spawn", "0,0"],
            vec!["bad.toml"],
        ),
        (
            vec!["--world", &world, "--spawn", "40,0"],
            vec!["outside the world", "-15..15", "give a spawn inside"],
        ),
        (
            vec!["--world", &world, "--spawn", "-3,6.5"],
            vec!["inside or touching an obstacle", "choose a free spot"],
        ),
        (
            vec!["--world", &world, "--spawn", "-6"],
            vec!["--spawn `-6`", "NORTH,EAST"],
        ),
    ] {
        let mut all = vec!["lidar-sim", "--connect", &addr];
        all.extend(args.iter().copied());
        let o = qavoid(&all);
        let e = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {e}");
        for s in says {
            assert!(e.contains(s), "{args:?}: `{s}` not in: {e}");
        }
        assert!(!received_anything(&sock), "{args:?}: something was sent");
    }
    // a --connect without a scheme is named as such
    let o = qavoid(&[
        "lidar-sim",
        "--world",
        &world,
        "--spawn",
        "-6,6",
        "--connect",
        "127.0.0.1:18573",
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("--connect"), "{}", stderr(&o));
}

#[test]
fn an_autopilot_without_a_pose_is_named_with_the_missing_messages_and_no_scan_is_sent() {
    let d = tempfile::tempdir().unwrap();
    let (_, world) = world_file(d.path());
    // GIVEN nobody on the other side: the HEARTBEAT is what is missing
    let (_silent, addr) = fake_autopilot();
    let o = qavoid(&[
        "lidar-sim",
        "--world",
        &world,
        "--spawn",
        "-6,6",
        "--connect",
        &addr,
        "--pose-timeout-s",
        "1",
    ]);
    let e = stderr(&o);
    assert_eq!(o.status.code(), Some(1), "{e}");
    assert!(
        e.contains("no pose from the autopilot") && e.contains("HEARTBEAT"),
        "{e}"
    );
    // GIVEN a PX4 that answers with HEARTBEATs but streams no pose on this link
    let (sock, addr) = fake_autopilot();
    let answer = std::thread::spawn(move || {
        let hb = MavMessage::HEARTBEAT(mav::HEARTBEAT_DATA {
            autopilot: mav::MavAutopilot::MAV_AUTOPILOT_PX4,
            mavtype: mav::MavType::MAV_TYPE_QUADROTOR,
            ..Default::default()
        });
        let mut scans = 0;
        let mut buf = [0u8; 2048];
        let t0 = std::time::Instant::now();
        while t0.elapsed() < Duration::from_secs(4) {
            if let Ok((n, from)) = sock.recv_from(&mut buf) {
                // MAVLink 2: message id in bytes 7..10
                if n > 10
                    && buf[0] == 0xFD
                    && u32::from_le_bytes([buf[7], buf[8], buf[9], 0]) == 330
                {
                    scans += 1;
                }
                let f = qavoid_sitl::fixtures::frame(4, 1, 0, &hb);
                let _ = sock.send_to(&f, from);
            }
        }
        scans
    });
    let o = qavoid(&[
        "lidar-sim",
        "--world",
        &world,
        "--spawn",
        "-6,6",
        "--connect",
        &addr,
        "--pose-timeout-s",
        "1",
    ]);
    let e = stderr(&o);
    assert_eq!(o.status.code(), Some(1), "{e}");
    assert!(
        e.contains("LOCAL_POSITION_NED, ATTITUDE never arrived"),
        "{e}"
    );
    assert!(e.contains("does not stream its pose"), "{e}");
    assert_eq!(
        answer.join().unwrap(),
        0,
        "no OBSTACLE_DISTANCE without a pose"
    );
}

/// The newest OBSTACLE_DISTANCE in `tlog` from (system 1, `component`).
fn newest_scan(tlog: &Path, component: u8) -> (usize, Option<mav::OBSTACLE_DISTANCE_DATA>) {
    let mut n = 0;
    let mut last = None;
    for rec in qavoid_sitl::contract::tlog::read_checked(tlog).unwrap() {
        if rec.msg_id() != 330 || rec.component_id() != component || rec.system_id() != 1 {
            continue;
        }
        let mut rd = mavlink::MavlinkReader::new(&rec.packet[..]);
        if let Ok((_, MavMessage::OBSTACLE_DISTANCE(od))) = rd.read_any_message::<MavMessage>() {
            n += 1;
            last = Some(od);
        }
    }
    (n, last)
}

/// The built-in SITL of `profile` landed at world (-6, 6) heading 30° in the world of
/// [`world_file`], recording its tlog to `tlog`, and `qavoid lidar-sim` (with `extra`) on its
/// GCS link for 3 s, the local origin at the world's origin (the built-in SITL's local frame is
/// the world's). Asserts lidar-sim was still running; returns its stderr.
async fn lidar_sim_beside_the_sitl(
    dir: &Path,
    profile: Profile,
    extra: &[&str],
    tlog: &Path,
) -> String {
    let (world, world_path) = world_file(dir);
    let mut cfg = loopback_config(profile, &["offboard", "gcs"], 1.0);
    cfg.spawn = Some(Spawn {
        north_m: -6.0,
        east_m: 6.0,
        yaw_deg: 30.0,
    });
    cfg.tlog = Some(tlog.to_path_buf());
    let sitl = start(
        Server::bind(cfg, world, SimConfig::default())
            .await
            .unwrap(),
    );
    let gcs = sitl.local("gcs");
    let mut child = Command::new(env!("CARGO_BIN_EXE_qavoid"))
        .args(["lidar-sim", "--world", &world_path, "--spawn", "0,0"])
        .args(["--connect", &format!("udpout:{gcs}")])
        .args(extra)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    tokio::time::sleep(Duration::from_secs(3)).await;
    let alive = child.try_wait().unwrap().is_none();
    child.kill().unwrap();
    let out = child.wait_with_output().unwrap();
    sitl.stop().await;
    let e = String::from_utf8_lossy(&out.stderr).to_string();
    assert!(alive, "lidar-sim exited early: {e}");
    e
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn against_the_built_in_sitl_it_sends_the_scan_the_sitl_itself_casts() {
    // GIVEN the built-in PX4-profile SITL among two posts and a wall, and lidar-sim with the
    // same world on its GCS link WHEN it runs for 3 s
    let d = tempfile::tempdir().unwrap();
    let tlog = d.path().join("sitl.tlog");
    let e = lidar_sim_beside_the_sitl(d.path(), Profile::Px4, &[], &tlog).await;
    // THEN the SITL received its scans as system 1, component 158, at about 10 Hz
    let (n_ours, ours) = newest_scan(&tlog, 158);
    let (n_sitl, sitl_scan) = newest_scan(&tlog, 1);
    assert!(n_ours >= 15, "{n_ours} scans from lidar-sim: {e}");
    assert!(n_sitl >= 15, "{n_sitl} scans from the SITL");
    let (ours, theirs) = (ours.unwrap(), sitl_scan.unwrap());
    // AND they are the same scan: the same sectors see something, at the same ranges. The SITL
    // casts from its true pose, lidar-sim from the reported estimate: on the ground the fan's
    // tilt differs by a fraction of a degree between the two, enough to move a floor return
    // in or out of range in a sector or two, never an obstacle's.
    assert_eq!(ours.frame, theirs.frame);
    assert_eq!(ours.max_distance, theirs.max_distance);
    let (mut near, mut differ) = (0, Vec::new());
    for (i, (a, b)) in ours
        .distances
        .iter()
        .zip(theirs.distances.iter())
        .enumerate()
    {
        let (a, b) = (i32::from(*a), i32::from(*b));
        if (a - b).abs() > 10 {
            differ.push((i, a, b));
        }
        if a <= i32::from(ours.max_distance) {
            near += 1;
        }
    }
    eprintln!(
        "lidar-sim vs the SITL's own scan: {} of 72 sectors differ (sector, lidar-sim cm, SITL cm): {differ:?}",
        differ.len()
    );
    assert!(
        differ.len() <= 3,
        "(sector, lidar-sim cm, SITL cm): {differ:?}"
    );
    assert!(
        near >= 10,
        "{near} sectors see an obstacle: {:?}",
        ours.distances
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn to_an_ardupilot_it_sends_obstacle_distance_when_asked_and_its_8_sectors_otherwise() {
    // GIVEN the built-in ArduPilot-profile SITL among two posts and a wall, recording a tlog
    let d = tempfile::tempdir().unwrap();
    let run = |extra: &'static [&'static str], name: &'static str| {
        let d = d.path().to_path_buf();
        async move {
            let tlog = d.join(name);
            let e = lidar_sim_beside_the_sitl(&d, Profile::ArduPilot, extra, &tlog).await;
            let (mut od, mut ds) = (0, 0);
            for rec in qavoid_sitl::contract::tlog::read_checked(&tlog).unwrap() {
                if rec.component_id() == 158 && rec.system_id() == 1 {
                    od += (rec.msg_id() == 330) as u32;
                    ds += (rec.msg_id() == 132) as u32;
                }
            }
            (od, ds, e)
        }
    };
    // WHEN lidar-sim runs with --obstacle-distance THEN the SITL receives OBSTACLE_DISTANCE from
    // component 158 (72 sectors of 5°), and no DISTANCE_SENSOR
    let (od, ds, e) = run(&["--obstacle-distance"], "od.tlog").await;
    assert!(
        od >= 15 && ds == 0,
        "OBSTACLE_DISTANCE {od}, DISTANCE_SENSOR {ds}: {e}"
    );
    // AND without it, ArduPilot's own form: 8 DISTANCE_SENSOR sectors per scan
    let (od, ds, e) = run(&[], "ds.tlog").await;
    assert!(
        od == 0 && ds >= 8 * 15,
        "OBSTACLE_DISTANCE {od}, DISTANCE_SENSOR {ds}: {e}"
    );
}
