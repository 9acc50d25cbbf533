//! Every safety rule of `docs/FLYING.md`, provoked against the REAL built-in SITL (PX4 profile,
//! 4x speed, in-process on free loopback ports) instead of the scripted peer of `fly.rs`.
//!
//! The SITL gets two UDP links: `offboard` for the companion and `gcs` for a second MAVLink
//! client (a ground station or the pilot). The SITL's streams are global (SET_MESSAGE_INTERVAL
//! from any link changes what every link receives) and replies go back on the link a request
//! came from, so the second client can stop the lidar or change the mode without touching
//! the companion's link. Client-facing timeouts (offboard loss, the companion's own) run on
//! the wall clock at any speedup (`docs/SITL.md`), so the waits below are wall-clock.

use std::net::SocketAddr;
use std::sync::Arc;
use std::time::{Duration, Instant};

use qavoid::flight::link::address::Address;
use qavoid::flight::link::codec;
use qavoid::flight::link::connection::{Link, LinkError};
use qavoid::flight::link::pilot::{fly, FlightReport};
use qavoid::flight::mission::settings::FlightSettings;
use qavoid::flight::mission::{Command, MissionConfig, Outcome};
use qavoid::flight::policy::actions::Action;
use qavoid::flight::policy::design_policy::DesignPolicy;
use qavoid::flight::policy::proposal::{Policy, Proposal};
use qavoid::flight::pose::Pose;
use qavoid::flight::safety::Fence;
use qavoid::offline::fixtures::step;
use qavoid::offline::train::paper::TrainOptions;
use qavoid_sitl::autopilot::{Profile, RunStats, Server, Spawn};
use qavoid_sitl::contract::geometry::Vec3;
use qavoid_sitl::contract::scan::Scan;
use qavoid_sitl::netem::{Impairment, LinkProxy, ProxyConfig};
use qavoid_sitl::sim::SimConfig;
use qavoid_sitl::world::{Obstacle, Rect, World};

use crate::support::{loopback_config, open_link, start, trained, Running};

/// The SITL's speed: as `qavoid demo`.
const SPEEDUP: f64 = 4.0;
/// OBSTACLE_DISTANCE's message id.
const OBSTACLE_DISTANCE: u32 = 330;
/// MAV_CMD_SET_MESSAGE_INTERVAL.
const SET_MESSAGE_INTERVAL: u32 = 511;

/// The built-in SITL running on this runtime, with its companion and ground-station links.
struct Sitl {
    offboard: SocketAddr,
    gcs: SocketAddr,
    running: Running,
}

impl Sitl {
    async fn start(opts: &TrainOptions) -> Sitl {
        Sitl::start_in(opts.world.clone(), opts.sim.clone(), None).await
    }

    /// The SITL in `world`, at `spawn` (`None`: the world's default spawn).
    async fn start_in(world: Arc<World>, sim: SimConfig, spawn: Option<Spawn>) -> Sitl {
        let mut cfg = loopback_config(Profile::Px4, &["offboard", "gcs"], SPEEDUP);
        cfg.spawn = spawn;
        let server = Server::bind(cfg, world, sim).await.unwrap();
        let running = start(server);
        Sitl {
            offboard: running.local("offboard"),
            gcs: running.local("gcs"),
            running,
        }
    }

    async fn finish(self) -> RunStats {
        self.running.stop().await
    }
}

/// A MAVLink client on `to` (udpout), heard by the autopilot: the companion (system 1) or the
/// ground station / pilot (system 255).
async fn client(to: SocketAddr, system_id: u8) -> (Arc<Link>, tokio::task::JoinHandle<()>) {
    let addr: Address = format!("udpout:{to}").parse().unwrap();
    let (link, hb, _) = open_link(&addr, system_id, None, None, 10.0).await;
    (link, hb)
}

fn paper_mission(opts: &TrainOptions, decisions: u32) -> MissionConfig {
    MissionConfig {
        land_at_end: false,
        ..qavoid::offline::env::mission_in(
            &FlightSettings::of(&opts.config),
            &opts.world,
            Some(decisions),
        )
    }
}

