//! The server: tokio I/O around the pure logic. One loop owns the vehicle, the flight logic and
//! the stream table; it `select!`s on the shutdown future, a fixed wall-clock tick (each tick
//! runs `speedup x tick` of physics) and inbound packets. Socket readers are small tasks that
//! forward bytes over a channel and also `select!` on shutdown (mini-redis style). Sends never
//! block the loop: UDP `try_send_to`, TCP through a bounded per-client channel to a writer task.
//!
//! Who may command (docs/RELIABILITY.md, "Who may command"): with a signing key every frame sent
//! is signed (one [`Signer`] per link, its own link id) and every frame received goes through
//! one [`Verifier`] before anything acts on it; rejected frames are counted by reason and
//! logged (rate-limited, never the key). Commands, SET_MODE and setpoints are obeyed only when
//! addressed to us ([`addressed_to_us`]); the rest is ignored and counted.

use std::future::Future;
use std::net::SocketAddr;
use std::sync::Arc;

use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::{TcpListener, TcpStream, UdpSocket};
use tokio::sync::{mpsc, watch};
use tokio::task::JoinSet;
use tokio::time::{Instant, MissedTickBehavior};

use mavlink::Message;

use super::codec::{self, Encoder, Framer, Incoming};
use super::commands::{self, Request};
use super::config::{ServerConfig, Spawn};
use super::error::AutopilotError;
use super::flight::{Clock, FlightCommand, FlightLogic, FlightSettings, VehicleView};
use super::streams::{Stream, StreamTable};
use super::vehicle::{SimVehicle, Vehicle};
use crate::contract::geometry::{yaw_of, Vec3};
use crate::contract::mav::{self, MavMessage, MavResult};
use crate::contract::signing::{unix_now_us, Signer, Verifier, VerifyCounts};
use crate::contract::tlog::TlogWriter;
use crate::contract::Profile;
use crate::sim::{Sim, SimConfig};
use crate::world::World;

/// The flight logic runs at this simulated rate (the sim's own cascade runs inside `step`).
const CONTROL_DT_S: f64 = 0.01;
/// At most this much wall time of backlog is caught up; beyond, the sim runs slower than asked
/// (reported in [`RunStats::achieved_speedup`]) instead of spiralling.
const MAX_BACKLOG_WALL_S: f64 = 0.1;
/// Per TCP client, packets queued before new ones are dropped (a stalled client).
const TCP_QUEUE: usize = 4096;

/// Where the server listens and sends.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Endpoints {
    pub links: Vec<LinkEndpoint>,
}

#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LinkEndpoint {
    pub name: String,
    /// "udp" or "tcp".
    pub transport: &'static str,
    pub local: SocketAddr,
    /// Where it sends before a peer talks to it (UDP).
    pub remote: Option<SocketAddr>,
}

impl Endpoints {
    /// The local address of the link called `name`.
    pub fn local(&self, name: &str) -> Option<SocketAddr> {
        self.links.iter().find(|l| l.name == name).map(|l| l.local)
    }
}

impl std::fmt::Display for Endpoints {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        for l in &self.links {
            match (l.transport, l.remote) {
                ("tcp", _) => writeln!(f, "  {:<9} tcp server on {}", l.name, l.local)?,
                (_, Some(r)) => writeln!(
                    f,
                    "  {:<9} udp bound on {}, sending to {} (and to whoever talks to it)",
                    l.name, l.local, r
                )?,
                (_, None) => writeln!(
                    f,
                    "  {:<9} udp bound on {}, answering whoever talks to it",
                    l.name, l.local
                )?,
            }
        }
        Ok(())
    }
}

/// What a run did.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RunStats {
    pub sim_time_s: f64,
    pub wall_time_s: f64,
    /// sim_time / wall_time.
    pub achieved_speedup: f64,
    pub physics_steps: u64,
    pub packets_sent: u64,
    pub packets_received: u64,
    /// Inbound bytes that were not a CRC-valid packet of our dialect.
    pub bad_packets: u64,
    /// Outbound packets dropped (socket buffer full, stalled TCP client).
    pub send_drops: u64,
    pub commands: u64,
    pub collisions: u64,
    pub failsafes: u64,
    pub setpoints_accepted: u64,
    pub setpoints_rejected: u64,
    pub scans: u64,
    pub tlog_records: u64,
    /// Frames the signature check accepted and rejected, by reason (all zero without a key).
    /// Rejected frames are never acted on.
    pub signing: VerifyCounts,
    /// Commands, SET_MODE, setpoints and parameter requests addressed to another system or
    /// component: ignored.
    pub misaddressed: u64,
}

/// How often a rejected frame is logged: the first, then every this many (a flood of forged
/// frames cannot flood the log).
const REJECT_LOG_EVERY: u64 = 100;

/// What kind of request a target check is for (the rules differ, as on the real autopilots).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Addressed {
    /// COMMAND_LONG / COMMAND_INT with this command.
    Command(mav::MavCmd),
    /// SET_MODE (it has no target component).
    SetMode,
    /// SET_POSITION_TARGET_LOCAL_NED.
    Setpoint,
    /// PARAM_* and REQUEST_DATA_STREAM requests.
    Request,
}

/// Whether a request with these target ids is for us (system [`codec::SYSTEM_ID`], component
/// [`codec::COMPONENT_ID`]); `target_component` 0 means every component.
///
/// PX4 (mavlink_receiver.cpp `evaluate_target_ok`) obeys a command only when target_system is
/// its own id, except REQUEST_AUTOPILOT_CAPABILITIES and REQUEST_PROTOCOL_VERSION, which may be
/// broadcast (target_system 0, any component); its commander likewise ignores SET_MODE and
/// setpoints for another system. ArduPilot's routing treats target_system 0 as a broadcast that
/// every vehicle processes. Parameter and stream requests accept 0 on both (ground stations
/// broadcast them).
// The two broadcast commands are superseded by REQUEST_MESSAGE; old clients still send them.
#[allow(deprecated)]
pub fn addressed_to_us(
    profile: Profile,
    kind: Addressed,
    target_system: u8,
    target_component: u8,
) -> bool {
    let ours_or_broadcast = target_system == 0 || target_system == codec::SYSTEM_ID;
    let component_ok = target_component == 0 || target_component == codec::COMPONENT_ID;
    match (profile, kind) {
        (
            Profile::Px4,
            Addressed::Command(
                mav::MavCmd::MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES
                | mav::MavCmd::MAV_CMD_REQUEST_PROTOCOL_VERSION,
            ),
        ) => ours_or_broadcast,
        (Profile::Px4, Addressed::Command(_) | Addressed::Setpoint) => {
            target_system == codec::SYSTEM_ID && component_ok
        }
        (Profile::Px4, Addressed::SetMode) => target_system == codec::SYSTEM_ID,
        (_, Addressed::SetMode) => ours_or_broadcast,
        _ => ours_or_broadcast && component_ok,
    }
}

struct UdpLink {
    socket: Arc<UdpSocket>,
    /// The last peer that talked to us, else the configured send address. With a signing key,
    /// only a peer whose frame passed the signature check (a forger cannot steal the telemetry).
    remote: Option<SocketAddr>,
    enc: Encoder,
    /// Signs what this link sends (with a key).
    signer: Option<Signer>,
}

