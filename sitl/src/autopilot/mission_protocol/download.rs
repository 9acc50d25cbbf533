//! The download half of the mission microservice: MISSION_REQUEST_LIST answers the count,
//! each MISSION_REQUEST(_INT) an item (PX4 in order inside its transfer, ArduPilot any in-range
//! seq), MISSION_ACK ends it.

// The legacy float MISSION_ITEM and the *_INT frame names are deprecated in the spec but still
// sent and answered by both firmwares.
#![allow(deprecated)]

use super::{ack, slot, text, MissionProtocol, Peer};
use crate::contract::mav::{
    MavFrame, MavMessage, MavMissionResult, MavMissionType, MavSeverity, MISSION_COUNT_DATA,
};
use crate::contract::Profile;

/// A download in progress.
#[derive(Debug, Clone)]
pub(super) struct Download {
    pub(super) peer: Peer,
    pub(super) mission_type: MavMissionType,
    /// PX4's `_transfer_seq`: the next item it expects to be asked for.
    pub(super) next_seq: u16,
    pub(super) last_recv_s: f64,
}

/// MAV_FRAME_GLOBAL*_INT -> the same frame's float name (ArduPilot's downloads).
fn float_frame_name(f: MavFrame) -> MavFrame {
    match f {
        MavFrame::MAV_FRAME_GLOBAL_INT => MavFrame::MAV_FRAME_GLOBAL,
        MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT => MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT,
        MavFrame::MAV_FRAME_GLOBAL_TERRAIN_ALT_INT => MavFrame::MAV_FRAME_GLOBAL_TERRAIN_ALT,
        other => other,
    }
}

impl MissionProtocol {
    pub(super) fn on_request_list(
        &mut self,
        from: Peer,
        t: MavMissionType,
        now_s: f64,
    ) -> Vec<MavMessage> {
        if self.upload.is_some() {
            return match self.profile {
                Profile::Px4 => vec![text(
                    MavSeverity::MAV_SEVERITY_INFO,
                    "Mission download request ignored, already active",
                )],
                Profile::ArduPilot => vec![ack(from, MavMissionResult::MAV_MISSION_DENIED, t, 0)],
            };
        }
        if slot(t).is_none() {
            return vec![ack(from, MavMissionResult::MAV_MISSION_UNSUPPORTED, t, 0)];
        }
        let count = self.list(t).len() as u16;
        self.download = Some(Download {
            peer: from,
            mission_type: t,
            next_seq: 0,
            last_recv_s: now_s,
        });
        vec![MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
            count,
            target_system: from.sysid,
            target_component: from.compid,
            mission_type: t,
            opaque_id: self.id_of(t),
        })]
    }

    pub(super) fn on_request(
        &mut self,
        from: Peer,
        seq: u16,
        t: MavMissionType,
        int: bool,
        now_s: f64,
    ) -> Vec<MavMessage> {
        if self.upload.is_some() {
            return match self.profile {
                Profile::Px4 => vec![text(
                    MavSeverity::MAV_SEVERITY_CRITICAL,
                    "WPM: REJ. CMD: Busy",
                )],
                Profile::ArduPilot => vec![ack(from, MavMissionResult::MAV_MISSION_DENIED, t, 0)],
            };
        }
        let items = self.list(t);
        match self.profile {
            Profile::Px4 => {
                // PX4 serves requests only inside a download it started, in order (the same
                // seq again is a retry); anything else ends it with ERROR.
                let Some(d) = &mut self.download else {
                    return Vec::new();
                };
                if d.peer != from || d.mission_type != t {
                    return Vec::new();
                }
                d.last_recv_s = now_s;
                if seq == d.next_seq && usize::from(seq) < items.len() {
                    d.next_seq += 1;
                } else if seq + 1 != d.next_seq {
                    self.download = None;
                    return vec![
                        ack(from, MavMissionResult::MAV_MISSION_ERROR, t, 0),
                        text(
                            MavSeverity::MAV_SEVERITY_CRITICAL,
                            "WPM: REJ. CMD: Req. WP was unexpected",
                        ),
                    ];
                }
            }
            // ArduPilot answers any in-range request, in any order.
            Profile::ArduPilot if usize::from(seq) >= items.len() => {
                return vec![ack(
                    from,
                    MavMissionResult::MAV_MISSION_INVALID_SEQUENCE,
                    t,
                    0,
                )];
            }
            Profile::ArduPilot => {}
        }
        let item = items[usize::from(seq)];
        let current = t == MavMissionType::MAV_MISSION_TYPE_MISSION && seq == self.current_seq;
        let to = (from.sysid, from.compid);
        vec![if int {
            let mut m = item.to_int(seq, current, t, to);
            if self.profile == Profile::ArduPilot {
                // ArduPilot stores the altitude frame, not the message kind: a MISSION_ITEM_INT
                // comes back in the float frame names (`AP_Mission::mission_cmd_to_mavlink_int`,
                // `libraries/AP_Mission/AP_Mission.cpp`; seen on ArduCopter 4.7).
                m.frame = float_frame_name(m.frame);
            }
            MavMessage::MISSION_ITEM_INT(m)
        } else {
            MavMessage::MISSION_ITEM(item.to_float(seq, current, t, to))
        }]
    }

    pub(super) fn on_ack(&mut self, from: Peer, result: MavMissionResult, t: MavMissionType) {
        if self
            .download
            .as_ref()
            .is_some_and(|d| d.peer == from && d.mission_type == t)
        {
            self.download = None;
        }
        if result == MavMissionResult::MAV_MISSION_OPERATION_CANCELLED
            && self.upload.as_ref().is_some_and(|u| u.peer == from)
        {
            self.upload = None;
        }
    }
}
