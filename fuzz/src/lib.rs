//! The bodies of qavoid's fuzz targets, one public function per target, so that libFuzzer
//! (`fuzz_targets/*.rs`, through cargo-fuzz) and the seeded random runner (`random_inputs`)
//! run exactly the same code. Each body feeds bytes into a wire-facing path of the companion or
//! the SITL and `assert!`s what must hold; a panic is a finding.
//!
//! The glue here mirrors what the I/O tasks do with a received datagram (the companion's
//! `receive_task`, the SITL server's `on_packet`), calling the same library functions; the I/O
//! itself is held by the socket tests (`tests/it/robustness.rs`, `sitl/tests/it/robustness.rs`).

use std::io::Read;
use std::path::Path;

use mavlink::dialects::ardupilotmega::{
    self as mav, MavAutopilot, MavCmd, MavFrame, MavMessage, MavModeFlag, MavResult, MavState,
    MavType, PositionTargetTypemask,
};
use mavlink::{MavHeader, MavlinkReader, MavlinkVersion, Message};
use qavoid::flight::link::lidar::{obstacle_distance_beams, ScanAssembler, UNKNOWN_CM};
use qavoid::flight::link::telemetry::Telemetry;
use qavoid_sitl::autopilot::codec::Framer;
use qavoid_sitl::autopilot::commands::{decode_int, decode_long, Request};
use qavoid_sitl::autopilot::flight::{
    Actuation, Clock, FlightCommand, FlightLogic, FlightSettings, VehicleView, MAX_TAKEOFF_ALT_M,
};
use qavoid_sitl::autopilot::offboard::MAX_SETPOINT_POS_M;
use qavoid_sitl::autopilot::params::Params;
use qavoid_sitl::autopilot::streams::{Stream, StreamTable};
use qavoid_sitl::autopilot::Profile;
use qavoid_sitl::contract::geometry::Vec3;
use qavoid_sitl::contract::scan::Scan;

/// Reads little-endian pieces off the front of the fuzzer's bytes; runs dry into zeros.
struct Bytes<'a>(&'a [u8]);

impl<'a> Bytes<'a> {
    fn is_empty(&self) -> bool {
        self.0.is_empty()
    }
    fn u8(&mut self) -> u8 {
        let (b, rest) = self.0.split_first().map_or((0, &[][..]), |(b, r)| (*b, r));
        self.0 = rest;
        b
    }
    fn take(&mut self, n: usize) -> &'a [u8] {
        let n = n.min(self.0.len());
        let (a, b) = self.0.split_at(n);
        self.0 = b;
        a
    }
    fn f32(&mut self) -> f32 {
        let b = self.take(4);
        let mut a = [0u8; 4];
        a[..b.len()].copy_from_slice(b);
        f32::from_le_bytes(a)
    }
    fn f64(&mut self) -> f64 {
        let b = self.take(8);
        let mut a = [0u8; 8];
        a[..b.len()].copy_from_slice(b);
        f64::from_le_bytes(a)
    }
}

// ---------------------------------------------------------------------------------------------
// obstacle_distance_to_scan

fn assert_scan_sane(s: &Scan) {
    for b in &s.beams {
        assert!(
            b.angle_deg.is_finite() && b.angle_deg > -180.0 && b.angle_deg <= 180.0,
            "beam angle {b:?}"
        );
        if let Some(r) = b.range_m {
            assert!(
                r.is_finite() && (0.0..=655.35).contains(&r),
                "beam range {b:?}"
            );
        }
    }
    assert!(
        s.beams.windows(2).all(|w| w[0].angle_deg <= w[1].angle_deg),
        "scan not sorted"
    );
    assert!(s.max_range_m.is_finite() && s.max_range_m >= 0.0);
}

