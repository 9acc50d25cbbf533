//! The link layer over real loopback UDP: a scripted autopilot peer (`fake`), tlog read-back.
//!
//! `fake` is a small kinematic autopilot that speaks MAVLink like PX4 or ArduPilot (modes,
//! arming, the offboard stream rule and its failsafe, NAV_TAKEOFF refused before the "EKF" is
//! ready, SET_MESSAGE_INTERVAL, OBSTACLE_DISTANCE or ArduPilot's DISTANCE_SENSOR sectors) with
//! hooks a test uses to provoke the safety rules: stop the lidar, cut the link, change the mode
//! as a pilot would. The built-in SITL (`qavoid_sitl::autopilot`) is the full-fidelity peer;
//! this one is exact and fast, so the rules can be provoked at precise moments.

pub mod fake {
    use std::net::SocketAddr;
    use std::sync::atomic::{AtomicBool, AtomicU32, Ordering};
    use std::sync::{Arc, Mutex};
    use std::time::{Duration, Instant};

    use mavlink::dialects::ardupilotmega::*;
    use mavlink::{MavHeader, MavlinkReader};
    use tokio::net::UdpSocket;

    /// The firmware the fake imitates: the contract's profile, as the companion reads it.
    pub use qavoid_sitl::contract::profile::Profile;

    /// A vertical cylinder: (north, east, radius), metres.
    pub type Cylinder = (f64, f64, f64);

    #[derive(Debug, Clone)]
    pub struct FakeConfig {
        pub profile: Profile,
        pub obstacles: Vec<Cylinder>,
        /// Square walls at +-this (north and east), metres.
        pub wall_m: f64,
        pub start_ne: (f64, f64),
        pub start_yaw_rad: f64,
        pub speed_mps: f64,
        /// ArduPilot: NAV_TAKEOFF is refused before this many seconds.
        pub ekf_ready_s: f64,
    }

    impl FakeConfig {
        pub fn new(profile: Profile) -> Self {
            Self {
                profile,
                obstacles: Vec::new(),
                wall_m: 30.0,
                start_ne: (0.0, 0.0),
                start_yaw_rad: 0.0,
                speed_mps: 4.0,
                ekf_ready_s: 0.0,
            }
        }
    }

    /// What the test can observe and change.
    #[derive(Default)]
    pub struct Hooks {
        pub lidar_off: AtomicBool,
        /// Drop everything in and out (a cut link).
        pub cut: AtomicBool,
        /// A pilot's mode change (custom_mode), applied by the sim loop.
        pub pilot_mode: Mutex<Option<u32>>,
        pub contacts: AtomicU32,
        pub setpoints: AtomicU32,
        pub state: Mutex<Vehicle>,
        /// Positions of setpoints received (north, east).
        pub setpoint_log: Mutex<Vec<(f64, f64)>>,
        /// Companion heartbeats received (type, compid).
        pub companion_heartbeats: Mutex<Vec<(MavType, u8)>>,
    }

    #[derive(Debug, Clone, Default)]
    pub struct Vehicle {
        pub pos: [f64; 3],
        pub yaw: f64,
        pub armed: bool,
        pub custom_mode: u32,
        pub sp: Option<([f64; 3], f64)>,
        pub last_sp_s: f64,
        pub climb_to: Option<f64>,
        pub landing: bool,
        pub streams: bool,
        pub min_clearance_m: f64,
    }

    pub const PX4_OFFBOARD: u32 = 6 << 16;
    pub const PX4_POSCTL: u32 = 3 << 16;
    pub const PX4_LOITER: u32 = (4 << 16) | (3 << 24);
    pub const PX4_LAND: u32 = (4 << 16) | (6 << 24);

    pub struct FakeAutopilot {
        pub addr: SocketAddr,
        pub hooks: Arc<Hooks>,
        task: tokio::task::JoinHandle<()>,
    }

    impl Drop for FakeAutopilot {
        fn drop(&mut self) {
            self.task.abort();
        }
    }

