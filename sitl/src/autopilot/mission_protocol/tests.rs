//! Unit and property tests of the mission microservice ([`super::MissionProtocol`]): uploads,
//! downloads, re-requests, timeouts and malformed input, per profile.

// The legacy float messages (MISSION_ITEM, MISSION_REQUEST, MISSION_SET_CURRENT) and the
// *_INT frame names are deprecated in the spec but still sent and answered by both firmwares.
#![allow(deprecated)]

use super::*;
use crate::contract::mav::{
    MavCmd, MavFrame, MISSION_CLEAR_ALL_DATA, MISSION_COUNT_DATA, MISSION_ITEM_INT_DATA,
    MISSION_REQUEST_DATA, MISSION_REQUEST_INT_DATA, MISSION_REQUEST_LIST_DATA,
};
use proptest::prelude::*;

const GCS: Peer = Peer {
    sysid: 255,
    compid: 190,
};
const OTHER: Peer = Peer {
    sysid: 42,
    compid: 1,
};
const MISSION: MavMissionType = MavMissionType::MAV_MISSION_TYPE_MISSION;

fn wp(k: i32) -> MissionItem {
    MissionItem {
        command: MavCmd::MAV_CMD_NAV_WAYPOINT,
        frame: MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
        params: [0.0, 0.5, 0.0, f32::NAN],
        x: 473_977_420 + 100 * k,
        y: 85_455_940 + 100 * k,
        z: 3.0,
        autocontinue: true,
    }
}

fn item_msg(it: &MissionItem, seq: u16) -> MavMessage {
    MavMessage::MISSION_ITEM_INT(it.to_int(seq, false, MISSION, (1, 1)))
}

fn count_msg(n: u16, t: MavMissionType) -> MavMessage {
    MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
        count: n,
        target_system: 1,
        target_component: 1,
        mission_type: t,
        opaque_id: 0,
    })
}

fn requested(out: &[MavMessage]) -> Option<u16> {
    out.iter().find_map(|m| match m {
        MavMessage::MISSION_REQUEST_INT(r) => Some(r.seq),
        MavMessage::MISSION_REQUEST(r) => Some(r.seq),
        _ => None,
    })
}

fn acked(out: &[MavMessage]) -> Option<MavMissionResult> {
    out.iter().find_map(|m| match m {
        MavMessage::MISSION_ACK(a) => Some(a.mavtype),
        _ => None,
    })
}

/// A well-behaved client uploads `items`; returns the final ACK.
fn upload(p: &mut MissionProtocol, items: &[MissionItem], now_s: f64) -> MavMissionResult {
    let mut out = p.handle(GCS, &count_msg(items.len() as u16, MISSION), now_s);
    for _ in 0..=items.len() {
        if let Some(r) = acked(&out) {
            return r;
        }
        let seq = requested(&out).expect("a request or an ack");
        out = p.handle(GCS, &item_msg(&items[usize::from(seq)], seq), now_s);
    }
    acked(&out).expect("an ack at the end")
}

/// A well-behaved client downloads the mission with MISSION_REQUEST_INT.
fn download(p: &mut MissionProtocol, now_s: f64) -> Vec<MissionItem> {
    let list = MavMessage::MISSION_REQUEST_LIST(MISSION_REQUEST_LIST_DATA {
        target_system: 1,
        target_component: 1,
        mission_type: MISSION,
    });
    let out = p.handle(GCS, &list, now_s);
    let n = match &out[0] {
        MavMessage::MISSION_COUNT(c) => c.count,
        other => panic!("expected MISSION_COUNT, got {other:?}"),
    };
    let mut got = Vec::new();
    for seq in 0..n {
        let req = MavMessage::MISSION_REQUEST_INT(MISSION_REQUEST_INT_DATA {
            seq,
            target_system: 1,
            target_component: 1,
            mission_type: MISSION,
        });
        match &p.handle(GCS, &req, now_s)[..] {
            [MavMessage::MISSION_ITEM_INT(i)] => {
                assert_eq!(i.seq, seq);
                got.push(MissionItem::from_int(i));
            }
            other => panic!("expected one MISSION_ITEM_INT, got {other:?}"),
        }
    }
    p.handle(
        GCS,
        &MavMessage::MISSION_ACK(MISSION_ACK_DATA {
            target_system: 1,
            target_component: 1,
            mavtype: MavMissionResult::MAV_MISSION_ACCEPTED,
            mission_type: MISSION,
            opaque_id: 0,
        }),
        now_s,
    );
    got
}