struct TcpClient {
    id: u64,
    tx: mpsc::Sender<Vec<u8>>,
    framer: Framer,
    enc: Encoder,
    signer: Option<Signer>,
}

/// Which link a packet came from / a reply goes to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum LinkId {
    Udp(usize),
    Tcp(u64),
}

enum Inbound {
    Udp {
        link: usize,
        from: SocketAddr,
        bytes: Vec<u8>,
    },
    TcpData {
        id: u64,
        bytes: Vec<u8>,
    },
    TcpClosed {
        id: u64,
    },
}

/// A bound server, ready to [`Server::run`].
pub struct Server {
    cfg: ServerConfig,
    vehicle: Box<dyn Vehicle>,
    logic: FlightLogic,
    streams: StreamTable,
    udp: Vec<UdpLink>,
    tcp: Option<TcpListener>,
    tcp_clients: Vec<TcpClient>,
    next_tcp_id: u64,
    tlog: Option<TlogWriter>,
    tlog_enc: Encoder,
    tlog_epoch_us: u64,
    endpoints: Endpoints,
    spawn: Spawn,
    stats: RunStats,
    scratch: Vec<u8>,
    due: Vec<Stream>,
    last_home: Vec3,
    boot_wall: Option<Instant>,
    last_heartbeat_wall_s: f64,
    /// What the controller tracks now (POSITION_TARGET_LOCAL_NED reports it).
    target: crate::state::Setpoint,
    /// Checks every received frame (with a key).
    verifier: Option<Verifier>,
}

fn bind_err(addr: SocketAddr) -> impl FnOnce(std::io::Error) -> AutopilotError {
    move |source| AutopilotError::Bind { addr, source }
}

impl Server {
    /// Builds the simulator over `world` (validating `sim`), places the vehicle landed at the
    /// spawn pose and binds every socket. Fails with the address that could not be bound, the
    /// config field that is wrong, or a spawn pose inside an obstacle.
    pub async fn bind(
        cfg: ServerConfig,
        world: Arc<World>,
        sim: SimConfig,
    ) -> Result<Server, AutopilotError> {
        cfg.validate()?;
        let dt = sim.physics_dt_s;
        let body_radius_m = sim.body_radius_m;
        let spawn = match cfg.spawn {
            Some(s) => s,
            None => default_spawn(&world, body_radius_m),
        };
        let p = Vec3::new(spawn.north_m, spawn.east_m, -body_radius_m);
        if world.contact(&p, body_radius_m) {
            return Err(AutopilotError::SpawnBlocked {
                north_m: spawn.north_m,
                east_m: spawn.east_m,
            });
        }
        let sim = Sim::new(sim, world, cfg.seed)?;
        Server::bind_with_vehicle(cfg, Box::new(SimVehicle::new(sim, dt)), spawn).await
    }

    /// As [`Server::bind`] over any [`Vehicle`] (benchmarks, stand-in models), at `spawn`.
    pub async fn bind_with_vehicle(
        cfg: ServerConfig,
        mut vehicle: Box<dyn Vehicle>,
        spawn: Spawn,
    ) -> Result<Server, AutopilotError> {
        cfg.validate()?;
        if let Some(k) = &cfg.signing_key {
            tracing::info!(
                "MAVLink 2 signing on (key fingerprint {}): unsigned and badly signed frames are ignored",
                k.fingerprint()
            );
        }
        vehicle.reset_landed(spawn.north_m, spawn.east_m, spawn.yaw_deg.to_radians());
        let mut udp = Vec::new();
        let mut links = Vec::new();
        for l in &cfg.udp_links {
            let s = UdpSocket::bind(l.bind).await.map_err(bind_err(l.bind))?;
            let local = s.local_addr().map_err(bind_err(l.bind))?;
            links.push(LinkEndpoint {
                name: l.name.clone(),
                transport: "udp",
                local,
                remote: l.send_to,
            });
            // Link ids 0.. for the UDP links in order; TCP clients take the ids after them.
            let link_id = udp.len() as u8;
            udp.push(UdpLink {
                socket: Arc::new(s),
                remote: l.send_to,
                enc: Encoder::new(),
                signer: cfg.signing_key.as_ref().map(|k| Signer::new(k, link_id)),
            });
        }
        let tcp = match cfg.tcp_listen {
            Some(a) => {
                let l = TcpListener::bind(a).await.map_err(bind_err(a))?;
                links.push(LinkEndpoint {
                    name: "tcp".into(),
                    transport: "tcp",
                    local: l.local_addr().map_err(bind_err(a))?,
                    remote: None,
                });
                Some(l)
            }
            None => None,
        };
        let tlog = match &cfg.tlog {
            Some(p) => Some(TlogWriter::create(p)?),
            None => None,
        };
        let params = cfg.param_table();
        let settings = FlightSettings {
            home_alt_m: cfg.home.alt_m,
            offboard_prime_s: cfg.behaviour.offboard_prime_s,
            px4_ekf_ready_s: cfg.behaviour.ekf_ready_s,
        };
        let view = view_of(vehicle.as_ref());
        let logic = FlightLogic::new(params, settings, vehicle.time_s(), &view);
        let streams = stream_table(&cfg);
        let tlog_epoch_us = crate::contract::signing::unix_now_us();
        Ok(Server {
            last_home: logic.home_ned_m(),
            vehicle,
            logic,
            streams,
            udp,
            tcp,
            tcp_clients: Vec::new(),
            next_tcp_id: 0,
            tlog,
            tlog_enc: Encoder::new(),
            tlog_epoch_us,
            endpoints: Endpoints { links },
            spawn,
            stats: RunStats::default(),
            scratch: Vec::with_capacity(512),
            due: Vec::with_capacity(Stream::ALL.len()),
            boot_wall: None,
            last_heartbeat_wall_s: f64::NEG_INFINITY,
            target: crate::state::Setpoint::default(),
            verifier: cfg.signing_key.as_ref().map(|k| Verifier::new(k, false)),
            cfg,
        })
    }

    /// Every bound local address and every address it sends to.
    pub fn endpoints(&self) -> Endpoints {
        self.endpoints.clone()
    }

    pub fn spawn(&self) -> Spawn {
        self.spawn
    }

