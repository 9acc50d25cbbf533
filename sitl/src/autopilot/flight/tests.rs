//! The flight logic's unit tests: arming, modes, take-off / land / RTL, failsafes and
//! collisions, driven with hand-made vehicle views and clocks.

use super::*;
use crate::autopilot::params::Params;
use crate::contract::geometry::Vec3;
use crate::contract::modes::Mode;
use crate::contract::Profile;
use mavlink::dialects::ardupilotmega::{
    MavFrame, PositionTargetTypemask, SET_POSITION_TARGET_LOCAL_NED_DATA,
};
use mavlink::dialects::ardupilotmega::{MavLandedState, MavResult, MavState};

fn ground() -> VehicleView {
    VehicleView {
        pos_ned_m: Vec3::new(0.0, 0.0, 0.0),
        vel_ned_mps: Vec3::zeros(),
        yaw_rad: 0.0,
        on_ground: true,
        crashed: false,
    }
}
fn air(z: f64) -> VehicleView {
    VehicleView {
        pos_ned_m: Vec3::new(0.0, 0.0, z),
        on_ground: false,
        ..ground()
    }
}
fn at(sim_s: f64, wall_s: f64) -> Clock {
    Clock { sim_s, wall_s }
}
fn px4() -> FlightLogic {
    FlightLogic::new(
        Params::defaults(Profile::Px4),
        FlightSettings::default(),
        0.0,
        &ground(),
    )
}
fn ap() -> FlightLogic {
    FlightLogic::new(
        Params::defaults(Profile::ArduPilot),
        FlightSettings::default(),
        0.0,
        &ground(),
    )
}
fn sp(x: f32, y: f32, z: f32) -> SET_POSITION_TARGET_LOCAL_NED_DATA {
    SET_POSITION_TARGET_LOCAL_NED_DATA {
        x,
        y,
        z,
        type_mask: PositionTargetTypemask::from_bits_retain(0x09F8),
        coordinate_frame: MavFrame::MAV_FRAME_LOCAL_NED,
        ..Default::default()
    }
}
const OFFBOARD: FlightCommand = FlightCommand::SetMode {
    base: 1.0,
    custom: 6.0,
    sub: 0.0,
};

#[test]
fn px4_arming_waits_for_the_estimator_and_ground() {
    let mut f = px4();
    assert_eq!(
        f.command(FlightCommand::Arm { force: false }, at(0.5, 0.5), &ground()),
        MavResult::MAV_RESULT_DENIED
    );
    assert_eq!(
        f.command(
            FlightCommand::Arm { force: false },
            at(2.0, 2.0),
            &air(-5.0)
        ),
        MavResult::MAV_RESULT_DENIED
    );
    assert_eq!(
        f.command(FlightCommand::Arm { force: false }, at(2.0, 2.0), &ground()),
        MavResult::MAV_RESULT_ACCEPTED
    );
    assert!(f.armed());
    // armed + custom mode + PX4's Hold flags (auto, guided, stabilize)
    assert_eq!(f.heartbeat().1.bits(), 128 | 1 | 4 | 8 | 16);
}

#[test]
fn disarm_in_air_needs_force() {
    let mut f = px4();
    f.command(FlightCommand::Arm { force: false }, at(2.0, 2.0), &ground());
    assert_eq!(
        f.command(
            FlightCommand::Disarm { force: false },
            at(3.0, 3.0),
            &air(-3.0)
        ),
        MavResult::MAV_RESULT_DENIED
    );
    assert!(f.armed());
    assert_eq!(
        f.command(
            FlightCommand::Disarm { force: true },
            at(3.0, 3.0),
            &air(-3.0)
        ),
        MavResult::MAV_RESULT_ACCEPTED
    );
    assert!(!f.armed());
}

#[test]
fn px4_takeoff_nan_uses_mis_takeoff_alt_and_ends_in_hold() {
    // GIVEN an armed PX4 with MIS_TAKEOFF_ALT = 4
    let mut f = px4();
    f.params.set("MIS_TAKEOFF_ALT", 4.0).unwrap();
    f.command(FlightCommand::Arm { force: false }, at(2.0, 2.0), &ground());
    // WHEN NAV_TAKEOFF comes with NaN altitude (as MAVSDK sends it)
    let r = f.command(
        FlightCommand::Takeoff { param7: f32::NAN },
        at(2.0, 2.0),
        &ground(),
    );
    assert_eq!(r, MavResult::MAV_RESULT_ACCEPTED);
    assert_eq!(f.mode(), Mode::Takeoff);
    // THEN the ramp climbs towards 4 m, motors on
    let mut z_sp = 0.0;
    for k in 1..=500 {
        let a = f.update(at(2.0 + 0.01 * k as f64, 2.0 + 0.01 * k as f64), &ground());
        z_sp = a.setpoint.pos_ned_m.unwrap().z;
        assert!(a.motors_on);
    }
    assert!((z_sp + 4.0).abs() < 1e-9, "{z_sp}");
    // AND reaching it switches to Hold
    f.update(at(8.0, 8.0), &air(-4.0));
    assert_eq!(f.mode(), Mode::Hold);
}

