//! Tests of the cruise design: columns, the brake, the room scan, validation.
use std::path::Path;

use qavoid_sitl::contract::geometry::Vec3;
use qavoid_sitl::contract::scan::{Beam, Scan};

use crate::flight::ground::Tilt;
use crate::flight::policy::cruise::*;
use crate::flight::pose::Pose;

pub(crate) fn design() -> CruiseDesign {
    CruiseDesign {
        decision_hz: 5.0,
        headings_deg: vec![0.0, 20.0, -20.0],
        speeds_mps: vec![4.0, 1.5],
        brake: Brake {
            decel_mps2: 2.5,
            latency_s: 0.35,
            margin_m: 0.8,
            half_width_m: 0.7,
            turn_step_deg: 0.0,
            lookahead_s: 0.0,
            sight_memory_s: 0.0,
            vehicle_decel_fraction: 0.0,
            latency_accel_mps2: 0.0,
        },
        heading_from: HeadingFrom::Vehicle,
        speed: SpeedChoice::Table,
        ramp_mps2: 0.0,
        slow_to_arrive: false,
        bend: None,
        sector_map: None,
    }
}

#[test]
fn clearance_columns_are_headings_offered_fastest_first() {
    let mut d = design();
    d.speed = SpeedChoice::Clearance;
    d.heading_from = HeadingFrom::Goal;
    d.speeds_mps = vec![2.0, 4.0, 3.0];
    assert_eq!(d.count(), 3);
    assert_eq!(d.name(1), "g+20@fit");
    let speeds: Vec<f64> = d
        .commands(1, 0.0, None)
        .iter()
        .map(|c| c.speed_mps)
        .collect();
    assert_eq!(speeds, vec![4.0, 3.0, 2.0]);
    assert!(d
        .commands(1, 0.0, None)
        .iter()
        .all(|c| (c.heading_rad + 20f64.to_radians()).abs() < 1e-12));
    assert_eq!(design().commands(4, 0.0, None).len(), 1);
}

#[test]
fn a_bent_column_tries_its_heading_then_its_bends_nearest_the_travel_at_each_level() {
    let mut d = design();
    d.speed = SpeedChoice::Clearance;
    d.speeds_mps = vec![4.0, 2.0];
    d.bend = Some(Bend {
        max_deg: 10.0,
        step_deg: 5.0,
    });
    let ned_deg = |cs: &[CruiseCommand]| -> Vec<(i64, f64)> {
        cs.iter()
            .map(|c| (c.heading_rad.to_degrees().round() as i64, c.speed_mps))
            .collect()
    };
    // column 0 (heading change 0) from a base heading of north, hovering: the heading, then
    // the smallest bends, left (NED: counter-clockwise, negative) before right
    let hovering = ned_deg(&d.commands(0, 0.0, None));
    let at = |v: f64| [0, -5, 5, -10, 10].map(|h| (h, v));
    assert_eq!(hovering, [at(4.0), at(2.0)].concat());
    // travelling 8° right of it: the bends to the right come first, the nearest first
    let right = ned_deg(&d.commands(0, 0.0, Some(8f64.to_radians())));
    assert_eq!(
        right[..5],
        [(0, 4.0), (10, 4.0), (5, 4.0), (-5, 4.0), (-10, 4.0)]
    );
    // the offsets are mirror images of each other
    let b = d.bend.unwrap();
    assert_eq!(b.offsets_deg(None), vec![5.0, -5.0, 10.0, -10.0]);
    assert_eq!(b.offsets_deg(Some(-8.0)), vec![-10.0, -5.0, 5.0, 10.0]);
    assert_eq!(b.offsets_deg(Some(8.0)), vec![10.0, 5.0, -5.0, -10.0]);
    // a step larger than the bend is refused by name
    let mut bad = d.clone();
    bad.bend = Some(Bend {
        max_deg: 5.0,
        step_deg: 10.0,
    });
    let e = bad
        .validate(std::path::Path::new("c.toml"), "design.cruise")
        .unwrap_err()
        .to_string();
    assert!(e.contains("design.cruise.bend.step_deg"), "{e}");
}

