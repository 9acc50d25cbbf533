//! Flying to goals (issue 12) with the `qavoid fly` binary over real MAVLink (loopback UDP, a
//! free port) against the built-in SITL (PX4 profile, 4x) in small worlds written here: a goal
//! behind a wall reached through its 4 m gap with 0 contacts, a goal inside an obstacle refused
//! before take-off, and a goal behind a closed wall ending in a hold with a message. The
//! mission download (`--mission`, a mission uploaded by pymavlink) is flown by
//! `tests/peers/goal_mission.sh`.

use std::path::Path;
use std::sync::Arc;

use qavoid_sitl::autopilot::{Profile, Server};
use qavoid_sitl::world::World;

use crate::support::{loopback_config, start};

/// A walled field 26 x 18 m, spawn at the origin facing north, and a wall across at north
/// 5 m: with `gap_m` > 0 a gap of that width centred at east 0, else closed.
fn wall_world(gap_m: f64) -> String {
    let mut s = String::from(
        "name = \"goal-wall\"\naltitude_m = 2.0\n\
         [bounds]\nnorth_min_m = -4.0\nnorth_max_m = 14.0\neast_min_m = -13.0\neast_max_m = 13.0\n\
         [spawn]\nnorth_min_m = -0.5\nnorth_max_m = 0.5\neast_min_m = -0.5\neast_max_m = 0.5\n",
    );
    let wall = |from: (f64, f64), to: (f64, f64)| {
        format!(
            "[[obstacles]]\ntype = \"wall\"\nfrom = [{}, {}]\nto = [{}, {}]\nthickness_m = 0.2\nheight_m = 4.0\n",
            from.0, from.1, to.0, to.1
        )
    };
    if gap_m > 0.0 {
        s += &wall((5.0, -13.0), (5.0, -gap_m / 2.0));
        s += &wall((5.0, gap_m / 2.0), (5.0, 13.0));
    } else {
        s += &wall((5.0, -13.0), (5.0, 13.0));
    }
    s
}

/// Serves the PX4 profile at 4x in `world`; the companion's address.
pub(crate) async fn serve(world: &Path) -> (String, crate::support::Running) {
    let (opts, _) = crate::support::trained();
    let w = World::load(world).unwrap();
    let cfg = loopback_config(Profile::Px4, &["offboard"], 4.0);
    let server = Server::bind(cfg, Arc::new(w), opts.sim.clone())
        .await
        .unwrap();
    let running = start(server);
    let addr = format!("udpout:{}", running.local("offboard"));
    (addr, running)
}

/// Flies `qavoid fly EXTRA` against the SITL in `wall_world(gap_m)`: its output, the SITL's
/// counters, and the directory (the world, the table, the picture).
async fn fly_wall(
    gap_m: f64,
    extra: &[&str],
) -> (
    std::process::Output,
    qavoid_sitl::autopilot::RunStats,
    tempfile::TempDir,
) {
    let dir = tempfile::tempdir().unwrap();
    let world = dir.path().join("wall.toml");
    std::fs::write(&world, wall_world(gap_m)).unwrap();
    let qtable = table(dir.path());
    let (addr, sitl) = serve(&world).await;
    let mut a = args(&addr, &qtable, &world, extra);
    a.push("--picture".into());
    a.push(dir.path().join("wall.png").display().to_string());
    let out = fly(a).await;
    (out, sitl.stop().await, dir)
}

/// A table the fly command loads for its settings (the goal planner steers).
fn table(dir: &Path) -> std::path::PathBuf {
    let p = dir.join("qtable.json");
    crate::support::trained().1.table.save(&p).unwrap();
    p
}

pub(crate) async fn fly(args: Vec<String>) -> std::process::Output {
    tokio::task::spawn_blocking(move || {
        std::process::Command::new(env!("CARGO_BIN_EXE_qavoid"))
            .args(&args)
            .current_dir(env!("CARGO_MANIFEST_DIR"))
            .output()
            .unwrap()
    })
    .await
    .unwrap()
}