const ORIGIN: GeoPoint = GeoPoint {
    lat_deg: 47.397742,
    lon_deg: 8.545594,
    alt_m: 488.0,
};

#[test]
fn px4_upload_then_download_is_identical() {
    // GIVEN PX4 and three waypoints
    let mut p = MissionProtocol::new(Profile::Px4);
    let items = [wp(1), wp(2), wp(3)];
    // WHEN they are uploaded THEN ACCEPTED, and the download returns them exactly
    assert_eq!(
        upload(&mut p, &items, 0.0),
        MavMissionResult::MAV_MISSION_ACCEPTED
    );
    assert_eq!(download(&mut p, 1.0), items.to_vec());
    assert_eq!(p.current_seq(), 0);
    assert!(!p.busy());
}

#[test]
fn ardupilot_item_zero_is_home() {
    // GIVEN ArduPilot with a known home and nothing uploaded: the mission is home alone
    let mut p = MissionProtocol::new(Profile::ArduPilot);
    let home_ned = Vec3::new(0.0, 0.0, 0.0);
    p.set_home(&ORIGIN, home_ned);
    let home = MissionItem::home(&ORIGIN, home_ned);
    assert_eq!(download(&mut p, 0.0), vec![home]);
    // WHEN a mission whose item 0 is something else is uploaded
    let items = [wp(9), wp(1), wp(2)];
    assert_eq!(
        upload(&mut p, &items, 0.0),
        MavMissionResult::MAV_MISSION_ACCEPTED
    );
    // THEN item 0 reads back as home, the rest as sent (in the float frame names, as
    // AP_Mission::mission_cmd_to_mavlink_int answers), and the mission starts at item 1
    let float = |it: MissionItem| MissionItem {
        frame: MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT,
        ..it
    };
    assert_eq!(
        download(&mut p, 1.0),
        vec![home, float(wp(1)), float(wp(2))]
    );
    assert_eq!(p.current_seq(), 1);
    // AND ArduPilot asks with the legacy MISSION_REQUEST
    let out = p.handle(GCS, &count_msg(1, MISSION), 2.0);
    assert!(matches!(out[0], MavMessage::MISSION_REQUEST(_)), "{out:?}");
}

#[test]
fn lost_requests_are_repeated_at_the_profile_rate_then_time_out() {
    // PX4: re-request after 250 ms, give up after 5 s without a message
    let mut p = MissionProtocol::new(Profile::Px4);
    p.handle(GCS, &count_msg(2, MISSION), 0.0);
    assert!(p.tick(0.2).is_empty());
    assert_eq!(requested(&p.tick(0.3)), Some(0));
    p.handle(GCS, &item_msg(&wp(0), 0), 0.4);
    assert_eq!(requested(&p.tick(0.7)), Some(1));
    assert!(p.busy());
    let out = p.tick(5.5);
    assert!(!p.busy());
    assert!(
        acked(&out).is_none(),
        "PX4 sends no ACK on timeout: {out:?}"
    );
    assert!(p.mission().is_empty(), "the stored mission is unchanged");
    // ArduPilot: re-request after 1 s, OPERATION_CANCELLED after 8 s
    let mut a = MissionProtocol::new(Profile::ArduPilot);
    a.handle(GCS, &count_msg(2, MISSION), 0.0);
    assert!(a.tick(0.9).is_empty());
    assert_eq!(requested(&a.tick(1.1)), Some(0));
    assert_eq!(
        acked(&a.tick(8.2)),
        Some(MavMissionResult::MAV_MISSION_OPERATION_CANCELLED)
    );
}