#[test]
fn a_mirror_column_turns_the_other_way_at_the_same_speed() {
    let d = design();
    let m: Vec<_> = (0..d.count()).map(|i| d.mirror_column(i)).collect();
    assert_eq!(m, [0, 2, 1, 3, 5, 4].map(Some));
    for (i, mirror) in m.iter().enumerate() {
        let (h, v) = d.column(i);
        assert_eq!(d.column(mirror.unwrap()), (-h, v));
    }
    assert_eq!(d.mirror_column(6), None);
    let mut lopsided = design();
    lopsided.headings_deg = vec![0.0, 20.0];
    assert_eq!(lopsided.mirror_column(3), None);
}

#[test]
fn columns_are_headings_at_each_speed_and_commands_turn_left_positive() {
    let d = design();
    assert_eq!(d.count(), 6);
    assert_eq!(d.column(4), (20.0, 1.5));
    assert_eq!(d.name(2), "h-20@4");
    // heading north, +20 left: NED heading -20°
    let c = d.command(1, 0.0);
    assert!((c.heading_rad + 20f64.to_radians()).abs() < 1e-12);
    assert_eq!(c.speed_mps, 4.0);
    let sp = c.setpoint_at(Vec3::new(0.0, 0.0, -2.0), 0.5, 0.1);
    assert!(((sp.pos_ned_m - Vec3::new(0.0, 0.0, -2.0)).norm() - 2.4).abs() < 1e-12);
    assert!((sp.vel_ned_mps.norm() - 4.0).abs() < 1e-12);
    assert!(sp.pos_ned_m.y < 0.0 && sp.pos_ned_m.z == -2.0);
}

