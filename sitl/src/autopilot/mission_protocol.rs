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

mod download;
mod state;
mod upload;
pub use super::profiles::Timing;
pub use state::{MissionProtocol, MissionStatus, Peer, MAX_ITEMS};

#[cfg(test)]
mod tests;
