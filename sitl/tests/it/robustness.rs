//! Bad input never panics and changes nothing it should not (issue 6): property tests on the
//! SITL's pure handlers (SET_POSITION_TARGET_LOCAL_NED, COMMAND_LONG / COMMAND_INT, SET_MODE,
//! SET_MESSAGE_INTERVAL) with NaN, infinite and absurd values, and random, truncated and
//! garbled datagrams into a running server over loopback.
//!
//! "Unaffected" is checked two ways: a refused command leaves the whole state machine equal
//! (its `Debug` image, once the STATUSTEXT queue is drained) to a copy that never saw it; a
//! rejected setpoint (which only bumps a counter and the notice rate limiter) makes the next
//! control steps produce exactly the copy's actuation, mode and heartbeat.

use std::sync::Arc;
use std::time::Duration;

use crate::support::{command_long_data, sim_server, square_world};
use mav::{MavCmd, MavFrame, MavMessage, MavResult, PositionTargetTypemask};
use mavlink::dialects::ardupilotmega as mav;
use proptest::prelude::*;
use qavoid_sitl::autopilot::codec::Encoder;
use qavoid_sitl::autopilot::commands::{decode_int, decode_long, Request};
use qavoid_sitl::autopilot::flight::{
    Actuation, Clock, FlightCommand, FlightLogic, FlightSettings, VehicleView, MAX_TAKEOFF_ALT_M,
};
use qavoid_sitl::autopilot::offboard::{SetpointReject, MAX_SETPOINT_POS_M};
use qavoid_sitl::autopilot::params::Params;
use qavoid_sitl::autopilot::streams::{Stream, StreamTable};
use qavoid_sitl::autopilot::Profile;
use qavoid_sitl::contract::geometry::Vec3;
use qavoid_sitl::fixtures::bad_datagram;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

// ---------------------------------------------------------------------------------------------
// Vehicle states to throw bad input at.

fn ground() -> VehicleView {
    VehicleView {
        pos_ned_m: Vec3::new(1.0, -2.0, 0.0),
        vel_ned_mps: Vec3::zeros(),
        yaw_rad: 0.3,
        on_ground: true,
        crashed: false,
    }
}

fn hovering() -> VehicleView {
    VehicleView {
        pos_ned_m: Vec3::new(1.0, -2.0, -2.5),
        on_ground: false,
        ..ground()
    }
}

fn at(t: f64) -> Clock {
    Clock {
        sim_s: t,
        wall_s: t,
    }
}

fn position_sp(x: f32, y: f32, z: f32) -> mav::SET_POSITION_TARGET_LOCAL_NED_DATA {
    mav::SET_POSITION_TARGET_LOCAL_NED_DATA {
        x,
        y,
        z,
        type_mask: PositionTargetTypemask::from_bits_retain(0x09F8),
        coordinate_frame: MavFrame::MAV_FRAME_LOCAL_NED,
        target_system: 1,
        target_component: 1,
        ..Default::default()
    }
}

/// Which state the logic is in when the bad input arrives.
#[derive(Debug, Clone, Copy)]
enum State {
    /// Booted, estimator ready, disarmed on the ground.
    Disarmed,
    /// Armed, idling on the ground.
    Armed,
    /// Flying in the companion's mode (PX4 OFFBOARD / ArduPilot GUIDED), hovering at 2.5 m.
    Flying,
}

