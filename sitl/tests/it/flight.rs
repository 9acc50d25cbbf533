//! Real flights in the simulator: hover, steps, yaw, the paper's next-pose move, the paper's
//! sample-time finding, setpoint modes, limits, the floor, crashes, estimate error, wind and
//! determinism. Each flies a few simulated seconds to tens of seconds.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use qavoid_sitl::contract::geometry::{wrap_pi, yaw_of, Vec3};
use qavoid_sitl::estimator::{Estimator, EstimatorConfig};
use qavoid_sitl::sim::{MoveResult, Setpoint, Sim, SimConfig, Tolerance};
use qavoid_sitl::wind::WindConfig;
use qavoid_sitl::world::{Obstacle, World};
use rand::SeedableRng;

const ALT: f64 = -2.0;

fn empty_world() -> Arc<World> {
    world_with(vec![])
}

/// An open 200 m x 200 m area with `obstacles`. Built from TOML text, the way users write
/// worlds (and independent of how `World` caches its spatial index).
fn world_with(obstacles: Vec<Obstacle>) -> Arc<World> {
    let mut w: World =
        qavoid_sitl::contract::config::parse_toml(OPEN_WORLD, Path::new("<test world>"))
            .expect("the test world parses");
    w.obstacles = obstacles;
    Arc::new(w)
}

const OPEN_WORLD: &str = r#"
name = "open"
altitude_m = 2.0
bounds = { north_min_m = -100.0, north_max_m = 100.0, east_min_m = -100.0, east_max_m = 100.0 }
spawn = { north_min_m = -1.0, north_max_m = 1.0, east_min_m = -1.0, east_max_m = 1.0 }
"#;

fn sim_with(config: SimConfig, seed: u64) -> Sim {
    let mut s = Sim::new(config, empty_world(), seed).expect("test config is valid");
    s.reset_hover(Vec3::new(0.0, 0.0, ALT), 0.0);
    s
}

fn hover_sim() -> Sim {
    sim_with(SimConfig::default(), 7)
}

fn dt_config(dt: f64) -> SimConfig {
    SimConfig {
        physics_dt_s: dt,
        ..SimConfig::default()
    }
}

fn pos_sp(p: Vec3, yaw: f64) -> Setpoint {
    Setpoint {
        pos_ned_m: Some(p),
        yaw_rad: Some(yaw),
        ..Setpoint::default()
    }
}

fn repo_file(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..").join(rel)
}

fn load_text(text: &str) -> Result<SimConfig, qavoid_sitl::contract::config::ConfigError> {
    let d = tempfile::tempdir().unwrap();
    let p = d.path().join("quad.toml");
    std::fs::write(&p, text).unwrap();
    SimConfig::load(&p)
}

/// Step response of a 1 m north step: (max overshoot m, settling time s, final error m).
fn step_response(sim: &mut Sim, seconds: f64) -> (f64, Option<f64>, f64) {
    let start = sim.truth().pos_ned_m;
    let target = start + Vec3::new(1.0, 0.0, 0.0);
    sim.set_setpoint(pos_sp(target, 0.0));
    let t0 = sim.time_s();
    let (mut max_n, mut settled) = (start.x, None);
    while sim.time_s() - t0 < seconds {
        sim.step();
        let p = sim.truth().pos_ned_m;
        max_n = max_n.max(p.x);
        if (p - target).norm() > 0.15 {
            settled = None;
        } else if settled.is_none() {
            settled = Some(sim.time_s() - t0);
        }
    }
    let err = (sim.truth().pos_ned_m - target).norm();
    (max_n - target.x, settled, err)
}

// ---------------------------------------------------------------- configuration

#[test]
fn quad_toml_equals_the_built_in_defaults() {
    // GIVEN the shipped vehicle file
    let c = SimConfig::load(&repo_file("configs/vehicle/quad.toml")).expect("quad.toml loads");
    // THEN it is exactly SimConfig::default() (the two are kept in sync)
    assert_eq!(c, SimConfig::default());
}

