//! The MAVLink autopilot over loopback UDP / TCP with free ports, tests in parallel.
//!
//! Most tests fly a kinematic stand-in vehicle ([`Point`]: tracks its setpoint at a bounded
//! speed, falls when the motors stop, one cylinder obstacle seen by an analytic lidar) so the
//! protocol is tested apart from the dynamics; `sim_*` tests fly the real simulator.

use std::sync::Arc;
use std::time::Duration;

use mav::{MavCmd, MavMessage, MavResult};
use mavlink::dialects::ardupilotmega as mav;
use qavoid_sitl::autopilot::codec::{Encoder, Framer, Incoming};
use qavoid_sitl::autopilot::vehicle::Vehicle;
use qavoid_sitl::autopilot::{Profile, Server, ServerConfig};
use qavoid_sitl::contract::geometry::{quat_from_rpy, Vec3};
use qavoid_sitl::contract::scan::{Beam, Scan};
use qavoid_sitl::sim::{Estimate, Setpoint};
use tokio::net::{TcpStream, UdpSocket};
use tokio::time::{timeout, Instant};

use crate::support::{
    command_long, sim_server, spawn_facing, square_world, start, Client, Running, WEST_WALL,
};

// ---------------------------------------------------------------------------------------------
// A kinematic stand-in vehicle.

/// A point that flies to its position setpoint at up to `SPEED` m/s (or follows a velocity
/// setpoint), falls at 5 m/s with the motors off, and crashes on touching its one cylinder.
struct Point {
    t_s: f64,
    pos: Vec3,
    vel: Vec3,
    yaw: f64,
    armed: bool,
    sp: Setpoint,
    crashed: bool,
    /// (north, east, radius) of the obstacle.
    cylinder: Option<(f64, f64, f64)>,
    scan: Scan,
}

const SPEED: f64 = 3.0;
const DT: f64 = 0.002;
const BODY_R: f64 = 0.25;

impl Point {
    fn new(cylinder: Option<(f64, f64, f64)>) -> Self {
        Point {
            t_s: 0.0,
            pos: Vec3::zeros(),
            vel: Vec3::zeros(),
            yaw: 0.0,
            armed: false,
            sp: Setpoint::default(),
            crashed: false,
            cylinder,
            scan: Scan::default(),
        }
    }
}

impl Vehicle for Point {
    fn reset_landed(&mut self, n: f64, e: f64, yaw: f64) {
        self.pos = Vec3::new(n, e, 0.0);
        self.vel = Vec3::zeros();
        self.yaw = yaw;
        self.armed = false;
        self.crashed = false;
    }
    fn set_armed(&mut self, armed: bool) {
        self.armed = armed;
    }
    fn set_setpoint(&mut self, sp: Setpoint) {
        self.sp = sp;
    }
    fn step(&mut self) {
        self.t_s += DT;
        if self.armed && !self.crashed {
            let v = match (self.sp.pos_ned_m, self.sp.vel_ned_mps) {
                (Some(p), _) => {
                    let d = p - self.pos;
                    let n = d.norm();
                    if n < 1e-9 {
                        Vec3::zeros()
                    } else {
                        d / n * SPEED.min(n / DT)
                    }
                }
                (None, Some(v)) => v,
                _ => Vec3::zeros(),
            };
            self.vel = v;
            if let Some(y) = self.sp.yaw_rad {
                self.yaw = y;
            }
        } else {
            self.vel = if self.pos.z < 0.0 {
                Vec3::new(0.0, 0.0, 5.0)
            } else {
                Vec3::zeros()
            };
        }
        self.pos += self.vel * DT;
        if self.pos.z > 0.0 {
            self.pos.z = 0.0;
            self.vel.z = 0.0;
        }
        if let Some((n, e, r)) = self.cylinder {
            let d = ((self.pos.x - n).powi(2) + (self.pos.y - e).powi(2)).sqrt();
            if d < r + BODY_R {
                self.crashed = true;
            }
        }
    }
    fn physics_dt_s(&self) -> f64 {
        DT
    }
    fn time_s(&self) -> f64 {
        self.t_s
    }
    fn estimate(&self) -> Estimate {
        Estimate {
            pos_ned_m: self.pos,
            vel_ned_mps: self.vel,
            att: quat_from_rpy(0.0, 0.0, self.yaw),
            rate_frd_radps: Vec3::zeros(),
        }
    }
    fn scan(&mut self) -> &Scan {
        // 360 one-degree beams, left positive, against the cylinder (analytic).
        let mut beams = Vec::with_capacity(360);
        for i in 0..360 {
            let a = qavoid_sitl::contract::geometry::wrap_180(i as f64);
            // direction in NED: heading yaw, left positive = counter-clockwise = -a in NED yaw
            let dir_yaw = self.yaw - a.to_radians();
            let (s, c) = dir_yaw.sin_cos();
            let range = self.cylinder.and_then(|(n, e, r)| {
                let (ox, oy) = (self.pos.x - n, self.pos.y - e);
                let b = ox * c + oy * s;
                let cc = ox * ox + oy * oy - r * r;
                let disc = b * b - cc;
                if disc < 0.0 {
                    return None;
                }
                let t = -b - disc.sqrt();
                (t > 0.0 && t < 8.0).then_some(t)
            });
            beams.push(Beam {
                angle_deg: a,
                range_m: range,
            });
        }
        self.scan = Scan {
            beams,
            max_range_m: 8.0,
        };
        &self.scan
    }
    fn crashed(&self) -> bool {
        self.crashed
    }
    fn on_ground(&self) -> bool {
        self.pos.z >= -0.01
    }
}

