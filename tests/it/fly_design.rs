//! Design tables (issue 11) flown over real MAVLink against the built-in SITL, on free loopback
//! ports: the shipped long-flight table (`configs/long-flight.toml`, trained here, seed 1)
//! flies a generated forest it never trained on (the suite's `sparse-forest`, seed 1,000,002)
//! without contact and gets somewhere; a table trained for ArduPilot's 8 proximity sectors
//! flies the ArduPilot profile's DISTANCE_SENSORs the same way; and a table trained on 72
//! OBSTACLE_DISTANCE sectors is refused on the ground when the vehicle sends 8, before arming.

use std::path::Path;
use std::sync::{Arc, OnceLock};

use qavoid::flight::link::address::Address;
use qavoid::flight::link::connection::Link;
use qavoid::flight::link::pilot::{fly, FlightReport};
use qavoid::flight::mission::settings::FlightSettings;
use qavoid::flight::mission::Outcome;
use qavoid::flight::policy::design_policy::DesignPolicy;
use qavoid::flight::policy::proposal::Policy;
use qavoid::flight::policy::table::DesignTable;
use qavoid::flight::sense::sensor::SensorLayout;
use qavoid::offline::suite::Suite;
use qavoid::offline::train::design::{train, DesignTrainOptions};
use qavoid_sitl::autopilot::{Profile, RunStats, Server};
use qavoid_sitl::sim::SimConfig;
use qavoid_sitl::world::World;

use crate::support::{loopback_config, open_link, start};

/// The SITL's speed (physics; the companion's timeouts are wall-clock).
const SPEEDUP: f64 = 6.0;
/// Decisions per flight in the normal suite (docs/RESULTS.md records a 1000-decision run).
const DECISIONS: u32 = 40;

/// The shipped long-flight table and one trained the same way for 8 proximity sectors, each
/// trained once per test binary (about 10 s each, in parallel).
fn tables() -> &'static (DesignTable, DesignTable) {
    static T: OnceLock<(DesignTable, DesignTable)> = OnceLock::new();
    T.get_or_init(|| {
        let path = Path::new("configs/long-flight.toml");
        let px4 = DesignTrainOptions::from_file(path, 1).unwrap();
        let mut ap = px4.clone();
        ap.config.design.sensor = SensorLayout::DistanceSensor8;
        let ap = std::thread::spawn(move || train(&ap, &mut |_| {}).unwrap().table);
        let px4 = train(&px4, &mut |_| {}).unwrap().table;
        (px4, ap.join().unwrap())
    })
}

/// The suite's sparse forest: never trained on (its seed is outside every training range,
/// which `suite` checks for the shipped configs).
fn unseen_forest() -> Arc<World> {
    let sf = Suite::load(Path::new("configs/suites/unseen.toml")).unwrap();
    let w = sf
        .suite
        .worlds
        .iter()
        .find(|w| w.name == "sparse-forest")
        .expect("the suite has its sparse forest");
    Arc::new(w.build(&sf.path).unwrap())
}

/// Flies `table` for `decisions` in `world` against the built-in SITL's `profile`, the shield
/// on (its default threshold, the paper's collision distance); the flight and the SITL's count.
async fn flight(
    table: &DesignTable,
    world: Arc<World>,
    profile: Profile,
    decisions: u32,
) -> (FlightReport, RunStats) {
    flight_logged(table, world, profile, decisions, SPEEDUP, None).await
}

/// [`flight`] at `speedup`, writing the decision log to `log`.
async fn flight_logged(
    table: &DesignTable,
    world: Arc<World>,
    profile: Profile,
    decisions: u32,
    speedup: f64,
    log: Option<&Path>,
) -> (FlightReport, RunStats) {
    let cfg = loopback_config(profile, &["offboard"], speedup);
    let server = Server::bind(cfg, world.clone(), SimConfig::default())
        .await
        .unwrap();
    let running = start(server);
    let addr: Address = format!("udpout:{}", running.local("offboard"))
        .parse()
        .unwrap();
    let (link, hb, id) = open_link(&addr, 1, None, None, 10.0).await;
    let missing = link.request_streams(Link::target_of(&id)).await.unwrap();
    assert!(missing.is_empty(), "{missing:?}");
    let trained = qavoid::offline::provenance::design_config(&table.meta)
        .unwrap()
        .paper_config();
    let mut mission =
        qavoid::offline::env::mission_in(&FlightSettings::of(&trained), &world, Some(decisions));
    mission.autopilot = profile;
    mission.land_at_end = false;
    let mut policy = DesignPolicy::new(table.clone());
    let policy: &mut (dyn Policy + Send) = &mut policy;
    let report = fly(link, id, mission, policy, log, std::future::pending())
        .await
        .unwrap();
    hb.abort();
    (report, running.stop().await)
}