    impl FakeAutopilot {
        pub async fn start(cfg: FakeConfig) -> FakeAutopilot {
            let sock = UdpSocket::bind("127.0.0.1:0").await.unwrap();
            let addr = sock.local_addr().unwrap();
            let hooks = Arc::new(Hooks::default());
            {
                let mut v = hooks.state.lock().unwrap();
                v.pos = [cfg.start_ne.0, cfg.start_ne.1, 0.0];
                v.yaw = cfg.start_yaw_rad;
                v.custom_mode = match cfg.profile {
                    Profile::Px4 => PX4_POSCTL,
                    Profile::ArduPilot => 0,
                };
                v.streams = cfg.profile == Profile::Px4;
                v.min_clearance_m = f64::INFINITY;
            }
            let task = tokio::spawn(run(sock, cfg, hooks.clone()));
            FakeAutopilot { addr, hooks, task }
        }

        /// The address the companion uses to reach it.
        pub fn companion_address(&self) -> String {
            format!("udpout:{}", self.addr)
        }

        pub fn vehicle(&self) -> Vehicle {
            self.hooks.state.lock().unwrap().clone()
        }
    }

    fn encode(seq: &mut u8, msg: &MavMessage) -> Vec<u8> {
        let mut buf = Vec::new();
        let h = MavHeader {
            system_id: 1,
            component_id: 1,
            sequence: *seq,
        };
        *seq = seq.wrapping_add(1);
        mavlink::write_v2_msg(&mut buf, h, msg).unwrap();
        buf
    }

    fn ray_range(cfg: &FakeConfig, p: (f64, f64), bearing: f64, max: f64) -> Option<f64> {
        let (dn, de) = (bearing.cos(), bearing.sin());
        let mut best = f64::INFINITY;
        for &(n, e, r) in &cfg.obstacles {
            let (fx, fy) = (p.0 - n, p.1 - e);
            let b = fx * dn + fy * de;
            let c = fx * fx + fy * fy - r * r;
            let disc = b * b - c;
            if disc >= 0.0 {
                let t = -b - disc.sqrt();
                if t >= 0.0 {
                    best = best.min(t);
                }
            }
        }
        let w = cfg.wall_m;
        for (d, o) in [(dn, p.0), (de, p.1)] {
            if d.abs() > 1e-12 {
                let t = if d > 0.0 { (w - o) / d } else { (-w - o) / d };
                if t >= 0.0 {
                    best = best.min(t);
                }
            }
        }
        (best < max).then_some(best)
    }

    fn clearance(cfg: &FakeConfig, p: (f64, f64)) -> f64 {
        let mut c = f64::INFINITY;
        for &(n, e, r) in &cfg.obstacles {
            c = c.min(((p.0 - n).powi(2) + (p.1 - e).powi(2)).sqrt() - r);
        }
        c.min(cfg.wall_m - p.0.abs()).min(cfg.wall_m - p.1.abs())
    }

    fn ack(cmd: MavCmd, result: MavResult) -> MavMessage {
        MavMessage::COMMAND_ACK(COMMAND_ACK_DATA {
            command: cmd,
            result,
            ..Default::default()
        })
    }

    async fn run(sock: UdpSocket, cfg: FakeConfig, hooks: Arc<Hooks>) {
        let t0 = Instant::now();
        let mut peer: Option<SocketAddr> = None;
        let mut seq = 0u8;
        let mut buf = vec![0u8; 2048];
        let mut tick = tokio::time::interval(Duration::from_millis(10));
        let mut n_tick = 0u64;
        loop {
            let mut replies: Vec<MavMessage> = Vec::new();
            tokio::select! {
                r = sock.recv_from(&mut buf) => {
                    let Ok((n, from)) = r else { continue };
                    if hooks.cut.load(Ordering::SeqCst) { continue; }
                    peer = Some(from);
                    let mut rd = MavlinkReader::new(&buf[..n]);
                    while let Ok((h, msg)) = rd.read_any_message::<MavMessage>() {
                        handle(&cfg, &hooks, &h, &msg, t0.elapsed().as_secs_f64(), &mut replies);
                    }
                }
                _ = tick.tick() => {
                    n_tick += 1;
                    step(&cfg, &hooks, 0.01, t0.elapsed().as_secs_f64());
                    telemetry(&cfg, &hooks, n_tick, t0.elapsed().as_secs_f64(), &mut replies);
                }
            }
            if hooks.cut.load(Ordering::SeqCst) {
                continue;
            }
            if let Some(p) = peer {
                for m in &replies {
                    let _ = sock.send_to(&encode(&mut seq, m), p).await;
                }
            }
        }
    }

