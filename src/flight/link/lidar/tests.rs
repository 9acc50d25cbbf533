//! The lidar boundary's tests: conventions, merging, rejection, and the property tests of
//! "unknown, not made up".

use super::*;

/// Our SITL's layout: 72 x 5°, centres 2.5 + 5i clockwise, body FRD, 8 m range, all free.
fn sitl_msg(time_usec: u64) -> OBSTACLE_DISTANCE_DATA {
    crate::offline::fixtures::sitl_obstacle_distance(time_usec, [801; 72])
}

fn beams(m: &OBSTACLE_DISTANCE_DATA, yaw_rad: f64) -> Vec<SectorBeam> {
    let mut v = Vec::new();
    obstacle_distance_beams(m, yaw_rad, 0.0, &mut v).unwrap();
    v
}

#[test]
fn clockwise_elements_become_left_positive_angles() {
    // GIVEN an obstacle 2 m away in element 71 (cw 357.5° = 2.5° left) and element 18 (cw
    // 92.5° = right)
    let mut m = sitl_msg(1);
    m.distances[71] = 200;
    m.distances[18] = 300;
    // WHEN converted
    let v = beams(&m, 0.0);
    // THEN the left one has a positive angle, the right one a negative one
    assert_eq!(v.len(), 72);
    let left = v.iter().find(|b| b.range_m == Some(2.0)).unwrap();
    assert!((left.angle_deg - 2.5).abs() < 1e-9, "{left:?}");
    let right = v.iter().find(|b| b.range_m == Some(3.0)).unwrap();
    assert!((right.angle_deg + 92.5).abs() < 1e-9, "{right:?}");
    // and element 0 (cw 2.5°) is just right of the heading
    assert!((v[0].angle_deg + 2.5).abs() < 1e-9);
    assert!(v
        .iter()
        .all(|b| b.angle_deg > -180.0 && b.angle_deg <= 180.0));
}

#[test]
fn increment_f_wins_and_offsets_apply() {
    // GIVEN increment 10 (integer) but increment_f 2.5, offset -10
    let mut m = sitl_msg(1);
    m.increment = 10;
    m.increment_f = 2.5;
    m.angle_offset = -10.0;
    m.distances = [UNKNOWN_CM; 72];
    m.distances[4] = 150; // cw -10 + 4 * 2.5 = 0°
    m.distances[8] = 160; // cw +10 = 10° right
    let v = beams(&m, 0.0);
    // THEN unknowns are absent and the angles follow increment_f
    assert_eq!(v.len(), 2);
    assert!((v[0].angle_deg - 0.0).abs() < 1e-9);
    assert!((v[1].angle_deg + 10.0).abs() < 1e-9);
    assert!((v[0].half_width_deg - 1.25).abs() < 1e-12);
    // WHEN increment_f is 0, the integer increment counts
    m.increment_f = 0.0;
    let v = beams(&m, 0.0);
    assert!((v[0].angle_deg + 30.0).abs() < 1e-9, "{:?}", v[0]); // cw -10 + 40
}

#[test]
fn unknown_free_and_too_close() {
    let mut m = sitl_msg(1);
    m.distances[0] = UNKNOWN_CM;
    m.distances[1] = 800; // = max: free
    m.distances[2] = 5; // < min 10 cm: nearest valid reading
    m.distances[3] = 0; // touching: also the minimum
    m.distances[4] = 799;
    let v = beams(&m, 0.0);
    assert_eq!(v.len(), 71);
    assert_eq!(v[0].range_m, None);
    assert_eq!(v[1].range_m, Some(0.1));
    assert_eq!(v[2].range_m, Some(0.1));
    assert_eq!(v[3].range_m, Some(7.99));
    assert_eq!(v[4].range_m, None); // 801 = max + 1
}