/// Target `obstacle_distance_to_scan`: the first 8 bytes are the vehicle yaw (any f64 bit
/// pattern, NaN included); then records of `[kind, len, payload...]`, each decoded as an
/// OBSTACLE_DISTANCE (kind even) or DISTANCE_SENSOR (kind odd) payload exactly as a CRC-valid
/// frame would carry it, and added to one [`ScanAssembler`] 50 ms apart.
///
/// Checks: never a panic; a rejected message is counted and leaves the merged scan as it was;
/// an accepted OBSTACLE_DISTANCE yields exactly one beam per element it can place (not
/// UINT16_MAX, within the first turn) and none for the others; every scan has finite, wrapped,
/// sorted angles and finite ranges.
pub fn obstacle_distance_to_scan(data: &[u8]) {
    let mut b = Bytes(data);
    let yaw_rad = b.f64();
    let mut asm = ScanAssembler::new();
    let mut beams = Vec::new();
    let mut t_s = 0.0;
    while !b.is_empty() {
        let kind = b.u8();
        let len = usize::from(b.u8());
        let payload = b.take(len);
        t_s += 0.05;
        let id = if kind % 2 == 0 { 330 } else { 132 };
        let Ok(msg) = MavMessage::parse(MavlinkVersion::V2, id, payload) else {
            continue;
        };
        let mut before = Scan::default();
        asm.scan(t_s, &mut before);
        let rejected = asm.rejected;
        let r = match &msg {
            MavMessage::OBSTACLE_DISTANCE(m) => {
                let direct = obstacle_distance_beams(m, yaw_rad, t_s, &mut beams);
                if direct.is_ok() {
                    let inc = if m.increment_f != 0.0 {
                        f64::from(m.increment_f)
                    } else {
                        f64::from(m.increment)
                    };
                    let n = ((360.0 / inc + 1e-9).floor() as usize).clamp(1, m.distances.len());
                    let placeable = m.distances[..n]
                        .iter()
                        .filter(|d| **d != UNKNOWN_CM)
                        .count();
                    assert_eq!(beams.len(), placeable, "beams made up or lost: {m:?}");
                } else {
                    assert!(beams.is_empty());
                }
                let r = asm.add_obstacle_distance(m, yaw_rad, t_s);
                assert_eq!(r.is_ok(), direct.is_ok());
                r
            }
            MavMessage::DISTANCE_SENSOR(m) => asm.add_distance_sensor(m, t_s),
            _ => Ok(()),
        };
        let mut after = Scan::default();
        asm.scan(t_s, &mut after);
        assert_scan_sane(&after);
        if r.is_err() {
            assert_eq!(asm.rejected, rejected + 1, "a rejection not counted");
            assert_eq!(
                after.beams, before.beams,
                "a rejected message changed the scan"
            );
        }
    }
}

// ---------------------------------------------------------------------------------------------
// sitl_setpoint_and_command

fn at(t: f64) -> Clock {
    Clock {
        sim_s: t,
        wall_s: t,
    }
}

fn ground() -> VehicleView {
    VehicleView {
        pos_ned_m: Vec3::new(1.0, -2.0, 0.0),
        vel_ned_mps: Vec3::zeros(),
        yaw_rad: 0.3,
        on_ground: true,
        crashed: false,
    }
}

fn position_sp(x: f32, y: f32, z: f32, yaw: f32) -> mav::SET_POSITION_TARGET_LOCAL_NED_DATA {
    mav::SET_POSITION_TARGET_LOCAL_NED_DATA {
        x,
        y,
        z,
        yaw,
        type_mask: PositionTargetTypemask::from_bits_retain(0x09F8),
        coordinate_frame: MavFrame::MAV_FRAME_LOCAL_NED,
        target_system: 1,
        target_component: 1,
        ..Default::default()
    }
}