#[test]
fn a_tenth_of_a_second_physics_step_is_refused_with_the_papers_reason() {
    // GIVEN the paper's unstable sample time
    let e = load_text("physics_dt_s = 0.1\n").unwrap_err().to_string();
    // THEN loading fails naming the file, the field, the allowed range and why
    assert!(e.contains("quad.toml") && e.contains("physics_dt_s"), "{e}");
    assert!(
        e.contains("0.02") && e.contains("0.1") && e.contains("fell"),
        "{e}"
    );
}

/// Flies the bare dynamics + cascade (bypassing the config check) at `dt` with every loop at
/// the physics rate, hovering at 2 m then stepping 1 m north; returns (worst position error over
/// the last second, lowest altitude, whether it hit the floor).
fn fly_unchecked(dt: f64, seconds: f64) -> (f64, f64, bool) {
    use qavoid_sitl::control::{Cascade, ControlConfig, Limits};
    use qavoid_sitl::dynamics::{Quadrotor, VehicleConfig};
    use qavoid_sitl::sim::Estimate;
    let hz = 1.0 / dt;
    let mut control = ControlConfig::default();
    control.position.rate_hz = hz;
    control.velocity.rate_hz = hz;
    control.attitude.rate_hz = hz;
    control.rate.rate_hz = hz;
    let vehicle = VehicleConfig::default();
    let mut quad = Quadrotor::new(&vehicle, dt);
    quad.place(
        Vec3::new(0.0, 0.0, ALT),
        0.0,
        vehicle.hover_motor_speed_radps(),
    );
    let mut cascade = Cascade::new(&control, &Limits::default(), &vehicle, dt);
    let target = Vec3::new(1.0, 0.0, ALT);
    cascade.target.pos_ned_m = Some(target);
    cascade.target.vel_ned_mps = None;
    let steps = (seconds / dt).round() as u64;
    let (mut worst_late, mut lowest, mut hit_floor): (f64, f64, bool) = (0.0, ALT, false);
    for k in 0..steps {
        let s = quad.state;
        let est = Estimate {
            pos_ned_m: s.pos_ned_m,
            vel_ned_mps: s.vel_ned_mps,
            att: s.att,
            rate_frd_radps: s.rate_frd_radps,
        };
        let cmd = cascade.run(k, &est, quad.on_ground());
        quad.step(&cmd, &Vec3::zeros());
        let p = quad.state.pos_ned_m;
        lowest = lowest.max(p.z);
        hit_floor |= quad.on_ground();
        if (k + 1) as f64 * dt > seconds - 1.0 {
            worst_late = worst_late.max((p - target).norm());
        }
    }
    (worst_late, lowest, hit_floor)
}

#[test]
fn the_papers_finding_a_tenth_of_a_second_diverges_where_a_hundredth_flies() {
    // GIVEN the bare cascade forced to run at the paper's three sample times
    // WHEN each flies the 1 m step for 6 s
    let fine = fly_unchecked(0.001, 6.0);
    let good = fly_unchecked(0.01, 6.0);
    let coarse = fly_unchecked(0.1, 6.0);
    let coarse_later = fly_unchecked(0.1, 30.0);
    // THEN 0.001 s and 0.01 s hold the pose within 0.15 m and never touch the floor
    assert!(fine.0 < 0.15 && !fine.2, "{fine:?}");
    assert!(good.0 < 0.15 && !good.2, "{good:?}");
    // AND 0.1 s misses the pose and its oscillation grows (the reason it is refused at load):
    // the 10 Hz rate loop's discrete gain kp * dt reaches 2, the edge of stability
    assert!(coarse.0 > 0.15, "{coarse:?}");
    assert!(
        coarse_later.0 > coarse.0 * 1.2,
        "{coarse:?} {coarse_later:?}"
    );
    assert!(coarse_later.1 > ALT + 0.1, "it sinks: {coarse_later:?}");
}

#[test]
fn a_loop_rate_that_does_not_divide_the_physics_rate_is_refused() {
    // GIVEN a 100 Hz physics rate and a 500 Hz rate loop
    let e = load_text("physics_dt_s = 0.01\n[control.rate]\nrate_hz = 500.0\n")
        .unwrap_err()
        .to_string();
    // THEN the error names the loop and the physics rate
    assert!(
        e.contains("control.rate.rate_hz") && e.contains("100 Hz"),
        "{e}"
    );
    // AND a dividing rate is accepted
    load_text("physics_dt_s = 0.002\n[control.rate]\nrate_hz = 250.0\n").unwrap();
}