#[test]
fn the_brake_blocks_a_return_inside_the_stopping_corridor_only() {
    let b = design().brake;
    // 4 m/s: 1.4 m of latency + 3.2 m of braking
    assert!((b.stopping_m(4.0) - 4.6).abs() < 1e-12);
    let scan = ray_scan;
    assert!(b.blocking(&scan(0.0, 5.0), 0.0, 4.0).is_some());
    assert!(b.blocking(&scan(0.0, 5.0), 0.0, 1.5).is_none());
    assert!(b.blocking(&scan(0.0, 5.5), 0.0, 4.0).is_none());
    // 3 m off to the side at 30°: outside the 0.7 m corridor
    assert!(b.blocking(&scan(30.0, 3.0), 0.0, 4.0).is_none());
    // ... but in the way of a 30° left travel
    assert!(b.blocking(&scan(30.0, 3.0), 30.0, 4.0).is_some());
    // hovering, a post nearer ahead than the margin blocks; one beside the body does not
    assert!(b.blocking(&scan(0.0, 0.5), 0.0, 0.0).is_some());
    assert!(b.blocking(&scan(90.0, 0.5), 0.0, 0.0).is_none());
    // a turn from 0 to 60° left at 4 m/s past a post at 30°, 3 m: the straight corridors
    // are clear, the curve between them is not
    let turn = Brake {
        turn_step_deg: 15.0,
        ..b
    };
    let need = b.need_m(4.0, 4.0);
    let north = |v: f64| Motion {
        pose: Pose {
            pos_ned_m: Vec3::new(0.0, 0.0, -2.0),
            yaw_rad: 0.0,
        },
        vel_ned_mps: Vec3::new(v, 0.0, 0.0),
        tilt: None,
        commanded_mps: v,
    };
    let s = scan(30.0, 3.0);
    assert!(b
        .blocking_turn(Seen::now(&s), &north(4.0), 60.0, need)
        .is_none());
    assert!(turn
        .blocking_turn(Seen::now(&s), &north(4.0), 60.0, need)
        .is_some());
    assert!(turn
        .blocking_turn(Seen::now(&s), &north(0.0), 60.0, need)
        .is_none());
    // pitched 20° nose down 2 m up: the ground comes within 0.5 m of the beam ahead at
    // 1.5 / sin 20° = 4.4 m (the drop per metre of range), so an empty scan vouches for no corridor longer than that
    let mut tilted = north(4.0);
    tilted.tilt = Some(Tilt {
        roll_rad: 0.0,
        pitch_rad: -20f64.to_radians(),
        height_m: 2.0,
    });
    let sight = tilted.sight_m(0.0);
    assert!(
        (sight - 1.5 / 20f64.to_radians().sin()).abs() < 1e-9,
        "{sight}"
    );
    assert!(b
        .blocking_seen(Seen::now(&scan(90.0, 5.0)), &tilted, 0.0, 5.0)
        .is_some());
    assert!(b
        .blocking_seen(Seen::now(&scan(90.0, 5.0)), &tilted, 0.0, 3.5)
        .is_none());
    assert!(b
        .blocking_seen(Seen::now(&scan(90.0, 5.0)), &north(4.0), 0.0, 5.0)
        .is_none());
    assert!(tilted.sight_m(180.0).is_infinite());
    // what a beam proves to remember: ahead, as far as it sees; behind, where the tilted beam
    // rises, only until it is 1 m above the lidar (1 / sin 20° = 2.9 m)
    assert_eq!(tilted.proof_sight_m(0.0), sight);
    let behind = tilted.proof_sight_m(180.0);
    assert!(
        (behind - 1.0 / 20f64.to_radians().sin()).abs() < 1e-9,
        "{behind}"
    );
    assert!(north(4.0).proof_sight_m(180.0).is_infinite());
    // a level look 0.2 s earlier proved the corridor free past the tilted sight: a brake
    // with a sight memory vouches for it, one without does not
    let open = open_72();
    let mut memory = crate::flight::sense::sight_memory::SightMemory::new(1.0);
    memory.record(&open, &north(4.0).pose, |_| f64::INFINITY, 0.0);
    memory.record(&open, &tilted.pose, |a| tilted.sight_m(a), 0.2);
    let remembered = Seen {
        scan: &open,
        memory: Some(&memory),
    };
    let recalls = Brake {
        sight_memory_s: 1.0,
        ..b
    };
    assert!(recalls
        .blocking_seen(remembered, &tilted, 0.0, 5.0)
        .is_none());
    assert!(b.blocking_seen(remembered, &tilted, 0.0, 5.0).is_some());
    // fitted to the vehicle: the larger of the floor and the fraction of its limit
    let fits = Brake {
        vehicle_decel_fraction: 0.8,
        ..b
    };
    assert_eq!(fits.for_vehicle(Some(5.0)).decel_mps2, 4.0);
    assert_eq!(fits.for_vehicle(Some(2.5)).decel_mps2, b.decel_mps2);
    assert_eq!(fits.for_vehicle(None).decel_mps2, b.decel_mps2);
    assert_eq!(fits.for_vehicle(Some(f64::NAN)).decel_mps2, b.decel_mps2);
    assert_eq!(
        b.for_vehicle(Some(5.0)),
        b,
        "fraction 0: the design's brake always"
    );
    assert!(fits.for_vehicle(Some(5.0)).stopping_m(4.0) < b.stopping_m(4.0) - 1.0);
    // but not past what the level look saw (7.8 m)
    assert!(recalls
        .blocking_seen(remembered, &tilted, 0.0, 7.9)
        .is_some());
    // anticipation: speeding up or holding the speed needs more room, slowing down does not
    let ahead = Brake {
        lookahead_s: 0.4,
        ..b
    };
    assert!((ahead.need_m(4.0, 4.0) - (4.6 + 0.8 + 1.6)).abs() < 1e-12);
    assert!((ahead.need_m(2.0, 4.0) - b.need_m(2.0, 4.0)).abs() < 1e-12);
    assert!((b.need_m(2.0, 4.0) - 5.4).abs() < 1e-12);
}