/// The logic booted, past the estimator warm-up, then (by `state`) armed, or flying in the
/// companion's mode at 2.5 m. Returns it with its time and the vehicle it sees.
fn sitl_logic(profile: Profile, state: u8) -> (FlightLogic, f64, VehicleView) {
    let mut f = FlightLogic::new(
        Params::defaults(profile),
        FlightSettings::default(),
        0.0,
        &ground(),
    );
    let mut t = 6.0;
    f.update(at(t), &ground());
    let mut v = ground();
    let arm = FlightCommand::Arm { force: false };
    match state % 3 {
        0 => {}
        1 => {
            f.command(arm, at(t), &v);
        }
        _ => {
            let mode = match profile {
                Profile::Px4 => 6.0,
                Profile::ArduPilot => 4.0,
            };
            let set_mode = FlightCommand::SetMode {
                base: 1.0,
                custom: mode,
                sub: 0.0,
            };
            if profile == Profile::ArduPilot {
                f.command(set_mode, at(t), &v);
            }
            f.command(arm, at(t), &v);
            for _ in 0..25 {
                t += 0.05;
                let _ = f.setpoint(&position_sp(1.0, -2.0, -2.5, 0.0), at(t), &v);
            }
            if profile == Profile::Px4 {
                f.command(set_mode, at(t), &v);
            } else {
                f.command(FlightCommand::Takeoff { param7: 2.5 }, at(t), &v);
            }
            v.pos_ned_m.z = -2.5;
            v.on_ground = false;
            for _ in 0..300 {
                t += 0.01;
                f.update(at(t), &v);
            }
        }
    }
    f.take_notices();
    (f, t, v)
}

fn assert_actuation_sane(a: &Actuation) {
    let s = &a.setpoint;
    for v in [s.pos_ned_m, s.vel_ned_mps, s.acc_ned_mps2]
        .into_iter()
        .flatten()
    {
        assert!(
            v.iter().all(|c| c.is_finite()),
            "non-finite actuation {a:?}"
        );
    }
    if let Some(p) = s.pos_ned_m {
        let lim = MAX_SETPOINT_POS_M.max(MAX_TAKEOFF_ALT_M) + 10.0;
        assert!(p.iter().all(|c| c.abs() <= lim), "absurd position {a:?}");
    }
    for v in [s.yaw_rad, s.yaw_rate_radps].into_iter().flatten() {
        assert!(v.is_finite(), "non-finite yaw {a:?}");
    }
}

/// `f` and `snapshot` behave the same for the next `steps` control steps.
fn assert_same_future(
    f: &mut FlightLogic,
    snapshot: &mut FlightLogic,
    t0: f64,
    v: &VehicleView,
    steps: usize,
) {
    for k in 1..=steps {
        let c = at(t0 + 0.02 * k as f64);
        assert_eq!(
            f.update(c, v),
            snapshot.update(c, v),
            "bad input changed the vehicle"
        );
        assert_eq!(f.mode(), snapshot.mode());
        assert_eq!(f.armed(), snapshot.armed());
        assert_eq!(f.heartbeat(), snapshot.heartbeat());
    }
}

/// What the SITL server does with one decoded message, minus the I/O: the pure handlers it
/// calls, with the checks that bad input is refused and changes nothing. Returns the
/// COMMAND_ACK result for commands.
fn sitl_handle(
    f: &mut FlightLogic,
    streams: &mut StreamTable,
    msg: &MavMessage,
    t: f64,
    v: &VehicleView,
) -> Option<MavResult> {
    let flight = |f: &mut FlightLogic, fc: FlightCommand| -> MavResult {
        let mut snapshot = f.clone();
        let r = f.command(fc, at(t), v);
        if r != MavResult::MAV_RESULT_ACCEPTED {
            assert!(
                matches!(
                    r,
                    MavResult::MAV_RESULT_DENIED | MavResult::MAV_RESULT_FAILED
                ),
                "{fc:?}: {r:?}"
            );
            f.take_notices();
            snapshot.take_notices();
            assert_eq!(
                format!("{f:?}"),
                format!("{snapshot:?}"),
                "refused {fc:?} changed the state"
            );
        }
        r
    };
    let request = |f: &mut FlightLogic, streams: &mut StreamTable, r: Request| match r {
        Request::Flight(fc) => flight(f, fc),
        Request::SetMessageInterval {
            msg_id,
            interval_us,
        } => {
            let before = format!("{streams:?}");
            match streams.set_interval(msg_id, interval_us, t) {
                Ok(s) => {
                    let iv = streams.interval_s(s);
                    assert!(iv.is_none_or(|iv| iv.is_finite() && iv >= 1e-3), "{iv:?}");
                    MavResult::MAV_RESULT_ACCEPTED
                }
                Err(_) => {
                    assert_eq!(format!("{streams:?}"), before);
                    MavResult::MAV_RESULT_DENIED
                }
            }
        }
        Request::RequestMessage { .. } => MavResult::MAV_RESULT_ACCEPTED,
        // The server answers it from the stored mission (none in this harness): DENIED.
        Request::SetMissionCurrent { .. } => MavResult::MAV_RESULT_DENIED,
        Request::Unsupported => MavResult::MAV_RESULT_UNSUPPORTED,
    };
    match msg {
        MavMessage::COMMAND_LONG(c) => Some(request(f, streams, decode_long(c))),
        MavMessage::COMMAND_INT(c) => Some(request(f, streams, decode_int(c))),
        #[allow(deprecated)] // SET_MODE: superseded, still sent by pymavlink / MAVProxy.
        MavMessage::SET_MODE(s) => Some(flight(
            f,
            FlightCommand::SetModePacked {
                custom_mode: s.custom_mode,
            },
        )),
        MavMessage::SET_POSITION_TARGET_LOCAL_NED(s) => {
            let mut snapshot = f.clone();
            let before = f.counters;
            match f.setpoint(s, at(t), v) {
                Err(_) => {
                    assert_eq!(f.counters.setpoints_rejected, before.setpoints_rejected + 1);
                    assert_same_future(f, &mut snapshot, t, v, 2);
                }
                Ok(()) => {
                    assert_eq!(f.counters.setpoints_accepted, before.setpoints_accepted + 1);
                }
            }
            None
        }
        _ => None,
    }
}