#[test]
fn unknown_and_out_of_range_fields_are_named() {
    let e = load_text("[vehicle]\nmass = 1.5\n")
        .unwrap_err()
        .to_string();
    assert!(e.contains("mass"), "{e}");
    let e = load_text("[control.velocity]\nmax_tilt_deg = 95.0\n")
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("control.velocity.max_tilt_deg") && e.contains("[1, 80]"),
        "{e}"
    );
    let bad = SimConfig {
        physics_dt_s: 0.1,
        ..SimConfig::default()
    };
    assert!(Sim::new(bad, empty_world(), 0).is_err());
}

// ---------------------------------------------------------------- flight

#[test]
fn hover_holds_altitude_within_5_cm_for_10_s() {
    // GIVEN a vehicle hovering at 2 m
    let mut sim = hover_sim();
    let mut worst: f64 = 0.0;
    // WHEN 10 s pass
    while sim.time_s() < 10.0 {
        sim.step();
        worst = worst.max((sim.truth().pos_ned_m.z - ALT).abs());
    }
    // THEN the altitude never left a 5 cm band and it did not wander
    assert!(worst < 0.05, "{worst}");
    assert!(sim.truth().pos_ned_m.xy().norm() < 0.01);
}

#[test]
fn a_1_m_forward_step_settles_fast_without_much_overshoot() {
    // GIVEN a hovering vehicle
    let mut sim = hover_sim();
    // WHEN asked 1 m forward
    let (overshoot, settled, err) = step_response(&mut sim, 5.0);
    // THEN it settles within 0.15 m in under 3 s with under 20% overshoot
    let settled = settled.expect("settles");
    assert!(settled < 3.0, "{settled}");
    assert!(overshoot < 0.2, "{overshoot}");
    assert!(err < 0.05, "{err}");
}

#[test]
fn both_of_the_papers_good_sample_times_fly_the_1_m_step() {
    for dt in [0.001, 0.01] {
        // GIVEN physics at dt
        let mut sim = sim_with(dt_config(dt), 1);
        // WHEN stepping 1 m forward
        let (overshoot, settled, err) = step_response(&mut sim, 4.0);
        // THEN it gets there accurately and quickly
        assert!(err < 0.15 && overshoot < 0.2, "dt {dt}: {err} {overshoot}");
        assert!(settled.expect("settles") < 2.0, "dt {dt}");
        // AND the event-based move reports it reached in about a second
        let start = sim.truth().pos_ned_m;
        let o = sim.fly_to(
            start + Vec3::new(1.0, 0.0, 0.0),
            0.0,
            &Tolerance::default(),
            5.0,
        );
        assert_eq!(o.result, MoveResult::Reached, "dt {dt}");
        assert!(o.time_s < 1.5, "dt {dt}: {}", o.time_s);
    }
}

#[test]
fn a_45_degree_yaw_step_settles() {
    // GIVEN a hovering vehicle heading north
    let mut sim = hover_sim();
    let target = 45f64.to_radians();
    // WHEN asked to yaw 45° (clockwise, NED) in place
    sim.set_setpoint(pos_sp(Vec3::new(0.0, 0.0, ALT), target));
    let mut within_5 = None;
    while sim.time_s() < 4.0 {
        sim.step();
        let e = wrap_pi(yaw_of(&sim.truth().att) - target)
            .abs()
            .to_degrees();
        if e <= 5.0 && within_5.is_none() {
            within_5 = Some(sim.time_s());
        }
    }
    // THEN it is within 5° in under 2 s, within 1° after 4 s, and held its place
    assert!(within_5.expect("reaches") < 2.0);
    let e = wrap_pi(yaw_of(&sim.truth().att) - target)
        .abs()
        .to_degrees();
    assert!(e < 1.0, "{e}");
    assert!((sim.truth().pos_ned_m - Vec3::new(0.0, 0.0, ALT)).norm() < 0.05);
}