#[test]
fn north_aligned_frames_are_rotated_by_the_vehicle_yaw() {
    // GIVEN an obstacle due east (cw 90° from north) in LOCAL_NED, vehicle heading east
    let mut m = sitl_msg(1);
    m.frame = MavFrame::MAV_FRAME_LOCAL_NED;
    m.angle_offset = 0.0;
    m.distances = [UNKNOWN_CM; 72];
    m.distances[18] = 250;
    // THEN it is dead ahead in the body frame
    let v = beams(&m, 90f64.to_radians());
    assert!(v[0].angle_deg.abs() < 1e-9, "{v:?}");
    // and with the vehicle heading north it is 90° to the right
    let v = beams(&m, 0.0);
    assert!((v[0].angle_deg + 90.0).abs() < 1e-9);
    // and GLOBAL (the default frame) behaves the same
    m.frame = MavFrame::MAV_FRAME_GLOBAL;
    let v = beams(&m, 180f64.to_radians());
    assert!((v[0].angle_deg - 90.0).abs() < 1e-9);
}

#[test]
fn invalid_fields_are_rejected_and_counted_never_panic() {
    let mut asm = ScanAssembler::new();
    let mut m = sitl_msg(1);
    m.increment = 0;
    m.increment_f = 0.0;
    assert_eq!(
        asm.add_obstacle_distance(&m, 0.0, 0.0),
        Err(LidarReject::NoIncrement)
    );
    for bad in [f32::NAN, f32::INFINITY, -5.0, 1e30] {
        m.increment_f = bad;
        assert!(asm.add_obstacle_distance(&m, 0.0, 0.0).is_err(), "{bad}");
    }
    let mut m = sitl_msg(1);
    m.angle_offset = f32::NAN;
    assert!(matches!(
        asm.add_obstacle_distance(&m, 0.0, 0.0),
        Err(LidarReject::BadOffset(_))
    ));
    let mut m = sitl_msg(1);
    m.min_distance = 900;
    assert!(asm.add_obstacle_distance(&m, 0.0, 0.0).is_err());
    let mut m = sitl_msg(1);
    m.max_distance = 0;
    m.min_distance = 0;
    assert!(asm.add_obstacle_distance(&m, 0.0, 0.0).is_err());
    let mut m = sitl_msg(1);
    m.frame = MavFrame::MAV_FRAME_LOCAL_ENU;
    assert!(asm.add_obstacle_distance(&m, 0.0, 0.0).is_err());
    assert_eq!(asm.rejected, 9);
    assert_eq!(asm.accepted, 0);
    let mut s = Scan::default();
    assert!(!asm.scan(0.0, &mut s));
    // A huge increment still counts one element without overflowing.
    let mut m = sitl_msg(1);
    m.increment_f = 360.0;
    assert!(asm.add_obstacle_distance(&m, 0.0, 0.0).is_ok());
}