/// Target `sitl_setpoint_and_command`: byte 0 picks the profile (bit 0) and the start state
/// (disarmed, armed, flying in OFFBOARD / GUIDED); then records `[op, ...]`: a
/// SET_POSITION_TARGET_LOCAL_NED, COMMAND_LONG, COMMAND_INT or SET_MODE payload (`[op, len,
/// payload...]`, decoded as a CRC-valid frame would be), a position setpoint from four raw
/// f32s (x, y, z, yaw: reaches the accepted paths quickly), or a control step of `byte` ms.
///
/// Checks: never a panic; a rejected setpoint is counted and the next control steps equal a
/// copy that never saw it; a refused command is DENIED / FAILED and leaves the whole state
/// machine equal to such a copy; a refused SET_MESSAGE_INTERVAL leaves the stream table as it
/// was; every actuation ever produced is finite and within the setpoint limits.
pub fn sitl_setpoint_and_command(data: &[u8]) {
    let mut b = Bytes(data);
    let head = b.u8();
    let profile = if head & 1 == 0 {
        Profile::Px4
    } else {
        Profile::ArduPilot
    };
    let (mut f, mut t, mut v) = sitl_logic(profile, head >> 1);
    let mut streams = StreamTable::new(&[(Stream::Attitude, 10.0)], &[]);
    let mut last: Option<Actuation> = None;
    while !b.is_empty() {
        let op = b.u8() % 6;
        let msg = match op {
            0..=3 => {
                let id = [84, 76, 75, 11][usize::from(op)];
                let len = usize::from(b.u8());
                MavMessage::parse(MavlinkVersion::V2, id, b.take(len)).ok()
            }
            4 => Some(MavMessage::SET_POSITION_TARGET_LOCAL_NED(position_sp(
                b.f32(),
                b.f32(),
                b.f32(),
                b.f32(),
            ))),
            _ => {
                t += 0.001 * f64::from(b.u8()) + 0.001;
                let a = f.update(at(t), &v);
                assert_actuation_sane(&a);
                last = Some(a);
                None
            }
        };
        if let Some(m) = msg {
            sitl_handle(&mut f, &mut streams, &m, t, &v);
        }
        // The vehicle follows what it was last told, up to 0.5 m per record.
        if let Some(a) = last.filter(|a| a.motors_on) {
            if let Some(p) = a.setpoint.pos_ned_m {
                let d = p - v.pos_ned_m;
                let n = d.norm();
                if n > 0.0 {
                    v.pos_ned_m += d * (0.5 / n).min(1.0);
                }
            }
        } else if v.pos_ned_m.z < 0.0 {
            v.pos_ned_m.z = (v.pos_ned_m.z + 0.5).min(0.0);
        }
        v.on_ground = v.pos_ned_m.z >= -0.01;
        f.take_notices();
    }
}