#[test]
fn the_diagonal_next_pose_move_is_reached() {
    // GIVEN a vehicle hovering at heading 30°
    let mut sim = hover_sim();
    let yaw0 = 30f64.to_radians();
    sim.reset_hover(Vec3::new(2.0, -1.0, ALT), yaw0);
    for turn_deg in [45.0, -45.0, 45.0, 45.0] {
        // WHEN given the next pose: yaw + 45° and 1 m along the new heading, altitude held
        let p = sim.truth().pos_ned_m;
        let yaw1 = wrap_pi(yaw_of(&sim.truth().att) + f64::to_radians(turn_deg));
        let target = Vec3::new(p.x + yaw1.cos(), p.y + yaw1.sin(), ALT);
        let o = sim.fly_to(target, yaw1, &Tolerance::default(), 5.0);
        // THEN fly_to reaches it within the SPEC tolerance in well under the timeout
        assert_eq!(o.result, MoveResult::Reached);
        assert!(o.time_s < 2.0, "{}", o.time_s);
        let t = sim.truth();
        assert!((t.pos_ned_m - target).norm() <= 0.15);
        assert!(wrap_pi(yaw_of(&t.att) - yaw1).abs() <= 5f64.to_radians());
    }
}

#[test]
fn the_papers_2_m_moves_are_reached_too() {
    // GIVEN a hovering vehicle and the paper's longer action (L = 2 m)
    let mut sim = hover_sim();
    for turn_deg in [0.0, 45.0, -45.0] {
        let p = sim.truth().pos_ned_m;
        let yaw1 = wrap_pi(yaw_of(&sim.truth().att) + f64::to_radians(turn_deg));
        let target = Vec3::new(p.x + 2.0 * yaw1.cos(), p.y + 2.0 * yaw1.sin(), ALT);
        // WHEN flown as an event-based move
        let o = sim.fly_to(target, yaw1, &Tolerance::default(), 5.0);
        // THEN it is reached well within the SPEC timeout
        assert_eq!(o.result, MoveResult::Reached);
        assert!(o.time_s < 2.5, "{}", o.time_s);
    }
}

#[test]
fn px4_like_faster_inner_loops_fly_the_same_step_with_the_same_gains() {
    // GIVEN attitude at 250 Hz and rates at 500 Hz over 1 kHz physics (PX4-like)
    let mut c = SimConfig::default();
    c.control.attitude.rate_hz = 250.0;
    c.control.rate.rate_hz = 500.0;
    let mut sim = sim_with(c, 1);
    // WHEN stepping 1 m forward
    let (overshoot, settled, err) = step_response(&mut sim, 4.0);
    // THEN it flies it as well as the default 100 Hz cascade
    assert!(err < 0.05 && overshoot < 0.2, "{err} {overshoot}");
    assert!(settled.expect("settles") < 2.0);
}

#[test]
fn an_acceleration_only_setpoint_is_flown() {
    // GIVEN a hovering vehicle
    let mut sim = hover_sim();
    // WHEN asked for 1 m/s² north and nothing else for one second
    sim.set_setpoint(Setpoint {
        acc_ned_mps2: Some(Vec3::new(1.0, 0.0, 0.0)),
        yaw_rad: Some(0.0),
        ..Setpoint::default()
    });
    sim.run_for(1.0);
    // THEN it has gained about 1 m/s north (drag and the attitude lag take a little)
    let v = sim.truth().vel_ned_mps;
    assert!(v.x > 0.7 && v.x < 1.05 && v.y.abs() < 0.05, "{v}");
}