#[test]
fn malformed_uploads_get_the_firmwares_answers() {
    for profile in [Profile::Px4, Profile::ArduPilot] {
        let mut p = MissionProtocol::new(profile);
        assert_eq!(
            upload(&mut p, &[wp(1), wp(2)], 0.0),
            MavMissionResult::MAV_MISSION_ACCEPTED
        );
        let before = p.mission();
        // Out of order: PX4 ignores it, ArduPilot answers INVALID_SEQUENCE; both keep going.
        p.handle(GCS, &count_msg(3, MISSION), 1.0);
        let out = p.handle(GCS, &item_msg(&wp(5), 2), 1.0);
        match profile {
            Profile::Px4 => assert!(out.is_empty(), "{out:?}"),
            Profile::ArduPilot => assert_eq!(
                acked(&out),
                Some(MavMissionResult::MAV_MISSION_INVALID_SEQUENCE)
            ),
        }
        assert!(p.busy());
        // A second upload from someone else during this one is refused.
        let out = p.handle(OTHER, &count_msg(1, MISSION), 1.0);
        let want = match profile {
            Profile::Px4 => MavMissionResult::MAV_MISSION_ERROR,
            Profile::ArduPilot => MavMissionResult::MAV_MISSION_DENIED,
        };
        assert_eq!(acked(&out), Some(want));
        // An item for the fence list during a mission upload: ERROR.
        let mut fence = wp(0).to_int(0, false, MavMissionType::MAV_MISSION_TYPE_FENCE, (1, 1));
        fence.command = MavCmd::MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION;
        let out = p.handle(GCS, &MavMessage::MISSION_ITEM_INT(fence), 1.0);
        assert_eq!(acked(&out), Some(MavMissionResult::MAV_MISSION_ERROR));
        // A NaN altitude (item 1: ArduPilot does not check its item 0, home)
        p.handle(GCS, &item_msg(&wp(0), 0), 1.0);
        let nan = MissionItem {
            z: f32::NAN,
            ..wp(1)
        };
        let out = p.handle(GCS, &item_msg(&nan, 1), 1.0);
        assert_eq!(
            acked(&out),
            Some(MavMissionResult::MAV_MISSION_INVALID_PARAM7)
        );
        // THEN the transfer is over and the stored mission is what it was
        assert!(!p.busy());
        assert_eq!(p.mission(), before, "{profile}");
    }
}

#[test]
fn px4_reacks_a_duplicate_last_item_after_its_ack_was_lost() {
    let mut p = MissionProtocol::new(Profile::Px4);
    assert_eq!(
        upload(&mut p, &[wp(1), wp(2)], 0.0),
        MavMissionResult::MAV_MISSION_ACCEPTED
    );
    let out = p.handle(GCS, &item_msg(&wp(2), 1), 0.5);
    assert_eq!(acked(&out), Some(MavMissionResult::MAV_MISSION_ACCEPTED));
    assert_eq!(p.mission(), vec![wp(1), wp(2)]);
}

#[test]
fn clear_all_count_zero_set_current_and_unsupported_types() {
    let mut p = MissionProtocol::new(Profile::Px4);
    upload(&mut p, &[wp(1), wp(2), wp(3)], 0.0);
    let rev = p.revision();
    // MISSION_SET_CURRENT in range: MISSION_CURRENT with it; out of range: refused
    let set = |seq| {
        MavMessage::MISSION_SET_CURRENT(crate::contract::mav::MISSION_SET_CURRENT_DATA {
            seq,
            target_system: 1,
            target_component: 1,
        })
    };
    match &p.handle(GCS, &set(2), 0.0)[..] {
        [MavMessage::MISSION_CURRENT(c)] => assert_eq!((c.seq, c.total), (2, 3)),
        other => panic!("{other:?}"),
    }
    p.handle(GCS, &set(7), 0.0);
    assert_eq!(p.current_seq(), 2);
    // MISSION_CLEAR_ALL empties it
    let clear = MavMessage::MISSION_CLEAR_ALL(MISSION_CLEAR_ALL_DATA {
        target_system: 1,
        target_component: 1,
        mission_type: MISSION,
    });
    assert_eq!(
        acked(&p.handle(GCS, &clear, 0.0)),
        Some(MavMissionResult::MAV_MISSION_ACCEPTED)
    );
    assert!(p.mission().is_empty());
    assert!(p.revision() > rev);
    // An upload of type ALL is not a list: PX4 INVALID
    assert_eq!(
        acked(&p.handle(
            GCS,
            &count_msg(1, MavMissionType::MAV_MISSION_TYPE_ALL),
            0.0
        )),
        Some(MavMissionResult::MAV_MISSION_INVALID)
    );
    // A count beyond storage: NO_SPACE
    assert_eq!(
        acked(&p.handle(GCS, &count_msg(MAX_ITEMS + 1, MISSION), 0.0)),
        Some(MavMissionResult::MAV_MISSION_NO_SPACE)
    );
    // MISSION_CURRENT of an empty PX4 mission: total UINT16_MAX
    match p.mission_current(MissionState::MISSION_STATE_NOT_STARTED) {
        MavMessage::MISSION_CURRENT(c) => assert_eq!(c.total, u16::MAX),
        other => panic!("{other:?}"),
    }
}