// ---------------------------------------------------------------------------------------------
// mavlink_frame_parse

/// A MAVLink 2 frame from `system_id`, component 1 (the simulator crate's fixture).
fn frame(system_id: u8, msg: &MavMessage) -> Vec<u8> {
    qavoid_sitl::fixtures::frame(system_id, 1, 0, msg)
}

/// Good PX4 HEARTBEATs and OBSTACLE_DISTANCEs (our SITL's layout, one return at 2 m).
fn good_autopilot_frames(system_id: u8) -> Vec<u8> {
    let hb = MavMessage::HEARTBEAT(mav::HEARTBEAT_DATA {
        custom_mode: 0,
        mavtype: MavType::MAV_TYPE_QUADROTOR,
        autopilot: MavAutopilot::MAV_AUTOPILOT_PX4,
        base_mode: MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
        system_status: MavState::MAV_STATE_STANDBY,
        mavlink_version: 3,
    });
    let mut distances = [801u16; 72];
    distances[0] = 200;
    let od = MavMessage::OBSTACLE_DISTANCE(mav::OBSTACLE_DISTANCE_DATA {
        time_usec: u64::MAX / 2,
        distances,
        min_distance: 10,
        max_distance: 800,
        increment: 5,
        increment_f: 5.0,
        angle_offset: 2.5,
        frame: MavFrame::MAV_FRAME_BODY_FRD,
        ..Default::default()
    });
    // Three pairs: the companion ignores lidar until a HEARTBEAT identified the autopilot, and
    // a partial frame at the end of garbage may hold the first pair.
    let mut out = Vec::new();
    for _ in 0..3 {
        out.extend_from_slice(&frame(system_id, &hb));
        out.extend_from_slice(&frame(system_id, &od));
    }
    out
}

/// The companion's receive path on a byte stream (its UDP reader is a stream across
/// datagrams): rust-mavlink's reader, `MavMessage::parse`, `Telemetry::on_message`, as
/// `receive_task` does. Returns how many CRC-valid frames it read.
fn companion_receive(source: impl Read, telemetry: &mut Telemetry, now_s: f64) -> usize {
    let mut reader = MavlinkReader::new(source);
    let mut frames = 0;
    // Each frame consumes at least 8 bytes and the reader ends at EOF; the bound is a guard
    // against a reader that stops making progress, which would itself be a finding (a hang).
    for _ in 0..1_000_000 {
        let raw = match reader.read_any_raw_message::<MavMessage>() {
            Ok(raw) => raw,
            Err(_) => return frames,
        };
        frames += 1;
        let Ok(msg) = MavMessage::parse(raw.version(), raw.message_id(), raw.payload()) else {
            continue;
        };
        let header = MavHeader {
            system_id: raw.system_id(),
            component_id: raw.component_id(),
            sequence: raw.sequence(),
        };
        telemetry.on_message(&header, &msg, now_s);
    }
    panic!("the companion's reader made no progress (a hang)");
}