#[test]
fn partial_messages_merge_and_reordered_ones_do_not_overwrite() {
    // GIVEN two messages, each covering half the circle with 10° increments
    let mut asm = ScanAssembler::new();
    let mut front = sitl_msg(100);
    front.increment_f = 10.0;
    front.angle_offset = -85.0; // cw -85 .. +95 over 18 elements
    front.distances = [UNKNOWN_CM; 72];
    for d in front.distances.iter_mut().take(18) {
        *d = 500;
    }
    let mut back = front.clone();
    back.angle_offset = 95.0;
    for d in back.distances.iter_mut().take(18) {
        *d = 600;
    }
    asm.add_obstacle_distance(&front, 0.0, 1.0).unwrap();
    asm.add_obstacle_distance(&back, 0.0, 1.0).unwrap();
    let mut s = Scan::default();
    assert!(asm.scan(1.1, &mut s));
    // THEN the scan has both halves
    assert_eq!(s.beams.len(), 36);
    let ahead = s.beams.iter().find(|b| b.angle_deg.abs() < 6.0).unwrap();
    assert_eq!(ahead.range_m, Some(5.0));
    let behind = s.beams.iter().find(|b| b.angle_deg.abs() > 174.0).unwrap();
    assert_eq!(behind.range_m, Some(6.0));
    // WHEN a newer front message comes, it replaces the front only
    let mut front2 = front.clone();
    front2.time_usec = 200;
    front2.distances[8] = 250; // cw -5°
    asm.add_obstacle_distance(&front2, 0.0, 1.2).unwrap();
    assert!(asm.scan(1.2, &mut s));
    assert_eq!(s.beams.len(), 36);
    assert!(s.beams.iter().any(|b| b.range_m == Some(2.5)));
    // WHEN an older (reordered) front message arrives, it does not overwrite
    asm.add_obstacle_distance(&front, 0.0, 1.3).unwrap();
    assert!(asm.scan(1.3, &mut s));
    assert!(s.beams.iter().any(|b| b.range_m == Some(2.5)));
    // THEN beams go stale after BEAM_MAX_AGE_S: the back half (received at 1.0 s) is gone,
    // the front half (received at 1.2 s) is still there
    assert!(asm.scan(1.0 + BEAM_MAX_AGE_S + 0.05, &mut s));
    assert_eq!(s.beams.len(), 18);
    assert!(!asm.scan(1.2 + BEAM_MAX_AGE_S + 0.05, &mut s));
}

#[test]
fn distance_sensor_sectors_map_clockwise() {
    let mut asm = ScanAssembler::new();
    let mk = |o, cm| DISTANCE_SENSOR_DATA {
        time_boot_ms: 10,
        min_distance: 20,
        max_distance: 1000,
        current_distance: cm,
        orientation: o,
        ..Default::default()
    };
    asm.add_distance_sensor(
        &mk(MavSensorOrientation::MAV_SENSOR_ROTATION_NONE, 300),
        0.0,
    )
    .unwrap();
    asm.add_distance_sensor(
        &mk(MavSensorOrientation::MAV_SENSOR_ROTATION_YAW_45, 400),
        0.0,
    )
    .unwrap();
    asm.add_distance_sensor(
        &mk(MavSensorOrientation::MAV_SENSOR_ROTATION_YAW_315, 1000),
        0.0,
    )
    .unwrap();
    asm.add_distance_sensor(
        &mk(MavSensorOrientation::MAV_SENSOR_ROTATION_PITCH_90, 100),
        0.0,
    )
    .unwrap();
    let mut s = Scan::default();
    assert!(asm.scan(0.1, &mut s));
    assert_eq!(s.beams.len(), 3);
    assert_eq!(s.beams[0].angle_deg, -45.0); // YAW_45 is to the right
    assert_eq!(s.beams[0].range_m, Some(4.0));
    assert_eq!(s.beams[1].angle_deg, 0.0);
    assert_eq!(s.beams[2].angle_deg, 45.0); // YAW_315 is to the left
    assert_eq!(s.beams[2].range_m, None); // at max: free
    assert!((s.max_range_m - 10.0).abs() < 1e-12);
}

// -----------------------------------------------------------------------------------------
// Property tests: arbitrary fields, as a sender on the wire could write them.

use proptest::prelude::*;

/// Every frame the dialect can decode (the wire cannot carry any other value).
#[allow(deprecated)]
const ALL_FRAMES: [MavFrame; 22] = [
    MavFrame::MAV_FRAME_GLOBAL,
    MavFrame::MAV_FRAME_LOCAL_NED,
    MavFrame::MAV_FRAME_MISSION,
    MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT,
    MavFrame::MAV_FRAME_LOCAL_ENU,
    MavFrame::MAV_FRAME_GLOBAL_INT,
    MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
    MavFrame::MAV_FRAME_LOCAL_OFFSET_NED,
    MavFrame::MAV_FRAME_BODY_NED,
    MavFrame::MAV_FRAME_BODY_OFFSET_NED,
    MavFrame::MAV_FRAME_GLOBAL_TERRAIN_ALT,
    MavFrame::MAV_FRAME_GLOBAL_TERRAIN_ALT_INT,
    MavFrame::MAV_FRAME_BODY_FRD,
    MavFrame::MAV_FRAME_RESERVED_13,
    MavFrame::MAV_FRAME_RESERVED_14,
    MavFrame::MAV_FRAME_RESERVED_15,
    MavFrame::MAV_FRAME_RESERVED_16,
    MavFrame::MAV_FRAME_RESERVED_17,
    MavFrame::MAV_FRAME_RESERVED_18,
    MavFrame::MAV_FRAME_RESERVED_19,
    MavFrame::MAV_FRAME_LOCAL_FRD,
    MavFrame::MAV_FRAME_LOCAL_FLU,
];