const NAN7: [f32; 7] = [f32::NAN; 7];

fn p(p1: f32, p2: f32, p3: f32) -> [f32; 7] {
    [p1, p2, p3, 0.0, 0.0, 0.0, 0.0]
}

/// A px4 (or ardupilot-over-UDP) server over the stand-in vehicle, and a client it sends to.
async fn point_server(
    profile: Profile,
    cylinder: Option<(f64, f64, f64)>,
    tweak: impl FnOnce(&mut ServerConfig),
) -> (Running, Client) {
    let sock = UdpSocket::bind("127.0.0.1:0").await.unwrap();
    let me = sock.local_addr().unwrap();
    let mut cfg = ServerConfig::loopback_udp(profile, me);
    cfg.speedup = 5.0;
    tweak(&mut cfg);
    let server = Server::bind_with_vehicle(cfg, Box::new(Point::new(cylinder)), spawn_facing(0.0))
        .await
        .unwrap();
    let running = start(server).await;
    let client = Client::new(sock, running.offboard());
    (running, client)
}

async fn wait_armable(c: &mut Client) {
    c.until(
        "SYS_STATUS with PREARM healthy",
        Duration::from_secs(5),
        |m| match m {
            MavMessage::SYS_STATUS(s)
                if s.onboard_control_sensors_health.bits() & 0x1000_0000 != 0 =>
            {
                Some(())
            }
            _ => None,
        },
    )
    .await;
}

async fn takeoff_px4(c: &mut Client) {
    wait_armable(c).await;
    assert_eq!(
        c.command(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, p(1.0, 0.0, 0.0))
            .await,
        MavResult::MAV_RESULT_ACCEPTED
    );
    assert_eq!(
        c.command(MavCmd::MAV_CMD_NAV_TAKEOFF, NAN7).await,
        MavResult::MAV_RESULT_ACCEPTED
    );
    c.until("take-off to 2.5 m", Duration::from_secs(5), |m| match m {
        MavMessage::LOCAL_POSITION_NED(p) if (p.z + 2.5).abs() < 0.1 => Some(()),
        _ => None,
    })
    .await;
}

// ---------------------------------------------------------------------------------------------
// Tests.

#[tokio::test]
async fn px4_heartbeat_encoding_and_ids() {
    // GIVEN a px4 server
    let (srv, mut c) = point_server(Profile::Px4, None, |_| {}).await;
    // WHEN the first HEARTBEAT arrives
    let h = c.heartbeat().await;
    // THEN it is a PX4 quadrotor in Hold, disarmed, from sysid 1 compid 1, MAVLink 2
    assert_eq!(h.autopilot, mav::MavAutopilot::MAV_AUTOPILOT_PX4);
    assert_eq!(h.mavtype, mav::MavType::MAV_TYPE_QUADROTOR);
    assert_eq!(h.custom_mode, 0x0304_0000);
    assert_eq!(h.base_mode.bits(), 1);
    assert_eq!(h.system_status, mav::MavState::MAV_STATE_STANDBY);
    let hb = c.seen.iter().find(|p| p.msg_id == 0).unwrap();
    assert_eq!((hb.system_id, hb.component_id), (1, 1));
    assert_eq!(hb.packet[0], 0xFD, "MAVLink 2");
    srv.stop().await;
}

