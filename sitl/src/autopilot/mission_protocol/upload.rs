//! The upload half of the mission microservice: MISSION_COUNT opens a transfer, each
//! MISSION_ITEM(_INT) is checked and the next one requested, the last one stores the list
//! (per profile: who may restart, what a stray or out-of-order item gets).

// The legacy float MISSION_REQUEST is deprecated in the spec but still sent by both firmwares.
#![allow(deprecated)]

use super::{ack, slot, text, MissionProtocol, Peer, MAX_ITEMS};
use crate::autopilot::mission_items::MissionItem;
use crate::contract::mav::{
    MavMessage, MavMissionResult, MavMissionType, MavSeverity, MISSION_COUNT_DATA,
    MISSION_REQUEST_DATA, MISSION_REQUEST_INT_DATA,
};
use crate::contract::Profile;

/// An upload in progress.
#[derive(Debug, Clone)]
pub(super) struct Upload {
    pub(super) peer: Peer,
    pub(super) mission_type: MavMissionType,
    pub(super) count: u16,
    pub(super) items: Vec<MissionItem>,
    pub(super) current: Option<u16>,
    /// Request with MISSION_REQUEST_INT (PX4 falls back to MISSION_REQUEST after a float item).
    pub(super) int_mode: bool,
    pub(super) last_recv_s: f64,
    pub(super) last_request_s: f64,
}

impl MissionProtocol {
    pub(super) fn request(&self, u: &Upload, seq: u16) -> MavMessage {
        // ArduPilot asks with MISSION_REQUEST (MissionItemProtocol::queued_request_send) and
        // takes MISSION_ITEM_INT answers; PX4 with MISSION_REQUEST_INT in int mode.
        if self.profile == Profile::Px4 && u.int_mode {
            MavMessage::MISSION_REQUEST_INT(MISSION_REQUEST_INT_DATA {
                seq,
                target_system: u.peer.sysid,
                target_component: u.peer.compid,
                mission_type: u.mission_type,
            })
        } else {
            MavMessage::MISSION_REQUEST(MISSION_REQUEST_DATA {
                seq,
                target_system: u.peer.sysid,
                target_component: u.peer.compid,
                mission_type: u.mission_type,
            })
        }
    }

    pub(super) fn on_count(
        &mut self,
        from: Peer,
        m: &MISSION_COUNT_DATA,
        now_s: f64,
    ) -> Vec<MavMessage> {
        let t = m.mission_type;
        if slot(t).is_none() {
            // PX4: "mission type not handled" -> INVALID; ArduPilot: no protocol for the type.
            let r = match self.profile {
                Profile::Px4 => MavMissionResult::MAV_MISSION_INVALID,
                Profile::ArduPilot => MavMissionResult::MAV_MISSION_UNSUPPORTED,
            };
            return vec![ack(from, r, t, 0)];
        }
        if let Some(u) = &mut self.upload {
            let same = u.peer == from;
            match self.profile {
                // PX4: the same partner before any item = our request was lost: ask again.
                Profile::Px4 if same && u.items.is_empty() && u.mission_type == t => {
                    u.last_recv_s = now_s;
                    u.last_request_s = now_s;
                    let u = u.clone();
                    return vec![self.request(&u, 0)];
                }
                Profile::Px4 => {
                    return vec![
                        text(MavSeverity::MAV_SEVERITY_CRITICAL, "WPM: REJ. CMD: Busy"),
                        ack(from, MavMissionResult::MAV_MISSION_ERROR, t, 0),
                    ];
                }
                // ArduPilot: the same partner may restart; anyone else is DENIED.
                Profile::ArduPilot if same => self.upload = None,
                Profile::ArduPilot => {
                    return vec![ack(from, MavMissionResult::MAV_MISSION_DENIED, t, 0)]
                }
            }
        }
        if self.profile == Profile::Px4 && self.download.is_some() {
            return vec![
                text(
                    MavSeverity::MAV_SEVERITY_CRITICAL,
                    "WPM: IGN MISSION_COUNT: Busy",
                ),
                ack(from, MavMissionResult::MAV_MISSION_ERROR, t, 0),
            ];
        }
        if m.count > MAX_ITEMS {
            return vec![ack(from, MavMissionResult::MAV_MISSION_NO_SPACE, t, 0)];
        }
        if m.count == 0 {
            self.store(t, Vec::new(), None);
            return vec![ack(from, MavMissionResult::MAV_MISSION_ACCEPTED, t, 0)];
        }
        let u = Upload {
            peer: from,
            mission_type: t,
            count: m.count,
            items: Vec::with_capacity(usize::from(m.count)),
            current: None,
            int_mode: true,
            last_recv_s: now_s,
            last_request_s: now_s,
        };
        let out = vec![self.request(&u, 0)];
        self.upload = Some(u);
        out
    }