#[test]
fn px4_takeoff_while_disarmed_selects_auto_takeoff_and_climbs_once_armed() {
    // GIVEN a disarmed PX4 on the ground
    let mut f = px4();
    // WHEN NAV_TAKEOFF comes with NaN altitude (the real PX4 SITL accepts it so)
    let r = f.command(
        FlightCommand::Takeoff { param7: f32::NAN },
        at(2.0, 2.0),
        &ground(),
    );
    // THEN it is ACCEPTED, AUTO.TAKEOFF selected, the motors stay off while disarmed
    assert_eq!(r, MavResult::MAV_RESULT_ACCEPTED);
    assert_eq!(f.mode(), Mode::Takeoff);
    assert!(!f.update(at(2.5, 2.5), &ground()).motors_on);
    // AND arming climbs
    let r = f.command(FlightCommand::Arm { force: false }, at(3.0, 3.0), &ground());
    assert_eq!(r, MavResult::MAV_RESULT_ACCEPTED);
    let mut z_sp = 0.0;
    for k in 1..=300 {
        let t = 3.0 + 0.01 * k as f64;
        let a = f.update(at(t, t), &ground());
        assert!(a.motors_on);
        z_sp = a.setpoint.pos_ned_m.unwrap().z;
    }
    assert!(z_sp < -0.5, "climbing: {z_sp}");
}

#[test]
fn px4_manual_altitude_and_stabilized_are_selectable_on_the_ground() {
    let mut f = px4();
    for (main, mode) in [
        (1.0, Mode::Manual),
        (2.0, Mode::Altitude),
        (7.0, Mode::Stabilized),
    ] {
        let r = f.command(
            FlightCommand::SetMode {
                base: 1.0,
                custom: main,
                sub: 0.0,
            },
            at(2.0, 2.0),
            &ground(),
        );
        assert_eq!(r, MavResult::MAV_RESULT_ACCEPTED, "{mode:?}");
        assert_eq!(f.mode(), mode);
    }
}

#[test]
fn offboard_is_refused_without_a_stream_and_accepted_after() {
    let mut f = px4();
    f.command(FlightCommand::Arm { force: false }, at(2.0, 2.0), &ground());
    assert_eq!(
        f.command(OFFBOARD, at(2.0, 2.0), &ground()),
        MavResult::MAV_RESULT_DENIED
    );
    for k in 0..=24 {
        let t = 2.0 + 0.05 * k as f64;
        f.setpoint(&sp(0.0, 0.0, -2.0), at(t, t), &ground())
            .unwrap();
    }
    assert_eq!(
        f.command(OFFBOARD, at(3.2, 3.2), &ground()),
        MavResult::MAV_RESULT_ACCEPTED
    );
    let a = f.update(at(3.21, 3.21), &ground());
    assert!(a.motors_on, "a setpoint above ground lifts off in OFFBOARD");
    assert_eq!(a.setpoint.pos_ned_m, Some(Vec3::new(0.0, 0.0, -2.0)));
}

#[test]
fn disarmed_offboard_is_selectable_without_a_stream_and_arming_there_needs_one() {
    // GIVEN a disarmed PX4 that has never had a setpoint
    let mut f = px4();
    // WHEN OFFBOARD is asked THEN it is accepted and held ("Always allow mode change while
    // disarmed", PX4 `src/modules/commander/UserModeIntention.cpp`)
    assert_eq!(
        f.command(OFFBOARD, at(2.0, 2.0), &ground()),
        MavResult::MAV_RESULT_ACCEPTED
    );
    assert_eq!(f.mode(), Mode::Offboard);
    f.take_notices();
    // AND arming there is refused for want of the signal, saying so (modeCheck.cpp)
    assert_ne!(
        f.command(FlightCommand::Arm { force: false }, at(2.1, 2.1), &ground()),
        MavResult::MAV_RESULT_ACCEPTED
    );
    assert!(!f.armed());
    let texts: Vec<String> = f.take_notices().into_iter().map(|n| n.text).collect();
    assert!(
        texts.iter().any(|t| t.contains("No offboard signal")),
        "{texts:?}"
    );
    // WHEN a setpoint arrives THEN arming in OFFBOARD is accepted
    f.setpoint(&sp(0.0, 0.0, -2.0), at(2.2, 2.2), &ground())
        .unwrap();
    assert_eq!(
        f.command(
            FlightCommand::Arm { force: false },
            at(2.25, 2.25),
            &ground()
        ),
        MavResult::MAV_RESULT_ACCEPTED
    );
}