#[test]
fn velocity_and_yaw_rate_setpoints_are_tracked() {
    // GIVEN a hovering vehicle
    let mut sim = hover_sim();
    let v = Vec3::new(1.0, -0.5, -0.3);
    // WHEN asked for a velocity and a yaw rate of 30°/s
    sim.set_setpoint(Setpoint {
        vel_ned_mps: Some(v),
        yaw_rate_radps: Some(30f64.to_radians()),
        ..Setpoint::default()
    });
    sim.run_for(3.0);
    let yaw_a = yaw_of(&sim.truth().att);
    sim.run_for(1.0);
    let yaw_b = yaw_of(&sim.truth().att);
    // THEN the velocity is held within 5 cm/s and the heading turns at 30°/s
    assert!(
        (sim.truth().vel_ned_mps - v).norm() < 0.05,
        "{}",
        sim.truth().vel_ned_mps
    );
    let rate = wrap_pi(yaw_b - yaw_a).to_degrees();
    assert!((rate - 30.0).abs() < 1.0, "{rate}");
}

#[test]
fn speed_limits_are_respected() {
    // GIVEN a vehicle asked for a far target, a fast velocity and a fast climb
    let mut sim = hover_sim();
    let lim = sim.config().limits.clone();
    let (mut max_h, mut max_v): (f64, f64) = (0.0, 0.0);
    sim.set_setpoint(pos_sp(Vec3::new(20.0, 20.0, -12.0), 0.0));
    for _ in 0..8000 {
        sim.step();
        let v = sim.truth().vel_ned_mps;
        max_h = max_h.max(v.xy().norm());
        max_v = max_v.max(v.z.abs());
    }
    // THEN neither speed exceeds its limit (beyond a small transient) and both are used
    assert!(max_h <= lim.max_horizontal_speed_mps * 1.05, "{max_h}");
    assert!(max_h >= lim.max_horizontal_speed_mps * 0.95, "{max_h}");
    assert!(max_v <= lim.max_vertical_speed_mps * 1.05, "{max_v}");
    // AND a velocity setpoint beyond the limit is clamped
    sim.set_setpoint(Setpoint {
        vel_ned_mps: Some(Vec3::new(0.0, 10.0, 0.0)),
        ..Setpoint::default()
    });
    sim.run_for(4.0);
    let h = sim.truth().vel_ned_mps.xy().norm();
    assert!((h - lim.max_horizontal_speed_mps).abs() < 0.1, "{h}");
}

#[test]
fn non_finite_inputs_are_ignored_not_flown() {
    // GIVEN a hovering vehicle
    let mut sim = hover_sim();
    // WHEN given NaN setpoint fields, a NaN teleport and a NaN move
    sim.set_setpoint(Setpoint {
        pos_ned_m: Some(Vec3::new(f64::NAN, 0.0, ALT)),
        yaw_rad: Some(f64::INFINITY),
        ..Setpoint::default()
    });
    sim.teleport(Vec3::new(0.0, f64::NAN, ALT), 0.0);
    let o = sim.fly_to(
        Vec3::new(0.0, 0.0, f64::NAN),
        0.0,
        &Tolerance::default(),
        1.0,
    );
    sim.run_for(2.0);
    // THEN the move cannot be reached and the vehicle keeps hovering where it was
    assert_eq!(o.result, MoveResult::TimedOut);
    assert!((sim.truth().pos_ned_m - Vec3::new(0.0, 0.0, ALT)).norm() < 0.01);
}

// ---------------------------------------------------------------- the floor

#[test]
fn a_landed_vehicle_stays_put_even_armed_or_in_wind() {
    // GIVEN a vehicle landed and disarmed in a 4 m/s wind
    let mut c = SimConfig::default();
    c.wind.constant_ned_mps = [0.0, 4.0, 0.0];
    let mut sim = Sim::new(c, empty_world(), 3).unwrap();
    sim.reset_landed(1.0, 2.0, 0.5);
    // WHEN 5 s pass
    sim.run_for(5.0);
    // THEN it has not moved, sunk or bounced
    let p = sim.truth().pos_ned_m;
    assert_eq!(p, Vec3::new(1.0, 2.0, 0.0));
    assert!(sim.on_ground() && !sim.armed());
    // AND armed, holding its ground position, it stays on the floor within a centimetre
    sim.set_armed(true);
    sim.run_for(5.0);
    let d = sim.truth().pos_ned_m - Vec3::new(1.0, 2.0, 0.0);
    assert!(d.norm() < 0.01, "{d}");
}