    fn handle(
        cfg: &FakeConfig,
        hooks: &Hooks,
        h: &MavHeader,
        msg: &MavMessage,
        now: f64,
        out: &mut Vec<MavMessage>,
    ) {
        let mut v = hooks.state.lock().unwrap();
        let px4 = cfg.profile == Profile::Px4;
        match msg {
            MavMessage::HEARTBEAT(hb) => hooks
                .companion_heartbeats
                .lock()
                .unwrap()
                .push((hb.mavtype, h.component_id)),
            MavMessage::SET_POSITION_TARGET_LOCAL_NED(sp) => {
                hooks.setpoints.fetch_add(1, Ordering::SeqCst);
                hooks
                    .setpoint_log
                    .lock()
                    .unwrap()
                    .push((f64::from(sp.x), f64::from(sp.y)));
                v.sp = Some((
                    [f64::from(sp.x), f64::from(sp.y), f64::from(sp.z)],
                    f64::from(sp.yaw),
                ));
                v.last_sp_s = now;
            }
            MavMessage::COMMAND_LONG(c) => {
                let r = match c.command {
                    MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL => {
                        v.streams = true;
                        MavResult::MAV_RESULT_ACCEPTED
                    }
                    MavCmd::MAV_CMD_COMPONENT_ARM_DISARM => {
                        v.armed = c.param1 == 1.0;
                        MavResult::MAV_RESULT_ACCEPTED
                    }
                    MavCmd::MAV_CMD_DO_SET_MODE => {
                        let mode = if px4 {
                            ((c.param2 as u32) << 16) | ((c.param3 as u32) << 24)
                        } else {
                            c.param2 as u32
                        };
                        if px4 && mode == PX4_OFFBOARD && now - v.last_sp_s > 0.5 {
                            MavResult::MAV_RESULT_DENIED
                        } else {
                            v.custom_mode = mode;
                            if (px4 && mode == PX4_LAND) || (!px4 && mode == 9) {
                                v.landing = true;
                            }
                            MavResult::MAV_RESULT_ACCEPTED
                        }
                    }
                    MavCmd::MAV_CMD_NAV_TAKEOFF => {
                        if now < cfg.ekf_ready_s || !v.armed || v.custom_mode != 4 {
                            MavResult::MAV_RESULT_FAILED
                        } else {
                            v.climb_to = Some(f64::from(c.param7));
                            MavResult::MAV_RESULT_ACCEPTED
                        }
                    }
                    _ => MavResult::MAV_RESULT_UNSUPPORTED,
                };
                out.push(ack(c.command, r));
            }
            _ => {}
        }
    }