#[tokio::test]
async fn px4_streams_every_default_message_at_its_simulated_rate() {
    let (srv, mut c) = point_server(Profile::Px4, None, |cfg| cfg.speedup = 10.0).await;
    // GIVEN 2 s of simulated time
    let t0 = c.position().await.time_boot_ms;
    let mut n_local = 0;
    c.until(
        "2 s of simulated time",
        Duration::from_secs(3),
        |m| match m {
            MavMessage::LOCAL_POSITION_NED(p) => {
                n_local += 1;
                (p.time_boot_ms >= t0 + 2000).then_some(())
            }
            _ => None,
        },
    )
    .await;
    // THEN LOCAL_POSITION_NED came at ~50 Hz of simulated time
    assert!((95..=106).contains(&n_local), "{n_local}");
    // AND every default stream was seen
    for id in [0u32, 1, 245, 32, 30, 31, 33, 24, 141, 330] {
        assert!(
            c.seen.iter().any(|p| p.msg_id == id),
            "message {id} never arrived"
        );
    }
    // AND SYS_STATUS marks GPS and PREARM present, GPS healthy once the estimator is ready
    let s = c
        .until("SYS_STATUS", Duration::from_secs(2), |m| match m {
            MavMessage::SYS_STATUS(s) => Some(s.clone()),
            _ => None,
        })
        .await;
    assert_ne!(s.onboard_control_sensors_present.bits() & 32, 0);
    assert_ne!(s.onboard_control_sensors_health.bits() & 32, 0);
    assert_ne!(s.onboard_control_sensors_health.bits() & 0x1000_0000, 0);
    let stats = srv.stop().await;
    assert!(
        stats.packets_sent > 100 && stats.bad_packets == 0,
        "{stats:?}"
    );
}

#[tokio::test]
async fn every_command_is_acked_unsupported_ones_too() {
    let (srv, mut c) = point_server(Profile::Px4, None, |_| {}).await;
    c.heartbeat().await;
    // GIVEN a command PX4 dropped
    assert_eq!(
        c.command(MavCmd::MAV_CMD_NAV_GUIDED_ENABLE, p(1.0, 0.0, 0.0))
            .await,
        MavResult::MAV_RESULT_UNSUPPORTED
    );
    // AND a command number our dialect does not even know (31999): patched COMMAND_LONG
    let mut buf = Vec::new();
    let mut enc = Encoder::new();
    enc.encode(
        &MavMessage::COMMAND_LONG(mav::COMMAND_LONG_DATA {
            command: MavCmd::MAV_CMD_NAV_WAYPOINT,
            param1: 1.0,
            target_system: 1,
            target_component: 1,
            ..Default::default()
        }),
        &mut buf,
    );
    let payload_at = 10;
    let cmd = 31999u16.to_le_bytes();
    buf[payload_at + 28] = cmd[0];
    buf[payload_at + 29] = cmd[1];
    let n = buf.len();
    let crc = mavlink::calculate_crc(
        &buf[1..n - 2],
        <MavMessage as mavlink::Message>::extra_crc(76),
    );
    buf[n - 2..].copy_from_slice(&crc.to_le_bytes());
    c.send_raw(&buf).await;
    // THEN a COMMAND_ACK (77) comes back for command 31999 with result UNSUPPORTED (3)
    let (cmd, result) = c
        .until_packet("raw ACK for 31999", Duration::from_millis(500), |p| {
            (p.msg_id == 77 && p.message.is_none()).then(|| {
                (
                    u16::from_le_bytes([p.payload[0], p.payload[1]]),
                    p.payload[2],
                )
            })
        })
        .await;
    assert_eq!((cmd, result), (31999, 3));
    srv.stop().await;
}