/// The logic in `state`, the time it is at, and the vehicle it sees.
fn logic_in(profile: Profile, state: State) -> (FlightLogic, f64, VehicleView) {
    let mut f = FlightLogic::new(
        Params::defaults(profile),
        FlightSettings::default(),
        0.0,
        &ground(),
    );
    // Past both estimators' warm-up (PX4 1 s, ArduPilot SIM_EKF_READY_S 5 s).
    let mut t = 6.0;
    f.update(at(t), &ground());
    let arm = FlightCommand::Arm { force: false };
    match (state, profile) {
        (State::Disarmed, _) => {}
        (State::Armed, _) => {
            assert_eq!(
                f.command(arm, at(t), &ground()),
                MavResult::MAV_RESULT_ACCEPTED
            );
        }
        (State::Flying, Profile::Px4) => {
            assert_eq!(
                f.command(arm, at(t), &ground()),
                MavResult::MAV_RESULT_ACCEPTED
            );
            for _ in 0..25 {
                t += 0.05;
                f.setpoint(&position_sp(1.0, -2.0, -2.5), at(t), &ground())
                    .unwrap();
            }
            let offboard = FlightCommand::SetMode {
                base: 1.0,
                custom: 6.0,
                sub: 0.0,
            };
            assert_eq!(
                f.command(offboard, at(t), &ground()),
                MavResult::MAV_RESULT_ACCEPTED
            );
            t += 0.01;
            f.update(at(t), &hovering());
        }
        (State::Flying, Profile::ArduPilot) => {
            let guided = FlightCommand::SetMode {
                base: 1.0,
                custom: 4.0,
                sub: 0.0,
            };
            assert_eq!(
                f.command(guided, at(t), &ground()),
                MavResult::MAV_RESULT_ACCEPTED
            );
            assert_eq!(
                f.command(arm, at(t), &ground()),
                MavResult::MAV_RESULT_ACCEPTED
            );
            let takeoff = FlightCommand::Takeoff { param7: 2.5 };
            assert_eq!(
                f.command(takeoff, at(t), &ground()),
                MavResult::MAV_RESULT_ACCEPTED
            );
            for _ in 0..300 {
                t += 0.01;
                f.update(at(t), &hovering());
            }
        }
    }
    f.take_notices();
    (f, t, hovering_if(state))
}

fn hovering_if(state: State) -> VehicleView {
    match state {
        State::Flying => hovering(),
        _ => ground(),
    }
}

/// Every value an actuation carries is finite and within the setpoint limits.
fn assert_sane(a: &Actuation) -> Result<(), TestCaseError> {
    let s = &a.setpoint;
    for v in [s.pos_ned_m, s.vel_ned_mps, s.acc_ned_mps2]
        .into_iter()
        .flatten()
    {
        prop_assert!(v.iter().all(|c| c.is_finite()), "{:?}", a);
    }
    if let Some(p) = s.pos_ned_m {
        prop_assert!(
            p.iter()
                .all(|c| c.abs() <= MAX_SETPOINT_POS_M.max(MAX_TAKEOFF_ALT_M) + 10.0),
            "{:?}",
            a
        );
    }
    for v in [s.yaw_rad, s.yaw_rate_radps].into_iter().flatten() {
        prop_assert!(v.is_finite(), "{:?}", a);
    }
    Ok(())
}

/// The next `steps` control steps of `f` and `snapshot` are the same in every observable.
fn same_future(
    f: &mut FlightLogic,
    snapshot: &mut FlightLogic,
    t0: f64,
    v: &VehicleView,
    steps: usize,
) -> Result<(), TestCaseError> {
    for k in 1..=steps {
        let c = at(t0 + 0.02 * k as f64);
        let a = f.update(c, v);
        let b = snapshot.update(c, v);
        prop_assert_eq!(a, b, "actuation differs at step {}", k);
        prop_assert_eq!(f.mode(), snapshot.mode());
        prop_assert_eq!(f.armed(), snapshot.armed());
        prop_assert_eq!(f.heartbeat(), snapshot.heartbeat());
    }
    Ok(())
}

// ---------------------------------------------------------------------------------------------
// Generators: what a sender on the wire could write.

/// Any f32 bit pattern, weighted towards the values that break handlers.
fn wire_f32() -> impl Strategy<Value = f32> {
    prop_oneof![
        3 => any::<u32>().prop_map(f32::from_bits),
        3 => prop::sample::select(vec![
            0.0f32,
            -0.0,
            1.0,
            4.0,
            6.0,
            f32::NAN,
            f32::INFINITY,
            f32::NEG_INFINITY,
            f32::MAX,
            f32::MIN,
            1e30,
            -1e30,
            1e9,
            -5.0,
            21196.0,
            1e5,
            100.0,
            100.001,
        ]),
        2 => -200.0f32..200.0,
    ]
}

#[allow(deprecated)]
const FRAMES: [MavFrame; 13] = [
    MavFrame::MAV_FRAME_GLOBAL,
    MavFrame::MAV_FRAME_LOCAL_NED,
    MavFrame::MAV_FRAME_MISSION,
    MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT,
    MavFrame::MAV_FRAME_LOCAL_ENU,
    MavFrame::MAV_FRAME_GLOBAL_INT,
    MavFrame::MAV_FRAME_LOCAL_OFFSET_NED,
    MavFrame::MAV_FRAME_BODY_NED,
    MavFrame::MAV_FRAME_BODY_OFFSET_NED,
    MavFrame::MAV_FRAME_GLOBAL_TERRAIN_ALT,
    MavFrame::MAV_FRAME_BODY_FRD,
    MavFrame::MAV_FRAME_LOCAL_FRD,
    MavFrame::MAV_FRAME_LOCAL_FLU,
];