/// Any f32 bit pattern, weighted towards the values that break conversions.
fn wire_f32() -> impl Strategy<Value = f32> {
    prop_oneof![
        any::<u32>().prop_map(f32::from_bits),
        prop::sample::select(vec![
            0.0,
            -0.0,
            f32::NAN,
            f32::INFINITY,
            f32::NEG_INFINITY,
            f32::MAX,
            f32::MIN,
            f32::MIN_POSITIVE,
            1e-45,
            -5.0,
            1e30,
            360.0,
            360.001,
            -360.0,
            5.0,
            2.5,
        ]),
        -400.0f32..400.0,
    ]
}

/// Any u16, weighted towards 0, 1, the SITL's limits and UINT16_MAX.
fn wire_u16() -> impl Strategy<Value = u16> {
    prop_oneof![
        any::<u16>(),
        prop::sample::select(vec![0u16, 1, 10, 800, 801, u16::MAX - 1, u16::MAX]),
    ]
}

prop_compose! {
    fn any_obstacle_distance()(
        time_usec in any::<u64>(),
        fill in wire_u16(),
        sparse in prop::collection::vec((0usize..72, wire_u16()), 0..80),
        min_distance in wire_u16(),
        max_distance in wire_u16(),
        increment in prop_oneof![any::<u8>(), Just(0u8), Just(5u8)],
        increment_f in wire_f32(),
        angle_offset in wire_f32(),
        frame in prop::sample::select(ALL_FRAMES.to_vec()),
    ) -> OBSTACLE_DISTANCE_DATA {
        let mut distances = [fill; 72];
        for (i, d) in sparse {
            distances[i] = d;
        }
        OBSTACLE_DISTANCE_DATA {
            time_usec,
            distances,
            min_distance,
            max_distance,
            increment,
            increment_f,
            angle_offset,
            frame,
            ..Default::default()
        }
    }
}

/// What a valid message's element `i` must become (the module's rules, restated).
fn expected_range(d_cm: u16, min_cm: u16, max_cm: u16) -> Option<Option<f64>> {
    if d_cm == u16::MAX {
        return None;
    }
    if d_cm >= max_cm {
        return Some(None);
    }
    Some(Some(f64::from(d_cm.max(min_cm)) / 100.0))
}