#[test]
fn take_off_from_the_ground_then_land() {
    // GIVEN a landed vehicle
    let mut sim = Sim::new(SimConfig::default(), empty_world(), 3).unwrap();
    sim.reset_landed(0.0, 0.0, 0.0);
    assert!(sim.on_ground());
    // WHEN armed and given a position 2 m up
    sim.set_armed(true);
    sim.set_setpoint(pos_sp(Vec3::new(0.0, 0.0, ALT), 0.0));
    sim.run_for(5.0);
    // THEN it is flying there
    assert!(!sim.on_ground());
    assert!((sim.truth().pos_ned_m - Vec3::new(0.0, 0.0, ALT)).norm() < 0.05);
    // AND asked down to the floor, it lands and rests
    sim.set_setpoint(pos_sp(Vec3::new(0.0, 0.0, 0.2), 0.0));
    sim.run_for(5.0);
    assert!(sim.on_ground());
    assert_eq!(sim.truth().pos_ned_m.z, 0.0);
    assert_eq!(sim.truth().vel_ned_mps, Vec3::zeros());
}

// ---------------------------------------------------------------- contact

fn pole_world() -> Arc<World> {
    world_with(vec![Obstacle::Cylinder {
        north_m: 3.0,
        east_m: 0.0,
        radius_m: 0.3,
        height_m: 5.0,
    }])
}

#[test]
fn flying_into_a_pole_ends_the_move_with_contact_and_crashes() {
    // GIVEN a pole 3 m ahead of a hovering vehicle
    let mut sim = Sim::new(SimConfig::default(), pole_world(), 1).unwrap();
    sim.reset_hover(Vec3::new(0.0, 0.0, ALT), 0.0);
    assert!(!sim.in_contact() && !sim.crashed());
    // WHEN told to fly through it
    let o = sim.fly_to(Vec3::new(6.0, 0.0, ALT), 0.0, &Tolerance::default(), 10.0);
    // THEN the move ends in contact when the body sphere touches the pole, not before
    assert_eq!(o.result, MoveResult::Contact);
    let gap = (sim.truth().pos_ned_m.xy() - nalgebra::Vector2::new(3.0, 0.0)).norm() - 0.3;
    assert!(gap <= 0.25 && gap > 0.2, "{gap}");
    assert!(sim.crashed() && !sim.armed() && sim.contacts() >= 1);
    // AND the vehicle falls to the floor where it hit, on this side of the pole (it neither
    // carries on through it nor drifts away), and stays there disarmed, arming refused
    let hit = sim.truth().pos_ned_m;
    sim.run_for(3.0);
    assert!(sim.on_ground());
    let rest = sim.truth().pos_ned_m;
    assert!(
        (rest.xy() - hit.xy()).norm() < 0.01,
        "hit at {hit:?}, rests at {rest:?}"
    );
    assert!(rest.x < 3.0 - 0.3, "{rest:?}");
    sim.set_armed(true);
    sim.run_for(1.0);
    assert!(!sim.armed() && sim.on_ground());
    assert_eq!(sim.motor_speeds_radps(), [0.0; 4]);
    assert_eq!(
        sim.fly_to(Vec3::new(0.0, 0.0, ALT), 0.0, &Tolerance::default(), 1.0)
            .result,
        MoveResult::Contact
    );
    // AND a reset clears the crash
    sim.reset_hover(Vec3::new(0.0, 0.0, ALT), 0.0);
    assert!(!sim.crashed() && sim.armed() && sim.contacts() == 0);
}

#[test]
fn contact_is_exact_at_the_body_radius() {
    // GIVEN a vehicle hovering 1 mm outside touching distance of the pole
    let mut sim = Sim::new(SimConfig::default(), pole_world(), 1).unwrap();
    sim.reset_hover(Vec3::new(3.0 - 0.3 - 0.25 - 0.001, 0.0, ALT), 0.0);
    sim.run_for(1.0);
    // THEN no contact
    assert!(!sim.in_contact() && !sim.crashed());
    // WHEN teleported 2 mm closer
    sim.teleport(Vec3::new(3.0 - 0.3 - 0.25 + 0.001, 0.0, ALT), 0.0);
    // THEN that is contact and a crash
    assert!(sim.in_contact() && sim.crashed());
}