prop_compose! {
    fn any_setpoint()(
        xyz in [wire_f32(), wire_f32(), wire_f32()],
        v in [wire_f32(), wire_f32(), wire_f32()],
        a in [wire_f32(), wire_f32(), wire_f32()],
        yaw in wire_f32(),
        yaw_rate in wire_f32(),
        mask in prop_oneof![any::<u16>(), prop::sample::select(vec![0x09F8u16, 0x0DF8, 0x0DC7, 0x0DFC, 0])],
        frame in prop::sample::select(FRAMES.to_vec()),
    ) -> mav::SET_POSITION_TARGET_LOCAL_NED_DATA {
        mav::SET_POSITION_TARGET_LOCAL_NED_DATA {
            time_boot_ms: 0,
            x: xyz[0], y: xyz[1], z: xyz[2],
            vx: v[0], vy: v[1], vz: v[2],
            afx: a[0], afy: a[1], afz: a[2],
            yaw,
            yaw_rate,
            type_mask: PositionTargetTypemask::from_bits_retain(mask),
            target_system: 1,
            target_component: 1,
            coordinate_frame: frame,
        }
    }
}

#[allow(deprecated)]
const COMMANDS: [MavCmd; 9] = [
    MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
    MavCmd::MAV_CMD_NAV_TAKEOFF,
    MavCmd::MAV_CMD_NAV_LAND,
    MavCmd::MAV_CMD_NAV_RETURN_TO_LAUNCH,
    MavCmd::MAV_CMD_DO_SET_MODE,
    MavCmd::MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN,
    MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
    MavCmd::MAV_CMD_REQUEST_MESSAGE,
    MavCmd::MAV_CMD_DO_CHANGE_SPEED,
];

/// A decoded request from COMMAND_LONG, COMMAND_INT or the SET_MODE message.
#[derive(Debug, Clone)]
enum Incoming {
    Long(mav::COMMAND_LONG_DATA),
    Int(mav::COMMAND_INT_DATA),
    SetMode(u32),
}

impl Incoming {
    fn request(&self) -> Request {
        match self {
            Incoming::Long(c) => decode_long(c),
            Incoming::Int(c) => decode_int(c),
            Incoming::SetMode(custom_mode) => Request::Flight(FlightCommand::SetModePacked {
                custom_mode: *custom_mode,
            }),
        }
    }
}

fn params7() -> impl Strategy<Value = [f32; 7]> {
    [
        wire_f32(),
        wire_f32(),
        wire_f32(),
        wire_f32(),
        wire_f32(),
        wire_f32(),
        wire_f32(),
    ]
}

fn any_command() -> impl Strategy<Value = Incoming> {
    prop_oneof![
        (prop::sample::select(COMMANDS.to_vec()), params7())
            .prop_map(|(command, p)| { Incoming::Long(command_long_data(command, p, 1, 1)) }),
        (
            prop::sample::select(COMMANDS.to_vec()),
            params7(),
            any::<i32>(),
            any::<i32>()
        )
            .prop_map(|(command, p, x, y)| {
                Incoming::Int(mav::COMMAND_INT_DATA {
                    param1: p[0],
                    param2: p[1],
                    param3: p[2],
                    param4: p[3],
                    x,
                    y,
                    z: p[6],
                    command,
                    target_system: 1,
                    target_component: 1,
                    ..Default::default()
                })
            }),
        prop_oneof![
            any::<u32>(),
            prop::sample::select(vec![0u32, 4, 9, 6 << 16, 0x0304_0000, 0x0604_0000])
        ]
        .prop_map(Incoming::SetMode),
    ]
}

fn any_state() -> impl Strategy<Value = (Profile, State)> {
    (
        prop::sample::select(vec![Profile::Px4, Profile::ArduPilot]),
        prop::sample::select(vec![State::Disarmed, State::Armed, State::Flying]),
    )
}

// ---------------------------------------------------------------------------------------------
// Property tests on the pure handlers.

