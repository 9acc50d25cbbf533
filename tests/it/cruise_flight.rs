//! Cruise flight over real MAVLink against the built-in SITL at speed-up 10, on free loopback
//! ports: the companion keeps the vehicle's clock (its setpoints stream at 20 Hz of the
//! SITL's simulated time, not of the wall clock), both profiles fly the position + velocity
//! target at the commanded speed and answer the speed limits the companion reads before
//! arming.

use std::path::Path;
use std::sync::Arc;

use mavlink::dialects::ardupilotmega::MavMessage;
use qavoid::flight::link::address::Address;
use qavoid::flight::link::connection::Link;
use qavoid::flight::link::limits::read_limits;
use qavoid::flight::link::pilot::{fly, FlightReport};
use qavoid::flight::mission::cruise::{
    CruiseDecision, CruiseSettings, CruiseSpec, CruiseView, CRUISE_DECISION_PERIOD_S,
};
use qavoid::flight::mission::settings::FlightSettings;
use qavoid::flight::mission::{MissionConfig, Outcome};
use qavoid::flight::policy::proposal::{Policy, Proposal};
use qavoid::flight::pose::Pose;
use qavoid_sitl::autopilot::{Profile, RunStats, Server};
use qavoid_sitl::contract::scan::Scan;
use qavoid_sitl::sim::SimConfig;
use qavoid_sitl::world::{Rect, World};

use crate::support::{loopback_config, open_link, start, trained};

/// The SITL's speed-up: the companion's timers keep its simulated time.
const SPEEDUP: f64 = 10.0;
/// The scripted cruise speed, m/s.
const CRUISE_MPS: f64 = 3.0;

/// A 100 x 100 m field with nothing in it, the vehicle spawned at the origin.
fn open_field() -> Arc<World> {
    let bounds = Rect {
        north_min_m: -50.0,
        north_max_m: 50.0,
        east_min_m: -50.0,
        east_max_m: 50.0,
    };
    let spawn = Rect {
        north_min_m: -0.1,
        north_max_m: 0.1,
        east_min_m: -0.1,
        east_max_m: 0.1,
    };
    Arc::new(World::new("open-field", 3.0, bounds, spawn, vec![]))
}

/// A cruise rule for the flight side alone: head north-east at [`CRUISE_MPS`], whatever the
/// scan says (the learned rule and its shield are the cruise table's).
struct HeadNorthEast;

impl Policy for HeadNorthEast {
    fn propose(&mut self, _scan: &Scan, _pose: &Pose) -> Proposal {
        Proposal {
            state_id: 0,
            candidates: vec![],
        }
    }

    fn cruise_spec(&self) -> Option<CruiseSpec> {
        Some(CruiseSpec {
            decision_period_s: CRUISE_DECISION_PERIOD_S,
            cruise_speed_mps: CRUISE_MPS,
            brake_decel_mps2: 2.0,
            ramp_mps2: 0.0,
        })
    }

    fn cruise(&mut self, _view: &CruiseView) -> Option<CruiseDecision> {
        Some(CruiseDecision {
            heading_rad: std::f64::consts::FRAC_PI_4,
            speed_mps: CRUISE_MPS,
            state_id: 0,
            greedy_action: "north_east",
            action: "north_east",
            shield_override: false,
            fence_override: false,
            yaw_sweep: Default::default(),
        })
    }
}