#[test]
fn offboard_loss_falls_back_per_com_obl_rc_act_on_the_wall_clock() {
    let mut f = px4();
    f.params.set("COM_OBL_RC_ACT", 4.0).unwrap(); // Land
    f.command(FlightCommand::Arm { force: false }, at(2.0, 2.0), &ground());
    for k in 0..=24 {
        let t = 2.0 + 0.05 * k as f64;
        f.setpoint(&sp(0.0, 0.0, -2.0), at(t, t), &ground())
            .unwrap();
    }
    f.command(OFFBOARD, at(3.2, 3.2), &ground());
    // Much simulated time passes (speedup), little wall time: no failsafe.
    f.update(at(50.0, 3.9), &air(-2.0));
    assert_eq!(f.mode(), Mode::Offboard);
    // 1 s of wall time without setpoints: Land, failsafe flagged, STATUSTEXT.
    f.update(at(51.0, 4.3), &air(-2.0));
    assert_eq!(f.mode(), Mode::Land);
    assert!(f.failsafe());
    assert_eq!(f.heartbeat().2, MavState::MAV_STATE_CRITICAL);
    assert!(f
        .take_notices()
        .iter()
        .any(|n| n.text.contains("offboard signal lost")));
}

#[test]
fn setpoints_do_not_act_outside_offboard() {
    let mut f = px4();
    f.command(FlightCommand::Arm { force: false }, at(2.0, 2.0), &ground());
    f.setpoint(&sp(9.0, 9.0, -9.0), at(2.0, 2.0), &ground())
        .unwrap();
    let a = f.update(at(2.01, 2.01), &ground());
    assert!(!a.motors_on);
}

#[test]
fn ardupilot_takeoff_refused_before_ekf_ready_and_disarms_if_idle() {
    let mode = |custom: f32| FlightCommand::SetMode {
        base: 1.0,
        custom,
        sub: 0.0,
    };
    let arm = FlightCommand::Arm { force: false };
    // GIVEN ArduPilot with a 5 s EKF warm-up: disarmed, GUIDED is accepted before the EKF
    // has a position (ArduCopter checks a mode's needs only when armed, mode.cpp)
    let mut f = ap();
    assert_eq!(
        f.command(mode(4.0), at(1.0, 1.0), &ground()),
        MavResult::MAV_RESULT_ACCEPTED
    );
    // BUT arming in GUIDED is refused: FAILED, "PreArm: Need Position Estimate"
    assert_eq!(
        f.command(arm, at(1.0, 1.0), &ground()),
        MavResult::MAV_RESULT_FAILED
    );
    assert!(f
        .take_notices()
        .iter()
        .any(|n| n.text == "PreArm: Need Position Estimate"));
    // WHEN back in STABILIZE it arms (no position needed) and take-off is FAILED there
    f.command(mode(0.0), at(1.0, 1.0), &ground());
    assert_eq!(
        f.command(arm, at(1.0, 1.0), &ground()),
        MavResult::MAV_RESULT_ACCEPTED
    );
    // AND armed on the ground it still says STANDBY (land_complete), as ArduCopter
    assert_eq!(f.heartbeat().2, MavState::MAV_STATE_STANDBY);
    assert_eq!(
        f.command(
            FlightCommand::Takeoff { param7: 3.0 },
            at(1.5, 1.5),
            &ground()
        ),
        MavResult::MAV_RESULT_FAILED
    );
    // AND after DISARM_DELAY (10 s) of *vehicle* time without taking off it disarms, however
    // little wall time passed (motors.cpp counts on its own clock)
    f.update(at(10.5, 1.6), &ground());
    assert!(f.armed(), "9.5 s of vehicle time: still armed");
    f.update(at(11.5, 1.7), &ground());
    assert!(!f.armed());
    // WHEN the EKF is ready, GUIDED + arm + take-off works
    assert_eq!(
        f.command(mode(4.0), at(12.0, 12.0), &ground()),
        MavResult::MAV_RESULT_ACCEPTED
    );
    assert_eq!(
        f.command(arm, at(12.0, 12.0), &ground()),
        MavResult::MAV_RESULT_ACCEPTED
    );
    assert_eq!(
        f.command(
            FlightCommand::Takeoff { param7: 3.0 },
            at(12.0, 12.0),
            &ground()
        ),
        MavResult::MAV_RESULT_ACCEPTED
    );
    assert_eq!(f.heartbeat().0, 4);
    // AND refused preconditions answer FAILED on ArduPilot, DENIED on PX4
    f.update(at(13.0, 13.0), &air(-2.0));
    assert_eq!(
        f.command(
            FlightCommand::Disarm { force: false },
            at(13.0, 13.0),
            &air(-2.0)
        ),
        MavResult::MAV_RESULT_FAILED
    );
    assert_eq!(f.heartbeat().2, MavState::MAV_STATE_ACTIVE, "in the air");
    let mut p = px4();
    assert_eq!(
        p.command(
            FlightCommand::Takeoff {
                param7: f32::INFINITY
            },
            at(2.0, 2.0),
            &ground()
        ),
        MavResult::MAV_RESULT_DENIED
    );
}