    /// Serves until `shutdown` completes, then stops every task, flushes the tlog and returns
    /// what happened.
    pub async fn run(
        mut self,
        shutdown: impl Future<Output = ()>,
    ) -> Result<RunStats, AutopilotError> {
        tokio::pin!(shutdown);
        let (stop_tx, stop_rx) = watch::channel(false);
        let (in_tx, mut in_rx) = mpsc::channel::<Inbound>(1024);
        let mut tasks = JoinSet::new();
        for (i, l) in self.udp.iter().enumerate() {
            tasks.spawn(udp_reader(
                i,
                l.socket.clone(),
                in_tx.clone(),
                stop_rx.clone(),
            ));
        }
        let tcp = self.tcp.take();
        let start = Instant::now();
        self.boot_wall = Some(start);
        let mut tick = tokio::time::interval(std::time::Duration::from_secs_f64(self.cfg.tick_s));
        tick.set_missed_tick_behavior(MissedTickBehavior::Delay);
        let mut last_wall_s = 0.0;
        let mut owed_sim_s = 0.0;
        // Say hello at once (PX4 starts the traffic).
        self.send_heartbeat(0.0);
        let result = loop {
            tokio::select! {
                _ = &mut shutdown => break Ok(()),
                _ = tick.tick() => {
                    let wall_s = start.elapsed().as_secs_f64();
                    let dt_wall = (wall_s - last_wall_s).clamp(0.0, MAX_BACKLOG_WALL_S);
                    last_wall_s = wall_s;
                    owed_sim_s += dt_wall * self.cfg.speedup;
                    let cap = MAX_BACKLOG_WALL_S * self.cfg.speedup;
                    if owed_sim_s > cap {
                        owed_sim_s = cap;
                    }
                    owed_sim_s = self.advance(owed_sim_s, wall_s);
                    if let Err(e) = self.flush_notices(wall_s) {
                        break Err(e);
                    }
                }
                Some(inb) = in_rx.recv() => {
                    let wall_s = start.elapsed().as_secs_f64();
                    self.on_inbound(inb, wall_s, &in_tx, &stop_rx, &mut tasks);
                    if let Err(e) = self.flush_notices(wall_s) {
                        break Err(e);
                    }
                }
                acc = accept(&tcp) => {
                    if let Ok((stream, _addr)) = acc {
                        self.add_tcp_client(stream, &in_tx, &stop_rx, &mut tasks);
                    }
                }
            }
        };
        let _ = stop_tx.send(true);
        drop(in_rx);
        while tasks.join_next().await.is_some() {}
        let wall = start.elapsed().as_secs_f64();
        self.stats.wall_time_s = wall;
        self.stats.sim_time_s = self.vehicle.time_s();
        self.stats.achieved_speedup = if wall > 0.0 {
            self.stats.sim_time_s / wall
        } else {
            0.0
        };
        let c = self.logic.counters;
        self.stats.collisions = c.collisions;
        self.stats.failsafes = c.failsafes;
        self.stats.setpoints_accepted = c.setpoints_accepted;
        self.stats.setpoints_rejected = c.setpoints_rejected;
        if let Some(v) = &self.verifier {
            self.stats.signing = v.counts();
        }
        if let Some(t) = self.tlog.as_mut() {
            t.flush()?;
            self.stats.tlog_records = t.records();
        }
        result.map(|_| self.stats)
    }

    fn clock(&self, wall_s: f64) -> Clock {
        Clock {
            sim_s: self.vehicle.time_s(),
            wall_s,
        }
    }

    /// Runs physics for `owed_sim_s`, interleaving control steps and telemetry at their
    /// simulated times. Returns the remainder (< one physics step).
    fn advance(&mut self, mut owed_sim_s: f64, wall_s: f64) -> f64 {
        let dt = self.vehicle.physics_dt_s();
        let mut next_control_s = self.vehicle.time_s();
        while owed_sim_s >= dt - 1e-12 {
            let t = self.vehicle.time_s();
            if t + 1e-9 >= next_control_s {
                self.control(wall_s);
                next_control_s = t + CONTROL_DT_S;
            }
            self.vehicle.step();
            self.stats.physics_steps += 1;
            owed_sim_s -= dt;
            if self.vehicle.time_s() + 1e-9 >= self.streams.next_due_s() {
                self.emit_due(wall_s);
            }
        }
        // A heartbeat at least once per wall second too (a slow or paused sim stays visible).
        if wall_s - self.last_heartbeat_wall_s >= 1.0 {
            self.send_heartbeat(wall_s);
        }
        owed_sim_s.max(0.0)
    }

    fn control(&mut self, wall_s: f64) {
        let clock = self.clock(wall_s);
        let view = view_of(self.vehicle.as_ref());
        let act = self.logic.update(clock, &view);
        self.vehicle.set_armed(act.motors_on);
        if act.motors_on {
            self.vehicle.set_setpoint(act.setpoint);
        }
        self.target = act.setpoint;
        let home = self.logic.home_ned_m();
        if home != self.last_home {
            self.last_home = home;
            let m = self.home_position();
            self.broadcast(&m);
        }
    }

    fn flush_notices(&mut self, _wall_s: f64) -> Result<(), AutopilotError> {
        for n in self.logic.take_notices() {
            tracing::info!("{}", n.text);
            let m = codec::statustext(n.severity, &n.text);
            self.broadcast(&m);
        }
        Ok(())
    }

    fn time_boot_ms(&self) -> u32 {
        (self.vehicle.time_s() * 1000.0) as u32
    }

    fn tlog_write(&mut self, packet: &[u8]) {
        if let Some(t) = self.tlog.as_mut() {
            let us = self.tlog_epoch_us + (self.vehicle.time_s() * 1e6) as u64;
            if let Err(e) = t.write_packet(us, packet) {
                tracing::warn!("{e}; tlog disabled");
                self.tlog = None;
            }
        }
    }

    /// Sends `msg` on every link that has a peer (and logs it once).
    fn broadcast(&mut self, msg: &MavMessage) {
        if self.tlog.is_some() {
            let mut buf = std::mem::take(&mut self.scratch);
            buf.clear();
            self.tlog_enc.encode(msg, &mut buf);
            self.tlog_write(&buf);
            self.scratch = buf;
        }
        for i in 0..self.udp.len() {
            self.send_udp(i, msg);
        }
        for k in 0..self.tcp_clients.len() {
            self.send_tcp(k, msg);
        }
    }

    fn send_udp(&mut self, i: usize, msg: &MavMessage) {
        let l = &mut self.udp[i];
        let Some(to) = l.remote else { return };
        let mut buf = std::mem::take(&mut self.scratch);
        buf.clear();
        l.enc.encode(msg, &mut buf);
        if !sign_in_place(l.signer.as_mut(), &mut buf, msg.message_id()) {
            self.stats.send_drops += 1;
            self.scratch = buf;
            return;
        }
        match l.socket.try_send_to(&buf, to) {
            Ok(_) => self.stats.packets_sent += 1,
            Err(_) => self.stats.send_drops += 1,
        }
        self.scratch = buf;
    }

    fn send_tcp(&mut self, k: usize, msg: &MavMessage) {
        let c = &mut self.tcp_clients[k];
        let mut buf = Vec::with_capacity(64);
        c.enc.encode(msg, &mut buf);
        if !sign_in_place(c.signer.as_mut(), &mut buf, msg.message_id()) {
            self.stats.send_drops += 1;
            return;
        }
        match c.tx.try_send(buf) {
            Ok(()) => self.stats.packets_sent += 1,
            Err(_) => self.stats.send_drops += 1,
        }
    }

    /// Sends `msg` only on the link a request came from (and logs it).
    fn reply(&mut self, link: LinkId, msg: &MavMessage) {
        if self.tlog.is_some() {
            let mut buf = Vec::with_capacity(64);
            self.tlog_enc.encode(msg, &mut buf);
            self.tlog_write(&buf);
        }
        match link {
            LinkId::Udp(i) => self.send_udp(i, msg),
            LinkId::Tcp(id) => {
                if let Some(k) = self.tcp_clients.iter().position(|c| c.id == id) {
                    self.send_tcp(k, msg);
                }
            }
        }
    }