    fn step(cfg: &FakeConfig, hooks: &Hooks, dt: f64, now: f64) {
        let mut v = hooks.state.lock().unwrap();
        let px4 = cfg.profile == Profile::Px4;
        if let Some(m) = hooks.pilot_mode.lock().unwrap().take() {
            v.custom_mode = m;
        }
        // PX4's offboard-loss failsafe: 1 s without setpoints -> Hold.
        if px4 && v.custom_mode == PX4_OFFBOARD && now - v.last_sp_s > 1.0 {
            v.custom_mode = PX4_LOITER;
        }
        if v.landing {
            v.pos[2] = (v.pos[2] + 1.5 * dt).min(0.0);
            if v.pos[2] >= 0.0 {
                v.armed = false;
                v.landing = false;
            }
            return;
        }
        if !v.armed {
            return;
        }
        if let Some(alt) = v.climb_to {
            v.pos[2] = (v.pos[2] - 2.0 * dt).max(-alt);
            if (v.pos[2] + alt).abs() < 1e-6 {
                v.climb_to = None;
                v.sp = Some((v.pos, v.yaw));
            }
            return;
        }
        let commanding = if px4 {
            v.custom_mode == PX4_OFFBOARD
        } else {
            v.custom_mode == 4
        };
        let target = if commanding { v.sp } else { None };
        // Hold modes keep the position: no target.
        if let Some((sp, yaw)) = target {
            let d = [sp[0] - v.pos[0], sp[1] - v.pos[1], sp[2] - v.pos[2]];
            let n = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
            let s = (cfg.speed_mps * dt).min(n);
            if n > 1e-9 {
                for (p, dk) in v.pos.iter_mut().zip(d) {
                    *p += dk / n * s;
                }
            }
            let mut dy = yaw - v.yaw;
            while dy > std::f64::consts::PI {
                dy -= std::f64::consts::TAU;
            }
            while dy < -std::f64::consts::PI {
                dy += std::f64::consts::TAU;
            }
            let ys = 4.0 * dt;
            v.yaw += dy.clamp(-ys, ys);
        }
        let c = clearance(cfg, (v.pos[0], v.pos[1]));
        v.min_clearance_m = v.min_clearance_m.min(c);
        if c < 0.25 {
            hooks.contacts.fetch_add(1, Ordering::SeqCst);
        }
    }

    fn telemetry(cfg: &FakeConfig, hooks: &Hooks, n: u64, now: f64, out: &mut Vec<MavMessage>) {
        let v = hooks.state.lock().unwrap().clone();
        let ms = (now * 1000.0) as u32;
        if n.is_multiple_of(20) {
            let mut base = MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED;
            if v.armed {
                base |= MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED;
            }
            out.push(MavMessage::HEARTBEAT(HEARTBEAT_DATA {
                custom_mode: v.custom_mode,
                mavtype: MavType::MAV_TYPE_QUADROTOR,
                autopilot: match cfg.profile {
                    Profile::Px4 => MavAutopilot::MAV_AUTOPILOT_PX4,
                    Profile::ArduPilot => MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
                },
                base_mode: base,
                system_status: if v.armed {
                    MavState::MAV_STATE_ACTIVE
                } else {
                    MavState::MAV_STATE_STANDBY
                },
                mavlink_version: 3,
            }));
        }
        if !v.streams {
            return;
        }
        if n.is_multiple_of(3) {
            out.push(MavMessage::LOCAL_POSITION_NED(LOCAL_POSITION_NED_DATA {
                time_boot_ms: ms,
                x: v.pos[0] as f32,
                y: v.pos[1] as f32,
                z: v.pos[2] as f32,
                ..Default::default()
            }));
            out.push(MavMessage::ATTITUDE(ATTITUDE_DATA {
                time_boot_ms: ms,
                yaw: v.yaw as f32,
                ..Default::default()
            }));
        }
        if n.is_multiple_of(10) && !hooks.lidar_off.load(Ordering::SeqCst) {
            let p = (v.pos[0], v.pos[1]);
            match cfg.profile {
                Profile::Px4 => {
                    let mut d = [0u16; 72];
                    for (i, x) in d.iter_mut().enumerate() {
                        // Clockwise sector centre from the heading.
                        let cw = (2.5 + 5.0 * i as f64).to_radians();
                        *x = ray_range(cfg, p, v.yaw + cw, 8.0).map_or(801, |r| (r * 100.0) as u16);
                    }
                    out.push(MavMessage::OBSTACLE_DISTANCE(
                        qavoid::offline::fixtures::sitl_obstacle_distance((now * 1e6) as u64, d),
                    ));
                }
                Profile::ArduPilot => {
                    // One message per 45° sector: the nearest return inside it.
                    for k in 0..8u8 {
                        let mut best: Option<f64> = None;
                        for j in -22..=22 {
                            let cw = (f64::from(k) * 45.0 + f64::from(j)).to_radians();
                            if let Some(r) = ray_range(cfg, p, v.yaw + cw, 8.0) {
                                best = Some(best.map_or(r, |b: f64| b.min(r)));
                            }
                        }
                        out.push(MavMessage::DISTANCE_SENSOR(DISTANCE_SENSOR_DATA {
                            time_boot_ms: ms,
                            min_distance: 20,
                            max_distance: 800,
                            current_distance: best.map_or(800, |r| (r * 100.0) as u16),
                            id: 10 + k,
                            orientation: num_traits_from(k),
                            ..Default::default()
                        }));
                    }
                }
            }
        }
    }