#[test]
fn a_corridor_longer_than_the_lidar_s_range_is_not_vouched_for() {
    // GIVEN an 8 m lidar with nothing in range, a level vehicle (no tilt) moving north
    let b = design().brake;
    let open = open_72();
    let level = Motion {
        pose: Pose {
            pos_ned_m: Vec3::new(0.0, 0.0, -2.0),
            yaw_rad: 0.0,
        },
        vel_ned_mps: Vec3::new(4.0, 0.0, 0.0),
        tilt: None,
        commanded_mps: 4.0,
    };
    // THEN a corridor within the range is clear, and one of 8.8 m (ArduCopter's brake at
    // 4 m/s) is blocked at the range: past 8 m an empty beam proves nothing
    assert!(b
        .blocking_seen(Seen::now(&open), &level, 0.0, 7.9)
        .is_none());
    assert_eq!(
        b.blocking_seen(Seen::now(&open), &level, 0.0, 8.8),
        Some((8.0, 0.0))
    );
    // a scan that states no range (0) is not cut
    let unstated = Scan {
        max_range_m: 0.0,
        ..open.clone()
    };
    assert!(b
        .blocking_seen(Seen::now(&unstated), &level, 0.0, 8.8)
        .is_none());
}

/// OBSTACLE_DISTANCE's 72 sectors of an 8 m lidar, nothing in range.
fn open_72() -> Scan {
    Scan {
        beams: (0..72)
            .map(|i| Beam {
                angle_deg: qavoid_sitl::contract::geometry::wrap_180(-(2.5 + 5.0 * i as f64)),
                range_m: None,
            })
            .collect(),
        max_range_m: 8.0,
    }
}

/// The simulator's 360 rays of 1°, one return at integer `angle_deg`.
fn ray_scan(angle_deg: f64, range_m: f64) -> Scan {
    Scan {
        beams: (0..360)
            .map(|k| {
                let a = k as f64 - 179.0;
                Beam {
                    angle_deg: a,
                    range_m: (a == angle_deg).then_some(range_m),
                }
            })
            .collect(),
        max_range_m: 8.0,
    }
}

#[test]
fn a_sector_return_blocks_wherever_in_its_sector_it_may_lie() {
    // GIVEN ArduPilot's 8 sectors, a return at 1.5 m in the front-left one (22.5-67.5° left)
    let b = design().brake;
    let eight = |left_deg: f64, r: f64| Scan {
        beams: (0..8)
            .map(|k| {
                let a = wrap_deg(k as f64 * 45.0);
                Beam {
                    angle_deg: a,
                    range_m: (a == left_deg).then_some(r),
                }
            })
            .collect(),
        max_range_m: 8.0,
    };
    assert_eq!(sector_width_deg(&eight(45.0, 1.5)), 45.0);
    // WHEN the brake judges the way straight ahead at 4 m/s
    // THEN it blocks: the return may lie 22.5° off, 0.57 m beside the travel, inside the
    // 0.7 m corridor (at the sector's centre, 1.06 m beside, it would not)
    assert!(b.blocking(&eight(45.0, 1.5), 0.0, 4.0).is_some());
    assert!(b.blocking(&ray_scan(45.0, 1.5), 0.0, 4.0).is_none());
    // AND a return of the side sector (67.5-112.5°) does not
    assert!(b.blocking(&eight(90.0, 1.5), 0.0, 4.0).is_none());
    // AND OBSTACLE_DISTANCE's 5° sectors are arcs too
    let mut od = ray_scan(0.0, 1.0);
    od.beams = (0..72)
        .map(|k| Beam {
            angle_deg: -(2.5 + 5.0 * k as f64),
            range_m: None,
        })
        .collect();
    assert_eq!(sector_width_deg(&od), 5.0);
}

fn wrap_deg(a: f64) -> f64 {
    qavoid_sitl::contract::geometry::wrap_180(a)
}