/// Connects the companion on `to`, requests its streams and flies `cfg` with the trained table.
async fn companion_flight(
    to: SocketAddr,
    cfg: MissionConfig,
    policy: DesignPolicy,
) -> (Arc<Link>, tokio::task::JoinHandle<FlightReport>) {
    let (link, flight) = companion_flight_with(to, cfg, policy).await;
    let flight = tokio::spawn(async move { flight.await.unwrap().unwrap() });
    (link, flight)
}

/// As [`companion_flight`] with any policy, handing back how `fly` ended (a crash may end it
/// with an error).
async fn companion_flight_with<P: Policy + Send + 'static>(
    to: SocketAddr,
    cfg: MissionConfig,
    mut policy: P,
) -> (
    Arc<Link>,
    tokio::task::JoinHandle<Result<FlightReport, LinkError>>,
) {
    let (link, hb) = client(to, 1).await;
    let id = link.shared.telemetry().autopilot.unwrap();
    let missing = link.request_streams(Link::target_of(&id)).await.unwrap();
    assert!(missing.is_empty(), "{missing:?}");
    let l = link.clone();
    let flight = tokio::spawn(async move {
        let r = fly(l, id, cfg, &mut policy, None, std::future::pending()).await;
        hb.abort();
        r
    });
    (link, flight)
}

/// What the ground station sees: the mode name, and how many OBSTACLE_DISTANCE it received.
fn gcs_view(gcs: &Link) -> (String, u64) {
    let t = gcs.shared.telemetry();
    (
        t.status.mode_name.clone(),
        t.counts.get(&OBSTACLE_DISTANCE).copied().unwrap_or(0),
    )
}

