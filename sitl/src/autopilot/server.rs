//! The server: tokio I/O around the pure logic. One loop owns the vehicle, the flight logic and
//! the stream table; it `select!`s on the shutdown future, a fixed wall-clock tick (each tick
//! runs `speedup x tick` of physics) and inbound packets. The sockets, readers and the tlog are
//! the transport's (`transport`), what a packet means is `dispatch`'s, and every message sent is
//! built by the pure `telemetry` from a snapshot taken here.
//!
//! Who may command (docs/RELIABILITY.md, "Who may command"): with a signing key every frame sent
//! is signed (one [`Signer`] per link, its own link id) and every frame received goes through
//! one [`Verifier`] before anything acts on it; rejected frames are counted by reason and
//! logged (rate-limited, never the key). Commands, SET_MODE and setpoints are obeyed only when
//! addressed to us ([`addressed_to_us`]); the rest is ignored and counted.

use std::future::Future;
use std::sync::Arc;

use tokio::sync::{mpsc, watch};
use tokio::task::JoinSet;
use tokio::time::{Instant, MissedTickBehavior};

use super::codec;
use super::config::{ServerConfig, Spawn};
use super::error::AutopilotError;
use super::flight::{Clock, FlightLogic, FlightSettings, VehicleView};
use super::mission_exec::MissionRun;
use super::mission_protocol::MissionProtocol;
use super::streams::{Stream, StreamTable};
use super::telemetry::{self, Snapshot};
use super::transport::{accept, Inbound, LinkId, Links};
use super::vehicle::{SimVehicle, Vehicle};
use crate::contract::geometry::{yaw_of, Vec3};
use crate::contract::mav::MavMessage;
use crate::contract::signing::{Verifier, VerifyCounts};
use crate::contract::Profile;
use crate::sim::{Sim, SimConfig};
use crate::state::Setpoint;
use crate::world::World;

pub use super::transport::{Endpoints, LinkEndpoint};

/// The flight logic runs at this simulated rate (the sim's own cascade runs inside `step`).
const CONTROL_DT_S: f64 = 0.01;
/// ArduPilot asks its peers for a TIMESYNC this often, simulated seconds (`GCS_Common.cpp`).
const TIMESYNC_REQUEST_S: f64 = 10.0;
/// PX4 streams TIMESYNC requests at 10 Hz on its onboard (offboard) link
/// (`configure_stream_local("TIMESYNC", 10.0f)`, MAVLINK_MODE_ONBOARD, `mavlink_main.cpp`).
const PX4_TIMESYNC_REQUEST_S: f64 = 0.1;
/// At most this much wall time of backlog is caught up; beyond, the sim runs slower than asked
/// (reported in [`RunStats::achieved_speedup`]) instead of spiralling.
const MAX_BACKLOG_WALL_S: f64 = 0.1;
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

