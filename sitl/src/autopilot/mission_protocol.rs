//! The MAVLink mission microservice as each profile's firmware runs it: upload
//! (MISSION_COUNT -> MISSION_REQUEST(_INT) ... -> MISSION_ACK) with re-requests and a timeout,
//! download (MISSION_REQUEST_LIST -> MISSION_COUNT -> REQUEST/ITEM ... -> ACK), clear, set
//! current, the three lists (mission, fence, rally) and ArduPilot's item 0 = home. PURE: the
//! inbound message, its sender and `now_s` are arguments; the messages to send are returned.
//!
//! Sources: PX4 `src/modules/mavlink/mavlink_mission.cpp` (+ `mavlink_mission.h`:
//! MAVLINK_MISSION_RETRY_TIMEOUT_DEFAULT 250 ms, MAVLINK_MISSION_PROTOCOL_TIMEOUT_DEFAULT 5 s);
//! ArduPilot `libraries/GCS_MAVLink/MissionItemProtocol.cpp` (`update()`: re-request after
//! 1000 ms + stream slow-down, cancel after `upload_timeout_ms` = 8 s with
//! MAV_MISSION_OPERATION_CANCELLED) and `GCS_Common.cpp`. Time is the wall clock: these wait
//! for the client. One deliberate difference: ArduPilot writes uploaded items into its live
//! mission as they arrive; here (as on PX4, which fills its inactive dataman slot) an upload
//! replaces the stored list only when it completes, so a failed upload leaves it unchanged.

// The legacy float messages (MISSION_ITEM, MISSION_REQUEST, MISSION_SET_CURRENT) and the
// *_INT frame names are deprecated in the spec but still sent and answered by both firmwares.
#![allow(deprecated)]

use super::codec::{statustext, GeoPoint};
use super::mission_items::MissionItem;
use crate::contract::geometry::Vec3;
use crate::contract::mav::{
    MavMessage, MavMissionResult, MavMissionType, MavSeverity, MissionState, MISSION_ACK_DATA,
    MISSION_CURRENT_DATA, MISSION_ITEM_REACHED_DATA,
};
use crate::contract::Profile;

mod download;
mod upload;
use download::Download;
use upload::Upload;

/// Largest list accepted (MISSION_COUNT above it: MAV_MISSION_NO_SPACE).
pub const MAX_ITEMS: u16 = 1000;

/// What MISSION_CURRENT says: the current item, the count as the profile counts it, the
/// mission's state and the ids of the mission, fence and rally lists. Plain data, so the
/// telemetry snapshot carries it and the stream is built like every other one.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MissionStatus {
    pub seq: u16,
    pub total: u16,
    pub state: MissionState,
    pub ids: [u32; 3],
}

impl MissionStatus {
    pub fn message(&self) -> MavMessage {
        MavMessage::MISSION_CURRENT(MISSION_CURRENT_DATA {
            seq: self.seq,
            total: self.total,
            mission_state: self.state,
            mission_mode: 0,
            mission_id: self.ids[0],
            fence_id: self.ids[1],
            rally_points_id: self.ids[2],
        })
    }
}

/// Who sent a message (MAVLink header).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Peer {
    pub sysid: u8,
    pub compid: u8,
}

/// Re-request period and transfer timeout of a profile, wall seconds.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Timing {
    pub retry_s: f64,
    pub timeout_s: f64,
}

impl Timing {
    pub fn of(profile: Profile) -> Timing {
        match profile {
            Profile::Px4 => Timing {
                retry_s: 0.25,
                timeout_s: 5.0,
            },
            Profile::ArduPilot => Timing {
                retry_s: 1.0,
                timeout_s: 8.0,
            },
        }
    }
}

/// The stored lists and the transfer in progress.
#[derive(Debug, Clone)]
pub struct MissionProtocol {
    profile: Profile,
    timing: Timing,
    /// Mission, fence, rally, indexed by `MavMissionType as usize`. ArduPilot's mission keeps a
    /// slot 0 that always reads back as home.
    lists: [Vec<MissionItem>; 3],
    ids: [u32; 3],
    current_seq: u16,
    home: Option<MissionItem>,
    upload: Option<Upload>,
    download: Option<Download>,
    /// The last completed upload's partner and item count (PX4 re-acks a duplicate last item).
    last_upload: Option<(Peer, u16, MavMissionType)>,
    revision: u64,
}

fn slot(t: MavMissionType) -> Option<usize> {
    match t {
        MavMissionType::MAV_MISSION_TYPE_MISSION => Some(0),
        MavMissionType::MAV_MISSION_TYPE_FENCE => Some(1),
        MavMissionType::MAV_MISSION_TYPE_RALLY => Some(2),
        MavMissionType::MAV_MISSION_TYPE_ALL => None,
    }
}