#[test]
fn legacy_mission_request_is_answered_with_a_float_mission_item() {
    let mut p = MissionProtocol::new(Profile::ArduPilot);
    upload(&mut p, &[wp(0), wp(1)], 0.0);
    let req = MavMessage::MISSION_REQUEST(MISSION_REQUEST_DATA {
        seq: 1,
        target_system: 1,
        target_component: 1,
        mission_type: MISSION,
    });
    match &p.handle(GCS, &req, 0.0)[..] {
        [MavMessage::MISSION_ITEM(i)] => {
            assert_eq!(i.seq, 1);
            assert!((f64::from(i.x) - 47.397_742_1).abs() < 1e-5, "{}", i.x);
        }
        other => panic!("{other:?}"),
    }
}

/// Messages a confused or hostile client may send during an upload.
fn arb_msg() -> impl Strategy<Value = (bool, MavMessage)> {
    let types = prop_oneof![
        Just(MISSION),
        Just(MavMissionType::MAV_MISSION_TYPE_FENCE),
        Just(MavMissionType::MAV_MISSION_TYPE_ALL),
    ];
    let coord = prop_oneof![Just(f32::NAN), Just(f32::INFINITY), -100.0f32..600.0];
    let item = (0u16..6, types.clone(), coord, any::<i32>()).prop_map(|(seq, t, z, x)| {
        MavMessage::MISSION_ITEM_INT(MISSION_ITEM_INT_DATA {
            z,
            x,
            mission_type: t,
            ..wp(0).to_int(seq, false, t, (1, 1))
        })
    });
    let count = (0u16..8, types).prop_map(|(n, t)| count_msg(n, t));
    (any::<bool>(), prop_oneof![item, count])
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 200, ..ProptestConfig::default() })]

    /// Whatever arrives, the stored mission is either what it was or exactly a list of items
    /// that each passed the checks, with an ACCEPTED ack for that upload; nothing panics.
    #[test]
    fn garbage_never_corrupts_the_stored_mission(
        ardu in any::<bool>(),
        msgs in proptest::collection::vec(arb_msg(), 1..40),
    ) {
        let profile = if ardu { Profile::ArduPilot } else { Profile::Px4 };
        let mut p = MissionProtocol::new(profile);
        upload(&mut p, &[wp(1), wp(2)], 0.0);
        let mut stored = p.mission();
        for (k, (other, m)) in msgs.iter().enumerate() {
            let from = if *other { OTHER } else { GCS };
            let now = 0.1 * k as f64;
            let out = p.handle(from, m, now);
            p.tick(now);
            let now_stored = p.mission();
            if now_stored != stored {
                prop_assert!(acked(&out).is_some_and(|r| r == MavMissionResult::MAV_MISSION_ACCEPTED));
                let skip = usize::from(profile == Profile::ArduPilot);
                for it in now_stored.iter().skip(skip) {
                    prop_assert_eq!(it.check(MISSION), Ok(()));
                }
                stored = now_stored;
            }
        }
    }
}