/// Waits (wall clock, at most `timeout`) until the ground station has seen the vehicle in
/// OFFBOARD, armed, for `hold` without a break: the companion has control and is flying.
async fn wait_companion_in_control(gcs: &Link, hold: Duration, timeout: Duration) {
    let deadline = Instant::now() + timeout;
    let mut since: Option<Instant> = None;
    loop {
        let ok = {
            let t = gcs.shared.telemetry();
            t.status.companion_mode && t.status.armed
        };
        since = if ok {
            since.or(Some(Instant::now()))
        } else {
            None
        };
        if since.is_some_and(|s| s.elapsed() >= hold) {
            return;
        }
        assert!(
            Instant::now() < deadline,
            "the companion never took control: mode {:?}",
            gcs_view(gcs).0
        );
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
}

/// Sends `msg` from the ground station until the autopilot ACKs `command` (UDP may lose it),
/// returning the result code.
async fn command_acked(
    gcs: &Link,
    msg: &qavoid_sitl::autopilot::mav::MavMessage,
    command: u32,
) -> u32 {
    let asked = gcs.shared.now_s();
    for _ in 0..10 {
        gcs.send(msg).await.unwrap();
        tokio::time::sleep(Duration::from_millis(200)).await;
        if let Some((result, at_s)) = gcs.shared.telemetry().acks.get(&command).copied() {
            if at_s >= asked {
                return result;
            }
        }
    }
    panic!("no COMMAND_ACK for command {command}");
}

fn target() -> codec::Target {
    codec::Target {
        system: 1,
        component: 1,
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sitl_stopped_lidar_holds_without_deciding_then_resumes() {
    // GIVEN the companion flying the trained table in the paper world, and a ground station
    let (opts, policy) = trained();
    let sitl = Sitl::start(&opts).await;
    let (gcs, gcs_hb) = client(sitl.gcs, 255).await;
    let (link, flight) = companion_flight(sitl.offboard, paper_mission(&opts, 30), policy).await;
    wait_companion_in_control(&gcs, Duration::from_secs(2), Duration::from_secs(20)).await;
    // WHEN the ground station stops OBSTACLE_DISTANCE (SET_MESSAGE_INTERVAL 330, -1) for 2.5 s
    let off = codec::set_message_interval(target(), OBSTACLE_DISTANCE, -1.0);
    assert_eq!(command_acked(&gcs, &off, SET_MESSAGE_INTERVAL).await, 0);
    // (times on the companion's clock: the vehicle's, as the decision log's)
    let vehicle_now = || link.shared.telemetry().vehicle_now_s(link.shared.now_s());
    let stopped_s = vehicle_now();
    // (the stale timeout is 0.5 s; at 4x the vehicle has 3 s of simulated time to stop)
    tokio::time::sleep(Duration::from_millis(800)).await;
    let (_, scans0) = gcs_view(&gcs);
    let p0 = gcs.shared.telemetry().pos_ned_m.unwrap();
    let held_from_s = vehicle_now();
    tokio::time::sleep(Duration::from_millis(1700)).await;
    let held_to_s = vehicle_now();
    let p1 = gcs.shared.telemetry().pos_ned_m.unwrap();
    let (mode_stale, scans1) = gcs_view(&gcs);
    let on = codec::set_message_interval(target(), OBSTACLE_DISTANCE, 100_000.0);
    assert_eq!(command_acked(&gcs, &on, SET_MESSAGE_INTERVAL).await, 0);
    let r = tokio::time::timeout(Duration::from_secs(40), flight)
        .await
        .expect("the flight finished after the lidar came back")
        .unwrap();
    gcs_hb.abort();
    let stats = sitl.finish().await;
    // THEN the lidar really stopped, and the vehicle held still in OFFBOARD (the hold is
    // streamed), with no decision taken while it was stale
    assert_eq!(scans0, scans1, "OBSTACLE_DISTANCE kept arriving");
    assert_eq!(mode_stale, "OFFBOARD");
    let moved_m = (p1 - p0).xy().norm();
    assert!(moved_m < 0.3, "moved {moved_m:.2} m without lidar");
    let stale: Vec<_> = r
        .recent_decisions
        .iter()
        .filter(|d| d.t_s > stopped_s + 0.6 && d.t_s < held_to_s)
        .map(|d| d.decision)
        .collect();
    assert!(
        stale.is_empty(),
        "decisions {stale:?} while stale ({held_from_s:.1}..{held_to_s:.1} s)"
    );
    assert!(r.stats.lidar_stale_events >= 1, "{:?}", r.stats);
    // and once it was back the flight resumed and completed, without contact
    assert_eq!(
        r.outcome,
        Outcome::Completed {
            interrupted: false,
            landed: false
        },
        "{:?}",
        r.stats
    );
    assert_eq!(r.stats.decisions, 30);
    assert!(r.recent_decisions.iter().any(|d| d.t_s > held_to_s));
    assert_eq!(stats.collisions, 0, "{stats:?}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sitl_pilot_switching_to_hold_is_yielded_to_at_once() {
    // GIVEN the companion in control of the SITL, and the pilot's ground station
    let (opts, policy) = trained();
    let sitl = Sitl::start(&opts).await;
    let (gcs, gcs_hb) = client(sitl.gcs, 255).await;
    let (_link, flight) = companion_flight(sitl.offboard, paper_mission(&opts, 200), policy).await;
    wait_companion_in_control(&gcs, Duration::from_secs(2), Duration::from_secs(20)).await;
    // WHEN the pilot switches to AUTO.LOITER (DO_SET_MODE p1 = 1|128, p2 = 4 AUTO, p3 = 3)
    let hold = codec::encode_command(&Command::Hold, Profile::Px4, true, target());
    let sent = Instant::now();
    assert_eq!(command_acked(&gcs, &hold, 176).await, 0);
    let r = tokio::time::timeout(Duration::from_secs(5), flight)
        .await
        .expect("the companion yielded")
        .unwrap();
    let yielded_after = sent.elapsed();
    // (the SITL counts setpoints accepted only in OFFBOARD: any the companion still sent
    // would try to take the vehicle back, and it never asks for OFFBOARD again)
    tokio::time::sleep(Duration::from_millis(1500)).await;
    let (mode_later, _) = gcs_view(&gcs);
    gcs_hb.abort();
    let stats = sitl.finish().await;
    // THEN the companion stopped at once, said why, and the vehicle stayed in the pilot's mode
    assert!(
        matches!(&r.outcome, Outcome::Yielded { reason } if reason.contains("someone else")),
        "{:?}",
        r.outcome
    );
    assert!(
        yielded_after < Duration::from_millis(1500),
        "yielded {yielded_after:?} after the mode change"
    );
    assert!(r.stats.decisions < 200);
    assert_eq!(mode_later, "AUTO.LOITER");
    assert_eq!(stats.collisions, 0, "{stats:?}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sitl_cut_link_trips_the_offboard_failsafe_and_the_companion_does_not_resume() {
    // GIVEN the companion in control of the SITL through a proxy on its link
    let (opts, policy) = trained();
    let sitl = Sitl::start(&opts).await;
    let (gcs, gcs_hb) = client(sitl.gcs, 255).await;
    let proxy = LinkProxy::bind(ProxyConfig::new(
        "127.0.0.1:0".parse().unwrap(),
        sitl.offboard,
    ))
    .await
    .unwrap()
    .spawn();
    let (_link, flight) =
        companion_flight(proxy.local_addr, paper_mission(&opts, 200), policy).await;
    wait_companion_in_control(&gcs, Duration::from_secs(2), Duration::from_secs(20)).await;
    // WHEN the link is cut both ways for 4 s (COM_OF_LOSS_T = 1 s; the companion's own
    // HEARTBEAT timeout is 3 s), then restored
    proxy.handle.cut(true);
    tokio::time::sleep(Duration::from_secs(4)).await;
    let (mode_cut, _) = gcs_view(&gcs);
    proxy.handle.cut(false);
    let r = tokio::time::timeout(Duration::from_secs(5), flight)
        .await
        .expect("the companion gave up once the link was back")
        .unwrap();
    tokio::time::sleep(Duration::from_millis(1500)).await;
    let (mode_later, _) = gcs_view(&gcs);
    let dropped = proxy.handle.stats().a_to_b.dropped_cut;
    gcs_hb.abort();
    proxy.stop().await;
    let stats = sitl.finish().await;
    // THEN the SITL's own failsafe left OFFBOARD while the link was down
    assert!(dropped > 0);
    assert_ne!(mode_cut, "OFFBOARD");
    assert!(stats.failsafes >= 1, "{stats:?}");
    // and the companion saw the link lost, then yielded instead of taking the vehicle back
    assert_eq!(r.stats.link_losses, 1, "{:?}", r.stats);
    assert!(
        matches!(&r.outcome, Outcome::Yielded { .. }),
        "{:?}",
        r.outcome
    );
    assert_eq!(mode_later, mode_cut, "the mode stayed the failsafe's");
    assert_eq!(stats.collisions, 0, "{stats:?}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sitl_fifty_decisions_through_loss_and_jitter_without_contact() {
    // GIVEN the companion's link through a proxy losing 20 % of the datagrams each way and
    // delaying each by 100 ms +- 100 ms (uniform jitter, in order as on a radio queue)
    let (opts, policy) = trained();
    let sitl = Sitl::start(&opts).await;
    let imp = Impairment {
        loss: 0.2,
        delay_ms: 100.0,
        jitter_ms: 100.0,
        ..Impairment::default()
    };
    let mut pc = ProxyConfig::new("127.0.0.1:0".parse().unwrap(), sitl.offboard).with_both(imp);
    pc.seed = 7;
    let proxy = LinkProxy::bind(pc).await.unwrap().spawn();
    // WHEN it flies 50 decisions
    let (_link, flight) =
        companion_flight(proxy.local_addr, paper_mission(&opts, 50), policy).await;
    let r = tokio::time::timeout(Duration::from_secs(60), flight)
        .await
        .expect("the flight finished")
        .unwrap();
    let ps = proxy.handle.stats();
    proxy.stop().await;
    let stats = sitl.finish().await;
    // THEN it completed with no physical contact, and the link really was that bad
    assert_eq!(
        r.outcome,
        Outcome::Completed {
            interrupted: false,
            landed: false
        },
        "{:?}",
        r.stats
    );
    assert_eq!(r.stats.decisions, 50);
    assert_eq!(stats.collisions, 0, "{stats:?}");
    let lost = ps.a_to_b.dropped_loss as f64 / ps.a_to_b.received.max(1) as f64;
    assert!((0.1..0.3).contains(&lost), "{ps:?}");
}

/// A policy that only ever proposes the move 1 m straight ahead (its one candidate): only the
/// shield can keep it off an obstacle.
struct ForwardOnly;

impl Policy for ForwardOnly {
    fn propose(&mut self, _scan: &Scan, pose: &Pose) -> Proposal {
        Proposal {
            state_id: 0,
            candidates: vec![step(pose, Action::Forward)],
        }
    }
}

/// The wall's near (south) face, north of the spawn, metres.
const WALL_FACE_N_M: f64 = 6.0;
/// The wall's thickness, metres.
const WALL_THICKNESS_M: f64 = 0.4;

/// An open 100 m x 100 m area without boundary walls, and one wall 20 m wide across the way
/// 6 m straight ahead of the spawn pose (the origin, facing north).
fn wall_ahead() -> (Arc<World>, Spawn) {
    let bounds = Rect {
        north_min_m: -50.0,
        north_max_m: 50.0,
        east_min_m: -50.0,
        east_max_m: 50.0,
    };
    let spawn_area = Rect {
        north_min_m: -1.0,
        north_max_m: 1.0,
        east_min_m: -1.0,
        east_max_m: 1.0,
    };
    let n = WALL_FACE_N_M + WALL_THICKNESS_M / 2.0;
    let wall = Obstacle::Wall {
        from: [n, -10.0],
        to: [n, 10.0],
        thickness_m: WALL_THICKNESS_M,
        height_m: 6.0,
    };
    let world = World::new("wall-ahead", 2.0, bounds, spawn_area, vec![wall]);
    let spawn = Spawn {
        north_m: 0.0,
        east_m: 0.0,
        yaw_deg: 0.0,
    };
    (Arc::new(world), spawn)
}

/// The paper's flight settings (Table I: 1.2 m collision distance), `decisions` long, in the
/// wall world with its whole 100 m area as the fence (never in the way here).
fn wall_mission(world: &World, decisions: u32, shield: bool) -> MissionConfig {
    let opts =
        TrainOptions::from_files(std::path::Path::new("configs/paper.toml"), None, 1).unwrap();
    MissionConfig {
        land_at_end: false,
        shield,
        ..qavoid::offline::env::mission_in(
            &FlightSettings::of(&opts.config),
            world,
            Some(decisions),
        )
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sitl_shield_on_stops_a_forward_only_policy_short_of_the_obstacle() {
    // GIVEN the SITL with a wide wall 6 m straight ahead of its spawn pose, and a policy that
    // only ever proposes 1 m forward
    let (world, spawn) = wall_ahead();
    let sitl = Sitl::start_in(world.clone(), SimConfig::default(), Some(spawn)).await;
    // WHEN the companion flies 10 decisions with the shield on
    let (link, flight) =
        companion_flight_with(sitl.offboard, wall_mission(&world, 10, true), ForwardOnly).await;
    let r = tokio::time::timeout(Duration::from_secs(15), flight)
        .await
        .expect("the flight finished")
        .unwrap()
        .expect("the flight ended with a report");
    let last = link.shared.telemetry().pos_ned_m.unwrap();
    let stats = sitl.finish().await;
    // THEN it flew them all without contact, the shield stepped in, and the vehicle ended
    // short of the wall
    assert_eq!(
        r.outcome,
        Outcome::Completed {
            interrupted: false,
            landed: false
        },
        "{:?}",
        r.stats
    );
    assert_eq!(r.stats.decisions, 10);
    assert_eq!(stats.collisions, 0, "{stats:?}");
    assert!(r.stats.shield_interventions >= 1, "{:?}", r.stats);
    assert!(r.recent_decisions.iter().any(|d| d.shield_override));
    let reached_n_m = r
        .path_ned_m
        .iter()
        .map(|p| p.x)
        .fold(f64::NEG_INFINITY, f64::max);
    assert!(
        reached_n_m > 3.0,
        "it never went forward: {reached_n_m:.2} m"
    );
    assert!(
        last.x < WALL_FACE_N_M - 0.5 && reached_n_m < WALL_FACE_N_M - 0.5,
        "ended at N {:.2} m (furthest {reached_n_m:.2} m), wall face at {WALL_FACE_N_M} m",
        last.x
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sitl_shield_off_lets_the_forward_only_policy_hit_the_obstacle() {
    // GIVEN the same wall 6 m ahead, the same forward-only policy, and a fence far away
    let (world, spawn) = wall_ahead();
    let sitl = Sitl::start_in(world.clone(), SimConfig::default(), Some(spawn)).await;
    // WHEN the companion flies 10 decisions with the shield off
    let (link, flight) =
        companion_flight_with(sitl.offboard, wall_mission(&world, 10, false), ForwardOnly).await;
    let ended = tokio::time::timeout(Duration::from_secs(15), flight)
        .await
        .expect("the flight ended after the crash, without hanging")
        .unwrap();
    let last = link.shared.telemetry().pos_ned_m.unwrap();
    let stats = sitl.finish().await;
    // THEN the SITL crashed the vehicle into the wall, and the companion did not fly on as if
    // nothing happened (an error, or a report that stopped short of its 10 decisions)
    assert!(stats.collisions >= 1, "{stats:?}");
    assert!(
        last.x > WALL_FACE_N_M - 1.0,
        "crashed at N {:.2} m, wall face at {WALL_FACE_N_M} m",
        last.x
    );
    if let Ok(r) = &ended {
        assert_eq!(r.stats.shield_interventions, 0, "{:?}", r.stats);
        assert!(
            !matches!(r.outcome, Outcome::Completed { .. }),
            "{:?} {:?}",
            r.outcome,
            r.stats
        );
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sitl_geofence_keeps_every_setpoint_inside_where_the_shield_is_off() {
    // GIVEN the SITL with the wall 6 m ahead, a fence whose north edge is 3 m ahead of the
    // spawn, the shield OFF and a policy that only ever proposes 1 m forward (it would fly
    // into the wall, as the test above shows)
    let (world, spawn) = wall_ahead();
    let sitl = Sitl::start_in(world.clone(), SimConfig::default(), Some(spawn)).await;
    let fence = Fence {
        north_min_m: spawn.north_m - 5.0,
        north_max_m: spawn.north_m + 3.0,
        east_min_m: spawn.east_m - 5.0,
        east_max_m: spawn.east_m + 5.0,
    };
    let cfg = MissionConfig {
        fence: Some(fence),
        ..wall_mission(&world, 8, false)
    };
    let dir = tempfile::tempdir().unwrap();
    let tlog = dir.path().join("fence.tlog");
    // WHEN the companion flies 8 decisions, recording everything it sends
    let addr: Address = format!("udpout:{}", sitl.offboard).parse().unwrap();
    let (link, hb, id) = open_link(&addr, 1, Some(&tlog), None, 10.0).await;
    let missing = link.request_streams(Link::target_of(&id)).await.unwrap();
    assert!(missing.is_empty(), "{missing:?}");
    let r = tokio::time::timeout(
        Duration::from_secs(30),
        fly(
            link.clone(),
            id,
            cfg,
            &mut ForwardOnly,
            None,
            std::future::pending(),
        ),
    )
    .await
    .expect("the flight finished")
    .expect("the flight ended with a report");
    hb.abort();
    drop(link);
    let stats = sitl.finish().await;
    // THEN it flew its decisions, the fence stepped in, nothing was touched
    assert_eq!(r.stats.decisions, 8, "{:?}", r.outcome);
    assert!(r.stats.fence_interventions >= 1, "{:?}", r.stats);
    assert!(r.recent_decisions.iter().any(|d| d.fence_override));
    assert_eq!(stats.collisions, 0, "{stats:?}");
    // AND every position setpoint the companion put on the wire is inside the fence
    let mut setpoints = 0;
    for rec in qavoid_sitl::contract::tlog::read_checked(&tlog).unwrap() {
        if rec.msg_id() != 84 || rec.component_id() != 191 {
            continue;
        }
        let mut rd = mavlink::MavlinkReader::new(&rec.packet[..]);
        let (_, m) = rd
            .read_any_message::<mavlink::dialects::ardupilotmega::MavMessage>()
            .unwrap();
        let mavlink::dialects::ardupilotmega::MavMessage::SET_POSITION_TARGET_LOCAL_NED(sp) = m
        else {
            panic!("message 84 that is not a setpoint")
        };
        setpoints += 1;
        let p = Vec3::new(f64::from(sp.x), f64::from(sp.y), f64::from(sp.z));
        assert!(fence.contains(&p), "setpoint {p:?} outside {fence:?}");
    }
    assert!(setpoints > 50, "{setpoints} setpoints");
    // AND the vehicle went forward as far as the fence lets it, and no further
    let furthest_n_m = r
        .path_ned_m
        .iter()
        .map(|p| p.x)
        .fold(f64::NEG_INFINITY, f64::max);
    assert!(
        furthest_n_m > fence.north_max_m - 1.0 && furthest_n_m < fence.north_max_m + 0.3,
        "furthest north {furthest_n_m:.2} m, fence edge {} m",
        fence.north_max_m
    );
}
