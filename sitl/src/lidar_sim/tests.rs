use super::*;
use std::sync::Arc;

use crate::contract::geometry::Vec3;
use crate::contract::geometry::{quat_from_rpy, yaw_of};
use crate::contract::mav::MavMessage;
use crate::contract::scan::Scan;
use crate::contract::Profile;
use crate::fixtures::square_world;
use crate::lidar::{Lidar, LidarConfig};
use crate::world::World;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// A post of radius 1 m at north 5, east 3 (world coordinates) in the 30 x 30 m square.
fn post_world() -> Arc<World> {
    square_world(
        "lidar-sim",
        r#"
[[obstacles]]
type = "cylinder"
north_m = 5.0
east_m = 3.0
radius_m = 1.0
height_m = 6.0
"#,
    )
}

fn config(spawn_north_m: f64, spawn_east_m: f64) -> LidarSimConfig {
    LidarSimConfig {
        obstacle_distance: false,
        profile: None,
        spawn_north_m,
        spawn_east_m,
        lidar: LidarConfig::default(),
        body_radius_m: 0.25,
        rate_hz: 10.0,
        seed: 0,
        pose_timeout_s: 3.0,
        component_id: PERIPHERAL_COMPONENT_ID,
    }
}

fn pose(n: f64, e: f64, z: f64, yaw_rad: f64) -> VehiclePose {
    VehiclePose {
        pos_local_ned_m: Vec3::new(n, e, z),
        att: quat_from_rpy(0.0, 0.0, yaw_rad),
        time_boot_ms: 42_000,
    }
}

#[test]
fn a_spawn_outside_the_world_or_in_an_obstacle_is_refused_with_what_to_do() {
    let e = LidarSim::new(config(20.0, 0.0), post_world()).unwrap_err();
    let t = e.to_string();
    assert!(matches!(e, LidarSimError::SpawnOutside { .. }), "{t}");
    assert!(
        t.contains("outside the world `lidar-sim`") && t.contains("-15..15"),
        "{t}"
    );
    let e = LidarSim::new(config(5.0, 3.5), post_world()).unwrap_err();
    let t = e.to_string();
    assert!(matches!(e, LidarSimError::SpawnBlocked { .. }), "{t}");
    assert!(
        t.contains("inside or touching an obstacle") && t.contains("choose a free spot"),
        "{t}"
    );
}

#[test]
fn the_scan_is_the_simulators_lidar_cast_from_spawn_plus_local_position() {
    // GIVEN the local origin at world (-1, 3) and the vehicle 2 m north of it, 2 m up, facing
    // north: the post (centre 4 m ahead, radius 1 m) is 3 m ahead
    let mut sim = LidarSim::new(config(-1.0, 3.0), post_world()).unwrap();
    let p = pose(2.0, 0.0, -2.0, 0.0);
    let f = sim.frame(&p, Profile::Px4);
    // THEN it was cast from world (1, 3, -2), and the direct cast there agrees beam by beam
    assert_eq!(f.pos_world_ned_m, Vec3::new(1.0, 3.0, -2.0));
    assert_eq!(f.crossing, None);
    let mut direct = Scan::default();
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    Lidar::new(LidarConfig::default()).scan_into(
        &post_world(),
        &f.pos_world_ned_m,
        &p.att,
        &mut rng,
        &mut direct,
    );
    assert_eq!(sim.last_scan(), &direct);
    let ahead = sim.last_scan().beams[0].range_m.expect("the post ahead");
    assert!((ahead - 3.0).abs() < 1e-6, "{ahead}");
    // AND the PX4 form is one OBSTACLE_DISTANCE, body FRD, stamped with the vehicle's clock,
    // the sector straight ahead at 3 m
    let [MavMessage::OBSTACLE_DISTANCE(od)] = f.messages.as_slice() else {
        panic!("{:?}", f.messages)
    };
    assert_eq!(od.time_usec, 42_000_000);
    assert_eq!(od.frame, crate::contract::mav::MavFrame::MAV_FRAME_BODY_FRD);
    assert!(
        od.distances[0] == 300 || od.distances[71] == 300,
        "{:?}",
        od.distances
    );
    // AND the ArduPilot form is the eight 45-degree sectors, the forward one at 3 m
    let f = sim.frame(&p, Profile::ArduPilot);
    assert_eq!(f.messages.len(), 8);
    let MavMessage::DISTANCE_SENSOR(ds) = &f.messages[0] else {
        panic!("{:?}", f.messages[0])
    };
    assert_eq!(ds.current_distance, 300);
}

#[test]
fn turning_the_vehicle_turns_the_scan_and_the_floor_clamps_the_height() {
    // GIVEN the vehicle facing east at the post's latitude, landed with the EKF origin 0.3 m
    // above the ground (local z +0.3)
    let mut sim = LidarSim::new(config(5.0, -3.0), post_world()).unwrap();
    let p = pose(0.0, 0.0, 0.3, std::f64::consts::FRAC_PI_2);
    let f = sim.frame(&p, Profile::Px4);
    // THEN the sensor stays above the floor and the post (6 m east, radius 1) is 5 m ahead
    assert!(f.pos_world_ned_m.z < 0.0, "{:?}", f.pos_world_ned_m);
    let ahead = sim.last_scan().beams[0].range_m.expect("the post ahead");
    assert!((ahead - 5.0).abs() < 1e-6, "{ahead}");
    assert!((yaw_of(&p.att) - std::f64::consts::FRAC_PI_2).abs() < 1e-9);
}

#[test]
fn leaving_the_world_reads_nothing_in_range_and_says_so_once() {
    let mut sim = LidarSim::new(config(14.0, 0.0), post_world()).unwrap();
    let inside = sim.frame(&pose(0.0, 0.0, -2.0, 0.0), Profile::Px4);
    assert_eq!(inside.crossing, None);
    // WHEN the vehicle flies 2 m north of the spawn: world north 16 m, past the 15 m bound
    let out = sim.frame(&pose(2.0, 0.0, -2.0, 0.0), Profile::Px4);
    assert_eq!(
        out.crossing,
        Some(Crossing::Left {
            north_m: 16.0,
            east_m: 0.0
        })
    );
    assert!(sim.last_scan().beams.iter().all(|b| b.range_m.is_none()));
    assert_eq!(sim.last_scan().beams.len(), 360);
    let [MavMessage::OBSTACLE_DISTANCE(od)] = out.messages.as_slice() else {
        panic!("{:?}", out.messages)
    };
    assert!(od.distances.iter().all(|&d| d == od.max_distance + 1));
    // THEN the next scan outside says nothing new, and coming back is reported
    let again = sim.frame(&pose(3.0, 0.0, -2.0, 0.0), Profile::Px4);
    assert_eq!(again.crossing, None);
    let back = sim.frame(&pose(0.0, 0.0, -2.0, 0.0), Profile::Px4);
    assert_eq!(back.crossing, Some(Crossing::Returned));
}