pub(crate) fn args(addr: &str, qtable: &Path, world: &Path, extra: &[&str]) -> Vec<String> {
    let mut v: Vec<String> = ["fly", "--connect", addr, "--qtable"]
        .iter()
        .map(|s| s.to_string())
        .collect();
    v.push(qtable.display().to_string());
    v.push("--world".into());
    v.push(world.display().to_string());
    v.extend(extra.iter().map(|s| s.to_string()));
    v
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_goal_behind_a_wall_is_reached_through_its_gap_without_contact() {
    // GIVEN a wall across the way with a 4 m gap, and a goal behind it off the gap's line
    // WHEN `qavoid fly --goal 10,8` flies it
    let (out, stats, dir) = fly_wall(4.0, &["--goal", "10,8", "--land-at-end"]).await;
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    // THEN the goal is reached, the vehicle lands, nothing was touched (the SITL's own
    // contact count and the companion's path check agree)
    assert!(out.status.success(), "{stdout}\n{stderr}");
    assert!(stdout.contains("flight completed, landed"), "{stdout}");
    assert!(stdout.contains("waypoints reached 1/1"), "{stdout}");
    assert!(
        stdout.contains("collisions (path samples touching the world's obstacles): 0"),
        "{stdout}"
    );
    assert_eq!(stats.collisions, 0, "{stats:?}");
    assert!(stderr.contains("goal: waypoint 1/1 reached"), "{stderr}");
    // AND the floor returns of the SITL's tilting lidar were left out (the ground rule is on
    // by default; braking pitches the fan into the floor every few moves)
    let dropped: u64 = stdout
        .split("ground returns left out ")
        .nth(1)
        .and_then(|t| t.split_whitespace().next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("no ground count in the summary: {stdout}"));
    assert!(dropped > 0, "{stdout}");
    assert!(
        std::fs::metadata(dir.path().join("wall.png"))
            .unwrap()
            .len()
            > 1000
    );
}

#[test]
fn a_goal_inside_an_obstacle_is_refused_before_connecting() {
    // GIVEN a goal on the wall itself (no autopilot is even listening)
    let dir = tempfile::tempdir().unwrap();
    let world = dir.path().join("closed.toml");
    std::fs::write(&world, wall_world(0.0)).unwrap();
    let qtable = table(dir.path());
    // WHEN `qavoid fly --goal 5,3` starts
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_qavoid"))
        .args(args(
            "udpout:127.0.0.1:9",
            &qtable,
            &world,
            &["--goal", "5,3"],
        ))
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    // THEN it refuses at once, saying which goal, why and what to do
    assert!(!out.status.success());
    assert!(stderr.contains("the goal"), "{stderr}");
    assert!(stderr.contains("inside an obstacle"), "{stderr}");
    assert!(stderr.contains("refused before take-off"), "{stderr}");
    assert!(!stderr.contains("waiting for an autopilot"), "{stderr}");
    // AND a goal outside the fence likewise
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_qavoid"))
        .args(args(
            "udpout:127.0.0.1:9",
            &qtable,
            &world,
            &["--goal", "30,0"],
        ))
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("outside the geofence"), "{stderr}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_unreachable_goal_ends_in_a_hold_with_a_message() {
    // GIVEN a goal behind a closed wall
    // WHEN `qavoid fly --goal 10,0` flies with a short give-up time
    let (out, stats, _dir) = fly_wall(
        0.0,
        &[
            "--goal",
            "10,0",
            "--land-at-end",
            "--unreachable-after-s",
            "6",
        ],
    )
    .await;
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    // THEN it holds (not lands, although asked to land at the end), says why, exits 1, and
    // touched nothing
    assert!(!out.status.success(), "{stdout}\n{stderr}");
    assert!(stdout.contains("flight completed, holding"), "{stdout}");
    assert!(stdout.contains("unreachable"), "{stdout}");
    assert!(stdout.contains("waypoints reached 0/1"), "{stdout}");
    assert!(
        stderr.contains("route was not flown to its end"),
        "{stderr}"
    );
    assert_eq!(stats.collisions, 0, "{stats:?}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn reading_only_a_lidar_the_vehicle_lacks_fails_before_take_off_naming_the_flag() {
    // GIVEN the SITL, whose only lidar is the autopilot's own, WHEN `qavoid fly` reads only a
    // lidar of the vehicle's own MAVLink component (`--lidar-from sensor`)
    let (out, stats, _dir) = fly_wall(4.0, &["--goal", "10,8", "--lidar-from", "sensor"]).await;
    let stderr = String::from_utf8_lossy(&out.stderr);
    // THEN the flight fails pre-flight, and the error names the flag, what it left out and
    // what to do; the vehicle never took off
    assert!(!out.status.success(), "{stderr}");
    assert!(stderr.contains("pre-flight: no lidar"), "{stderr}");
    assert!(
        stderr.contains("--lidar-from sensor reads one lidar only")
            && stderr.contains("of the autopilot's own were left out")
            && stderr.contains("--lidar-from any"),
        "{stderr}"
    );
    assert_eq!(stats.collisions, 0);
}
