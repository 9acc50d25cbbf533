//! The companion flying over real loopback UDP: take-off, the avoidance loop, and every safety
//! rule provoked at a precise moment through the scripted peer's hooks.

use std::sync::atomic::Ordering;
use std::sync::Arc;
use std::time::Duration;

use qavoid::flight::link::address::Address;
use qavoid::flight::link::connection::Link;
use qavoid::flight::link::pilot::{fly, FlightReport};
use qavoid::flight::mission::{MissionConfig, Outcome};
use qavoid::flight::policy::actions::Action;
use qavoid::flight::policy::proposal::{Policy, Proposal};
use qavoid::flight::pose::Pose;
use qavoid::flight::safety::Fence;
use qavoid::offline::fixtures::{mission_config, step};
use qavoid_sitl::contract::geometry::{wrap_180, Vec3};
use qavoid_sitl::contract::scan::Scan;

use super::link::fake::{self, FakeAutopilot, FakeConfig, Profile};
use crate::support::open_link;

/// A reactive stand-in for the Q-table: forward while it is clear, else the clearer diagonal.
pub struct Clearance {
    pub always_forward: bool,
}

fn clear_in(scan: &Scan, dir_deg: f64) -> f64 {
    scan.beams
        .iter()
        .filter(|b| wrap_180(b.angle_deg - dir_deg).abs() <= 30.0)
        .map(|b| b.range_m.unwrap_or(scan.max_range_m))
        .fold(f64::INFINITY, f64::min)
}

impl Policy for Clearance {
    fn propose(&mut self, scan: &Scan, pose: &Pose) -> Proposal {
        let mut c = [Action::Forward, Action::Left, Action::Right]
            .map(|a| step(pose, a))
            .to_vec();
        if !self.always_forward && clear_in(scan, 0.0) < 3.0 {
            let (l, r) = (clear_in(scan, 45.0), clear_in(scan, -45.0));
            c = if l >= r {
                vec![c[1].clone(), c[2].clone(), c[0].clone()]
            } else {
                vec![c[2].clone(), c[1].clone(), c[0].clone()]
            };
        }
        Proposal {
            state_id: 2233,
            candidates: c,
        }
    }
}

pub fn mission(kind: Profile, decisions: u32) -> MissionConfig {
    MissionConfig {
        max_decisions: Some(decisions),
        land_at_end: true,
        ..mission_config(kind)
    }
}

/// Connects to the peer, waits for it, requests streams, and flies.
pub async fn fly_against(
    ap: &FakeAutopilot,
    cfg: MissionConfig,
    policy: &mut (dyn Policy + Send),
    tlog: Option<&std::path::Path>,
    shutdown: impl std::future::Future<Output = ()>,
) -> FlightReport {
    let addr: Address = ap.companion_address().parse().unwrap();
    let (link, hb, id) = open_link(&addr, 1, tlog, None, 5.0).await;
    let missing = link.request_streams(Link::target_of(&id)).await.unwrap();
    assert!(missing.is_empty(), "{missing:?}");
    let r = fly(link.clone(), id, cfg, policy, None, shutdown)
        .await
        .unwrap();
    hb.abort();
    r
}