/// An opaque id of a list (PX4 sends a CRC32 as `opaque_id` / `mission_id`; 0 = empty).
fn list_id(items: &[MissionItem]) -> u32 {
    if items.is_empty() {
        return 0;
    }
    let mut h: u32 = 0x811c_9dc5;
    let mut eat = |b: &[u8]| {
        for x in b {
            h = (h ^ u32::from(*x)).wrapping_mul(0x0100_0193);
        }
    };
    for it in items {
        eat(&(it.command as u32).to_le_bytes());
        eat(&(it.frame as u32).to_le_bytes());
        for p in it.params {
            eat(&p.to_bits().to_le_bytes());
        }
        eat(&it.x.to_le_bytes());
        eat(&it.y.to_le_bytes());
        eat(&it.z.to_bits().to_le_bytes());
    }
    h.max(1)
}

fn ack(to: Peer, result: MavMissionResult, t: MavMissionType, opaque_id: u32) -> MavMessage {
    MavMessage::MISSION_ACK(MISSION_ACK_DATA {
        target_system: to.sysid,
        target_component: to.compid,
        mavtype: result,
        mission_type: t,
        opaque_id,
    })
}

fn text(severity: MavSeverity, t: &str) -> MavMessage {
    statustext(severity, t)
}

impl MissionProtocol {
    pub fn new(profile: Profile) -> MissionProtocol {
        MissionProtocol {
            profile,
            timing: Timing::of(profile),
            lists: Default::default(),
            ids: [0; 3],
            current_seq: 0,
            home: None,
            upload: None,
            download: None,
            last_upload: None,
            revision: 0,
        }
    }

    /// Where home is (ArduPilot's item 0 reads back as it): the local frame's geodetic
    /// `origin` and home in that frame.
    pub fn set_home(&mut self, origin: &GeoPoint, home_ned_m: Vec3) {
        self.home = Some(MissionItem::home(origin, home_ned_m));
    }

    /// The stored mission (mission_type 0) as the vehicle flies it: for ArduPilot item 0 is
    /// home (and the list is never empty once home is known).
    pub fn mission(&self) -> Vec<MissionItem> {
        let mut v = self.lists[0].clone();
        if self.profile == Profile::ArduPilot {
            if let Some(h) = self.home {
                if v.is_empty() {
                    v.push(h);
                } else {
                    v[0] = h;
                }
            }
        }
        v
    }

    /// A stored list (any type) as a client downloads it.
    pub fn list(&self, t: MavMissionType) -> Vec<MissionItem> {
        match slot(t) {
            Some(0) => self.mission(),
            Some(i) => self.lists[i].clone(),
            None => Vec::new(),
        }
    }

    /// Bumped whenever the stored mission changes (the executor restarts on it).
    pub fn revision(&self) -> u64 {
        self.revision
    }

    pub fn current_seq(&self) -> u16 {
        self.current_seq
    }

    /// Whether a transfer (upload or download) is in progress.
    pub fn busy(&self) -> bool {
        self.upload.is_some() || self.download.is_some()
    }

    /// MISSION_SET_CURRENT / DO_SET_MISSION_CURRENT: true if `seq` is in the mission.
    pub fn set_current(&mut self, seq: u16) -> bool {
        if usize::from(seq) < self.mission().len() {
            self.current_seq = seq;
            true
        } else {
            false
        }
    }

    /// What MISSION_CURRENT reports now, as the profile counts. PX4: `total` = item count
    /// (UINT16_MAX when empty), ids of the three lists; ArduPilot: `total` = items after home.
    pub fn status(&self, state: MissionState) -> MissionStatus {
        let n = self.mission().len() as u16;
        let total = match self.profile {
            Profile::Px4 if n == 0 => u16::MAX,
            Profile::Px4 => n,
            Profile::ArduPilot => n.saturating_sub(1),
        };
        let state = if n == 0 || (self.profile == Profile::ArduPilot && n <= 1) {
            MissionState::MISSION_STATE_NO_MISSION
        } else {
            state
        };
        MissionStatus {
            seq: self.current_seq,
            total,
            state,
            ids: self.ids,
        }
    }

    /// MISSION_CURRENT as the profile sends it ([`MissionProtocol::status`]).
    pub fn mission_current(&self, state: MissionState) -> MavMessage {
        self.status(state).message()
    }

    /// MISSION_ITEM_REACHED for `seq`.
    pub fn item_reached(seq: u16) -> MavMessage {
        MavMessage::MISSION_ITEM_REACHED(MISSION_ITEM_REACHED_DATA { seq })
    }