    fn reply_raw_ack(&mut self, link: LinkId, command: u16, result: MavResult) {
        let mut buf = Vec::with_capacity(16);
        let write = |enc: &mut Encoder, signer: Option<&mut Signer>, buf: &mut Vec<u8>| {
            buf.clear();
            enc.encode_ack_raw(command, result as u8, buf);
            // COMMAND_ACK is message 77; a frame the signer refuses is not sent.
            if !sign_in_place(signer, buf, 77) {
                buf.clear();
            }
        };
        match link {
            LinkId::Udp(i) => {
                let l = &mut self.udp[i];
                write(&mut l.enc, l.signer.as_mut(), &mut buf);
                if buf.is_empty() {
                    self.stats.send_drops += 1;
                } else if let Some(to) = l.remote {
                    match l.socket.try_send_to(&buf, to) {
                        Ok(_) => self.stats.packets_sent += 1,
                        Err(_) => self.stats.send_drops += 1,
                    }
                }
            }
            LinkId::Tcp(id) => {
                if let Some(c) = self.tcp_clients.iter_mut().find(|c| c.id == id) {
                    write(&mut c.enc, c.signer.as_mut(), &mut buf);
                    if buf.is_empty() {
                        self.stats.send_drops += 1;
                        return;
                    }
                    match c.tx.try_send(buf.clone()) {
                        Ok(()) => self.stats.packets_sent += 1,
                        Err(_) => self.stats.send_drops += 1,
                    }
                }
            }
        }
        self.tlog_write(&buf);
    }

    fn send_heartbeat(&mut self, wall_s: f64) {
        self.last_heartbeat_wall_s = wall_s;
        let m = self.heartbeat();
        self.broadcast(&m);
    }

    fn emit_due(&mut self, wall_s: f64) {
        let now = self.vehicle.time_s();
        let mut due = std::mem::take(&mut self.due);
        self.streams.due(now, &mut due);
        for s in due.iter().copied() {
            if s == Stream::Heartbeat {
                self.send_heartbeat(wall_s);
                continue;
            }
            for m in self.build(s, wall_s) {
                self.broadcast(&m);
            }
        }
        self.due = due;
    }

    fn on_inbound(
        &mut self,
        inb: Inbound,
        wall_s: f64,
        in_tx: &mpsc::Sender<Inbound>,
        stop_rx: &watch::Receiver<bool>,
        tasks: &mut JoinSet<()>,
    ) {
        let _ = (in_tx, stop_rx, tasks);
        match inb {
            Inbound::Udp { link, from, bytes } => {
                if self.verifier.is_none() {
                    self.udp[link].remote = Some(from);
                }
                let mut framer = Framer::new();
                framer.push(&bytes);
                while let Some(p) = framer.next_packet() {
                    if self.admit(&p) {
                        // Replies go to whoever sent the last frame we accept.
                        self.udp[link].remote = Some(from);
                        self.on_packet(LinkId::Udp(link), p, wall_s);
                    }
                }
                framer.clear_partial();
                self.stats.bad_packets += framer.bad_packets;
            }
            Inbound::TcpData { id, bytes } => {
                let Some(k) = self.tcp_clients.iter().position(|c| c.id == id) else {
                    return;
                };
                self.tcp_clients[k].framer.push(&bytes);
                // The client is looked up again per packet: handling one may not remove it, but
                // the borrow of `tcp_clients` must end before `on_packet` takes `self`.
                while let Some(k) = self.tcp_clients.iter().position(|c| c.id == id) {
                    let c = &mut self.tcp_clients[k];
                    let before = c.framer.bad_packets;
                    let p = c.framer.next_packet();
                    self.stats.bad_packets += c.framer.bad_packets - before;
                    match p {
                        Some(p) => {
                            if self.admit(&p) {
                                self.on_packet(LinkId::Tcp(id), p, wall_s);
                            }
                        }
                        None => break,
                    }
                }
            }
            Inbound::TcpClosed { id } => {
                self.tcp_clients.retain(|c| c.id != id);
            }
        }
    }

    fn add_tcp_client(
        &mut self,
        stream: TcpStream,
        in_tx: &mpsc::Sender<Inbound>,
        stop_rx: &watch::Receiver<bool>,
        tasks: &mut JoinSet<()>,
    ) {
        let _ = stream.set_nodelay(true);
        let id = self.next_tcp_id;
        self.next_tcp_id += 1;
        let (rd, wr) = stream.into_split();
        let (tx, rx) = mpsc::channel::<Vec<u8>>(TCP_QUEUE);
        tasks.spawn(tcp_reader(id, rd, in_tx.clone(), stop_rx.clone()));
        tasks.spawn(tcp_writer(wr, rx, stop_rx.clone()));
        // Link ids after the UDP links' (wrapping: a stream is (system, component, link id), so
        // a reused id only matters to a verifier that sees two such clients of one sender).
        let link_id = (self.udp.len() as u64).wrapping_add(id) as u8;
        self.tcp_clients.push(TcpClient {
            id,
            tx,
            framer: Framer::new(),
            enc: Encoder::new(),
            signer: self
                .cfg
                .signing_key
                .as_ref()
                .map(|k| Signer::new(k, link_id)),
        });
        // Greet the new client at once (ArduPilot's heartbeat is what clients wait for).
        let hb = self.heartbeat();
        let k = self.tcp_clients.len() - 1;
        self.send_tcp(k, &hb);
    }

    /// With a key: whether the frame's signature is good (a rejected frame is counted by the
    /// verifier, logged now and then, written to the tlog, and never acted on). Without: true.
    fn admit(&mut self, p: &Incoming) -> bool {
        let Some(v) = self.verifier.as_mut() else {
            return true;
        };
        match v.verify(&p.packet, unix_now_us()) {
            Ok(_) => true,
            Err(why) => {
                let c = v.counts();
                let rejected = c.unsigned + c.bad_signature + c.replayed + c.stale + c.malformed;
                if rejected == 1 || rejected.is_multiple_of(REJECT_LOG_EVERY) {
                    tracing::warn!(
                        "ignored a frame from system {} component {} (message {}): {why} ({rejected} rejected so far: {} unsigned, {} bad signature, {} replayed, {} stale, {} malformed)",
                        p.system_id, p.component_id, p.msg_id,
                        c.unsigned, c.bad_signature, c.replayed, c.stale, c.malformed
                    );
                }
                self.tlog_write(&p.packet);
                false
            }
        }
    }

    /// Whether a request is for us ([`addressed_to_us`]); counts the ones that are not.
    fn for_us(&mut self, kind: Addressed, target_system: u8, target_component: u8) -> bool {
        let ok = addressed_to_us(self.cfg.profile, kind, target_system, target_component);
        if !ok {
            self.stats.misaddressed += 1;
            if self.stats.misaddressed == 1
                || self.stats.misaddressed.is_multiple_of(REJECT_LOG_EVERY)
            {
                tracing::info!(
                    "ignored {kind:?} addressed to system {target_system} component {target_component} ({} so far)",
                    self.stats.misaddressed
                );
            }
        }
        ok
    }

