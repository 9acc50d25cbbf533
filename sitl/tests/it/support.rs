//! What several test modules need to run the built-in SITL: start a server and stop it, a UDP
//! MAVLink client that talks to it, worlds from TOML text and the frames tests send.
//!
//! Only the harness lives here; what a test checks (and its GIVEN / WHEN / THEN) stays in its
//! module. Everything is loopback with free ports, so the tests run in parallel.

use std::net::SocketAddr;
use std::sync::Arc;
use std::time::Duration;

use mav::{MavCmd, MavMessage, MavResult};
use mavlink::dialects::ardupilotmega as mav;
use qavoid_sitl::autopilot::codec::{Encoder, Framer, Incoming};
use qavoid_sitl::autopilot::{
    AutopilotError, Endpoints, Profile, RunStats, Server, ServerConfig, Spawn,
};
use qavoid_sitl::world::World;
use tokio::net::UdpSocket;
use tokio::sync::oneshot;
use tokio::task::JoinHandle;
use tokio::time::{timeout, Instant};

// ---------------------------------------------------------------------------------------------
// A server running in the background.

/// A server task and the shutdown signal it `select!`s on (the server's `run(shutdown)`).
pub struct Running {
    stop: Option<oneshot::Sender<()>>,
    task: JoinHandle<Result<RunStats, AutopilotError>>,
    /// Where it listens and sends, taken before it started.
    pub endpoints: Endpoints,
}

impl Running {
    /// Signals shutdown and returns the run's counters; panics if it takes over 5 s, panicked
    /// or ended in an error (each a failed test).
    pub async fn stop(mut self) -> RunStats {
        if let Some(s) = self.stop.take() {
            let _ = s.send(());
        }
        timeout(Duration::from_secs(5), self.task)
            .await
            .expect("server stops within 5 s")
            .expect("server task did not panic")
            .expect("server ran without error")
    }

    /// The local address of the UDP link named "offboard" (the companion's).
    pub fn offboard(&self) -> SocketAddr {
        self.endpoints
            .local("offboard")
            .expect("the server has an offboard UDP link")
    }
}

/// Runs `server` on the test's runtime until [`Running::stop`].
pub async fn start(server: Server) -> Running {
    let endpoints = server.endpoints();
    let (tx, rx) = oneshot::channel::<()>();
    let task = tokio::spawn(server.run(async move {
        let _ = rx.await;
    }));
    Running {
        stop: Some(tx),
        task,
        endpoints,
    }
}

/// A spawn point at the origin facing `yaw_deg` (0 = north).
pub fn spawn_facing(yaw_deg: f64) -> Spawn {
    Spawn {
        north_m: 0.0,
        east_m: 0.0,
        yaw_deg,
    }
}

/// The real simulator (default [`qavoid_sitl::sim::SimConfig`]) in `world` behind a `profile`
/// server whose offboard link sends to a fresh client; spawned at the origin facing north
/// unless `tweak` (which sees the config last) says otherwise.
pub async fn sim_server(
    profile: Profile,
    world: Arc<World>,
    tweak: impl FnOnce(&mut ServerConfig),
) -> (Running, Client) {
    let sock = UdpSocket::bind("127.0.0.1:0").await.unwrap();
    let mut cfg = ServerConfig::loopback_udp(profile, sock.local_addr().unwrap());
    cfg.spawn = Some(spawn_facing(0.0));
    tweak(&mut cfg);
    let server = Server::bind(cfg, world, qavoid_sitl::sim::SimConfig::default())
        .await
        .unwrap();
    let running = start(server).await;
    let client = Client::new(sock, running.offboard());
    (running, client)
}

// The square test world and its west wall are the crate's fixtures (shared with the fuzz crate
// and the companion's tests).
pub use qavoid_sitl::fixtures::{square_world, WEST_WALL};

// ---------------------------------------------------------------------------------------------
// Frames tests send.

/// A COMMAND_LONG with all seven params, to `target_system` / `target_component`.
pub fn command_long(
    cmd: MavCmd,
    p: [f32; 7],
    target_system: u8,
    target_component: u8,
) -> MavMessage {
    MavMessage::COMMAND_LONG(command_long_data(cmd, p, target_system, target_component))
}

/// [`command_long`]'s payload, for the pure handlers that take it unwrapped.
pub fn command_long_data(
    command: MavCmd,
    p: [f32; 7],
    target_system: u8,
    target_component: u8,
) -> mav::COMMAND_LONG_DATA {
    qavoid_sitl::contract::wire::command_long_data(command, p, target_system, target_component)
}

/// A SET_POSITION_TARGET_LOCAL_NED to (x, y, z) in `frame`, yaw 0, the rest NaN, `mask` as the
/// type mask, to `target_system` / `target_component`.
pub fn setpoint_to(
    (x, y, z): (f32, f32, f32),
    frame: mav::MavFrame,
    mask: u16,
    target_system: u8,
    target_component: u8,
) -> MavMessage {
    MavMessage::SET_POSITION_TARGET_LOCAL_NED(mav::SET_POSITION_TARGET_LOCAL_NED_DATA {
        x,
        y,
        z,
        vx: f32::NAN,
        vy: f32::NAN,
        vz: f32::NAN,
        afx: f32::NAN,
        afy: f32::NAN,
        afz: f32::NAN,
        yaw: 0.0,
        yaw_rate: f32::NAN,
        type_mask: mav::PositionTargetTypemask::from_bits_retain(mask),
        target_system,
        target_component,
        coordinate_frame: frame,
        ..Default::default()
    })
}