#[tokio::test]
async fn arming_denied_until_armable_and_disarm_in_air_needs_force() {
    // GIVEN a px4 whose estimator takes 3 s of simulated time (real time)
    let (srv, mut c) = point_server(Profile::Px4, None, |cfg| {
        cfg.speedup = 1.0;
        cfg.behaviour.ekf_ready_s = 3.0;
    })
    .await;
    c.heartbeat().await;
    // WHEN arming at once: DENIED with a STATUSTEXT
    assert_eq!(
        c.command(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, p(1.0, 0.0, 0.0))
            .await,
        MavResult::MAV_RESULT_DENIED
    );
    c.wait_text("Arming denied", Duration::from_secs(1)).await;
    srv.stop().await;

    // GIVEN a flying px4
    let (srv, mut c) = point_server(Profile::Px4, None, |_| {}).await;
    takeoff_px4(&mut c).await;
    // WHEN disarming in the air: DENIED; with 21196: ACCEPTED and it falls
    assert_eq!(
        c.command(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, p(0.0, 0.0, 0.0))
            .await,
        MavResult::MAV_RESULT_DENIED
    );
    assert_eq!(
        c.command(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, p(0.0, 21196.0, 0.0))
            .await,
        MavResult::MAV_RESULT_ACCEPTED
    );
    let h = c.heartbeat().await;
    assert_eq!(h.base_mode.bits() & 128, 0);
    c.until("fall to the ground", Duration::from_secs(3), |m| match m {
        MavMessage::LOCAL_POSITION_NED(p) if p.z > -0.05 => Some(()),
        _ => None,
    })
    .await;
    srv.stop().await;
}

#[tokio::test]
async fn takeoff_nan_uses_mis_takeoff_alt_set_by_param() {
    let (srv, mut c) = point_server(Profile::Px4, None, |_| {}).await;
    c.heartbeat().await;
    // GIVEN MIS_TAKEOFF_ALT set to 4 m over the parameter protocol
    let mut id = [0u8; 16];
    id[..15].copy_from_slice(b"MIS_TAKEOFF_ALT");
    c.send(&MavMessage::PARAM_SET(mav::PARAM_SET_DATA {
        param_value: 4.0,
        target_system: 1,
        target_component: 1,
        param_id: id.into(),
        param_type: mav::MavParamType::MAV_PARAM_TYPE_REAL32,
    }))
    .await;
    let v = c
        .until("PARAM_VALUE", Duration::from_millis(500), |m| match m {
            MavMessage::PARAM_VALUE(v)
                if v.param_id
                    .to_str()
                    .unwrap_or("")
                    .starts_with("MIS_TAKEOFF_ALT") =>
            {
                Some(v.param_value)
            }
            _ => None,
        })
        .await;
    assert_eq!(v, 4.0);
    // AND read back (persisted for the session)
    c.send(&MavMessage::PARAM_REQUEST_READ(
        mav::PARAM_REQUEST_READ_DATA {
            param_index: -1,
            target_system: 1,
            target_component: 1,
            param_id: id.into(),
        },
    ))
    .await;
    let v = c
        .until(
            "PARAM_VALUE read",
            Duration::from_millis(500),
            |m| match m {
                MavMessage::PARAM_VALUE(v)
                    if v.param_id
                        .to_str()
                        .unwrap_or("")
                        .starts_with("MIS_TAKEOFF_ALT") =>
                {
                    Some(v.clone())
                }
                _ => None,
            },
        )
        .await;
    assert_eq!(v.param_value, 4.0);
    assert!(v.param_count >= 10);
    wait_armable(&mut c).await;
    // WHEN armed and NAV_TAKEOFF comes with NaN altitude (MAVSDK)
    assert_eq!(
        c.command(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, p(1.0, 0.0, 0.0))
            .await,
        MavResult::MAV_RESULT_ACCEPTED
    );
    assert_eq!(
        c.command(MavCmd::MAV_CMD_NAV_TAKEOFF, NAN7).await,
        MavResult::MAV_RESULT_ACCEPTED
    );
    let h = c.heartbeat().await;
    assert_eq!(h.custom_mode, 0x0204_0000, "AUTO.TAKEOFF");
    assert_eq!(h.base_mode.bits(), 129);
    assert_eq!(h.system_status, mav::MavState::MAV_STATE_ACTIVE);
    // THEN it climbs to 4 m and switches to Hold
    c.until("4 m", Duration::from_secs(5), |m| match m {
        MavMessage::LOCAL_POSITION_NED(p) if (p.z + 4.0).abs() < 0.1 => Some(()),
        _ => None,
    })
    .await;
    c.until("Hold after take-off", Duration::from_secs(3), |m| match m {
        MavMessage::HEARTBEAT(h) if h.custom_mode == 0x0304_0000 => Some(()),
        _ => None,
    })
    .await;
    srv.stop().await;
}