proptest! {
    #![proptest_config(ProptestConfig::with_cases(1500))]

    /// GIVEN the autopilot disarmed, armed or flying in the companion's mode (both profiles)
    /// WHEN any SET_POSITION_TARGET_LOCAL_NED arrives (any mask, frame, NaN / inf / 1e30)
    /// THEN a rejected one is counted and the vehicle's next steps are exactly what they would
    /// have been without it; an accepted one yields only finite, in-limit setpoints.
    #[test]
    fn any_setpoint_is_flown_within_limits_or_rejected_and_changes_nothing(
        (profile, state) in any_state(),
        m in any_setpoint(),
    ) {
        let (mut f, t, v) = logic_in(profile, state);
        let mut snapshot = f.clone();
        let before = f.counters;
        let r = f.setpoint(&m, at(t + 0.01), &v);
        match r {
            Err(_) => {
                prop_assert_eq!(f.counters.setpoints_rejected, before.setpoints_rejected + 1);
                prop_assert_eq!(f.counters.setpoints_accepted, before.setpoints_accepted);
                same_future(&mut f, &mut snapshot, t + 0.01, &v, 3)?;
            }
            Ok(()) => {
                prop_assert_eq!(f.counters.setpoints_accepted, before.setpoints_accepted + 1);
                for k in 1..=3 {
                    assert_sane(&f.update(at(t + 0.01 + 0.02 * k as f64), &v))?;
                }
            }
        }
    }

    /// GIVEN the autopilot in any of those states
    /// WHEN any COMMAND_LONG / COMMAND_INT / SET_MODE arrives (NaN, inf, 1e30, -5 ...)
    /// THEN it is answered (the server ACKs every decoded result); a refused one leaves the
    /// whole state machine as it was; an accepted one yields only finite, in-limit setpoints.
    #[test]
    fn any_command_is_answered_and_a_refused_one_changes_nothing(
        (profile, state) in any_state(),
        cmd in any_command(),
    ) {
        let (mut f, t, v) = logic_in(profile, state);
        let mut snapshot = f.clone();
        let mut streams = StreamTable::new(&[(Stream::Attitude, 10.0)], &[]);
        let streams_before = format!("{streams:?}");
        match cmd.request() {
            Request::Flight(fc) => {
                let r = f.command(fc, at(t + 0.01), &v);
                if r == MavResult::MAV_RESULT_ACCEPTED {
                    for k in 1..=3 {
                        assert_sane(&f.update(at(t + 0.01 + 0.02 * k as f64), &v))?;
                    }
                } else {
                    prop_assert!(matches!(r, MavResult::MAV_RESULT_DENIED | MavResult::MAV_RESULT_FAILED), "{:?}", r);
                    f.take_notices();
                    snapshot.take_notices();
                    prop_assert_eq!(format!("{f:?}"), format!("{snapshot:?}"), "refused {:?} changed the state", fc);
                    same_future(&mut f, &mut snapshot, t + 0.01, &v, 3)?;
                }
            }
            Request::SetMessageInterval { msg_id, interval_us } => {
                match streams.set_interval(msg_id, interval_us, t) {
                    Ok(s) => {
                        let iv = streams.interval_s(s);
                        prop_assert!(iv.is_none_or(|iv| iv.is_finite() && iv >= 1e-3), "{:?}", iv);
                    }
                    Err(_) => prop_assert_eq!(format!("{streams:?}"), streams_before),
                }
            }
            Request::RequestMessage { .. } | Request::SetMissionCurrent { .. } | Request::Unsupported => {}
        }
    }
}

/// One step of a random session: a setpoint, a command, or time passing.
#[derive(Debug, Clone)]
enum Op {
    Setpoint(mav::SET_POSITION_TARGET_LOCAL_NED_DATA),
    Command(Incoming),
    Step(u8),
}