/// Target `mavlink_frame_parse`: raw bytes into both endpoints' parse paths.
///
/// - Companion: the bytes as its UDP stream, then good autopilot frames behind them. Checks:
///   no panic or hang; telemetry holds only finite poses and yaws and a sane scan; the good
///   OBSTACLE_DISTANCE behind the garbage is still accepted (it keeps working).
/// - SITL: the bytes as one UDP datagram into its [`Framer`] (and as a TCP stream), every
///   packet through the pure handlers, then a good COMMAND_LONG. Checks: no panic or hang,
///   bad bytes counted, the good command comes out whole afterwards (it keeps answering),
///   and bad input changes the autopilot only as its handlers allow (see
///   [`sitl_setpoint_and_command`]).
pub fn mavlink_frame_parse(data: &[u8]) {
    // Companion.
    let mut alone = Telemetry::new(None);
    companion_receive(data, &mut alone, 1.0);
    if let Some(p) = alone.pos_ned_m {
        assert!(p.iter().all(|c| c.is_finite()), "{p:?}");
    }
    if let Some(y) = alone.yaw_rad {
        assert!(y.is_finite());
    }
    alone.refresh_scan(1.0);
    assert_scan_sane(&alone.scan);
    let system = alone.want_system.unwrap_or(1);
    let accepted_alone = alone.lidar.accepted;
    let mut then_good = Telemetry::new(None);
    let good = good_autopilot_frames(system);
    companion_receive(data.chain(&good[..]), &mut then_good, 1.0);
    assert!(
        then_good.lidar.accepted > accepted_alone,
        "a good OBSTACLE_DISTANCE after the garbage was lost ({} vs {accepted_alone})",
        then_good.lidar.accepted
    );
    assert!(then_good.refresh_scan(1.0));
    assert_scan_sane(&then_good.scan);

    // SITL.
    let (mut f, t, v) = sitl_logic(Profile::Px4, 2);
    let mut streams = StreamTable::new(&[(Stream::Attitude, 10.0)], &[]);
    let good_cmd = frame(
        255,
        &MavMessage::COMMAND_LONG(mav::COMMAND_LONG_DATA {
            command: MavCmd::MAV_CMD_REQUEST_MESSAGE,
            target_system: 1,
            target_component: 1,
            ..Default::default()
        }),
    );
    let is_good = |p: &qavoid_sitl::autopilot::codec::Incoming| {
        p.packet == good_cmd && matches!(p.message, Some(MavMessage::COMMAND_LONG(_)))
    };
    // As a UDP datagram: whatever is left over is dropped; the next datagram starts clean.
    let mut framer = Framer::new();
    framer.push(data);
    let mut packets = 0;
    while let Some(p) = framer.next_packet() {
        packets += 1;
        assert!(p.packet.len() <= 280 && p.payload.len() <= 255);
        if let Some(m) = &p.message {
            sitl_handle(&mut f, &mut streams, m, t, &v);
        }
        assert!(packets <= data.len(), "the framer made no progress");
    }
    framer.clear_partial();
    assert!(
        packets > 0 || data.is_empty() || framer.bad_packets > 0,
        "bytes neither parsed nor counted"
    );
    framer.push(&good_cmd);
    let p = framer.next_packet().expect("a good datagram after garbage");
    assert!(is_good(&p), "{p:?}");
    assert_actuation_sane(&f.update(at(t + 0.02), &v));
    // As a TCP stream: good frames right behind the garbage still come out. (A partial frame
    // at the end of the garbage holds the stream until its declared length has arrived, as
    // every stream parser must: enough good frames follow to fill the longest one.)
    let mut framer = Framer::new();
    framer.push(data);
    for _ in 0..8 {
        framer.push(&good_cmd);
    }
    let mut found = false;
    let mut n = 0;
    while let Some(p) = framer.next_packet() {
        found |= is_good(&p);
        n += 1;
        assert!(n <= data.len() + 8, "the framer made no progress");
    }
    assert!(
        found,
        "a good frame behind the garbage on a stream was lost"
    );
}

// ---------------------------------------------------------------------------------------------
// file_parse (the Q-table and TOML loaders, on the text a file could hold)

/// Target `file_parse`: the bytes as the text of a Q-table JSON file, a paper config TOML and
/// a world TOML. Checks: never a panic; every error names the file.
pub fn file_parse(data: &[u8]) {
    let text = String::from_utf8_lossy(data);
    let q = Path::new("fuzz-q.json");
    if let Err(e) = qavoid::flight::policy::table::DesignTable::from_json(&text, q) {
        assert!(e.to_string().contains("fuzz-q.json"), "{e}");
    }
    let c = Path::new("fuzz-config.toml");
    match qavoid_sitl::contract::config::parse_toml::<qavoid::config::PaperConfig>(&text, c) {
        Ok(cfg) => {
            if let Err(e) = cfg.validate(c) {
                assert!(e.to_string().contains("fuzz-config.toml"), "{e}");
            }
        }
        Err(e) => assert!(e.to_string().contains("fuzz-config.toml"), "{e}"),
    }
    let w = Path::new("fuzz-world.toml");
    match qavoid_sitl::contract::config::parse_toml::<qavoid_sitl::world::World>(&text, w) {
        Ok(world) => {
            if let Err(e) = world.validate(w) {
                assert!(e.to_string().contains("fuzz-world.toml"), "{e}");
            }
        }
        Err(e) => assert!(e.to_string().contains("fuzz-world.toml"), "{e}"),
    }
}