#[tokio::test]
async fn offboard_needs_a_stream_flies_and_falls_back_on_loss() {
    let (srv, mut c) = point_server(Profile::Px4, None, |_| {}).await;
    takeoff_px4(&mut c).await;
    // GIVEN no setpoint stream: OFFBOARD is DENIED
    assert_eq!(
        c.command(MavCmd::MAV_CMD_DO_SET_MODE, p(1.0, 6.0, 0.0))
            .await,
        MavResult::MAV_RESULT_DENIED
    );
    // WHEN setpoints stream at 20 Hz for 1.2 s
    c.stream(5.0, 2.0, -3.0, 1.2).await;
    // THEN OFFBOARD is ACCEPTED and the heartbeat says so
    assert_eq!(
        c.command(MavCmd::MAV_CMD_DO_SET_MODE, p(129.0, 6.0, 0.0))
            .await,
        MavResult::MAV_RESULT_ACCEPTED
    );
    c.until("OFFBOARD heartbeat", Duration::from_secs(1), |m| match m {
        MavMessage::HEARTBEAT(h) if h.custom_mode == 0x0006_0000 => Some(()),
        _ => None,
    })
    .await;
    // AND it flies to the setpoint while the stream goes on
    c.stream(5.0, 2.0, -3.0, 1.0).await;
    c.until(
        "converge on (5, 2, -3)",
        Duration::from_secs(2),
        |m| match m {
            MavMessage::LOCAL_POSITION_NED(p)
                if (p.x - 5.0).abs() < 0.1
                    && (p.y - 2.0).abs() < 0.1
                    && (p.z + 3.0).abs() < 0.1 =>
            {
                Some(())
            }
            _ => None,
        },
    )
    .await;
    // WHEN the stream stops for more than COM_OF_LOSS_T (1 s wall)
    // THEN a failsafe STATUSTEXT and Position mode (COM_OBL_RC_ACT = 0)
    c.wait_text("offboard signal lost", Duration::from_secs(3))
        .await;
    c.until("POSCTL heartbeat", Duration::from_secs(2), |m| match m {
        MavMessage::HEARTBEAT(h) if h.custom_mode == 0x0003_0000 => Some(h.system_status),
        _ => None,
    })
    .await;
    let stats = srv.stop().await;
    assert_eq!(stats.failsafes, 1);
    assert!(stats.setpoints_accepted >= 40);
}

#[tokio::test]
#[allow(deprecated)]
async fn px4_drops_frames_it_does_not_honour_and_force_setpoints() {
    let (srv, mut c) = point_server(Profile::Px4, None, |_| {}).await;
    c.heartbeat().await;
    c.send(&Client::setpoint(
        1.0,
        0.0,
        -2.0,
        mav::MavFrame::MAV_FRAME_LOCAL_OFFSET_NED,
        0x09F8,
    ))
    .await;
    c.wait_text("Setpoint rejected: frame 7", Duration::from_secs(1))
        .await;
    // (rejection notices are rate-limited to one per wall second)
    tokio::time::sleep(Duration::from_millis(1050)).await;
    c.send(&Client::setpoint(
        1.0,
        0.0,
        -2.0,
        mav::MavFrame::MAV_FRAME_LOCAL_NED,
        0x09F8 | 0x200,
    ))
    .await;
    c.wait_text("force", Duration::from_secs(1)).await;
    let stats = srv.stop().await;
    assert_eq!(stats.setpoints_rejected, 2);
    assert_eq!(stats.setpoints_accepted, 0);
}