#[test]
fn near_the_goal_the_speed_is_the_fastest_level_that_stops_there() {
    // GIVEN levels 4 and 1.5 m/s (stopping 4.6 m and 1.425 m)
    let mut d = design();
    assert!(d.arrival_cap_mps(2.0).is_infinite());
    d.slow_to_arrive = true;
    // THEN far away 4, nearer than 4.6 m 1.5, and nearer than every stop still the slowest
    assert_eq!(d.arrival_cap_mps(10.0), 4.0);
    assert_eq!(d.arrival_cap_mps(3.0), 1.5);
    assert_eq!(d.arrival_cap_mps(0.5), 1.5);
}

#[test]
fn the_room_scan_subtracts_the_stopping_distance() {
    let d = design();
    let s = Scan {
        beams: vec![
            Beam {
                angle_deg: 0.0,
                range_m: Some(6.0),
            },
            Beam {
                angle_deg: 90.0,
                range_m: None,
            },
        ],
        max_range_m: 8.0,
    };
    let mut out = Scan::default();
    d.room_scan(&s, 4.0, &mut out);
    assert!((out.beams[0].range_m.unwrap() - 1.4).abs() < 1e-12);
    assert_eq!(out.beams[1].range_m, None);
    d.room_scan(&s, 0.0, &mut out);
    assert_eq!(out.beams[0].range_m, Some(6.0));
}

#[test]
fn bad_cruise_designs_name_the_field() {
    let p = Path::new("cruise.toml");
    let mut d = design();
    d.speeds_mps = vec![4.0, 4.0];
    let e = d.validate(p, "design.cruise").unwrap_err().to_string();
    assert!(e.contains("design.cruise.speeds_mps[1]"), "{e}");
    let mut d = design();
    d.brake.decel_mps2 = 0.0;
    let e = d.validate(p, "design.cruise").unwrap_err().to_string();
    assert!(e.contains("design.cruise.brake.decel_mps2"), "{e}");
    let mut d = design();
    d.decision_hz = 0.0;
    assert!(d
        .validate(p, "design.cruise")
        .unwrap_err()
        .to_string()
        .contains("decision_hz"));
}

#[test]
fn a_ramped_setpoint_speeds_up_at_the_ramp_and_slows_down_at_once() {
    let c = CruiseCommand {
        heading_rad: 0.0,
        speed_mps: 4.0,
    };
    let o = Vec3::new(0.0, 0.0, -2.0);
    let ramp = Ramp {
        from_mps: 2.0,
        accel_mps2: 2.0,
    };
    // 0.5 s in: 3 m/s; the target 0.6 s along (the lead): 2 * 0.6 + 0.6² = 1.56 m
    let sp = c.setpoint_ramped(o, ramp, 0.5, 0.1);
    assert!((sp.vel_ned_mps.x - 3.0).abs() < 1e-12);
    assert!((sp.pos_ned_m.x - (2.0 * 0.6 + 0.6 * 0.6)).abs() < 1e-12);
    // past the ramp (1 s): at the command, 3 m in the first second then 4 m/s
    let sp = c.setpoint_ramped(o, ramp, 1.9, 0.1);
    assert!((sp.vel_ned_mps.x - 4.0).abs() < 1e-12);
    assert!((sp.pos_ned_m.x - (3.0 + 4.0)).abs() < 1e-12);
    // slowing down, or no ramp: the step of setpoint_at
    let slow = CruiseCommand {
        speed_mps: 1.0,
        ..c
    };
    assert_eq!(
        slow.setpoint_ramped(o, ramp, 0.5, 0.1),
        slow.setpoint_at(o, 0.5, 0.1)
    );
    assert_eq!(
        c.setpoint_ramped(o, Ramp::STEP, 0.5, 0.1),
        c.setpoint_at(o, 0.5, 0.1)
    );
    let r = Ramp::onto(&c, Vec3::new(-1.0, 3.0, 0.0), Vec3::zeros(), 2.0);
    assert_eq!(r.from_mps, 0.0);
    let r = Ramp::onto(&c, Vec3::new(1.0, 0.0, 0.0), Vec3::new(2.5, 0.0, 0.0), 2.0);
    assert_eq!(r.from_mps, 2.5);
}
