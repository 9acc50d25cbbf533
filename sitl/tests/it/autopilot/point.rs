//! The kinematic stand-in vehicle the protocol tests fly, and their helpers.

use std::time::Duration;

use mav::{MavCmd, MavMessage, MavResult};
use mavlink::dialects::ardupilotmega as mav;
use qavoid_sitl::autopilot::vehicle::Vehicle;
use qavoid_sitl::autopilot::{Profile, Server, ServerConfig};
use qavoid_sitl::contract::geometry::{quat_from_rpy, Vec3};
use qavoid_sitl::contract::scan::{Beam, Scan};
use qavoid_sitl::sim::{Estimate, Setpoint};
use tokio::net::UdpSocket;

use crate::support::{spawn_facing, start, Client, Running};

// ---------------------------------------------------------------------------------------------
// A kinematic stand-in vehicle.

/// A point that flies to its position setpoint at up to `SPEED` m/s (or follows a velocity
/// setpoint), falls at 5 m/s with the motors off, and crashes on touching its one cylinder.
pub(super) struct Point {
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
    pub(super) fn new(cylinder: Option<(f64, f64, f64)>) -> Self {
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

pub(super) const NAN7: [f32; 7] = [f32::NAN; 7];

pub(super) fn p(p1: f32, p2: f32, p3: f32) -> [f32; 7] {
    [p1, p2, p3, 0.0, 0.0, 0.0, 0.0]
}

/// A px4 (or ardupilot-over-UDP) server over the stand-in vehicle, and a client it sends to.
pub(super) async fn point_server(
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

pub(super) async fn wait_armable(c: &mut Client) {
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

pub(super) async fn takeoff_px4(c: &mut Client) {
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