#[tokio::test]
async fn set_message_interval_and_request_message() {
    let (srv, mut c) = point_server(Profile::Px4, None, |cfg| cfg.speedup = 10.0).await;
    c.heartbeat().await;
    // GIVEN LOCAL_POSITION_NED slowed to 5 Hz
    assert_eq!(
        c.command(
            MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
            p(32.0, 200_000.0, 0.0)
        )
        .await,
        MavResult::MAV_RESULT_ACCEPTED
    );
    let t0 = c.position().await.time_boot_ms;
    let mut n = 0;
    c.until("2 s simulated", Duration::from_secs(3), |m| match m {
        MavMessage::LOCAL_POSITION_NED(p) => {
            n += 1;
            (p.time_boot_ms >= t0 + 2000).then_some(())
        }
        _ => None,
    })
    .await;
    assert!((9..=11).contains(&n), "{n}");
    // AND a message we do not stream: DENIED
    assert_eq!(
        c.command(MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL, p(9999.0, 1e5, 0.0))
            .await,
        MavResult::MAV_RESULT_DENIED
    );
    // WHEN HOME_POSITION and AUTOPILOT_VERSION are requested
    assert_eq!(
        c.command(MavCmd::MAV_CMD_REQUEST_MESSAGE, p(242.0, 0.0, 0.0))
            .await,
        MavResult::MAV_RESULT_ACCEPTED
    );
    let home = c
        .until("HOME_POSITION", Duration::from_millis(500), |m| match m {
            MavMessage::HOME_POSITION(h) => Some(h.clone()),
            _ => None,
        })
        .await;
    assert_eq!(home.latitude, 473_977_420);
    assert_eq!(home.altitude, 488_000);
    assert_eq!(
        c.command(MavCmd::MAV_CMD_REQUEST_MESSAGE, p(148.0, 0.0, 0.0))
            .await,
        MavResult::MAV_RESULT_ACCEPTED
    );
    let v = c
        .until(
            "AUTOPILOT_VERSION",
            Duration::from_millis(500),
            |m| match m {
                MavMessage::AUTOPILOT_VERSION(v) => Some(v.clone()),
                _ => None,
            },
        )
        .await;
    assert_ne!(v.capabilities.bits() & 8192, 0, "MAVLINK2");
    assert_ne!(v.capabilities.bits() & 16, 0, "PARAM_ENCODE_BYTEWISE");
    srv.stop().await;
}

#[tokio::test]
async fn obstacle_on_the_left_appears_in_the_clockwise_270_sectors() {
    // GIVEN a cylinder of radius 0.5 m, 3.5 m to the left of a vehicle facing north (i.e. west)
    let (srv, mut c) = point_server(Profile::Px4, Some((0.0, -3.5, 0.5)), |_| {}).await;
    let od = c
        .until("OBSTACLE_DISTANCE", Duration::from_secs(2), |m| match m {
            MavMessage::OBSTACLE_DISTANCE(o) => Some(o.clone()),
            _ => None,
        })
        .await;
    // THEN the nearest return, 3.0 m, is in sectors 53/54 (clockwise 265-275°)
    let (imin, dmin) = od
        .distances
        .iter()
        .enumerate()
        .min_by_key(|(_, d)| **d)
        .unwrap();
    assert!((53..=54).contains(&imin), "nearest in sector {imin}");
    assert_eq!(*dmin, 300);
    // AND the right side is free
    assert_eq!(od.distances[18], od.max_distance + 1);
    assert_eq!(od.frame, mav::MavFrame::MAV_FRAME_BODY_FRD);
    assert_eq!(
        (
            od.increment_f,
            od.angle_offset,
            od.min_distance,
            od.max_distance
        ),
        (5.0, 2.5, 10, 800)
    );
    srv.stop().await;
}

#[tokio::test]
async fn collision_crashes_disarms_and_says_so() {
    // GIVEN a cylinder 3 m north
    let (srv, mut c) = point_server(Profile::Px4, Some((3.0, 0.0, 0.5)), |_| {}).await;
    takeoff_px4(&mut c).await;
    c.stream(6.0, 0.0, -2.5, 1.1).await;
    assert_eq!(
        c.command(MavCmd::MAV_CMD_DO_SET_MODE, p(1.0, 6.0, 0.0))
            .await,
        MavResult::MAV_RESULT_ACCEPTED
    );
    // WHEN it flies into the obstacle
    c.stream(6.0, 0.0, -2.5, 0.5).await;
    // THEN a crash STATUSTEXT, disarmed, CRITICAL, counted
    c.wait_text("Collision", Duration::from_secs(3)).await;
    let h = c.heartbeat().await;
    assert_eq!(h.base_mode.bits() & 128, 0);
    assert_eq!(h.system_status, mav::MavState::MAV_STATE_CRITICAL);
    assert_eq!(
        c.command(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, p(1.0, 0.0, 0.0))
            .await,
        MavResult::MAV_RESULT_DENIED
    );
    let stats = srv.stop().await;
    assert_eq!(stats.collisions, 1);
}