fn any_op() -> impl Strategy<Value = Op> {
    prop_oneof![
        3 => any_setpoint().prop_map(Op::Setpoint),
        2 => any_command().prop_map(Op::Command),
        3 => any::<u8>().prop_map(Op::Step),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(300))]

    /// GIVEN any session of setpoints, commands and control steps from any start state, the
    /// vehicle following its setpoints kinematically
    /// THEN nothing panics and every actuation the logic ever produces is finite and in limits.
    #[test]
    fn any_session_only_ever_produces_sane_actuation(
        (profile, state) in any_state(),
        ops in prop::collection::vec(any_op(), 1..60),
    ) {
        let (mut f, mut t, mut v) = logic_in(profile, state);
        let mut last: Option<Actuation> = None;
        for op in ops {
            match op {
                Op::Setpoint(m) => {
                    let _ = f.setpoint(&m, at(t), &v);
                }
                Op::Command(c) => {
                    if let Request::Flight(fc) = c.request() {
                        let _ = f.command(fc, at(t), &v);
                    }
                }
                Op::Step(ms) => {
                    t += 0.001 * f64::from(ms) + 0.001;
                    let a = f.update(at(t), &v);
                    assert_sane(&a)?;
                    last = Some(a);
                }
            }
            // The vehicle moves up to 0.5 m per op towards what it was last told.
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
}

// ---------------------------------------------------------------------------------------------
// The brief's named examples, as plain tests.

#[test]
fn absurd_setpoints_are_rejected_counted_and_the_vehicle_holds() {
    for profile in [Profile::Px4, Profile::ArduPilot] {
        // GIVEN a vehicle hovering in the companion's mode
        let (f0, t, v) = logic_in(profile, State::Flying);
        let mut yaw_nan = position_sp(0.0, 0.0, -2.0);
        yaw_nan.yaw = f32::NAN;
        let mut yaw_huge = position_sp(0.0, 0.0, -2.0);
        yaw_huge.yaw = 1e30;
        let mut vel_huge = position_sp(0.0, 0.0, -2.0);
        vel_huge.type_mask = PositionTargetTypemask::from_bits_retain(0x0DC7);
        vel_huge.vx = 1e4;
        let cases = [
            (position_sp(1e30, 0.0, -2.0), SetpointReject::OutOfRange),
            (position_sp(0.0, -1e6, -2.0), SetpointReject::OutOfRange),
            (
                position_sp(f32::INFINITY, 0.0, -2.0),
                SetpointReject::NonFinite,
            ),
            (yaw_nan, SetpointReject::NonFinite),
            (yaw_huge, SetpointReject::OutOfRange),
            (vel_huge, SetpointReject::OutOfRange),
        ];
        for (m, why) in cases {
            let mut f = f0.clone();
            let mut snapshot = f0.clone();
            // WHEN the absurd setpoint arrives
            let r = f.setpoint(&m, at(t + 0.01), &v);
            // THEN it is rejected for the right reason, counted, and nothing else changes
            assert_eq!(r, Err(why), "{profile} {m:?}");
            assert_eq!(f.counters.setpoints_rejected, 1);
            same_future(&mut f, &mut snapshot, t + 0.01, &v, 5).unwrap();
        }
        // and a sane one right after is still flown
        let mut f = f0.clone();
        f.setpoint(&position_sp(3.0, -2.0, -2.5), at(t + 0.01), &v)
            .unwrap();
        let a = f.update(at(t + 0.03), &v);
        assert_eq!(a.setpoint.pos_ned_m, Some(Vec3::new(3.0, -2.0, -2.5)));
    }
}

#[test]
fn absurd_commands_get_a_failure_ack_and_change_nothing() {
    let long = |command, p: [f32; 7]| Incoming::Long(command_long_data(command, p, 1, 1));
    let takeoff = |alt| {
        long(
            MavCmd::MAV_CMD_NAV_TAKEOFF,
            [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, alt],
        )
    };
    let arm_nan = long(
        MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
        [f32::NAN, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    );
    let mode = |p1, p2| {
        long(
            MavCmd::MAV_CMD_DO_SET_MODE,
            [p1, p2, 0.0, 0.0, 0.0, 0.0, 0.0],
        )
    };
    for profile in [Profile::Px4, Profile::ArduPilot] {
        for state in [State::Armed, State::Flying] {
            let (f0, t, v) = logic_in(profile, state);
            let refused = [
                takeoff(1e9),
                takeoff(f32::INFINITY),
                takeoff(-1e30),
                mode(1.0, f32::NAN),
                mode(1.0, 1e30),
                mode(f32::NAN, 6.0),
                Incoming::SetMode(u32::MAX),
            ];
            for c in refused {
                let mut f = f0.clone();
                let Request::Flight(fc) = c.request() else {
                    panic!("{c:?} is a flight command")
                };
                // WHEN the absurd command arrives THEN a failure result, the state unchanged
                let r = f.command(fc, at(t + 0.01), &v);
                assert!(
                    matches!(
                        r,
                        MavResult::MAV_RESULT_DENIED | MavResult::MAV_RESULT_FAILED
                    ),
                    "{profile} {state:?} {c:?}: {r:?}"
                );
                f.take_notices();
                let mut g = f0.clone();
                g.take_notices();
                assert_eq!(format!("{f:?}"), format!("{g:?}"), "{c:?}");
            }
            // Arm with param1 NaN is neither arm nor disarm: the server ACKs it UNSUPPORTED.
            assert_eq!(arm_nan.request(), Request::Unsupported);
        }
    }
    // A PX4 take-off altitude below home is not garbage: PX4 flies its minimum (as PX4 does),
    // ArduPilot refuses it.
    let (mut f, t, v) = logic_in(Profile::Px4, State::Armed);
    assert_eq!(
        f.command(FlightCommand::Takeoff { param7: -5.0 }, at(t), &v),
        MavResult::MAV_RESULT_ACCEPTED
    );
    assert!(f
        .take_notices()
        .iter()
        .any(|n| n.text.contains("minimum takeoff altitude")));
    let (mut f, t, _) = logic_in(Profile::ArduPilot, State::Armed);
    let guided = FlightCommand::SetMode {
        base: 1.0,
        custom: 4.0,
        sub: 0.0,
    };
    f.command(guided, at(t), &ground());
    assert_eq!(
        f.command(FlightCommand::Takeoff { param7: -5.0 }, at(t), &ground()),
        MavResult::MAV_RESULT_FAILED
    );
}

// ---------------------------------------------------------------------------------------------
// Random, truncated and garbled datagrams into a running server.

/// A 30 x 30 m world with nothing in it but its bounds.
fn open_world() -> Arc<qavoid_sitl::world::World> {
    square_world("open", "obstacles = []")
}

/// Real frames a client sends, to garble.
fn real_frames() -> Vec<Vec<u8>> {
    let mut enc = Encoder::new();
    let msgs = [
        MavMessage::HEARTBEAT(mav::HEARTBEAT_DATA::default()),
        MavMessage::COMMAND_LONG(mav::COMMAND_LONG_DATA {
            command: MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            param1: 1.0,
            param2: 21196.0,
            target_system: 1,
            target_component: 1,
            ..Default::default()
        }),
        MavMessage::SET_POSITION_TARGET_LOCAL_NED(position_sp(5.0, 0.0, -3.0)),
        MavMessage::COMMAND_LONG(mav::COMMAND_LONG_DATA {
            command: MavCmd::MAV_CMD_NAV_TAKEOFF,
            param7: 3.0,
            target_system: 1,
            target_component: 1,
            ..Default::default()
        }),
    ];
    msgs.iter()
        .map(|m| {
            let mut b = Vec::new();
            enc.encode(m, &mut b);
            b
        })
        .collect()
}

#[tokio::test]
async fn random_and_garbled_datagrams_are_counted_and_the_sitl_keeps_answering() {
    // GIVEN a running PX4-profile SITL on loopback
    let (srv, mut c) = sim_server(Profile::Px4, open_world(), |_| {}).await;
    // WHEN 400 bad datagrams arrive (seeded: random bytes, truncated and garbled real frames
    // including force-arm and take-off commands)
    let frames = real_frames();
    let mut rng = ChaCha8Rng::seed_from_u64(6);
    for k in 0..400 {
        let d = bad_datagram(&mut rng, &frames, &[]);
        c.send_raw(&d).await;
        if k % 50 == 0 {
            tokio::time::sleep(Duration::from_millis(5)).await;
        }
    }
    // an empty datagram and a maximal one too
    c.send_raw(&[]).await;
    c.send_raw(&vec![0xFD; 65_000]).await;
    // THEN it still answers a command at once
    c.send(&MavMessage::COMMAND_LONG(mav::COMMAND_LONG_DATA {
        command: MavCmd::MAV_CMD_REQUEST_MESSAGE,
        param1: 0.0, // HEARTBEAT
        target_system: 1,
        target_component: 1,
        ..Default::default()
    }))
    .await;
    let mut armed_seen = false;
    c.until(
        "the SITL's answer within 3 s after the barrage",
        Duration::from_secs(3),
        |m| match m {
            MavMessage::COMMAND_ACK(a) if a.command == MavCmd::MAV_CMD_REQUEST_MESSAGE => {
                assert_eq!(a.result, MavResult::MAV_RESULT_ACCEPTED);
                Some(())
            }
            MavMessage::HEARTBEAT(h) => {
                armed_seen |= h
                    .base_mode
                    .contains(mav::MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED);
                None
            }
            _ => None,
        },
    )
    .await;
    // and no garbled arm command armed it
    assert!(!armed_seen, "a garbled frame armed the vehicle");
    let stats = srv.stop().await;
    // and the bad bytes were counted, the good command received
    assert!(stats.bad_packets >= 300, "{stats:?}");
    assert!(stats.commands >= 1, "{stats:?}");
    assert_eq!(stats.setpoints_accepted, 0, "{stats:?}");
}