/// Every target by name, for the random runner.
pub const TARGETS: [(&str, fn(&[u8])); 4] = [
    ("obstacle_distance_to_scan", obstacle_distance_to_scan),
    ("sitl_setpoint_and_command", sitl_setpoint_and_command),
    ("mavlink_frame_parse", mavlink_frame_parse),
    ("file_parse", file_parse),
];

// ---------------------------------------------------------------------------------------------
// Seeds: one good input per target (written to `seeds/` by `random_inputs --write-seeds`, and
// the starting points the random runner mutates).

fn payload(msg: &MavMessage) -> Vec<u8> {
    let mut buf = [0u8; 280];
    let n = msg.ser(MavlinkVersion::V2, &mut buf);
    buf[..n].to_vec()
}

fn record(out: &mut Vec<u8>, op: u8, msg: &MavMessage) {
    let p = payload(msg);
    out.push(op);
    out.push(p.len() as u8);
    out.extend_from_slice(&p);
}

/// Good inputs for `target`: the paths a real peer takes, for the fuzzer to start from.
pub fn seeds(target: &str) -> Vec<Vec<u8>> {
    let command = |command, p1: f32, p2: f32, p7: f32| {
        MavMessage::COMMAND_LONG(mav::COMMAND_LONG_DATA {
            command,
            param1: p1,
            param2: p2,
            param7: p7,
            target_system: 1,
            target_component: 1,
            ..Default::default()
        })
    };
    let sp = MavMessage::SET_POSITION_TARGET_LOCAL_NED(position_sp(3.0, -2.0, -2.5, 0.2));
    match target {
        "obstacle_distance_to_scan" => {
            let mut s = 0.0f64.to_le_bytes().to_vec();
            let good = good_autopilot_frames(1);
            let mut r = MavlinkReader::new(&good[..]);
            while let Ok(raw) = r.read_any_raw_message::<MavMessage>() {
                if raw.message_id() == 330 {
                    s.push(0);
                    s.push(raw.payload().len() as u8);
                    s.extend_from_slice(raw.payload());
                }
            }
            let ds = MavMessage::DISTANCE_SENSOR(mav::DISTANCE_SENSOR_DATA {
                time_boot_ms: 10,
                min_distance: 20,
                max_distance: 1000,
                current_distance: 300,
                ..Default::default()
            });
            record(&mut s, 1, &ds);
            vec![s]
        }
        "sitl_setpoint_and_command" => {
            let mut flying = vec![4u8];
            record(&mut flying, 0, &sp);
            flying.push(5);
            flying.push(20);
            record(
                &mut flying,
                1,
                &command(MavCmd::MAV_CMD_NAV_LAND, 0.0, 0.0, 0.0),
            );
            flying.push(5);
            flying.push(200);
            let mut ground = vec![0u8];
            record(
                &mut ground,
                1,
                &command(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, 1.0, 0.0, 0.0),
            );
            record(
                &mut ground,
                1,
                &command(MavCmd::MAV_CMD_NAV_TAKEOFF, 0.0, 0.0, f32::NAN),
            );
            ground.push(5);
            ground.push(100);
            vec![flying, ground]
        }
        "mavlink_frame_parse" => {
            let mut s = good_autopilot_frames(1);
            s.extend_from_slice(&frame(
                255,
                &command(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, 1.0, 0.0, 0.0),
            ));
            s.extend_from_slice(&frame(255, &sp));
            vec![s]
        }
        "file_parse" => vec![
            include_bytes!("../../configs/paper.toml").to_vec(),
            include_bytes!("../../configs/worlds/paper.toml").to_vec(),
            br#"{"format": "qavoid-qtable", "format_version": 1}"#.to_vec(),
        ],
        _ => Vec::new(),
    }
}