#[tokio::test]
async fn speedup_runs_simulated_time_faster() {
    // GIVEN a 20x server (what it reaches is a benchmark figure; here: it runs faster at all)
    let (srv, mut c) = point_server(Profile::Px4, None, |cfg| cfg.speedup = 20.0).await;
    let t0 = c.position().await.time_boot_ms;
    let wall0 = Instant::now();
    tokio::time::sleep(Duration::from_millis(500)).await;
    c.drain();
    let t1 = c.position().await.time_boot_ms;
    let wall_ms = wall0.elapsed().as_millis() as u32;
    let stats = srv.stop().await;
    // THEN simulated time ran well ahead of the wall clock
    assert!(
        t1 - t0 > 2 * wall_ms,
        "{} ms simulated in {wall_ms} ms",
        t1 - t0
    );
    assert!(stats.achieved_speedup > 2.0, "{stats:?}");
}

#[tokio::test]
async fn tlog_holds_every_packet_readable_back() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("run.tlog");
    let p2 = path.clone();
    let (srv, mut c) = point_server(Profile::Px4, None, move |cfg| cfg.tlog = Some(p2)).await;
    c.heartbeat().await;
    c.command(MavCmd::MAV_CMD_REQUEST_MESSAGE, p(148.0, 0.0, 0.0))
        .await;
    tokio::time::sleep(Duration::from_millis(300)).await;
    let stats = srv.stop().await;
    let mut framer = Framer::new();
    let mut n = 0u64;
    let mut last_ts = 0;
    for r in qavoid_sitl::contract::tlog::TlogReader::open(&path).unwrap() {
        let r = r.unwrap();
        assert!(r.timestamp_us >= last_ts, "timestamps in order");
        last_ts = r.timestamp_us;
        framer.push(&r.packet);
        let pk = framer
            .next_packet()
            .expect("each record is one valid packet");
        assert!(pk.message.is_some());
        n += 1;
    }
    assert_eq!(framer.bad_packets, 0);
    assert_eq!(n, stats.tlog_records);
    assert!(n > 20);
}

#[tokio::test]
async fn ardupilot_over_tcp_streams_only_on_request_and_guards_takeoff() {
    // GIVEN an ardupilot server on a free TCP port, EKF ready after 4 s simulated, 2x speed
    let mut cfg = ServerConfig::new(Profile::ArduPilot, 0);
    cfg.tcp_listen = Some("127.0.0.1:0".parse().unwrap());
    cfg.speedup = 2.0;
    cfg.params.insert("SIM_EKF_READY_S".into(), 4.0);
    let spawn = spawn_facing(0.0);
    let server = Server::bind_with_vehicle(cfg, Box::new(Point::new(None)), spawn)
        .await
        .unwrap();
    let addr = server.endpoints().local("tcp").unwrap();
    let srv = start(server).await;
    let mut tcp = TcpStream::connect(addr).await.unwrap();
    let mut t = TcpClient {
        enc: Encoder::new(),
        framer: Framer::new(),
        seen: Vec::new(),
    };
    // WHEN nothing was requested for 0.5 s
    t.collect(&mut tcp, Duration::from_millis(500)).await;
    // THEN only HEARTBEAT (and STATUSTEXT) came, an ArduCopter in STABILIZE
    assert!(
        t.seen.iter().all(|p| p.msg_id == 0 || p.msg_id == 253),
        "{:?}",
        t.seen.iter().map(|p| p.msg_id).collect::<Vec<_>>()
    );
    let hb = t
        .seen
        .iter()
        .find_map(|p| match &p.message {
            Some(MavMessage::HEARTBEAT(h)) => Some(h.clone()),
            _ => None,
        })
        .unwrap();
    assert_eq!(hb.autopilot, mav::MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA);
    assert_eq!(hb.custom_mode, 0);
    // WHEN GUIDED is asked before the EKF is ready: DENIED; arming is allowed; takeoff FAILED
    assert_eq!(
        t.command(&mut tcp, MavCmd::MAV_CMD_DO_SET_MODE, p(1.0, 4.0, 0.0))
            .await,
        MavResult::MAV_RESULT_DENIED
    );
    assert_eq!(
        t.command(
            &mut tcp,
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            p(1.0, 0.0, 0.0)
        )
        .await,
        MavResult::MAV_RESULT_ACCEPTED
    );
    let mut tk = p(0.0, 0.0, 0.0);
    tk[6] = 3.0;
    assert_eq!(
        t.command(&mut tcp, MavCmd::MAV_CMD_NAV_TAKEOFF, tk).await,
        MavResult::MAV_RESULT_FAILED
    );
    // AND EKF_STATUS_REPORT, once requested, gains POS_HORIZ_ABS
    assert_eq!(
        t.command(
            &mut tcp,
            MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
            p(193.0, 100_000.0, 0.0)
        )
        .await,
        MavResult::MAV_RESULT_ACCEPTED
    );
    assert_eq!(
        t.command(
            &mut tcp,
            MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
            p(32.0, 100_000.0, 0.0)
        )
        .await,
        MavResult::MAV_RESULT_ACCEPTED
    );
    t.until(
        &mut tcp,
        "POS_HORIZ_ABS",
        Duration::from_secs(3),
        |m| match m {
            MavMessage::EKF_STATUS_REPORT(e) if e.flags.bits() & 16 != 0 => Some(()),
            _ => None,
        },
    )
    .await;
    // THEN GUIDED + take-off works and it climbs
    assert_eq!(
        t.command(&mut tcp, MavCmd::MAV_CMD_DO_SET_MODE, p(1.0, 4.0, 0.0))
            .await,
        MavResult::MAV_RESULT_ACCEPTED
    );
    assert_eq!(
        t.command(&mut tcp, MavCmd::MAV_CMD_NAV_TAKEOFF, tk).await,
        MavResult::MAV_RESULT_ACCEPTED
    );
    t.until(&mut tcp, "3 m", Duration::from_secs(5), |m| match m {
        MavMessage::LOCAL_POSITION_NED(p) if (p.z + 3.0).abs() < 0.1 => Some(()),
        _ => None,
    })
    .await;
    assert!(
        t.seen.iter().all(|p| p.msg_id != 330),
        "ArduPilot never sends OBSTACLE_DISTANCE"
    );
    drop(tcp);
    srv.stop().await;
}