#[test]
fn the_scan_is_taken_at_the_true_pose_even_when_the_estimate_drifts() {
    // GIVEN the pole 3 m north (radius 0.3) and an estimate that has drifted 0.5 m
    let mut c = SimConfig::default();
    c.estimator.pos_drift_rate_ned_mps = [0.05, 0.0, 0.0];
    let mut sim = Sim::new(c, pole_world(), 1).unwrap();
    sim.reset_hover(Vec3::new(0.0, 0.0, ALT), 0.0);
    sim.run_for(10.0);
    let truth_n = sim.truth().pos_ned_m.x;
    assert!((sim.estimate().pos_ned_m.x - truth_n - 0.5).abs() < 0.01);
    // WHEN scanning
    let scan = sim.scan();
    // THEN the forward beam sees the pole from where the vehicle truly is (±1 cm)
    let fwd = scan
        .beams
        .iter()
        .find(|b| b.angle_deg == 0.0)
        .expect("a beam straight ahead");
    let r = fwd.range_m.expect("the pole is in range");
    assert!(
        (r - (3.0 - 0.3 - truth_n)).abs() < 0.01,
        "{r} vs truth at {truth_n}"
    );
    // AND the beam behind sees nothing
    assert!(scan
        .beams
        .iter()
        .all(|b| b.angle_deg.abs() < 90.0 || b.range_m.is_none()));
}

// ---------------------------------------------------------------- estimate

#[test]
fn by_default_the_estimate_is_the_truth() {
    let mut sim = hover_sim();
    sim.fly_to(Vec3::new(1.0, 0.0, ALT), 0.3, &Tolerance::default(), 5.0);
    let (e, t) = (sim.estimate(), *sim.truth());
    assert_eq!(
        (e.pos_ned_m, e.vel_ned_mps, e.att, e.rate_frd_radps),
        (t.pos_ned_m, t.vel_ned_mps, t.att, t.rate_frd_radps)
    );
}

#[test]
fn estimate_noise_has_the_configured_statistics() {
    // GIVEN 0.1 m position and 0.05 m/s velocity noise
    let mut c = SimConfig::default();
    c.estimator.pos_noise_std_m = 0.1;
    c.estimator.vel_noise_std_mps = 0.05;
    let mut sim = sim_with(c, 11);
    // WHEN the error is sampled once per control period for 20 s
    let (mut n, mut sum, mut sum2, mut sumv2) = (0.0, 0.0, 0.0, 0.0);
    for i in 0..20_000 {
        sim.step();
        if i % 10 == 0 {
            let e = sim.estimate().pos_ned_m - sim.truth().pos_ned_m;
            let ev = sim.estimate().vel_ned_mps - sim.truth().vel_ned_mps;
            sum += e.x;
            sum2 += e.x * e.x;
            sumv2 += ev.y * ev.y;
            n += 1.0;
        }
    }
    // THEN mean ~ 0 and std ~ configured (2000 samples: within 6%)
    let std = (sum2 / n - (sum / n).powi(2)).sqrt();
    assert!((sum / n).abs() < 0.01, "{}", sum / n);
    assert!((std - 0.1).abs() < 0.006, "{std}");
    let stdv = (sumv2 / n).sqrt();
    assert!((stdv - 0.05).abs() < 0.003, "{stdv}");
    // AND the vehicle still hovers near its setpoint (the noise is not amplified into a crash)
    assert!((sim.truth().pos_ned_m - Vec3::new(0.0, 0.0, ALT)).norm() < 0.2);
}

#[test]
fn random_walk_drift_grows_as_sqrt_time() {
    // GIVEN 300 independent estimators with a 0.1 m/√s random walk
    let cfg = EstimatorConfig {
        pos_drift_rw_m_per_sqrt_s: 0.1,
        ..EstimatorConfig::default()
    };
    let mut sum2 = 0.0;
    for seed in 0..300 {
        let mut e = Estimator::new(cfg.clone(), rand_chacha::ChaCha8Rng::seed_from_u64(seed));
        // WHEN 9 s pass in 10 ms periods
        for _ in 0..900 {
            e.advance(0.01);
        }
        sum2 += e.drift_pos_m().x.powi(2);
    }
    // THEN the drift's std is 0.1 * sqrt(9) = 0.3 m (within 10%)
    let std = (sum2 / 300.0).sqrt();
    assert!((std - 0.3).abs() < 0.03, "{std}");
}