    // SET_MODE and REQUEST_DATA_STREAM: superseded, still sent by pymavlink / MAVProxy. Each arm
    // reads "which message", then "is it addressed to us": kept as two steps on purpose.
    #[allow(deprecated, clippy::collapsible_match)]
    fn on_packet(&mut self, link: LinkId, p: Incoming, wall_s: f64) {
        self.stats.packets_received += 1;
        self.tlog_write(&p.packet);
        let Some(msg) = p.message else {
            // CRC-valid but undecodable: a command our dialect cannot name still gets its ACK.
            if let Some(cmd) = codec::raw_command_number(p.msg_id, &p.payload) {
                self.stats.commands += 1;
                self.reply_raw_ack(link, cmd, MavResult::MAV_RESULT_UNSUPPORTED);
            }
            return;
        };
        let clock = self.clock(wall_s);
        match msg {
            MavMessage::COMMAND_LONG(c) => {
                if self.for_us(
                    Addressed::Command(c.command),
                    c.target_system,
                    c.target_component,
                ) {
                    let r = commands::decode_long(&c);
                    self.on_command(link, c.command, r, wall_s);
                }
            }
            MavMessage::COMMAND_INT(c) => {
                if self.for_us(
                    Addressed::Command(c.command),
                    c.target_system,
                    c.target_component,
                ) {
                    let r = commands::decode_int(&c);
                    self.on_command(link, c.command, r, wall_s);
                }
            }
            MavMessage::SET_POSITION_TARGET_LOCAL_NED(s) => {
                if self.for_us(Addressed::Setpoint, s.target_system, s.target_component) {
                    let view = view_of(self.vehicle.as_ref());
                    let _ = self.logic.setpoint(&s, clock, &view);
                }
            }
            MavMessage::SET_MODE(s) => {
                if self.for_us(Addressed::SetMode, s.target_system, 0) {
                    let view = view_of(self.vehicle.as_ref());
                    let r = self.logic.command(
                        FlightCommand::SetModePacked {
                            custom_mode: s.custom_mode,
                        },
                        clock,
                        &view,
                    );
                    if self.cfg.profile == Profile::ArduPilot {
                        self.reply(link, &ack(mav::MavCmd::MAV_CMD_DO_SET_MODE, r));
                    }
                    self.after_mode_change();
                }
            }
            MavMessage::PARAM_REQUEST_LIST(r) => {
                if self.for_us(Addressed::Request, r.target_system, r.target_component) {
                    for i in 0..self.logic.params.len() {
                        let m = self.param_value(i);
                        self.reply(link, &m);
                    }
                }
            }
            MavMessage::PARAM_REQUEST_READ(r) => {
                if self.for_us(Addressed::Request, r.target_system, r.target_component) {
                    let idx = if r.param_index >= 0 {
                        Some(r.param_index as usize).filter(|i| *i < self.logic.params.len())
                    } else {
                        self.logic.params.index_of(&param_name(&r.param_id))
                    };
                    if let Some(i) = idx {
                        let m = self.param_value(i);
                        self.reply(link, &m);
                    }
                }
            }
            MavMessage::PARAM_SET(s) => {
                if self.for_us(Addressed::Request, s.target_system, s.target_component) {
                    let name = param_name(&s.param_id);
                    if let Some(v) = self.logic.params.decode(&name, s.param_value) {
                        let res = self.logic.params.set(&name, v);
                        if let Err(e) = &res {
                            let t = codec::statustext(
                                mav::MavSeverity::MAV_SEVERITY_WARNING,
                                &e.to_string(),
                            );
                            self.reply(link, &t);
                        }
                        // PARAM_VALUE with the value now in force (the old one on failure).
                        if let Some(i) = self.logic.params.index_of(&name) {
                            let m = self.param_value(i);
                            self.reply(link, &m);
                        }
                    }
                }
            }
            MavMessage::TIMESYNC(t) => {
                if t.tc1 == 0 {
                    let now_ns = (self.vehicle.time_s() * 1e9) as i64;
                    let m = MavMessage::TIMESYNC(mav::TIMESYNC_DATA {
                        tc1: now_ns,
                        ts1: t.ts1,
                        target_system: p.system_id,
                        target_component: p.component_id,
                    });
                    self.reply(link, &m);
                }
            }
            MavMessage::REQUEST_DATA_STREAM(r) => {
                if self.for_us(Addressed::Request, r.target_system, r.target_component) {
                    self.request_data_stream(
                        r.req_stream_id as u8,
                        r.req_message_rate,
                        r.start_stop,
                    );
                }
            }
            _ => {}
        }
    }

    /// ArduPilot's legacy stream groups (MAVProxy and older GCSs use them).
    fn request_data_stream(&mut self, group: u8, rate_hz: u16, start: u8) {
        use Stream::*;
        let members: &[Stream] = match group {
            0 => &[
                SysStatus,
                ExtendedSysState,
                GpsRawInt,
                LocalPositionNed,
                GlobalPositionInt,
                Attitude,
                Altitude,
                EkfStatusReport,
                DistanceSensor,
                ObstacleDistance,
            ],
            1 | 2 => &[SysStatus, ExtendedSysState, GpsRawInt],
            6 => &[LocalPositionNed, GlobalPositionInt],
            10 => &[Attitude],
            11 => &[Altitude],
            12 => &[EkfStatusReport, DistanceSensor],
            _ => &[],
        };
        let now = self.vehicle.time_s();
        let us = if start == 0 || rate_hz == 0 {
            -1.0
        } else {
            1e6 / rate_hz as f32
        };
        for s in members {
            if self.streams.available(*s) {
                let _ = self.streams.set_interval(s.msg_id(), us, now);
            }
        }
    }

    fn after_mode_change(&mut self) {
        // A heartbeat right away so clients (MAVSDK waits 3 s) see the new mode at once.
        let hb = self.heartbeat();
        self.broadcast(&hb);
    }

    fn on_command(&mut self, link: LinkId, cmd: mav::MavCmd, r: Request, wall_s: f64) {
        self.stats.commands += 1;
        let clock = self.clock(wall_s);
        let view = view_of(self.vehicle.as_ref());
        let mut follow_up: Vec<MavMessage> = Vec::new();
        let result = match r {
            Request::Flight(fc) => {
                let res = self.logic.command(fc, clock, &view);
                if res == MavResult::MAV_RESULT_ACCEPTED {
                    if fc == FlightCommand::Reboot {
                        let s = self.spawn;
                        self.vehicle
                            .reset_landed(s.north_m, s.east_m, s.yaw_deg.to_radians());
                        let v = view_of(self.vehicle.as_ref());
                        self.logic.reboot(self.clock(wall_s), &v);
                        follow_up.push(codec::statustext(
                            mav::MavSeverity::MAV_SEVERITY_INFO,
                            "Rebooted: vehicle reset to the spawn pose",
                        ));
                    }
                    follow_up.push(self.heartbeat());
                }
                res
            }
            Request::SetMessageInterval {
                msg_id,
                interval_us,
            } => match self.streams.set_interval(msg_id, interval_us, clock.sim_s) {
                Ok(_) => MavResult::MAV_RESULT_ACCEPTED,
                Err(_) => MavResult::MAV_RESULT_DENIED,
            },
            Request::RequestMessage { msg_id } => match self.one_shot(msg_id, wall_s) {
                Some(ms) => {
                    follow_up.extend(ms);
                    MavResult::MAV_RESULT_ACCEPTED
                }
                None => MavResult::MAV_RESULT_DENIED,
            },
            Request::Unsupported => MavResult::MAV_RESULT_UNSUPPORTED,
        };
        self.reply(link, &ack(cmd, result));
        for m in follow_up {
            if matches!(m, MavMessage::HEARTBEAT(_) | MavMessage::STATUSTEXT(_)) {
                self.broadcast(&m);
            } else {
                self.reply(link, &m);
            }
        }
    }