    #[allow(clippy::too_many_arguments)]
    pub(super) fn on_item(
        &mut self,
        from: Peer,
        seq: u16,
        t: MavMissionType,
        item: MissionItem,
        current: u8,
        int: bool,
        now_s: f64,
    ) -> Vec<MavMessage> {
        let profile = self.profile;
        let Some(u) = &mut self.upload else {
            // PX4 re-acks a duplicate of the last item of the upload it just completed (its
            // ACK was lost); otherwise "no transfer".
            if let Some((peer, n, lt)) = self.last_upload {
                if profile == Profile::Px4 && peer == from && lt == t && seq + 1 == n {
                    return vec![ack(
                        from,
                        MavMissionResult::MAV_MISSION_ACCEPTED,
                        t,
                        self.id_of(t),
                    )];
                }
            }
            return vec![ack(from, MavMissionResult::MAV_MISSION_ERROR, t, 0)];
        };
        if u.peer != from {
            return match profile {
                Profile::Px4 => vec![text(
                    MavSeverity::MAV_SEVERITY_CRITICAL,
                    "REJ. MIS ITEM: partner id mismatch",
                )],
                Profile::ArduPilot => vec![ack(from, MavMissionResult::MAV_MISSION_DENIED, t, 0)],
            };
        }
        if t != u.mission_type {
            // PX4: "Unexpected mission type" -> ERROR, the transfer goes on.
            return vec![ack(from, MavMissionResult::MAV_MISSION_ERROR, t, 0)];
        }
        u.last_recv_s = now_s;
        if usize::from(seq) != u.items.len() {
            // PX4 ignores it (its re-request asks again); ArduPilot answers INVALID_SEQUENCE.
            return match profile {
                Profile::Px4 => Vec::new(),
                Profile::ArduPilot => {
                    vec![ack(
                        from,
                        MavMissionResult::MAV_MISSION_INVALID_SEQUENCE,
                        t,
                        0,
                    )]
                }
            };
        }
        if !int {
            u.int_mode = false;
        }
        // ArduPilot's item 0 is home: whatever is uploaded there is not checked or flown.
        let is_home = profile == Profile::ArduPilot
            && t == MavMissionType::MAV_MISSION_TYPE_MISSION
            && seq == 0;
        if !is_home {
            if let Err(r) = item.check(t) {
                let peer = u.peer;
                self.upload = None;
                return vec![ack(peer, r, t, 0)];
            }
        }
        if current != 0 {
            u.current = Some(seq);
        }
        u.items.push(item);
        if u.items.len() == usize::from(u.count) {
            let u = self.upload.take().expect("checked above");
            self.store(t, u.items, u.current);
            self.last_upload = Some((u.peer, u.count, t));
            return vec![ack(
                u.peer,
                MavMissionResult::MAV_MISSION_ACCEPTED,
                t,
                self.id_of(t),
            )];
        }
        u.last_request_s = now_s;
        let next = u.items.len() as u16;
        let u = u.clone();
        vec![self.request(&u, next)]
    }
}