// ---------------------------------------------------------------------------------------------
// A UDP test client.

/// A ground-station-like client on its own UDP socket: sends unsigned frames to one server
/// address and keeps every packet it receives.
pub struct Client {
    pub sock: UdpSocket,
    pub server: SocketAddr,
    enc: Encoder,
    framer: Framer,
    /// Packets received, in order (every one, for later assertions).
    pub seen: Vec<Incoming>,
}

impl Client {
    /// A client sending from `sock` to `server`.
    pub fn new(sock: UdpSocket, server: SocketAddr) -> Client {
        Client {
            sock,
            server,
            enc: Encoder::new(),
            framer: Framer::new(),
            seen: Vec::new(),
        }
    }

    pub async fn send(&mut self, m: &MavMessage) {
        let mut buf = Vec::new();
        self.enc.encode(m, &mut buf);
        self.sock.send_to(&buf, self.server).await.unwrap();
    }

    pub async fn send_raw(&mut self, bytes: &[u8]) {
        self.sock.send_to(bytes, self.server).await.unwrap();
    }

    /// Receives until `f` returns Some for a decoded message, or `wait` passes (panics).
    pub async fn until<T>(
        &mut self,
        what: &str,
        wait: Duration,
        mut f: impl FnMut(&MavMessage) -> Option<T>,
    ) -> T {
        self.until_packet(what, wait, |p| p.message.as_ref().and_then(&mut f))
            .await
    }

    /// Receives until `f` returns Some for a packet (decodable or not), or `wait` passes.
    pub async fn until_packet<T>(
        &mut self,
        what: &str,
        wait: Duration,
        mut f: impl FnMut(&Incoming) -> Option<T>,
    ) -> T {
        let deadline = Instant::now() + wait;
        let mut buf = vec![0u8; 65536];
        loop {
            while let Some(p) = self.framer.next_packet() {
                let r = f(&p);
                self.seen.push(p);
                if let Some(r) = r {
                    return r;
                }
            }
            let left = deadline.saturating_duration_since(Instant::now());
            match timeout(left, self.sock.recv_from(&mut buf)).await {
                Ok(Ok((n, _))) => self.framer.push(&buf[..n]),
                Ok(Err(e)) => panic!("recv: {e}"),
                Err(_) => panic!("timed out after {wait:?} waiting for {what}"),
            }
        }
    }

    /// Sends COMMAND_LONG `cmd` to system 1 / component 1 and returns its ACK's result.
    pub async fn command(&mut self, cmd: MavCmd, p: [f32; 7]) -> MavResult {
        self.send(&command_long(cmd, p, 1, 1)).await;
        // MAVSDK's rule: the ACK within 0.5 s.
        self.until("COMMAND_ACK", Duration::from_millis(500), |m| match m {
            MavMessage::COMMAND_ACK(a) if a.command == cmd => Some(a.result),
            _ => None,
        })
        .await
    }

    pub async fn heartbeat(&mut self) -> mav::HEARTBEAT_DATA {
        self.until("HEARTBEAT", Duration::from_secs(3), |m| match m {
            MavMessage::HEARTBEAT(h) => Some(h.clone()),
            _ => None,
        })
        .await
    }

    pub async fn position(&mut self) -> mav::LOCAL_POSITION_NED_DATA {
        self.until("LOCAL_POSITION_NED", Duration::from_secs(2), |m| match m {
            MavMessage::LOCAL_POSITION_NED(p) => Some(p.clone()),
            _ => None,
        })
        .await
    }

    pub async fn wait_text(&mut self, needle: &str, wait: Duration) -> String {
        let needle = needle.to_string();
        self.until(
            &format!("STATUSTEXT containing {needle:?}"),
            wait,
            |m| match m {
                MavMessage::STATUSTEXT(s) => {
                    let t = s
                        .text
                        .to_str()
                        .unwrap_or("")
                        .trim_end_matches('\0')
                        .to_string();
                    t.contains(&needle).then_some(t)
                }
                _ => None,
            },
        )
        .await
    }

    /// A position setpoint to system 1 / component 1 (see [`setpoint_to`]).
    pub fn setpoint(x: f32, y: f32, z: f32, frame: mav::MavFrame, mask: u16) -> MavMessage {
        setpoint_to((x, y, z), frame, mask, 1, 1)
    }

    /// Forgets everything received so far (the next message is fresh).
    pub fn drain(&mut self) {
        let mut buf = vec![0u8; 65536];
        while self.sock.try_recv_from(&mut buf).is_ok() {}
        self.framer = Framer::new();
    }

    /// Streams a position setpoint at 20 Hz (wall) for `secs`.
    pub async fn stream(&mut self, x: f32, y: f32, z: f32, secs: f64) {
        let n = (secs * 20.0).ceil() as usize;
        for _ in 0..n {
            self.send(&Self::setpoint(
                x,
                y,
                z,
                mav::MavFrame::MAV_FRAME_LOCAL_NED,
                0x09F8,
            ))
            .await;
            tokio::time::sleep(Duration::from_millis(50)).await;
            // drain whatever arrived so the socket buffer never overflows
            let mut buf = vec![0u8; 65536];
            while let Ok((k, _)) = self.sock.try_recv_from(&mut buf) {
                self.framer.push(&buf[..k]);
            }
        }
    }
}