/// Flies `policy` under `mission` in `world` against the SITL's `profile` at [`SPEEDUP`],
/// recording the companion's tlog; with `read_speed_limit` the vehicle's limits are read
/// first and the mission cruises under them. The flight, the SITL's counters, the limit.
async fn flight(
    profile: Profile,
    world: Arc<World>,
    mut mission: MissionConfig,
    policy: &mut (dyn Policy + Send),
    tlog: &Path,
) -> (FlightReport, RunStats, f64) {
    let cfg = loopback_config(profile, &["offboard"], SPEEDUP);
    // The simulated airframe's own cap (configs/vehicle/quad.toml: 2.5 m/s) above the cruise.
    let mut sim = SimConfig::default();
    sim.limits.max_horizontal_speed_mps = 2.0 * CRUISE_MPS;
    let server = Server::bind(cfg, world, sim).await.unwrap();
    let running = start(server);
    let addr: Address = format!("udpout:{}", running.local("offboard"))
        .parse()
        .unwrap();
    let (link, hb, id) = open_link(&addr, 1, Some(tlog), None, 10.0).await;
    let missing = link.request_streams(Link::target_of(&id)).await.unwrap();
    assert!(missing.is_empty(), "{missing:?}");
    mission.autopilot = profile;
    let limits = read_limits(&link, id.kind).await.unwrap();
    if let Some(c) = mission.cruise.as_mut() {
        c.vehicle_max_mps = limits.max_speed_mps;
        c.vehicle_accel_mps2 = limits.max_accel_mps2;
    }
    let report = fly(link, id, mission, policy, None, std::future::pending())
        .await
        .unwrap();
    hb.abort();
    (report, running.stop().await, limits.max_speed_mps)
}

/// The companion's setpoints in `tlog` and the vehicle's time (LOCAL_POSITION_NED's
/// `time_boot_ms`, seconds) when each went out: (time, setpoint).
fn setpoints_on_vehicle_time(
    tlog: &Path,
) -> Vec<(
    f64,
    mavlink::dialects::ardupilotmega::SET_POSITION_TARGET_LOCAL_NED_DATA,
)> {
    let mut vehicle_s = None;
    let mut out = Vec::new();
    for rec in qavoid_sitl::contract::tlog::read_checked(tlog).unwrap() {
        let mut rd = mavlink::MavlinkReader::new(&rec.packet[..]);
        let Ok((_, m)) = rd.read_any_message::<MavMessage>() else {
            continue;
        };
        match m {
            MavMessage::LOCAL_POSITION_NED(p) if rec.component_id() == 1 => {
                vehicle_s = Some(f64::from(p.time_boot_ms) / 1000.0);
            }
            MavMessage::SET_POSITION_TARGET_LOCAL_NED(sp) if rec.component_id() == 191 => {
                if let Some(t) = vehicle_s {
                    out.push((t, sp));
                }
            }
            _ => {}
        }
    }
    out
}