    /// Re-requests and timeouts at `now_s`.
    pub fn tick(&mut self, now_s: f64) -> Vec<MavMessage> {
        let mut out = Vec::new();
        if let Some(u) = &self.upload {
            if now_s - u.last_recv_s > self.timing.timeout_s {
                let u = self.upload.take().expect("checked above");
                match self.profile {
                    Profile::Px4 => out.push(text(
                        MavSeverity::MAV_SEVERITY_CRITICAL,
                        "Operation timeout",
                    )),
                    Profile::ArduPilot => out.push(ack(
                        u.peer,
                        MavMissionResult::MAV_MISSION_OPERATION_CANCELLED,
                        u.mission_type,
                        0,
                    )),
                }
            } else if now_s - u.last_request_s > self.timing.retry_s {
                out.push(self.request(u, u.items.len() as u16));
                if let Some(u) = &mut self.upload {
                    u.last_request_s = now_s;
                }
            }
        }
        if let Some(d) = &self.download {
            if now_s - d.last_recv_s > Timing::of(Profile::Px4).timeout_s {
                self.download = None;
            }
        }
        out
    }

    /// Handles one inbound message from `from` at `now_s` (anything but the mission
    /// microservice's messages is ignored) and returns what to send back.
    pub fn handle(&mut self, from: Peer, msg: &MavMessage, now_s: f64) -> Vec<MavMessage> {
        match msg {
            MavMessage::MISSION_COUNT(m) => self.on_count(from, m, now_s),
            MavMessage::MISSION_ITEM_INT(m) => self.on_item(
                from,
                m.seq,
                m.mission_type,
                MissionItem::from_int(m),
                m.current,
                true,
                now_s,
            ),
            MavMessage::MISSION_ITEM(m) => self.on_item(
                from,
                m.seq,
                m.mission_type,
                MissionItem::from_float(m),
                m.current,
                false,
                now_s,
            ),
            MavMessage::MISSION_REQUEST_LIST(m) => {
                self.on_request_list(from, m.mission_type, now_s)
            }
            MavMessage::MISSION_REQUEST_INT(m) => {
                self.on_request(from, m.seq, m.mission_type, true, now_s)
            }
            MavMessage::MISSION_REQUEST(m) => {
                self.on_request(from, m.seq, m.mission_type, false, now_s)
            }
            MavMessage::MISSION_ACK(m) => {
                self.on_ack(from, m.mavtype, m.mission_type);
                Vec::new()
            }
            MavMessage::MISSION_CLEAR_ALL(m) => self.on_clear(from, m.mission_type),
            MavMessage::MISSION_SET_CURRENT(m) => {
                if self.busy() && self.profile == Profile::Px4 {
                    return vec![text(
                        MavSeverity::MAV_SEVERITY_CRITICAL,
                        "WPM: IGN WP CURR CMD: Busy",
                    )];
                }
                if self.set_current(m.seq) {
                    vec![self.mission_current(MissionState::MISSION_STATE_NOT_STARTED)]
                } else {
                    vec![text(
                        MavSeverity::MAV_SEVERITY_CRITICAL,
                        "WPM: WP CURR CMD: Not in list",
                    )]
                }
            }
            _ => Vec::new(),
        }
    }

    fn id_of(&self, t: MavMissionType) -> u32 {
        slot(t).map_or(0, |i| self.ids[i])
    }

    fn store(&mut self, t: MavMissionType, items: Vec<MissionItem>, current: Option<u16>) {
        let Some(i) = slot(t) else { return };
        self.ids[i] = list_id(&items);
        self.lists[i] = items;
        if i == 0 {
            // A new mission starts from its first item (ArduPilot: 1, after home) unless an
            // item was marked current.
            let first = u16::from(self.profile == Profile::ArduPilot);
            self.current_seq = current.unwrap_or(first);
            self.revision += 1;
        }
    }

    fn on_clear(&mut self, from: Peer, t: MavMissionType) -> Vec<MavMessage> {
        if self.busy() {
            return match self.profile {
                Profile::Px4 => vec![text(
                    MavSeverity::MAV_SEVERITY_CRITICAL,
                    "WPM: IGN CLEAR CMD: Busy",
                )],
                Profile::ArduPilot => vec![ack(from, MavMissionResult::MAV_MISSION_ERROR, t, 0)],
            };
        }
        match t {
            MavMissionType::MAV_MISSION_TYPE_ALL => {
                for lt in [
                    MavMissionType::MAV_MISSION_TYPE_MISSION,
                    MavMissionType::MAV_MISSION_TYPE_FENCE,
                    MavMissionType::MAV_MISSION_TYPE_RALLY,
                ] {
                    self.store(lt, Vec::new(), None);
                }
            }
            _ => self.store(t, Vec::new(), None),
        }
        vec![ack(from, MavMissionResult::MAV_MISSION_ACCEPTED, t, 0)]
    }
}

#[cfg(test)]
mod tests;
