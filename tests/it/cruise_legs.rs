//! The BendyRuler legs on the built-in SITL, short (issue 19): a cruise table trained here
//! (`configs/cruise.toml`, seed 1, fewer episodes; one per sensor layout) flies the first leg
//! of `tests/peers/bendyruler_legs.toml` (40 m north through ArduPilot's post field and back)
//! with the `qavoid fly` binary over real MAVLink (loopback UDP, a free port) against
//! `qavoid sitl`'s PX4 profile (72-sector OBSTACLE_DISTANCE) and ArduPilot profile (8
//! DISTANCE_SENSOR sectors) at speed-up 10, in `tests/peers/posts_world.toml`: every waypoint
//! reached, no contact, on the move (faster than the stop-and-go tables' 1 m/s). And
//! `configs/cruise-arducopter.toml`'s table of 72 sectors on the ArduPilot profile's 8, read
//! through its sector map.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use qavoid::flight::sense::sensor::SensorLayout;
use qavoid::offline::train::design::DesignTrainOptions;
use qavoid_sitl::autopilot::{Profile, Server};
use qavoid_sitl::sim::SimConfig;
use qavoid_sitl::world::World;

use crate::goals::{args, fly};
use crate::support::{loopback_config, start};

/// The SITL's speed-up (the companion keeps the vehicle's clock).
const SPEEDUP: f64 = 10.0;

/// The legs file's first leg and the way back, the file's own radius and end.
fn first_leg() -> String {
    let legs = std::fs::read_to_string(root().join("tests/peers/bendyruler_legs.toml")).unwrap();
    assert!(legs.contains("north_m = 40.0\neast_m = 0.0"), "{legs}");
    "acceptance_radius_m = 1.0\nend = \"land\"\n\
     [[waypoint]]\nnorth_m = 40.0\neast_m = 0.0\n\
     [[waypoint]]\nnorth_m = 0.0\neast_m = 0.0\n"
        .into()
}

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// A cruise table of `config` for `sensor`, seed 1, 400 episodes.
fn cruise_table(dir: &Path, config: &str, sensor: SensorLayout) -> PathBuf {
    let mut o = DesignTrainOptions::from_file(&root().join(config), 1).unwrap();
    o.config.design.sensor = sensor;
    o.episodes = Some(400);
    let rep = qavoid::offline::train::cruise::train(&o, &mut |_| {}).unwrap();
    assert!(rep.table.design().cruise.is_some());
    let p = dir.join(format!("cruise-{}.json", sensor.name()));
    rep.table.save(&p).unwrap();
    p
}

async fn flies_the_leg(profile: Profile, config: &str, sensor: SensorLayout) -> String {
    // GIVEN ArduPilot's post field, a cruise table for the profile's lidar, the first leg
    let dir = tempfile::tempdir().unwrap();
    let legs = dir.path().join("legs.toml");
    std::fs::write(&legs, first_leg()).unwrap();
    let world_file = root().join("tests/peers/posts_world.toml");
    let qtable = cruise_table(dir.path(), config, sensor);
    // the airframe's speed cap above the table's 4 m/s (tests/peers/cruise_vehicle.toml)
    let mut sim = SimConfig::default();
    sim.limits.max_horizontal_speed_mps = 6.0;
    let world = Arc::new(World::load(&world_file).unwrap());
    let server = Server::bind(loopback_config(profile, &["offboard"], SPEEDUP), world, sim)
        .await
        .unwrap();
    let sitl = start(server);
    let addr = format!("udpout:{}", sitl.local("offboard"));
    // WHEN `qavoid fly --waypoints` flies it
    let legs_arg = legs.display().to_string();
    let out = fly(args(
        &addr,
        &qtable,
        &world_file,
        &["--waypoints", &legs_arg],
    ))
    .await;
    let stats = sitl.stop().await;
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    // THEN both waypoints are reached and the vehicle lands, nothing is touched (the SITL's
    // contact count and the companion's path check agree), on the move
    assert!(out.status.success(), "{stdout}\n{stderr}");
    assert!(stdout.contains("waypoints reached 2/2"), "{stdout}");
    assert!(
        stdout.contains("collisions (path samples touching the world's obstacles): 0"),
        "{stdout}"
    );
    assert_eq!(stats.collisions, 0, "{stats:?}");
    let speed: f64 = stdout
        .split("mean speed ")
        .nth(1)
        .and_then(|s| s.split(' ').next())
        .and_then(|s| s.parse().ok())
        .unwrap_or_else(|| panic!("no mean speed in {stdout}"));
    assert!(speed > 1.2, "mean speed {speed} m/s: {stdout}");
    format!("{stdout}\n{stderr}")
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn px4_cruises_the_first_bendyruler_leg_through_the_posts() {
    flies_the_leg(
        Profile::Px4,
        "configs/cruise.toml",
        SensorLayout::ObstacleDistance72,
    )
    .await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn ardupilot_cruises_the_first_bendyruler_leg_through_the_posts() {
    flies_the_leg(
        Profile::ArduPilot,
        "configs/cruise.toml",
        SensorLayout::DistanceSensor8,
    )
    .await;
}

/// configs/cruise-arducopter.toml: a table of 72 sectors flying ArduPilot's 8 through its
/// sector map (the sweep and the map in flight, over MAVLink).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn ardupilot_cruises_the_first_bendyruler_leg_through_its_sector_map() {
    let out = flies_the_leg(
        Profile::ArduPilot,
        "configs/cruise-arducopter.toml",
        SensorLayout::ObstacleDistance72,
    )
    .await;
    assert!(out.contains("through its sector map"), "{out}");
}