    fn num_traits_from(k: u8) -> MavSensorOrientation {
        use MavSensorOrientation::*;
        [
            MAV_SENSOR_ROTATION_NONE,
            MAV_SENSOR_ROTATION_YAW_45,
            MAV_SENSOR_ROTATION_YAW_90,
            MAV_SENSOR_ROTATION_YAW_135,
            MAV_SENSOR_ROTATION_YAW_180,
            MAV_SENSOR_ROTATION_YAW_225,
            MAV_SENSOR_ROTATION_YAW_270,
            MAV_SENSOR_ROTATION_YAW_315,
        ][usize::from(k)]
    }
}

use std::time::Duration;

use fake::{FakeAutopilot, FakeConfig, Profile};
use qavoid::flight::link::address::Address;
use qavoid::flight::link::connection::Link;

#[tokio::test]
async fn connects_detects_the_autopilot_sends_heartbeats_and_gets_streams() {
    // GIVEN an ArduPilot-like peer that sends only HEARTBEAT until asked
    let ap = FakeAutopilot::start(FakeConfig::new(Profile::ArduPilot)).await;
    let dir = tempfile::tempdir().unwrap();
    let tlog = dir.path().join("flight.tlog");
    let addr: Address = ap.companion_address().parse().unwrap();
    // WHEN the companion connects
    let (link, hb, id) = crate::support::open_link(&addr, 1, Some(&tlog), None, 5.0).await;
    // THEN it detects ArduPilot and its streams arrive once requested
    assert_eq!(id.kind, qavoid_sitl::contract::profile::Profile::ArduPilot);
    let missing = link.request_streams(Link::target_of(&id)).await.unwrap();
    assert!(missing.is_empty(), "{missing:?}");
    tokio::time::sleep(Duration::from_millis(1200)).await;
    // and it sent HEARTBEATs as an onboard controller, compid 191
    let hbs = ap.hooks.companion_heartbeats.lock().unwrap().clone();
    assert!(hbs.len() >= 2, "{hbs:?}");
    assert!(hbs.iter().all(|(t, c)| *t
        == mavlink::dialects::ardupilotmega::MavType::MAV_TYPE_ONBOARD_CONTROLLER
        && *c == 191));
    // and the scan came from DISTANCE_SENSOR sectors
    {
        let now = link.shared.now_s();
        let mut t = link.shared.telemetry();
        assert!(t.refresh_scan(now));
        assert_eq!(t.scan.beams.len(), 8);
    }
    hb.abort();
    // and the tlog reads back with no bad packet, both directions present
    let n = link.flush_tlog().unwrap();
    let recs = qavoid_sitl::contract::tlog::read_checked(&tlog).unwrap();
    assert_eq!(recs.len() as u64, n);
    assert!(recs
        .iter()
        .any(|r| r.component_id() == 191 && r.msg_id() == 0));
    assert!(recs
        .iter()
        .any(|r| r.component_id() == 1 && r.msg_id() == 132));
    assert!(recs
        .windows(2)
        .all(|w| w[0].timestamp_us <= w[1].timestamp_us));
}

#[tokio::test]
async fn no_autopilot_is_a_clear_error_after_the_timeout() {
    // GIVEN a UDP port nobody answers on
    let silent = tokio::net::UdpSocket::bind("127.0.0.1:0").await.unwrap();
    let addr: Address = format!("udpout:{}", silent.local_addr().unwrap())
        .parse()
        .unwrap();
    let link = Link::open(&addr, 1, None, None).await.unwrap();
    // WHEN it waits 0.5 s THEN the error says what to check
    let e = link.wait_autopilot(0.5).await.unwrap_err().to_string();
    assert!(e.contains("no autopilot HEARTBEAT"), "{e}");
    assert!(e.contains("udpout:127.0.0.1:"), "{e}");
}