    /// The messages a REQUEST_MESSAGE for `msg_id` sends, `None` if we cannot send it.
    fn one_shot(&mut self, msg_id: u32, wall_s: f64) -> Option<Vec<MavMessage>> {
        match msg_id {
            148 => Some(vec![self.autopilot_version()]),
            242 => Some(vec![self.home_position()]),
            0 => Some(vec![self.heartbeat()]),
            id => {
                let s = Stream::from_msg_id(id)?;
                if !self.streams.available(s) {
                    return None;
                }
                Some(self.build(s, wall_s))
            }
        }
    }

    fn param_value(&self, i: usize) -> MavMessage {
        let ps = &self.logic.params;
        let p = ps
            .by_index(i)
            .expect("callers pass an index below params.len()");
        let mut id = [0u8; 16];
        id[..p.name.len()].copy_from_slice(p.name.as_bytes());
        MavMessage::PARAM_VALUE(mav::PARAM_VALUE_DATA {
            param_value: ps.encode(p),
            param_count: ps.len() as u16,
            param_index: i as u16,
            param_id: id.into(),
            param_type: p.kind.mav_type(),
        })
    }

    fn heartbeat(&self) -> MavMessage {
        let (custom_mode, base_mode, system_status) = self.logic.heartbeat();
        MavMessage::HEARTBEAT(mav::HEARTBEAT_DATA {
            custom_mode,
            mavtype: mav::MavType::MAV_TYPE_QUADROTOR,
            autopilot: match self.cfg.profile {
                Profile::Px4 => mav::MavAutopilot::MAV_AUTOPILOT_PX4,
                Profile::ArduPilot => mav::MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
            },
            base_mode,
            system_status,
            mavlink_version: 3,
        })
    }

    fn autopilot_version(&self) -> MavMessage {
        use mav::MavProtocolCapability as C;
        let mut caps = C::MAV_PROTOCOL_CAPABILITY_MAVLINK2
            | C::MAV_PROTOCOL_CAPABILITY_COMMAND_INT
            | C::MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED;
        let version = match self.cfg.profile {
            Profile::Px4 => {
                caps |= C::MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE;
                // v1.15.0 release (major << 24 | minor << 16 | patch << 8 | 255 = release)
                0x010F_00FF
            }
            Profile::ArduPilot => {
                caps |= C::MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST;
                0x0405_00FF
            }
        };
        MavMessage::AUTOPILOT_VERSION(mav::AUTOPILOT_VERSION_DATA {
            capabilities: caps,
            uid: 0x5157_4F49_4400_0000 + self.cfg.instance as u64,
            flight_sw_version: version,
            ..Default::default()
        })
    }

    fn home_position(&self) -> MavMessage {
        let h = self.logic.home_ned_m();
        let (lat, lon, alt) = self.cfg.home.offset(&h);
        MavMessage::HOME_POSITION(mav::HOME_POSITION_DATA {
            latitude: codec::deg_e7(lat),
            longitude: codec::deg_e7(lon),
            altitude: (alt * 1000.0).round() as i32,
            x: h.x as f32,
            y: h.y as f32,
            z: h.z as f32,
            q: [1.0, 0.0, 0.0, 0.0],
            approach_x: f32::NAN,
            approach_y: f32::NAN,
            approach_z: f32::NAN,
            time_usec: (self.vehicle.time_s() * 1e6) as u64,
        })
    }