fn completed(r: &FlightReport) {
    assert!(
        matches!(
            r.outcome,
            Outcome::Completed {
                interrupted: false,
                ..
            }
        ),
        "{:?}",
        r.outcome
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn at_speed_up_10_the_companion_streams_at_20_hz_of_the_vehicles_time() {
    // GIVEN the paper's table in the paper world, the SITL (PX4) at speed-up 10
    let (opts, mut policy) = trained();
    let dir = tempfile::tempdir().unwrap();
    let tlog = dir.path().join("flight.tlog");
    let mut mission =
        qavoid::offline::env::mission_in(&FlightSettings::of(&opts.config), &opts.world, Some(12));
    mission.land_at_end = false;
    // WHEN the companion flies 12 stop-and-go decisions
    let (r, sitl, _) = flight(
        Profile::Px4,
        opts.world.clone(),
        mission,
        &mut policy,
        &tlog,
    )
    .await;
    completed(&r);
    assert_eq!(sitl.collisions, 0, "{sitl:?}");
    // THEN its setpoints went out at 15-25 per second of the vehicle's time (20 Hz, each on a
    // 10 ms stamp of the vehicle's clock), where the wall clock would give 2 per simulated second
    let sp = setpoints_on_vehicle_time(&tlog);
    let (t0, t1) = (sp.first().unwrap().0, sp.last().unwrap().0);
    let rate_hz = sp.len() as f64 / (t1 - t0);
    assert!(
        (15.0..=25.0).contains(&rate_hz),
        "{rate_hz:.1} setpoints per simulated second ({} over {:.1} s)",
        sp.len(),
        t1 - t0
    );
    // AND the decision log's times are the vehicle's: 12 moves of about 1 m take several
    // simulated seconds, a few tenths of a wall second each at 10x
    let first = r.first_decision.as_ref().unwrap().t_s;
    let last = r.recent_decisions.back().unwrap().t_s;
    assert!(
        last - first > 4.0 && last - first < sitl.sim_time_s,
        "11 moves in {:.2} s of the companion's clock ({:.1} s simulated in all)",
        last - first,
        sitl.sim_time_s
    );
    assert!(
        sitl.sim_time_s / sitl.wall_time_s > 5.0,
        "the SITL ran at {:.1}x",
        sitl.sim_time_s / sitl.wall_time_s
    );
}

/// A cruise mission: `decisions` at the default rate, no shield (the scripted rule has none).
fn cruise_mission(world: &World, decisions: u32) -> MissionConfig {
    let settings = FlightSettings::load(Path::new("configs/paper.toml")).unwrap();
    let mut m = qavoid::offline::env::mission_in(&settings, world, Some(decisions));
    m.shield = false;
    m.land_at_end = false;
    m.cruise = Some(CruiseSettings {
        decision_period_s: CRUISE_DECISION_PERIOD_S,
        vehicle_max_mps: f64::INFINITY,
        vehicle_accel_mps2: f64::INFINITY,
        ramp_mps2: 0.0,
    });
    m
}

async fn cruises_at_the_commanded_speed(profile: Profile) {
    // GIVEN an open field, the SITL at speed-up 10, a rule heading north-east at 3 m/s
    let world = open_field();
    let dir = tempfile::tempdir().unwrap();
    let tlog = dir.path().join("flight.tlog");
    // WHEN the companion reads the vehicle's limits and cruises 60 decisions (6 s)
    let (r, sitl, limit_mps) = flight(
        profile,
        world.clone(),
        cruise_mission(&world, 60),
        &mut HeadNorthEast,
        &tlog,
    )
    .await;
    completed(&r);
    // THEN the SITL answered its speed limit (PX4 MPC_XY_VEL_MAX 12 m/s, ArduPilot
    // WPNAV_SPEED 1000 cm/s) and took every setpoint
    assert_eq!(limit_mps, if profile == Profile::Px4 { 12.0 } else { 10.0 });
    assert_eq!(sitl.setpoints_rejected, 0, "{sitl:?}");
    assert_eq!(r.stats.decisions, 60);
    // AND the setpoints were position + velocity feed-forward + yaw along the travel
    let sp = setpoints_on_vehicle_time(&tlog);
    let cruise: Vec<_> = sp
        .iter()
        .filter(|(_, s)| s.type_mask.bits() == 0x09C0)
        .collect();
    assert!(cruise.len() > 60, "{} cruise setpoints", cruise.len());
    let (_, last) = cruise.last().unwrap();
    let v = f64::from(last.vx).hypot(f64::from(last.vy));
    assert!((v - CRUISE_MPS).abs() < 0.05, "feed-forward {v:.2} m/s");
    assert!((f64::from(last.yaw) - std::f64::consts::FRAC_PI_4).abs() < 1e-3);
    // AND the vehicle flew north-east at close to the speed (its acceleration included)
    let mean = r.stats.mean_speed_mps().unwrap();
    assert!(
        mean > 0.7 * CRUISE_MPS && mean < 1.1 * CRUISE_MPS,
        "mean speed {mean:.2} m/s"
    );
    let end = r.path_ned_m.iter().last().unwrap();
    assert!(end.x > 5.0 && end.y > 5.0, "ended at {end:?}");
    assert!((end.x - end.y).abs() < 1.5, "off the diagonal: {end:?}");
    assert_eq!(sitl.collisions, 0);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn px4_cruises_the_position_velocity_target_at_the_commanded_speed() {
    cruises_at_the_commanded_speed(Profile::Px4).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn ardupilot_cruises_the_position_velocity_target_at_the_commanded_speed() {
    cruises_at_the_commanded_speed(Profile::ArduPilot).await;
}