#[tokio::test]
async fn a_bad_address_is_a_clear_error() {
    let e = "udpin:localhost"
        .parse::<Address>()
        .unwrap_err()
        .to_string();
    assert!(e.contains("bad MAVLink address"), "{e}");
    // and a device that does not exist fails at open, naming it
    let addr: Address = "serial:/dev/does-not-exist-qavoid:57600".parse().unwrap();
    let e = match Link::open(&addr, 1, None, None).await {
        Ok(_) => panic!("opened a missing device"),
        Err(e) => e.to_string(),
    };
    assert!(e.contains("/dev/does-not-exist-qavoid"), "{e}");
}

#[test]
fn an_obstacle_on_the_left_over_mavlink_is_seen_in_x1_and_x4() {
    use qavoid::flight::sense::perception::{state_of, PerceptionConfig};
    // GIVEN our SITL's OBSTACLE_DISTANCE layout with a return 2 m away at 330° clockwise
    // (= 30° to the LEFT: element 65, centre 327.5°)
    let mut m = qavoid::offline::fixtures::sitl_obstacle_distance(1, [801; 72]);
    m.distances[65] = 200;
    let mut asm = qavoid::flight::link::lidar::ScanAssembler::new();
    asm.add_obstacle_distance(&m, 0.0, 0.0).unwrap();
    let mut scan = qavoid_sitl::contract::scan::Scan::default();
    assert!(asm.scan(0.0, &mut scan));
    // WHEN perception (the training code) reads it
    let s = state_of(&scan, &PerceptionConfig::default());
    // THEN the left area is near (x1 = 0), the right free (x2 = 2), the left outer zone h2
    // holds it (x4 = 1) and the right side sees nothing (x3 = 3)
    assert_eq!((s.x1, s.x2, s.x3, s.x4), (0, 2, 3, 1), "{s:?}");
    // and mirrored to 30° right (element 6, centre 32.5° clockwise) it flips sides
    m.distances[65] = 801;
    m.distances[6] = 200;
    m.time_usec = 2;
    asm.add_obstacle_distance(&m, 0.0, 0.1).unwrap();
    assert!(asm.scan(0.1, &mut scan));
    let s = state_of(&scan, &PerceptionConfig::default());
    assert_eq!((s.x1, s.x2, s.x3, s.x4), (2, 0, 1, 3), "{s:?}");
}

#[test]
fn fly_takes_the_mavsdk_and_pymavlink_address_forms_and_names_a_missing_scheme() {
    // GIVEN addresses as MAVSDK and pymavlink users write them, and a table that does not exist
    // (so a flight that got past the address stops at the table, on the ground)
    for addr in [
        "udpin://0.0.0.0:14540",
        "udpout://127.0.0.1:14580",
        "tcpout://127.0.0.1:5760",
        "udp://:14540",
        "udp://[::1]:14540",
        "udp:127.0.0.1:14540",
        "tcp:127.0.0.1:5760",
        "serial:///dev/ttyACM0:57600",
    ] {
        // WHEN fly is started with it
        let o = crate::support::qavoid(&["fly", "--connect", addr, "--qtable", "no/such/q.json"]);
        let e = crate::support::stderr(&o);
        // THEN the address is taken and the table is what stops it
        assert_eq!(o.status.code(), Some(2), "{addr}: {e}");
        assert!(!e.contains("bad MAVLink address"), "{addr}: {e}");
        assert!(e.contains("q.json"), "{addr}: {e}");
    }
    // AND an address without a scheme is named as such, with both meanings offered
    let o = crate::support::qavoid(&["fly", "--connect", "127.0.0.1:14540", "--qtable", "q.json"]);
    let e = crate::support::stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{e}");
    assert!(
        e.contains("missing the scheme")
            && e.contains("udpin:127.0.0.1:14540")
            && e.contains("udpout:127.0.0.1:14540"),
        "{e}"
    );
}