    /// The message(s) of one stream now.
    fn build(&mut self, s: Stream, wall_s: f64) -> Vec<MavMessage> {
        let clock = self.clock(wall_s);
        let t_ms = self.time_boot_ms();
        let t_us = (self.vehicle.time_s() * 1e6) as u64;
        let est = self.vehicle.estimate();
        let view = view_of(self.vehicle.as_ref());
        let (roll, pitch, yaw) = est.att.euler_angles();
        let (lat, lon, alt_amsl) = self.cfg.home.offset(&est.pos_ned_m);
        let home = self.logic.home_ned_m();
        let rel_alt_m = home.z - est.pos_ned_m.z;
        let v = est.vel_ned_mps;
        match s {
            Stream::Heartbeat => vec![self.heartbeat()],
            Stream::SysStatus => {
                use mav::MavSysStatusSensor as S;
                let ready = self.logic.ekf_ready(clock);
                let base = S::MAV_SYS_STATUS_SENSOR_3D_GYRO
                    | S::MAV_SYS_STATUS_SENSOR_3D_ACCEL
                    | S::MAV_SYS_STATUS_SENSOR_3D_MAG
                    | S::MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
                    | S::MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
                    | S::MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
                    | S::MAV_SYS_STATUS_SENSOR_YAW_POSITION
                    | S::MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
                    | S::MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
                    | S::MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
                    | S::MAV_SYS_STATUS_AHRS
                    | S::MAV_SYS_STATUS_SENSOR_PROXIMITY;
                let present = base | S::MAV_SYS_STATUS_SENSOR_GPS | S::MAV_SYS_STATUS_PREARM_CHECK;
                let mut health = base;
                if ready {
                    health |= S::MAV_SYS_STATUS_SENSOR_GPS;
                }
                if self.logic.armable(clock) || (self.logic.armed() && !self.logic.crashed()) {
                    health |= S::MAV_SYS_STATUS_PREARM_CHECK;
                }
                vec![MavMessage::SYS_STATUS(mav::SYS_STATUS_DATA {
                    onboard_control_sensors_present: present,
                    onboard_control_sensors_enabled: present,
                    onboard_control_sensors_health: health,
                    load: 100,
                    voltage_battery: 16_200,
                    current_battery: -1,
                    battery_remaining: 100,
                    ..Default::default()
                })]
            }
            Stream::ExtendedSysState => vec![MavMessage::EXTENDED_SYS_STATE(
                mav::EXTENDED_SYS_STATE_DATA {
                    vtol_state: mav::MavVtolState::MAV_VTOL_STATE_UNDEFINED,
                    landed_state: self.logic.landed_state(&view),
                },
            )],
            Stream::LocalPositionNed => vec![MavMessage::LOCAL_POSITION_NED(
                mav::LOCAL_POSITION_NED_DATA {
                    time_boot_ms: t_ms,
                    x: est.pos_ned_m.x as f32,
                    y: est.pos_ned_m.y as f32,
                    z: est.pos_ned_m.z as f32,
                    vx: v.x as f32,
                    vy: v.y as f32,
                    vz: v.z as f32,
                },
            )],
            Stream::Attitude => vec![MavMessage::ATTITUDE(mav::ATTITUDE_DATA {
                time_boot_ms: t_ms,
                roll: roll as f32,
                pitch: pitch as f32,
                yaw: yaw as f32,
                rollspeed: est.rate_frd_radps.x as f32,
                pitchspeed: est.rate_frd_radps.y as f32,
                yawspeed: est.rate_frd_radps.z as f32,
            })],
            Stream::AttitudeQuaternion => {
                let q = est.att.quaternion();
                vec![MavMessage::ATTITUDE_QUATERNION(
                    mav::ATTITUDE_QUATERNION_DATA {
                        time_boot_ms: t_ms,
                        q1: q.w as f32,
                        q2: q.i as f32,
                        q3: q.j as f32,
                        q4: q.k as f32,
                        rollspeed: est.rate_frd_radps.x as f32,
                        pitchspeed: est.rate_frd_radps.y as f32,
                        yawspeed: est.rate_frd_radps.z as f32,
                        repr_offset_q: [0.0; 4],
                    },
                )]
            }
            Stream::GlobalPositionInt => {
                let hdg = (yaw.to_degrees().rem_euclid(360.0) * 100.0).round() as u16 % 36000;
                vec![MavMessage::GLOBAL_POSITION_INT(
                    mav::GLOBAL_POSITION_INT_DATA {
                        time_boot_ms: t_ms,
                        lat: codec::deg_e7(lat),
                        lon: codec::deg_e7(lon),
                        alt: (alt_amsl * 1000.0).round() as i32,
                        relative_alt: (rel_alt_m * 1000.0).round() as i32,
                        vx: (v.x * 100.0).round() as i16,
                        vy: (v.y * 100.0).round() as i16,
                        vz: (v.z * 100.0).round() as i16,
                        hdg,
                    },
                )]
            }
            Stream::GpsRawInt => {
                let ground_speed = (v.x * v.x + v.y * v.y).sqrt();
                let cog = if ground_speed > 0.1 {
                    (v.y.atan2(v.x).to_degrees().rem_euclid(360.0) * 100.0) as u16
                } else {
                    u16::MAX
                };
                let ready = self.logic.ekf_ready(clock);
                vec![MavMessage::GPS_RAW_INT(mav::GPS_RAW_INT_DATA {
                    time_usec: t_us,
                    lat: codec::deg_e7(lat),
                    lon: codec::deg_e7(lon),
                    alt: (alt_amsl * 1000.0).round() as i32,
                    eph: 90,
                    epv: 120,
                    vel: (ground_speed * 100.0) as u16,
                    cog,
                    fix_type: if ready {
                        mav::GpsFixType::GPS_FIX_TYPE_3D_FIX
                    } else {
                        mav::GpsFixType::GPS_FIX_TYPE_NO_FIX
                    },
                    satellites_visible: if ready { 12 } else { 3 },
                    alt_ellipsoid: (alt_amsl * 1000.0).round() as i32,
                    h_acc: 500,
                    v_acc: 800,
                    vel_acc: 200,
                    hdg_acc: 0,
                    yaw: 0,
                })]
            }
            Stream::Altitude => vec![MavMessage::ALTITUDE(mav::ALTITUDE_DATA {
                time_usec: t_us,
                altitude_monotonic: alt_amsl as f32,
                altitude_amsl: alt_amsl as f32,
                altitude_local: -est.pos_ned_m.z as f32,
                altitude_relative: rel_alt_m as f32,
                altitude_terrain: f32::NAN,
                // Flat floor at z = 0.
                bottom_clearance: -est.pos_ned_m.z as f32,
            })],
            Stream::HomePosition => vec![self.home_position()],
            Stream::ObstacleDistance => {
                self.stats.scans += 1;
                let scan = self.vehicle.scan();
                vec![MavMessage::OBSTACLE_DISTANCE(codec::obstacle_distance(
                    scan, t_us,
                ))]
            }
            Stream::DistanceSensor => {
                self.stats.scans += 1;
                let scan = self.vehicle.scan();
                codec::distance_sensors(scan, t_ms)
                    .into_iter()
                    .map(MavMessage::DISTANCE_SENSOR)
                    .collect()
            }
            Stream::EkfStatusReport => {
                use mav::EkfStatusFlags as F;
                let mut flags = F::EKF_ATTITUDE
                    | F::EKF_VELOCITY_HORIZ
                    | F::EKF_VELOCITY_VERT
                    | F::EKF_POS_HORIZ_REL
                    | F::EKF_POS_VERT_ABS
                    | F::EKF_PRED_POS_HORIZ_REL;
                if self.logic.ekf_ready(clock) {
                    flags |= F::EKF_POS_HORIZ_ABS | F::EKF_PRED_POS_HORIZ_ABS;
                } else {
                    flags |= F::EKF_CONST_POS_MODE;
                }
                vec![MavMessage::EKF_STATUS_REPORT(mav::EKF_STATUS_REPORT_DATA {
                    velocity_variance: 0.05,
                    pos_horiz_variance: 0.05,
                    pos_vert_variance: 0.05,
                    compass_variance: 0.05,
                    terrain_alt_variance: 0.0,
                    flags,
                    airspeed_variance: 0.0,
                })]
            }
            Stream::PositionTargetLocalNed => {
                let sp = self.target;
                let f = |v: Option<Vec3>, i: usize| v.map_or(f32::NAN, |v| v[i] as f32);
                vec![MavMessage::POSITION_TARGET_LOCAL_NED(
                    mav::POSITION_TARGET_LOCAL_NED_DATA {
                        time_boot_ms: t_ms,
                        x: f(sp.pos_ned_m, 0),
                        y: f(sp.pos_ned_m, 1),
                        z: f(sp.pos_ned_m, 2),
                        vx: f(sp.vel_ned_mps, 0),
                        vy: f(sp.vel_ned_mps, 1),
                        vz: f(sp.vel_ned_mps, 2),
                        afx: f(sp.acc_ned_mps2, 0),
                        afy: f(sp.acc_ned_mps2, 1),
                        afz: f(sp.acc_ned_mps2, 2),
                        yaw: sp.yaw_rad.map_or(f32::NAN, |y| y as f32),
                        yaw_rate: sp.yaw_rate_radps.map_or(f32::NAN, |y| y as f32),
                        type_mask: super::offboard::type_mask_for(&sp),
                        coordinate_frame: mav::MavFrame::MAV_FRAME_LOCAL_NED,
                    },
                )]
            }
        }
    }
}

/// Signs the unsigned frame in `buf` in place when the link has a signer (`msg_id` gives the
/// CRC's extra byte). False when it cannot be signed (then it must not be sent: a signed link
/// never sends unsigned frames); frames from our own encoder always can.
fn sign_in_place(signer: Option<&mut Signer>, buf: &mut Vec<u8>, msg_id: u32) -> bool {
    let Some(s) = signer else {
        return true;
    };
    match s.sign_frame(buf, MavMessage::extra_crc(msg_id), unix_now_us()) {
        Ok(signed) => {
            *buf = signed;
            true
        }
        Err(e) => {
            tracing::warn!("cannot sign outgoing message {msg_id}: {e}; not sent");
            false
        }
    }
}

fn ack(command: mav::MavCmd, result: MavResult) -> MavMessage {
    MavMessage::COMMAND_ACK(mav::COMMAND_ACK_DATA {
        command,
        result,
        ..Default::default()
    })
}