/// Every one of `decisions` flown, no contact in the SITL, and at least `min_m_per_decision`
/// flown per decision on average (not circling in place).
fn flew_without_contact(
    r: &FlightReport,
    sitl: &RunStats,
    decisions: u32,
    min_m_per_decision: f64,
) {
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
    assert_eq!(r.stats.decisions, decisions);
    assert_eq!(sitl.collisions, 0, "{sitl:?}");
    assert!(
        r.stats.distance_m >= min_m_per_decision * decisions as f64,
        "{:.1} m in {decisions} decisions",
        r.stats.distance_m
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_long_flight_table_flies_an_unseen_forest_over_mavlink_without_contact() {
    // GIVEN the shipped long-flight table (72 sectors) and a forest it never trained on
    let (px4, _) = tables();
    // WHEN qavoid's flight loop flies it against the SITL's PX4 profile (OBSTACLE_DISTANCE)
    let (r, sitl) = flight(px4, unseen_forest(), Profile::Px4, DECISIONS).await;
    // THEN every decision was flown, nothing was touched, and it got somewhere: at least 0.7
    // of the step length per decision on average (not circling in place)
    flew_without_contact(&r, &sitl, DECISIONS, 0.7 * px4.design().actions.step_m);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_8_sector_table_flies_the_ardupilot_profile_and_a_72_sector_one_is_refused_there() {
    let (px4, ap) = tables();
    // GIVEN the ArduPilot profile, which sends 8 DISTANCE_SENSOR proximity sectors
    // WHEN the table trained on 72 OBSTACLE_DISTANCE sectors is flown there
    let (r, sitl) = flight(px4, unseen_forest(), Profile::ArduPilot, DECISIONS).await;
    // THEN it is refused on the ground, before arming, saying what to fly instead
    let Outcome::Failed { reason } = &r.outcome else {
        panic!("flew: {:?}", r.outcome)
    };
    for needle in [
        "pre-flight",
        "obstacle_distance72",
        "qavoid train --config configs/long-flight.toml --sensor distance_sensor8",
    ] {
        assert!(reason.contains(needle), "{needle:?} in {reason}");
    }
    assert_eq!(r.stats.decisions, 0);
    assert_eq!(sitl.setpoints_accepted, 0, "{sitl:?}");
    // WHEN the table trained for the 8 sectors is flown there
    let (r, sitl) = flight(ap, unseen_forest(), Profile::ArduPilot, DECISIONS).await;
    // THEN it flies every decision without contact, and moves (at least 0.7 of the step
    // length per decision)
    flew_without_contact(&r, &sitl, DECISIONS, 0.7 * ap.design().actions.step_m);
}

/// The recorded run of docs/RESULTS.md ("Over MAVLink"): 1000 decisions of the long-flight
/// table in the unseen sparse forest, against the SITL's PX4 profile at 10x. Prints what it
/// measured. `cargo test --release --test it -- --ignored --nocapture one_thousand`
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
#[ignore = "about 15 minutes of flight (2-3 min at 10x): the recorded run of docs/RESULTS.md"]
async fn one_thousand_decisions_in_an_unseen_forest_over_mavlink() {
    const N: u32 = 1000;
    let (px4, _) = tables();
    let d = tempfile::tempdir().unwrap();
    let log = d.path().join("decisions.jsonl");
    let (r, sitl) = flight_logged(px4, unseen_forest(), Profile::Px4, N, 10.0, Some(&log)).await;
    // eq. 12 on the scans the decisions saw: the nearest return under the collision distance
    let d_collision_m = qavoid::offline::provenance::design_config(&px4.meta)
        .unwrap()
        .reward
        .d_collision_m;
    let text = std::fs::read_to_string(&log).unwrap();
    let nearest: Vec<f64> = text
        .lines()
        .filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
        .filter_map(|j| j["scan"]["nearest_m"].as_f64())
        .collect();
    let under = nearest.iter().filter(|m| **m < d_collision_m).count();
    let min = nearest.iter().copied().fold(f64::INFINITY, f64::min);
    eprintln!(
        "{N} decisions: outcome {:?}; {:.0} m flown ({:.2} m per decision); SITL contacts {}; \
         decisions with a return under {d_collision_m} m: {under}; nearest return {min:.2} m; \
         shield interventions {}, fence {}; {:.0} s simulated in {:.0} s",
        r.outcome,
        r.stats.distance_m,
        r.stats.distance_m / N as f64,
        sitl.collisions,
        r.stats.shield_interventions,
        r.stats.fence_interventions,
        sitl.sim_time_s,
        sitl.wall_time_s
    );
    flew_without_contact(&r, &sitl, N, 0.7 * px4.design().actions.step_m);
}