#[test]
fn the_controller_flies_on_the_estimate_so_drift_moves_the_truth() {
    // GIVEN an estimate drifting north at 5 cm/s
    let mut c = SimConfig::default();
    c.estimator.pos_drift_rate_ned_mps = [0.05, 0.0, 0.0];
    let mut sim = sim_with(c, 2);
    // WHEN it holds its position for 10 s
    sim.run_for(10.0);
    // THEN the estimate stays on the setpoint and the truth has moved 0.5 m south
    assert!((sim.estimate().pos_ned_m - Vec3::new(0.0, 0.0, ALT)).norm() < 0.03);
    let t = sim.truth().pos_ned_m;
    assert!((t.x + 0.5).abs() < 0.03, "{t}");
}

// ---------------------------------------------------------------- wind

#[test]
fn wind_pushes_the_vehicle_and_the_controller_compensates() {
    // GIVEN a hovering vehicle
    let mut sim = hover_sim();
    // WHEN a 5 m/s east wind starts
    sim.set_wind(WindConfig {
        constant_ned_mps: [0.0, 5.0, 0.0],
        ..WindConfig::default()
    })
    .unwrap();
    let mut max_east: f64 = 0.0;
    while sim.time_s() < 15.0 {
        sim.step();
        max_east = max_east.max(sim.truth().pos_ned_m.y);
    }
    // THEN it is pushed downwind, leans into the wind and comes back
    assert!(max_east > 0.05, "{max_east}");
    let (roll, _, _) = sim.truth().att.euler_angles();
    assert!(roll < -0.02, "leans west into the wind: {roll}");
    assert!(
        sim.truth().pos_ned_m.y.abs() < 0.03,
        "{}",
        sim.truth().pos_ned_m
    );
    // AND with gusts it still holds within half a metre
    sim.set_wind(WindConfig {
        constant_ned_mps: [2.0, 0.0, 0.0],
        gust_std_mps: 1.5,
        gust_time_constant_s: 1.0,
    })
    .unwrap();
    let mut worst: f64 = 0.0;
    for _ in 0..10_000 {
        sim.step();
        worst = worst.max((sim.truth().pos_ned_m - Vec3::new(0.0, 0.0, ALT)).norm());
    }
    assert!(worst < 0.5 && worst > 0.02, "{worst}");
}

// ---------------------------------------------------------------- determinism

fn noisy_flight(seed: u64) -> Vec<[u64; 7]> {
    let mut c = SimConfig::default();
    c.estimator.pos_noise_std_m = 0.02;
    c.estimator.att_noise_std_rad = 0.005;
    c.wind.gust_std_mps = 1.0;
    let mut sim = sim_with(c, seed);
    let mut out = vec![];
    let mut yaw: f64 = 0.0;
    for turn in [45.0, 0.0, -45.0, -45.0, 0.0] {
        yaw = wrap_pi(yaw + f64::to_radians(turn));
        let p = sim.truth().pos_ned_m;
        sim.fly_to(
            p + Vec3::new(yaw.cos(), yaw.sin(), 0.0),
            yaw,
            &Tolerance::default(),
            5.0,
        );
        let t = sim.truth();
        let q = t.att.quaternion();
        out.push(
            [
                t.pos_ned_m.x,
                t.pos_ned_m.y,
                t.pos_ned_m.z,
                q.w,
                q.i,
                q.j,
                sim.time_s(),
            ]
            .map(f64::to_bits),
        );
    }
    out
}

#[test]
fn same_config_and_seed_give_a_bit_identical_trajectory() {
    // GIVEN two runs with noise and gusts and the same seed
    let a = noisy_flight(42);
    let b = noisy_flight(42);
    // THEN they are identical to the bit; another seed differs
    assert_eq!(a, b);
    assert_ne!(a, noisy_flight(43));
}