fn param_name(id: &mavlink::types::CharArray<16>) -> String {
    let bytes: &[u8] = &id[..];
    let end = bytes.iter().position(|b| *b == 0).unwrap_or(bytes.len());
    String::from_utf8_lossy(&bytes[..end]).into_owned()
}

fn view_of(v: &dyn Vehicle) -> VehicleView {
    let e = v.estimate();
    VehicleView {
        pos_ned_m: e.pos_ned_m,
        vel_ned_mps: e.vel_ned_mps,
        yaw_rad: yaw_of(&e.att),
        on_ground: v.on_ground(),
        crashed: v.crashed(),
    }
}

fn stream_table(cfg: &ServerConfig) -> StreamTable {
    let mut rates: Vec<(Stream, f64)> = cfg
        .stream_rates_hz
        .iter()
        .filter_map(|(k, hz)| Stream::from_name(k).map(|s| (s, *hz)))
        .collect();
    if !rates.iter().any(|(s, _)| *s == Stream::Heartbeat) {
        rates.push((Stream::Heartbeat, 1.0));
    }
    let mut unavailable = Vec::new();
    if !cfg.behaviour.obstacle_distance {
        unavailable.push(Stream::ObstacleDistance);
    }
    if !cfg.behaviour.distance_sensor {
        unavailable.push(Stream::DistanceSensor);
    }
    if cfg.profile == Profile::Px4 {
        // PX4 has no EKF_STATUS_REPORT (it is ArduPilot's).
        unavailable.push(Stream::EkfStatusReport);
    }
    StreamTable::new(&rates, &unavailable)
}

/// The free spot nearest the centre of the world's spawn region (0.5 m grid search, clearance
/// of two body radii), else the centre itself (then `bind` reports it blocked).
fn default_spawn(world: &World, body_radius_m: f64) -> Spawn {
    let r = world.spawn;
    let (cn, ce) = (
        (r.north_min_m + r.north_max_m) / 2.0,
        (r.east_min_m + r.east_max_m) / 2.0,
    );
    let free = |n: f64, e: f64| {
        world.distance_to_obstacles(&Vec3::new(n, e, -body_radius_m)) > 4.0 * body_radius_m
    };
    let mut best: Option<(f64, f64, f64)> = None;
    let step = 0.5;
    let (nn, ne) = (
        ((r.north_max_m - r.north_min_m) / step) as i64,
        ((r.east_max_m - r.east_min_m) / step) as i64,
    );
    for i in 0..=nn.min(400) {
        for j in 0..=ne.min(400) {
            let (n, e) = (
                r.north_min_m + i as f64 * step,
                r.east_min_m + j as f64 * step,
            );
            if free(n, e) {
                let d = (n - cn).powi(2) + (e - ce).powi(2);
                if best.is_none_or(|b| d < b.2) {
                    best = Some((n, e, d));
                }
            }
        }
    }
    let (north_m, east_m) = best.map_or((cn, ce), |b| (b.0, b.1));
    Spawn {
        north_m,
        east_m,
        yaw_deg: 0.0,
    }
}

async fn accept(l: &Option<TcpListener>) -> std::io::Result<(TcpStream, SocketAddr)> {
    match l {
        Some(l) => l.accept().await,
        None => std::future::pending().await,
    }
}

async fn udp_reader(
    link: usize,
    socket: Arc<UdpSocket>,
    tx: mpsc::Sender<Inbound>,
    mut stop: watch::Receiver<bool>,
) {
    let mut buf = vec![0u8; 65_536];
    loop {
        tokio::select! {
            _ = stop.changed() => break,
            r = socket.recv_from(&mut buf) => match r {
                Ok((n, from)) => {
                    let bytes = buf[..n].to_vec();
                    if tx.send(Inbound::Udp { link, from, bytes }).await.is_err() {
                        break;
                    }
                }
                // ICMP port-unreachable / reset from a peer that went away: keep serving.
                Err(e) if matches!(
                    e.kind(),
                    std::io::ErrorKind::ConnectionRefused
                        | std::io::ErrorKind::ConnectionReset
                        | std::io::ErrorKind::Interrupted
                        | std::io::ErrorKind::WouldBlock
                ) => continue,
                // Anything else will not go away: stop reading this link rather than spin.
                Err(e) => {
                    tracing::warn!("link {link}: receive failed ({e}); no longer reading it");
                    break;
                }
            }
        }
    }
}

async fn tcp_reader(
    id: u64,
    mut rd: tokio::net::tcp::OwnedReadHalf,
    tx: mpsc::Sender<Inbound>,
    mut stop: watch::Receiver<bool>,
) {
    let mut buf = vec![0u8; 8192];
    loop {
        tokio::select! {
            _ = stop.changed() => break,
            r = rd.read(&mut buf) => match r {
                Ok(0) | Err(_) => {
                    let _ = tx.send(Inbound::TcpClosed { id }).await;
                    break;
                }
                Ok(n) => {
                    if tx.send(Inbound::TcpData { id, bytes: buf[..n].to_vec() }).await.is_err() {
                        break;
                    }
                }
            }
        }
    }
}

async fn tcp_writer(
    mut wr: tokio::net::tcp::OwnedWriteHalf,
    mut rx: mpsc::Receiver<Vec<u8>>,
    mut stop: watch::Receiver<bool>,
) {
    loop {
        tokio::select! {
            _ = stop.changed() => break,
            m = rx.recv() => match m {
                Some(bytes) => {
                    if wr.write_all(&bytes).await.is_err() {
                        break;
                    }
                }
                None => break,
            }
        }
    }
    let _ = wr.shutdown().await;
}

#[cfg(test)]
mod tests {
    use super::*;
    use mav::MavCmd;

    #[test]
    #[allow(deprecated)]
    fn px4_obeys_only_its_own_system_and_ardupilot_also_broadcasts() {
        let arm = Addressed::Command(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM);
        let caps = Addressed::Command(MavCmd::MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES);
        for p in [Profile::Px4, Profile::ArduPilot] {
            // GIVEN either profile: our system and component (or all components) are obeyed
            assert!(addressed_to_us(p, arm, 1, 1));
            assert!(addressed_to_us(p, arm, 1, 0));
            assert!(addressed_to_us(p, Addressed::Setpoint, 1, 0));
            assert!(addressed_to_us(p, Addressed::SetMode, 1, 0));
            // AND another system or another component never is
            for kind in [arm, Addressed::Setpoint, Addressed::Request] {
                assert!(!addressed_to_us(p, kind, 2, 1), "{p} {kind:?}");
                assert!(!addressed_to_us(p, kind, 1, 2), "{p} {kind:?}");
            }
            assert!(!addressed_to_us(p, Addressed::SetMode, 7, 0));
            // AND broadcast capability requests and parameter requests are answered
            assert!(addressed_to_us(p, caps, 0, 0));
            assert!(addressed_to_us(p, Addressed::Request, 0, 0));
        }
        // THEN broadcast commands, modes and setpoints: PX4 ignores them, ArduPilot obeys
        for kind in [arm, Addressed::Setpoint, Addressed::SetMode] {
            assert!(!addressed_to_us(Profile::Px4, kind, 0, 0), "{kind:?}");
            assert!(addressed_to_us(Profile::ArduPilot, kind, 0, 0), "{kind:?}");
        }
    }
}