fn forest() -> Vec<fake::Cylinder> {
    vec![
        (6.0, 0.5, 0.6),
        (9.0, -3.0, 0.8),
        (12.0, 2.0, 0.7),
        (4.0, -5.0, 0.5),
        (15.0, -1.0, 0.9),
        (2.0, 6.0, 0.6),
    ]
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn px4_takes_off_flies_decisions_without_contact_and_lands() {
    // GIVEN a PX4-like peer in a small forest, sending OBSTACLE_DISTANCE
    let mut c = FakeConfig::new(Profile::Px4);
    c.obstacles = forest();
    c.wall_m = 12.0;
    let ap = FakeAutopilot::start(c).await;
    let dir = tempfile::tempdir().unwrap();
    let tlog = dir.path().join("px4.tlog");
    // WHEN the companion flies 30 decisions and lands
    let r = fly_against(
        &ap,
        mission(Profile::Px4, 30),
        &mut Clearance {
            always_forward: false,
        },
        Some(&tlog),
        std::future::pending(),
    )
    .await;
    // THEN it completed, landed, and never touched anything
    assert_eq!(
        r.outcome,
        Outcome::Completed {
            interrupted: false,
            landed: true
        }
    );
    assert_eq!(r.stats.decisions, 30);
    assert_eq!(ap.hooks.contacts.load(Ordering::SeqCst), 0);
    let v = ap.vehicle();
    assert!(!v.armed && v.pos[2] >= -1e-6, "{v:?}");
    assert!(r.stats.distance_m > 20.0, "{}", r.stats.distance_m);
    // and the decisions lidar triggered were timed (read -> setpoint sent), at most one each
    let h = &r.sense_to_act_us;
    assert!(h.count > 0);
    assert!(h.count <= 30, "{}", h.count);
    assert!(h.min_us.unwrap() > 0.0 && h.max_us.unwrap() < 1e6, "{h:?}");
    let (p50, max) = (
        r.sense_to_act_quantile_us(0.5).unwrap(),
        r.sense_to_act_quantile_us(1.0).unwrap(),
    );
    assert!(p50 <= max);
    // and the tlog reads back, every packet's CRC good
    let recs = qavoid_sitl::contract::tlog::read_checked(&tlog).unwrap();
    assert_eq!(Some(recs.len() as u64), r.tlog_records);
    assert!(recs.iter().filter(|r| r.msg_id() == 84).count() > 100);
    assert!(recs.iter().any(|r| r.msg_id() == 330));
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn ardupilot_guided_takeoff_retried_until_ekf_ready_over_distance_sensors() {
    // GIVEN an ArduPilot-like peer refusing NAV_TAKEOFF for 2.5 s, lidar as 8 DISTANCE_SENSORs
    let mut c = FakeConfig::new(Profile::ArduPilot);
    c.obstacles = forest();
    c.wall_m = 12.0;
    c.ekf_ready_s = 2.5;
    let ap = FakeAutopilot::start(c).await;
    let r = fly_against(
        &ap,
        mission(Profile::ArduPilot, 20),
        &mut Clearance {
            always_forward: false,
        },
        None,
        std::future::pending(),
    )
    .await;
    assert_eq!(
        r.outcome,
        Outcome::Completed {
            interrupted: false,
            landed: true
        }
    );
    assert_eq!(r.stats.decisions, 20);
    assert_eq!(ap.hooks.contacts.load(Ordering::SeqCst), 0);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn stopped_lidar_holds_then_resumes() {
    // GIVEN a flight in open space
    let ap = Arc::new(FakeAutopilot::start(FakeConfig::new(Profile::Px4)).await);
    let hooks = ap.hooks.clone();
    let probe = tokio::spawn(async move {
        // WHEN the lidar stops for 2 s once the vehicle is flying
        while hooks.setpoints.load(Ordering::SeqCst) < 80 {
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
        hooks.lidar_off.store(true, Ordering::SeqCst);
        tokio::time::sleep(Duration::from_millis(800)).await;
        let v0 = hooks.state.lock().unwrap().pos;
        let n0 = hooks.setpoint_log.lock().unwrap().len();
        tokio::time::sleep(Duration::from_millis(1200)).await;
        let v1 = hooks.state.lock().unwrap().pos;
        let log = hooks.setpoint_log.lock().unwrap()[n0..].to_vec();
        hooks.lidar_off.store(false, Ordering::SeqCst);
        (v0, v1, log)
    });
    let r = fly_against(
        &ap,
        mission(Profile::Px4, 40),
        &mut Clearance {
            always_forward: true,
        },
        None,
        std::future::pending(),
    )
    .await;
    let (v0, v1, log) = probe.await.unwrap();
    // THEN while it was stale the vehicle held still under a constant, streamed setpoint
    let moved = ((v1[0] - v0[0]).powi(2) + (v1[1] - v0[1]).powi(2)).sqrt();
    assert!(moved < 0.05, "moved {moved} m without lidar");
    assert!(log.len() > 15, "kept streaming ({})", log.len());
    assert!(log.windows(2).all(|w| w[0] == w[1]));
    // and after it came back the flight finished
    assert_eq!(r.stats.decisions, 40);
    assert!(r.stats.lidar_stale_events >= 1);
}

/// A UDP relay between the companion and the peer that the test can cut.
struct Relay {
    addr: std::net::SocketAddr,
    cut: Arc<std::sync::atomic::AtomicBool>,
    task: tokio::task::JoinHandle<()>,
}

impl Relay {
    async fn start(to: std::net::SocketAddr) -> Relay {
        let front = Arc::new(tokio::net::UdpSocket::bind("127.0.0.1:0").await.unwrap());
        let back = Arc::new(tokio::net::UdpSocket::bind("127.0.0.1:0").await.unwrap());
        back.connect(to).await.unwrap();
        let addr = front.local_addr().unwrap();
        let cut = Arc::new(std::sync::atomic::AtomicBool::new(false));
        let (f, b, c) = (front.clone(), back.clone(), cut.clone());
        let task = tokio::spawn(async move {
            let mut client = None;
            let mut b1 = vec![0u8; 2048];
            let mut b2 = vec![0u8; 2048];
            loop {
                tokio::select! {
                    Ok((n, from)) = f.recv_from(&mut b1) => {
                        client = Some(from);
                        if !c.load(Ordering::SeqCst) { let _ = b.send(&b1[..n]).await; }
                    }
                    Ok(n) = b.recv(&mut b2) => {
                        if let (Some(cl), false) = (client, c.load(Ordering::SeqCst)) {
                            let _ = f.send_to(&b2[..n], cl).await;
                        }
                    }
                }
            }
        });
        Relay { addr, cut, task }
    }
}

impl Drop for Relay {
    fn drop(&mut self) {
        self.task.abort();
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_cut_link_stops_commanding_and_does_not_resume_after_the_failsafe() {
    // GIVEN a flight through a relay
    let ap = FakeAutopilot::start(FakeConfig::new(Profile::Px4)).await;
    let relay = Relay::start(ap.addr).await;
    let addr: Address = format!("udpout:{}", relay.addr).parse().unwrap();
    let (link, hb, id) = open_link(&addr, 1, None, None, 5.0).await;
    link.request_streams(Link::target_of(&id)).await.unwrap();
    let hooks = ap.hooks.clone();
    let cut = relay.cut.clone();
    let probe = tokio::spawn(async move {
        while hooks.setpoints.load(Ordering::SeqCst) < 150 {
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
        // WHEN the link is cut for 4 s (PX4 fails over to Hold after 1 s without setpoints)
        cut.store(true, Ordering::SeqCst);
        tokio::time::sleep(Duration::from_secs(4)).await;
        let mode_during = hooks.state.lock().unwrap().custom_mode;
        cut.store(false, Ordering::SeqCst);
        let n_back = hooks.setpoints.load(Ordering::SeqCst);
        tokio::time::sleep(Duration::from_secs(1)).await;
        (mode_during, n_back, hooks.setpoints.load(Ordering::SeqCst))
    });
    let r = fly(
        link.clone(),
        id,
        mission(Profile::Px4, 200),
        &mut Clearance {
            always_forward: true,
        },
        None,
        std::future::pending(),
    )
    .await
    .unwrap();
    let (mode_during, n_back, n_later) = probe.await.unwrap();
    hb.abort();
    // THEN the vehicle's own failsafe held it, and the companion yielded instead of resuming
    assert_eq!(mode_during, fake::PX4_LOITER);
    assert!(
        matches!(&r.outcome, Outcome::Yielded { reason } if reason.contains("AUTO.LOITER")),
        "{:?}",
        r.outcome
    );
    assert_eq!(r.stats.link_losses, 1);
    assert!(
        n_later - n_back <= 1,
        "no setpoints after the link came back ({n_back} -> {n_later})"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_pilot_mode_change_is_yielded_to() {
    for profile in [Profile::Px4, Profile::ArduPilot] {
        // GIVEN a flight
        let ap = FakeAutopilot::start(FakeConfig::new(profile)).await;
        let hooks = ap.hooks.clone();
        let probe = tokio::spawn(async move {
            while hooks.setpoints.load(Ordering::SeqCst) < 60 {
                tokio::time::sleep(Duration::from_millis(20)).await;
            }
            // WHEN the pilot (a second client, here the peer's hook) switches to a hold mode
            let m = if profile == Profile::Px4 {
                fake::PX4_POSCTL
            } else {
                5
            };
            *hooks.pilot_mode.lock().unwrap() = Some(m);
            tokio::time::sleep(Duration::from_millis(600)).await;
            let n = hooks.setpoints.load(Ordering::SeqCst);
            tokio::time::sleep(Duration::from_millis(1500)).await;
            (
                n,
                hooks.setpoints.load(Ordering::SeqCst),
                hooks.state.lock().unwrap().custom_mode,
            )
        });
        let kind = if profile == Profile::Px4 {
            Profile::Px4
        } else {
            Profile::ArduPilot
        };
        let r = fly_against(
            &ap,
            mission(kind, 200),
            &mut Clearance {
                always_forward: true,
            },
            None,
            std::future::pending(),
        )
        .await;
        let (n, n_later, mode) = probe.await.unwrap();
        // THEN the companion stopped at once, said why, and never took the mode back
        assert!(
            matches!(&r.outcome, Outcome::Yielded { reason } if reason.contains("someone else")),
            "{:?}",
            r.outcome
        );
        assert_eq!(n, n_later);
        assert_ne!(
            mode,
            if profile == Profile::Px4 {
                fake::PX4_OFFBOARD
            } else {
                4
            }
        );
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_shield_prevents_the_crash_a_forward_only_policy_would_make() {
    let run = |shield: bool| async move {
        // GIVEN a pole straight ahead and a policy that only goes forward
        let mut c = FakeConfig::new(Profile::Px4);
        c.obstacles = vec![(5.0, 0.0, 0.5)];
        let ap = FakeAutopilot::start(c).await;
        let mut m = mission(Profile::Px4, 10);
        m.shield = shield;
        let r = fly_against(
            &ap,
            m,
            &mut Clearance {
                always_forward: true,
            },
            None,
            std::future::pending(),
        )
        .await;
        (
            r,
            ap.vehicle().min_clearance_m,
            ap.hooks.contacts.load(Ordering::SeqCst),
        )
    };
    // WHEN the shield is on THEN it intervenes and the vehicle stays clear
    let (r, clearance, contacts) = run(true).await;
    assert!(r.stats.shield_interventions > 0);
    assert_eq!(contacts, 0);
    assert!(clearance > 0.5, "{clearance}");
    assert!(!r.shield_overrides_ne_m.is_empty());
    // WHEN it is off THEN the forward-only policy hits the pole
    let (r, _, contacts) = run(false).await;
    assert_eq!(r.stats.shield_interventions, 0);
    assert!(contacts > 0);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn no_setpoint_leaves_the_fence_and_ctrl_c_holds() {
    // GIVEN a fence 3 m ahead and a Ctrl-C after 4 s
    let ap = FakeAutopilot::start(FakeConfig::new(Profile::Px4)).await;
    let mut m = mission(Profile::Px4, 1000);
    m.land_at_end = false;
    let fence = Fence {
        north_min_m: -4.0,
        north_max_m: 3.0,
        east_min_m: -4.0,
        east_max_m: 4.0,
    };
    m.fence = Some(fence);
    let r = fly_against(
        &ap,
        m,
        &mut Clearance {
            always_forward: true,
        },
        None,
        async { tokio::time::sleep(Duration::from_secs(6)).await },
    )
    .await;
    // THEN every setpoint stayed inside, and the interrupt ended in Hold
    for (n, e) in ap.hooks.setpoint_log.lock().unwrap().iter() {
        assert!(fence.contains(&Vec3::new(*n, *e, 0.0)), "({n}, {e})");
    }
    assert!(r.stats.fence_interventions > 0);
    assert_eq!(
        r.outcome,
        Outcome::Completed {
            interrupted: true,
            landed: false
        }
    );
    tokio::time::sleep(Duration::from_millis(200)).await;
    assert_eq!(ap.vehicle().custom_mode, fake::PX4_LOITER);
}

#[test]
fn fly_refuses_a_bad_address_with_exit_code_2() {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_qavoid"))
        .args([
            "fly",
            "--connect",
            "udp-in:0.0.0.0",
            "--qtable",
            "nothing.json",
        ])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("bad MAVLink address `udp-in:0.0.0.0`"),
        "{err}"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_fly_command_flies_a_trained_table_and_writes_its_outputs() {
    // GIVEN a table trained with the library and a PX4-like peer
    let dir = tempfile::tempdir().unwrap();
    let table = dir.path().join("qtable.json");
    let opts = qavoid::offline::train::paper::TrainOptions::from_files(
        std::path::Path::new("configs/paper.toml"),
        None,
        3,
    )
    .unwrap();
    qavoid::offline::train::paper::train(&opts, &mut |_| {})
        .unwrap()
        .table
        .save(&table)
        .unwrap();
    let mut c = FakeConfig::new(Profile::Px4);
    c.obstacles = forest();
    c.wall_m = 12.0;
    let ap = FakeAutopilot::start(c).await;
    // WHEN `qavoid fly` runs as a process
    let (log, tlog, png) = (
        dir.path().join("d.jsonl"),
        dir.path().join("f.tlog"),
        dir.path().join("f.png"),
    );
    let mut cmd = std::process::Command::new(env!("CARGO_BIN_EXE_qavoid"));
    cmd.arg("fly")
        .args(["--connect", &ap.companion_address()])
        .arg("--qtable")
        .arg(&table)
        .args(["--steps", "8", "--land-at-end", "-v"])
        .arg("--log")
        .arg(&log)
        .arg("--tlog")
        .arg(&tlog)
        .arg("--picture")
        .arg(&png);
    let out = tokio::task::spawn_blocking(move || cmd.output().unwrap())
        .await
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    // THEN it exits 0 with a summary, one log line per decision, a readable tlog and a picture
    assert!(out.status.success(), "{stdout}\n{stderr}");
    assert!(stdout.contains("flight completed, landed"), "{stdout}");
    assert!(stdout.contains("decisions 8"), "{stdout}");
    assert!(
        stdout.contains("sense-to-act (lidar read -> setpoint sent"),
        "{stdout}"
    );
    assert!(stderr.contains("connected to PX4"), "{stderr}");
    assert!(stderr.contains("decision   1"), "{stderr}");
    let lines = std::fs::read_to_string(&log).unwrap();
    let decisions: Vec<serde_json::Value> = lines
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .filter(|v: &serde_json::Value| v["event"] == "decision")
        .collect();
    assert_eq!(decisions.len(), 8);
    assert!(decisions[0]["state_id"].as_u64().is_some());
    assert!(decisions[0]["next"]["pos_ned_m"].is_array());
    assert!(!qavoid_sitl::contract::tlog::read_checked(&tlog)
        .unwrap()
        .is_empty());
    assert!(std::fs::metadata(&png).unwrap().len() > 1000);
    assert_eq!(ap.hooks.contacts.load(Ordering::SeqCst), 0);
}
/// Against the built-in SITL (`qavoid_sitl::autopilot`), full fidelity: a table trained in the
/// test with the library's own trainer, the paper world, the PX4 and ArduPilot profiles.
mod sitl {
    use super::*;
    use qavoid::flight::mission::settings::FlightSettings;
    use qavoid::offline::train::paper::TrainOptions;
    use qavoid_sitl::autopilot::{Profile as ApProfile, RunStats, Server};

    use crate::support::{loopback_config, start, trained, Running};

    /// The SITL in `opts`' world at 4x: PX4 on one UDP link, ArduPilot on a TCP listener
    /// (as its SITL); the companion's address string and the running server.
    async fn serve(profile: ApProfile, opts: &TrainOptions) -> (String, Running) {
        let tcp = profile == ApProfile::ArduPilot;
        let links: &[&str] = if tcp { &[] } else { &["offboard"] };
        let mut cfg = loopback_config(profile, links, 4.0);
        if tcp {
            cfg.tcp_listen = Some("127.0.0.1:0".parse().unwrap());
        }
        let server = Server::bind(cfg, opts.world.clone(), opts.sim.clone())
            .await
            .unwrap();
        let running = start(server);
        let l = running
            .endpoints
            .links
            .iter()
            .find(|l| l.transport == if tcp { "tcp" } else { "udp" })
            .unwrap();
        let addr = format!("{}:{}", if tcp { "tcpout" } else { "udpout" }, l.local);
        (addr, running)
    }

    fn paper_mission(kind: Profile, opts: &TrainOptions, decisions: u32) -> MissionConfig {
        MissionConfig {
            autopilot: kind,
            ..qavoid::offline::env::mission_in(
                &FlightSettings::of(&opts.config),
                &opts.world,
                Some(decisions),
            )
        }
    }

    async fn fly_sitl(
        profile: ApProfile,
        decisions: u32,
        tlog: Option<&std::path::Path>,
    ) -> (FlightReport, RunStats) {
        let (opts, mut policy) = trained();
        let (addr, sitl) = serve(profile, &opts).await;
        let address: Address = addr.parse().unwrap();
        let (link, hb, id) = open_link(&address, 1, tlog, None, 10.0).await;
        let missing = link.request_streams(Link::target_of(&id)).await.unwrap();
        assert!(missing.is_empty(), "{missing:?}");
        let kind = if profile == ApProfile::Px4 {
            Profile::Px4
        } else {
            Profile::ArduPilot
        };
        assert_eq!(id.kind, kind);
        let r = fly(
            link.clone(),
            id,
            paper_mission(kind, &opts, decisions),
            &mut policy,
            None,
            std::future::pending(),
        )
        .await
        .unwrap();
        hb.abort();
        (r, sitl.stop().await)
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn px4_profile_fifty_decisions_in_the_paper_world_without_contact() {
        let dir = tempfile::tempdir().unwrap();
        let tlog = dir.path().join("px4.tlog");
        // GIVEN a trained table and the built-in SITL (PX4 profile) over loopback UDP
        // WHEN the companion takes off, flies 50 decisions and lands
        let (r, stats) = fly_sitl(ApProfile::Px4, 50, Some(&tlog)).await;
        // THEN it completed and landed, with no physical contact in the simulator
        assert_eq!(
            r.outcome,
            Outcome::Completed {
                interrupted: false,
                landed: true
            },
            "{:?}",
            r.stats
        );
        assert_eq!(r.stats.decisions, 50);
        assert_eq!(stats.collisions, 0, "{stats:?}");
        assert!(r.stats.distance_m > 25.0, "{}", r.stats.distance_m);
        assert!(stats.setpoints_accepted > 100);
        // and the companion's tlog reads back with every CRC good
        let recs = qavoid_sitl::contract::tlog::read_checked(&tlog).unwrap();
        assert!(recs
            .iter()
            .any(|x| x.component_id() == 191 && x.msg_id() == 84));
        assert!(recs
            .iter()
            .any(|x| x.component_id() == 1 && x.msg_id() == 330));
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn ardupilot_profile_fifty_decisions_over_tcp_without_contact() {
        // GIVEN the ArduPilot profile: TCP, streams on request, NAV_TAKEOFF refused until the
        // EKF is ready, lidar as eight DISTANCE_SENSOR sectors
        let (r, stats) = fly_sitl(ApProfile::ArduPilot, 50, None).await;
        assert_eq!(
            r.outcome,
            Outcome::Completed {
                interrupted: false,
                landed: true
            },
            "{:?}",
            r.stats
        );
        assert_eq!(r.stats.decisions, 50);
        assert_eq!(stats.collisions, 0, "{stats:?}");
    }
}