#[test]
fn ardupilot_velocity_target_times_out_after_3s() {
    let mut f = ap();
    let c = at(6.0, 6.0);
    f.command(
        FlightCommand::SetMode {
            base: 1.0,
            custom: 4.0,
            sub: 0.0,
        },
        c,
        &ground(),
    );
    f.command(FlightCommand::Arm { force: false }, c, &ground());
    f.command(FlightCommand::Takeoff { param7: 3.0 }, c, &ground());
    for k in 1..=300 {
        let t = 6.0 + 0.01 * k as f64;
        f.update(at(t, t), &air(-3.0));
    }
    assert!(!f.is_taking_off(), "take-off complete");
    let mut vel = sp(0.0, 0.0, 0.0);
    vel.type_mask = PositionTargetTypemask::from_bits_retain(0x0DC7);
    vel.vx = 1.0;
    f.setpoint(&vel, at(9.0, 9.0), &air(-3.0)).unwrap();
    let a = f.update(at(9.1, 9.1), &air(-3.0));
    assert_eq!(a.setpoint.vel_ned_mps, Some(Vec3::new(1.0, 0.0, 0.0)));
    let b = f.update(at(12.2, 12.2), &air(-3.0));
    assert_eq!(b.setpoint.vel_ned_mps, None, "stopped: holding position");
    assert!(b.setpoint.pos_ned_m.is_some());
}

#[test]
fn collision_disarms_counts_and_says_so() {
    let mut f = px4();
    f.command(FlightCommand::Arm { force: false }, at(2.0, 2.0), &ground());
    f.command(
        FlightCommand::Takeoff { param7: f32::NAN },
        at(2.0, 2.0),
        &ground(),
    );
    let mut v = air(-2.0);
    v.crashed = true;
    let a = f.update(at(4.0, 4.0), &v);
    assert!(!a.motors_on && !f.armed() && f.crashed());
    assert_eq!(f.counters.collisions, 1);
    assert!(f
        .take_notices()
        .iter()
        .any(|n| n.text.starts_with("Collision")));
    // A crashed vehicle cannot be armed until rebooted.
    assert_eq!(
        f.command(FlightCommand::Arm { force: false }, at(5.0, 5.0), &ground()),
        MavResult::MAV_RESULT_DENIED
    );
    f.update(at(6.0, 6.0), &v);
    assert_eq!(f.counters.collisions, 1, "counted once");
}

#[test]
fn land_disarms_after_touchdown_in_sim_time() {
    let mut f = px4();
    f.command(FlightCommand::Arm { force: false }, at(2.0, 2.0), &ground());
    f.command(
        FlightCommand::Takeoff { param7: f32::NAN },
        at(2.0, 2.0),
        &ground(),
    );
    f.update(at(3.0, 3.0), &air(-2.5));
    f.command(FlightCommand::Land, at(3.0, 3.0), &air(-2.5));
    assert_eq!(
        f.landed_state(&air(-2.0)),
        MavLandedState::MAV_LANDED_STATE_LANDING
    );
    f.update(at(10.0, 10.0), &ground());
    assert!(f.armed());
    f.update(at(12.1, 10.1), &ground());
    assert!(!f.armed());
}
