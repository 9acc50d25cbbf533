//! The real simulator behind the server.

use std::sync::Arc;
use std::time::Duration;

use mav::{MavCmd, MavMessage, MavResult};
use mavlink::dialects::ardupilotmega as mav;
use qavoid_sitl::autopilot::Profile;

use crate::support::{sim_server, spawn_facing, square_world, Client, Running, WEST_WALL};

use super::point::*;

/// A 30 x 30 m walled world with one tree of radius 0.5 m at (north, east).
fn tree_world(north_m: f64, east_m: f64) -> Arc<qavoid_sitl::world::World> {
    let tree = format!(
        r#"
[[obstacles]]
type = "cylinder"
north_m = {north_m}
east_m = {east_m}
radius_m = 0.5
height_m = 6.0"#
    );
    square_world("tree", &format!("{tree}{WEST_WALL}"))
}

/// The PX4 profile over the real simulator in `world` at `speedup`.
async fn px4_sim(world: Arc<qavoid_sitl::world::World>, speedup: f64) -> (Running, Client) {
    sim_server(Profile::Px4, world, |cfg| cfg.speedup = speedup).await
}

#[tokio::test]
async fn sim_obstacle_on_the_left_is_at_its_range_in_the_270_sectors() {
    // GIVEN the real sim and lidar, a tree of radius 0.5 m centred 3.5 m west (left) of the
    // north-facing vehicle
    let (srv, mut c) = px4_sim(tree_world(0.0, -3.5), 2.0).await;
    let od = c
        .until("OBSTACLE_DISTANCE", Duration::from_secs(3), |m| match m {
            MavMessage::OBSTACLE_DISTANCE(o) => Some(o.clone()),
            _ => None,
        })
        .await;
    // THEN the nearest return is 3.0 m away in sector 53 or 54 (clockwise 265-275°)
    let (imin, dmin) = od
        .distances
        .iter()
        .enumerate()
        .min_by_key(|(_, d)| **d)
        .unwrap();
    assert!(
        (53..=54).contains(&imin),
        "nearest in sector {imin}: {:?}",
        &od.distances[50..58]
    );
    assert!((295..=305).contains(dmin), "{dmin} cm");
    // AND the right (90° clockwise, sector 18) and the front see nothing but maybe the far wall
    assert_eq!(od.distances[18], od.max_distance + 1);
    srv.stop().await;
}

#[tokio::test]
async fn sim_px4_takeoff_offboard_flight_and_collision() {
    // GIVEN the real sim with a tree 6 m north, at 5x
    let (srv, mut c) = px4_sim(tree_world(6.0, 0.0), 5.0).await;
    takeoff_px4(&mut c).await;
    // WHEN it streams a setpoint 3 m north and enters OFFBOARD
    c.stream(3.0, 0.0, -2.5, 1.2).await;
    assert_eq!(
        c.command(MavCmd::MAV_CMD_DO_SET_MODE, p(1.0, 6.0, 0.0))
            .await,
        MavResult::MAV_RESULT_ACCEPTED
    );
    // THEN LOCAL_POSITION_NED (the estimate) converges there
    let mut reached = false;
    for _ in 0..60 {
        c.stream(3.0, 0.0, -2.5, 0.1).await;
        c.drain();
        let pos = c.position().await;
        if (pos.x - 3.0).abs() < 0.2 && pos.y.abs() < 0.2 && (pos.z + 2.5).abs() < 0.2 {
            reached = true;
            break;
        }
    }
    assert!(reached, "did not converge on (3, 0, -2.5)");
    // WHEN it is sent through the tree
    c.stream(9.0, 0.0, -2.5, 2.0).await;
    // THEN the crash is reported and counted
    c.wait_text("Collision", Duration::from_secs(3)).await;
    let stats = srv.stop().await;
    assert_eq!(stats.collisions, 1, "{stats:?}");
}

#[tokio::test]
#[allow(deprecated)] // MAV_FRAME_BODY_OFFSET_NED: deprecated in the spec, flown by ArduPilot users
async fn sim_ardupilot_guided_takeoff_by_command_int_and_body_offset_setpoint() {
    // GIVEN the ardupilot profile on a UDP link over the real sim, EKF ready after 1 s simulated
    let (srv, mut c) = sim_server(Profile::ArduPilot, tree_world(-8.0, -8.0), |cfg| {
        cfg.speedup = 4.0;
        cfg.spawn = Some(spawn_facing(90.0));
        cfg.params.insert("SIM_EKF_READY_S".into(), 1.0);
    })
    .await;
    c.heartbeat().await;
    assert_eq!(
        c.command(MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL, p(32.0, 50_000.0, 0.0))
            .await,
        MavResult::MAV_RESULT_ACCEPTED
    );
    c.position().await;
    tokio::time::sleep(Duration::from_millis(400)).await;
    assert_eq!(
        c.command(MavCmd::MAV_CMD_DO_SET_MODE, p(1.0, 4.0, 0.0))
            .await,
        MavResult::MAV_RESULT_ACCEPTED
    );
    assert_eq!(
        c.command(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, p(1.0, 0.0, 0.0))
            .await,
        MavResult::MAV_RESULT_ACCEPTED
    );
    // WHEN take-off comes as COMMAND_INT (z = 2 m)
    c.send(&MavMessage::COMMAND_INT(mav::COMMAND_INT_DATA {
        command: MavCmd::MAV_CMD_NAV_TAKEOFF,
        z: 2.0,
        target_system: 1,
        target_component: 1,
        ..Default::default()
    }))
    .await;
    let r = c
        .until(
            "ACK of COMMAND_INT",
            Duration::from_millis(500),
            |m| match m {
                MavMessage::COMMAND_ACK(a) if a.command == MavCmd::MAV_CMD_NAV_TAKEOFF => {
                    Some(a.result)
                }
                _ => None,
            },
        )
        .await;
    assert_eq!(r, MavResult::MAV_RESULT_ACCEPTED);
    c.until("2 m", Duration::from_secs(5), |m| match m {
        MavMessage::LOCAL_POSITION_NED(p) if (p.z + 2.0).abs() < 0.15 => Some(()),
        _ => None,
    })
    .await;
    // AND a BODY_OFFSET_NED setpoint says "3 m forward" to a vehicle facing east
    tokio::time::sleep(Duration::from_millis(500)).await;
    c.drain();
    let here = c.position().await;
    c.send(&Client::setpoint(
        3.0,
        0.0,
        0.0,
        mav::MavFrame::MAV_FRAME_BODY_OFFSET_NED,
        0x0DF8,
    ))
    .await;
    // THEN it flies 3 m east and holds there (a position target does not time out)
    c.until("3 m east", Duration::from_secs(8), |m| match m {
        MavMessage::LOCAL_POSITION_NED(p)
            if (p.y - here.y - 3.0).abs() < 0.2 && (p.x - here.x).abs() < 0.2 =>
        {
            Some(())
        }
        _ => None,
    })
    .await;
    let h = c.heartbeat().await;
    assert_eq!(
        (h.custom_mode, h.base_mode.bits() & 128),
        (4, 128),
        "GUIDED, armed"
    );
    srv.stop().await;
}