struct TcpClient {
    enc: Encoder,
    framer: Framer,
    seen: Vec<Incoming>,
}

impl TcpClient {
    async fn collect(&mut self, s: &mut TcpStream, d: Duration) {
        use tokio::io::AsyncReadExt;
        let end = Instant::now() + d;
        let mut buf = vec![0u8; 8192];
        while let Ok(Ok(n)) = timeout(
            end.saturating_duration_since(Instant::now()),
            s.read(&mut buf),
        )
        .await
        {
            if n == 0 {
                break;
            }
            self.framer.push(&buf[..n]);
            while let Some(p) = self.framer.next_packet() {
                self.seen.push(p);
            }
        }
    }

    async fn until<T>(
        &mut self,
        s: &mut TcpStream,
        what: &str,
        wait: Duration,
        mut f: impl FnMut(&MavMessage) -> Option<T>,
    ) -> T {
        use tokio::io::AsyncReadExt;
        let end = Instant::now() + wait;
        let mut buf = vec![0u8; 8192];
        loop {
            while let Some(p) = self.framer.next_packet() {
                let r = p.message.as_ref().and_then(&mut f);
                self.seen.push(p);
                if let Some(r) = r {
                    return r;
                }
            }
            match timeout(
                end.saturating_duration_since(Instant::now()),
                s.read(&mut buf),
            )
            .await
            {
                Ok(Ok(n)) if n > 0 => self.framer.push(&buf[..n]),
                _ => panic!("timed out waiting for {what}"),
            }
        }
    }

    async fn command(&mut self, s: &mut TcpStream, cmd: MavCmd, p: [f32; 7]) -> MavResult {
        use tokio::io::AsyncWriteExt;
        let mut buf = Vec::new();
        self.enc.encode(&command_long(cmd, p, 1, 1), &mut buf);
        s.write_all(&buf).await.unwrap();
        self.until(s, "COMMAND_ACK", Duration::from_millis(500), |m| match m {
            MavMessage::COMMAND_ACK(a) if a.command == cmd => Some(a.result),
            _ => None,
        })
        .await
    }
}

#[tokio::test]
async fn bind_errors_name_the_address() {
    let busy = UdpSocket::bind("127.0.0.1:0").await.unwrap();
    let addr = busy.local_addr().unwrap();
    let mut cfg = ServerConfig::loopback_udp(Profile::Px4, addr);
    cfg.udp_links[0].bind = addr;
    let spawn = spawn_facing(0.0);
    let e = Server::bind_with_vehicle(cfg, Box::new(Point::new(None)), spawn)
        .await
        .err()
        .unwrap();
    assert!(e.to_string().contains(&addr.to_string()), "{e}");
    let _ = Arc::new(());
}

// ---------------------------------------------------------------------------------------------
// The real simulator behind the server.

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