fn geometry_is_valid(m: &OBSTACLE_DISTANCE_DATA, yaw_rad: f64) -> bool {
    let inc = if m.increment_f != 0.0 {
        f64::from(m.increment_f)
    } else {
        f64::from(m.increment)
    };
    let north =
        frame_yaw_offset_deg(m.frame, 0.0).is_ok() && m.frame != MavFrame::MAV_FRAME_BODY_FRD;
    inc.is_finite()
        && inc > 0.0
        && inc <= 360.0
        && m.angle_offset.is_finite()
        && m.angle_offset.abs() <= 360.0
        && m.max_distance > 0
        && m.min_distance <= m.max_distance
        && frame_yaw_offset_deg(m.frame, 0.0).is_ok()
        && (!north || yaw_rad.to_degrees().is_finite())
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(3000))]

    /// GIVEN any OBSTACLE_DISTANCE and any vehicle yaw (NaN included)
    /// WHEN converted and added to an assembler holding a good scan
    /// THEN nothing panics; an invalid message is rejected, counted and changes nothing;
    /// a valid one yields a beam only for elements it can place, each with a finite angle
    /// in (-180, 180] and a range within its limits.
    #[test]
    fn any_obstacle_distance_is_placed_or_rejected_never_made_up(
        m in any_obstacle_distance(),
        yaw_rad in prop_oneof![-10.0f64..10.0, Just(f64::NAN), Just(f64::INFINITY), Just(1e300)],
    ) {
        let mut asm = ScanAssembler::new();
        asm.add_obstacle_distance(&sitl_msg(0), 0.0, 1.0).unwrap();
        let mut before = Scan::default();
        asm.scan(1.0, &mut before);

        let mut beams = Vec::new();
        let r = obstacle_distance_beams(&m, yaw_rad, 1.0, &mut beams);
        prop_assert_eq!(r.is_ok(), geometry_is_valid(&m, yaw_rad), "{:?}", r);
        let added = asm.add_obstacle_distance(&m, yaw_rad, 1.0);
        prop_assert_eq!(added.is_ok(), r.is_ok());
        let mut after = Scan::default();
        asm.scan(1.0, &mut after);
        match r {
            Err(_) => {
                prop_assert!(beams.is_empty());
                prop_assert_eq!(asm.rejected, 1);
                prop_assert_eq!(asm.accepted, 1);
                prop_assert_eq!(&after.beams, &before.beams, "a rejected message changed the scan");
                prop_assert_eq!(after.max_range_m, before.max_range_m);
            }
            Ok(max_range_m) => {
                prop_assert_eq!(max_range_m, f64::from(m.max_distance) / 100.0);
                prop_assert_eq!(asm.accepted, 2);
                let inc = if m.increment_f != 0.0 { f64::from(m.increment_f) } else { f64::from(m.increment) };
                let n = ((360.0 / inc + 1e-9).floor() as usize).clamp(1, 72);
                let placed: Vec<Option<f64>> = m.distances[..n]
                    .iter()
                    .filter_map(|&d| expected_range(d, m.min_distance, m.max_distance))
                    .collect();
                prop_assert_eq!(beams.len(), placed.len(), "one beam per placeable element, no more");
                let lo = f64::from(m.min_distance) / 100.0;
                let hi = f64::from(m.max_distance) / 100.0;
                for (b, want) in beams.iter().zip(&placed) {
                    prop_assert!(b.angle_deg.is_finite() && b.angle_deg > -180.0 && b.angle_deg <= 180.0, "{:?}", b);
                    prop_assert!(b.half_width_deg > 0.0 && b.half_width_deg <= 180.0, "{:?}", b);
                    prop_assert_eq!(b.range_m, *want);
                    if let Some(r) = b.range_m {
                        prop_assert!(r >= lo && r <= hi, "{} not in [{}, {}]", r, lo, hi);
                    }
                }
                // The merged scan holds only finite, sorted angles.
                prop_assert!(after.beams.iter().all(|b| b.angle_deg.is_finite()));
                prop_assert!(after.beams.windows(2).all(|w| w[0].angle_deg <= w[1].angle_deg));
            }
        }
    }

    /// GIVEN a message whose every element is UINT16_MAX (nothing known), valid or not
    /// THEN it yields no beam: the scan stays unknown.
    #[test]
    fn an_all_unknown_message_makes_up_nothing(mut m in any_obstacle_distance()) {
        m.distances = [UNKNOWN_CM; 72];
        let mut asm = ScanAssembler::new();
        let _ = asm.add_obstacle_distance(&m, 0.0, 1.0);
        let mut s = Scan::default();
        prop_assert!(!asm.scan(1.0, &mut s));
        prop_assert!(s.beams.is_empty());
    }

    /// GIVEN any payload bytes under OBSTACLE_DISTANCE's or DISTANCE_SENSOR's id (what a
    /// garbled but CRC-valid frame decodes to)
    /// THEN decoding and adding never panics, and whatever is accepted has finite angles.
    #[test]
    fn any_lidar_payload_from_the_wire_never_panics(
        id in prop::sample::select(vec![330u32, 132]),
        payload in prop::collection::vec(any::<u8>(), 0..200),
        yaw_rad in prop_oneof![-4.0f64..4.0, Just(f64::NAN)],
    ) {
        use mavlink::dialects::ardupilotmega::MavMessage;
        use mavlink::{MavlinkVersion, Message};
        let mut asm = ScanAssembler::new();
        if let Ok(msg) = MavMessage::parse(MavlinkVersion::V2, id, &payload) {
            let _ = match &msg {
                MavMessage::OBSTACLE_DISTANCE(od) => asm.add_obstacle_distance(od, yaw_rad, 0.0),
                MavMessage::DISTANCE_SENSOR(ds) => asm.add_distance_sensor(ds, 0.0),
                _ => Ok(()),
            };
        }
        let mut s = Scan::default();
        asm.scan(0.0, &mut s);
        prop_assert!(s.beams.iter().all(|b| b.angle_deg.is_finite() && b.angle_deg > -180.0 && b.angle_deg <= 180.0));
        prop_assert!(s.max_range_m.is_finite() && s.max_range_m >= 0.0);
    }

    /// GIVEN any DISTANCE_SENSOR fields (any orientation the wire can carry)
    /// THEN no panic; min > max or max = 0 is rejected and counted; an accepted reading is
    /// one beam at its sector centre with a range within its limits; UINT16_MAX and
    /// non-horizontal orientations add nothing.
    #[test]
    fn any_distance_sensor_is_placed_ignored_or_rejected(
        time_boot_ms in any::<u32>(),
        min_distance in wire_u16(),
        max_distance in wire_u16(),
        current_distance in wire_u16(),
        orientation_byte in any::<u8>(),
    ) {
        use mavlink::dialects::ardupilotmega::MavMessage;
        use mavlink::{MavlinkVersion, Message};
        // The orientation as the wire decodes it: build the payload and parse it.
        let mut payload = Vec::new();
        payload.extend_from_slice(&time_boot_ms.to_le_bytes());
        payload.extend_from_slice(&min_distance.to_le_bytes());
        payload.extend_from_slice(&max_distance.to_le_bytes());
        payload.extend_from_slice(&current_distance.to_le_bytes());
        payload.extend_from_slice(&[0, 0, orientation_byte, 0]);
        let Ok(MavMessage::DISTANCE_SENSOR(m)) = MavMessage::parse(MavlinkVersion::V2, 132, &payload) else {
            return Ok(()); // an orientation the dialect has no name for: undecodable
        };
        let mut asm = ScanAssembler::new();
        let r = asm.add_distance_sensor(&m, 0.0);
        let horizontal = (orientation_byte as u32) <= 7;
        let limits_ok = max_distance > 0 && min_distance <= max_distance;
        let mut s = Scan::default();
        let any_beam = asm.scan(0.0, &mut s);
        if !horizontal {
            prop_assert!(r.is_ok() && !any_beam);
            return Ok(());
        }
        prop_assert_eq!(r.is_ok(), limits_ok);
        if !limits_ok {
            prop_assert_eq!(asm.rejected, 1);
            prop_assert!(!any_beam);
            return Ok(());
        }
        prop_assert_eq!(any_beam, current_distance != UNKNOWN_CM);
        if any_beam {
            prop_assert_eq!(s.beams.len(), 1);
            let want_deg = wrap_180(-45.0 * f64::from(orientation_byte));
            prop_assert!((s.beams[0].angle_deg - want_deg).abs() < 1e-9);
            if let Some(r) = s.beams[0].range_m {
                prop_assert!(r >= f64::from(min_distance) / 100.0 && r <= f64::from(max_distance) / 100.0);
            }
        }
    }
}