/// A bound server, ready to [`Server::run`]. Its fields are the autopilot's own (`dispatch`
/// acts on them too).
pub struct Server {
    pub(super) cfg: ServerConfig,
    pub(super) vehicle: Box<dyn Vehicle>,
    pub(super) logic: FlightLogic,
    pub(super) streams: StreamTable,
    pub(super) links: Links,
    endpoints: Endpoints,
    pub(super) spawn: Spawn,
    pub(super) stats: RunStats,
    due: Vec<Stream>,
    last_home: Vec3,
    boot_wall: Option<Instant>,
    last_heartbeat_wall_s: f64,
    /// What the controller tracks now (POSITION_TARGET_LOCAL_NED reports it).
    target: Setpoint,
    /// Checks every received frame (with a key).
    pub(super) verifier: Option<Verifier>,
    /// The stored missions and the transfer in progress (`mission_link`).
    pub(super) mission: MissionProtocol,
    /// The link of the mission transfer in progress (re-requests go there).
    pub(super) mission_link: Option<LinkId>,
    /// The mission being flown in AUTO (`mission_link`).
    pub(super) mission_run: Option<MissionRun>,
    /// The revision of the stored mission whose run finished (MISSION_CURRENT: COMPLETE).
    pub(super) mission_done: Option<u64>,
    /// The id of the last chunked STATUSTEXT (1.., wrapping past 0).
    text_id: u16,
    /// When the next TIMESYNC request is due (simulated seconds).
    next_timesync_s: f64,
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
        let (links, link_endpoints) = Links::bind(&cfg).await?;
        let params = cfg.param_table();
        let settings = FlightSettings {
            home_alt_m: cfg.home.alt_m,
            px4_ekf_ready_s: cfg.behaviour.ekf_ready_s,
        };
        let view = view_of(vehicle.as_ref());
        let logic = FlightLogic::new(params, settings, vehicle.time_s(), &view);
        let streams = stream_table(&cfg);
        let mut mission = MissionProtocol::new(cfg.profile);
        mission.set_home(&cfg.home, logic.home_ned_m());
        Ok(Server {
            mission,
            mission_link: None,
            mission_run: None,
            mission_done: None,
            text_id: 0,
            next_timesync_s: timesync_period_s(cfg.profile),
            last_home: logic.home_ned_m(),
            vehicle,
            logic,
            streams,
            links,
            endpoints: Endpoints {
                links: link_endpoints,
            },
            spawn,
            stats: RunStats::default(),
            due: Vec::with_capacity(Stream::ALL.len()),
            boot_wall: None,
            last_heartbeat_wall_s: f64::NEG_INFINITY,
            target: Setpoint::default(),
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
        let tcp = self.links.start_readers(&in_tx, &stop_rx, &mut tasks);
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
                    self.mission_tick(wall_s);
                    if let Err(e) = self.flush_notices(wall_s) {
                        break Err(e);
                    }
                }
                Some(inb) = in_rx.recv() => {
                    let wall_s = start.elapsed().as_secs_f64();
                    self.on_inbound(inb, wall_s);
                    if let Err(e) = self.flush_notices(wall_s) {
                        break Err(e);
                    }
                }
                acc = accept(&tcp) => {
                    if let Ok((stream, _addr)) = acc {
                        let hb = self.heartbeat();
                        self.links
                            .add_tcp_client(stream, &in_tx, &stop_rx, &mut tasks, &hb);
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
        self.stats.packets_sent = self.links.packets_sent;
        self.stats.send_drops = self.links.send_drops;
        if let Some(records) = self.links.flush_tlog()? {
            self.stats.tlog_records = records;
        }
        result.map(|_| self.stats)
    }

    pub(super) fn clock(&self, wall_s: f64) -> Clock {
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
        let now_s = self.vehicle.time_s();
        if now_s >= self.next_timesync_s {
            self.next_timesync_s = now_s + timesync_period_s(self.cfg.profile);
            self.broadcast(&telemetry::timesync_request(now_s));
        }
        // A heartbeat at least once per wall second too (a slow or paused sim stays visible).
        if wall_s - self.last_heartbeat_wall_s >= 1.0 {
            self.send_heartbeat(wall_s);
        }
        owed_sim_s.max(0.0)
    }

    fn control(&mut self, wall_s: f64) {
        self.mission_control(wall_s);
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
            self.mission_home_moved();
            let m = self.home_position();
            self.broadcast(&m);
        }
    }

    fn flush_notices(&mut self, _wall_s: f64) -> Result<(), AutopilotError> {
        for n in self.logic.take_notices() {
            tracing::info!("{}", n.text);
            // A text longer than one STATUSTEXT goes out in chunks sharing a nonzero id.
            if n.text.len() > 50 {
                self.text_id = self.text_id.wrapping_add(1).max(1);
            }
            for m in codec::statustext_chunks(n.severity, &n.text, self.text_id) {
                self.broadcast(&m);
            }
        }
        Ok(())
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

    pub(super) fn after_mode_change(&mut self) {
        // A heartbeat right away so clients (MAVSDK waits 3 s) see the new mode at once.
        let hb = self.heartbeat();
        self.broadcast(&hb);
    }

    pub(super) fn heartbeat(&self) -> MavMessage {
        telemetry::heartbeat(self.cfg.profile, self.logic.heartbeat())
    }

    pub(super) fn autopilot_version(&self) -> MavMessage {
        telemetry::autopilot_version(self.cfg.profile, self.cfg.instance)
    }

    pub(super) fn home_position(&self) -> MavMessage {
        telemetry::home_position(
            &self.cfg.home,
            &self.logic.home_ned_m(),
            self.vehicle.time_s(),
        )
    }

    /// What the telemetry reports now.
    fn snapshot(&self, wall_s: f64) -> Snapshot {
        let clock = self.clock(wall_s);
        let view = view_of(self.vehicle.as_ref());
        Snapshot {
            profile: self.cfg.profile,
            home_geo: self.cfg.home,
            time_s: self.vehicle.time_s(),
            estimate: self.vehicle.estimate(),
            home_ned_m: self.logic.home_ned_m(),
            heartbeat: self.logic.heartbeat(),
            ekf_ready: self.logic.ekf_ready(clock),
            prearm_ok: self.logic.armable(clock) || (self.logic.armed() && !self.logic.crashed()),
            landed_state: self.logic.landed_state(&view),
            target: self.target,
            mission: self.mission_status(),
            unix_time_us: crate::contract::signing::unix_now_us(),
            armed: self.logic.armed(),
        }
    }

    /// The message(s) of one stream now (a scan is cast, and counted, only for a scan stream).
    pub(super) fn build(&mut self, s: Stream, wall_s: f64) -> Vec<MavMessage> {
        let snap = self.snapshot(wall_s);
        let (stats, vehicle) = (&mut self.stats, &mut self.vehicle);
        telemetry::stream(s, &snap, move || {
            stats.scans += 1;
            vehicle.scan()
        })
    }

    /// Sends `msg` on every link that has a peer (and logs it once).
    pub(super) fn broadcast(&mut self, msg: &MavMessage) {
        let t = self.vehicle.time_s();
        self.links.broadcast(msg, t);
    }

    /// Sends `msg` only on the link a request came from (and logs it).
    pub(super) fn reply(&mut self, link: LinkId, msg: &MavMessage) {
        let t = self.vehicle.time_s();
        self.links.reply(link, msg, t);
    }
}

/// How often the autopilot asks its peers for a TIMESYNC, simulated seconds.
fn timesync_period_s(profile: Profile) -> f64 {
    match profile {
        Profile::ArduPilot => TIMESYNC_REQUEST_S,
        Profile::Px4 => PX4_TIMESYNC_REQUEST_S,
    }
}

pub(super) fn view_of(v: &dyn Vehicle) -> VehicleView {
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
    match cfg.profile {
        // PX4 has no EKF_STATUS_REPORT (it is ArduPilot's).
        Profile::Px4 => unavailable.push(Stream::EkfStatusReport),
        // ArduCopter has no ALTITUDE stream (SET_MESSAGE_INTERVAL DENIED, fidelity probe).
        Profile::ArduPilot => unavailable.push(Stream::Altitude),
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
