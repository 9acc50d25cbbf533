//! Downloading the autopilot's mission (the MAVLink mission protocol, "Download a mission from
//! the vehicle"), as a pure client: it is told what arrived and the time (`now_s`), and says
//! what to send. The connection that carries the messages is the caller's.
//!
//! The exchange, PX4 and ArduPilot alike: MISSION_REQUEST_LIST -> MISSION_COUNT; then for each
//! seq a MISSION_REQUEST_INT -> MISSION_ITEM_INT, in order; then our MISSION_ACK (accepted). An
//! unanswered request is sent again after `timeout_s`, at most `max_retries` times in a row
//! before the download fails; late duplicates and items of another seq or mission type are
//! ignored; a MISSION_ACK from the vehicle during the transfer ends it with the vehicle's
//! result. ArduPilot's seq 0 is its home position, not a waypoint (`AP_Mission.cpp`: "command
//! #0 reserved to hold home"): [`raw_items`] leaves it out for ArduPilot.

use mavlink::dialects::ardupilotmega::{
    MavMessage, MavMissionResult, MavMissionType, MISSION_ACK_DATA, MISSION_ITEM_INT_DATA,
    MISSION_REQUEST_INT_DATA, MISSION_REQUEST_LIST_DATA,
};

use super::codec::Target;
use crate::flight::goal::items::RawItem;
use qavoid_sitl::contract::profile::Profile;

/// Wait this long for an answer before asking again, seconds. The mission protocol leaves the
/// value to the client; 1.5 s leaves room for a 100 ms-jitter link (`qavoid proxy`) and is
/// configurable ([`MissionDownload::new`]).
pub const MISSION_REQUEST_TIMEOUT_S: f64 = 1.5;
/// Ask this many times more for one message before giving up.
pub const MISSION_MAX_RETRIES: u32 = 5;

/// Why a download did not complete.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DownloadError {
    #[error(
        "mission download: no {waiting_for} from the autopilot after {tries} requests \
         {timeout_s} s apart: check the link (and that the autopilot holds a mission), then \
         try again"
    )]
    Timeout {
        waiting_for: String,
        tries: u32,
        timeout_s: f64,
    },
    #[error("mission download: the autopilot ended the transfer with {result:?} {during}")]
    Refused {
        result: MavMissionResult,
        during: String,
    },
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Waiting {
    Count,
    Item(u16),
    Done,
}

/// The download client; see the module doc.
#[derive(Debug, Clone)]
pub struct MissionDownload {
    target: Target,
    timeout_s: f64,
    max_retries: u32,
    waiting: Waiting,
    count: u16,
    items: Vec<MISSION_ITEM_INT_DATA>,
    last_sent_s: f64,
    retries: u32,
    /// Requests sent again after a timeout, for the log.
    pub re_requests: u32,
    outcome: Option<Result<Vec<MISSION_ITEM_INT_DATA>, DownloadError>>,
}

const MISSION: MavMissionType = MavMissionType::MAV_MISSION_TYPE_MISSION;

impl MissionDownload {
    /// A download from `target` (the autopilot); call [`MissionDownload::start`] to begin.
    pub fn new(target: Target, timeout_s: f64, max_retries: u32) -> Self {
        Self {
            target,
            timeout_s,
            max_retries,
            waiting: Waiting::Count,
            count: 0,
            items: Vec::new(),
            last_sent_s: 0.0,
            retries: 0,
            re_requests: 0,
            outcome: None,
        }
    }

    /// The first request (MISSION_REQUEST_LIST).
    pub fn start(&mut self, now_s: f64) -> Vec<MavMessage> {
        self.last_sent_s = now_s;
        vec![self.request()]
    }

    /// The result once finished: the items in seq order, or why not.
    pub fn outcome(&self) -> Option<&Result<Vec<MISSION_ITEM_INT_DATA>, DownloadError>> {
        self.outcome.as_ref()
    }

    pub fn is_done(&self) -> bool {
        self.outcome.is_some()
    }

    fn request(&self) -> MavMessage {
        match self.waiting {
            Waiting::Count | Waiting::Done => {
                MavMessage::MISSION_REQUEST_LIST(MISSION_REQUEST_LIST_DATA {
                    target_system: self.target.system,
                    target_component: self.target.component,
                    mission_type: MISSION,
                })
            }
            Waiting::Item(seq) => MavMessage::MISSION_REQUEST_INT(MISSION_REQUEST_INT_DATA {
                seq,
                target_system: self.target.system,
                target_component: self.target.component,
                mission_type: MISSION,
            }),
        }
    }

    fn ack(&self) -> MavMessage {
        MavMessage::MISSION_ACK(MISSION_ACK_DATA {
            target_system: self.target.system,
            target_component: self.target.component,
            mavtype: MavMissionResult::MAV_MISSION_ACCEPTED,
            mission_type: MISSION,
            opaque_id: 0,
        })
    }

    fn what(&self) -> String {
        match self.waiting {
            Waiting::Count | Waiting::Done => "MISSION_COUNT".into(),
            Waiting::Item(seq) => format!("MISSION_ITEM_INT seq {seq} of {}", self.count),
        }
    }

    /// Moves on to `waiting` and asks for it (or finishes).
    fn advance(&mut self, waiting: Waiting, now_s: f64) -> Vec<MavMessage> {
        self.waiting = waiting;
        self.retries = 0;
        self.last_sent_s = now_s;
        if waiting == Waiting::Done {
            self.outcome = Some(Ok(std::mem::take(&mut self.items)));
            return vec![self.ack()];
        }
        vec![self.request()]
    }

    /// A message from system `from_system`, received at `now_s`: what to send in reply.
    pub fn on_message(&mut self, from_system: u8, msg: &MavMessage, now_s: f64) -> Vec<MavMessage> {
        if self.is_done() || from_system != self.target.system {
            return Vec::new();
        }
        match (msg, self.waiting) {
            (MavMessage::MISSION_COUNT(c), Waiting::Count) if c.mission_type == MISSION => {
                self.count = c.count;
                self.items = Vec::with_capacity(c.count as usize);
                if c.count == 0 {
                    self.advance(Waiting::Done, now_s)
                } else {
                    self.advance(Waiting::Item(0), now_s)
                }
            }
            (MavMessage::MISSION_ITEM_INT(it), Waiting::Item(seq))
                if it.seq == seq && it.mission_type == MISSION =>
            {
                self.items.push(it.clone());
                if seq + 1 == self.count {
                    self.advance(Waiting::Done, now_s)
                } else {
                    self.advance(Waiting::Item(seq + 1), now_s)
                }
            }
            (MavMessage::MISSION_ACK(a), Waiting::Item(_) | Waiting::Count)
                if a.mission_type == MISSION =>
            {
                self.outcome = Some(Err(DownloadError::Refused {
                    result: a.mavtype,
                    during: format!("while we waited for {}", self.what()),
                }));
                self.waiting = Waiting::Done;
                Vec::new()
            }
            _ => Vec::new(),
        }
    }

    /// Called regularly: re-requests after a timeout, or fails after the last retry.
    pub fn poll(&mut self, now_s: f64) -> Vec<MavMessage> {
        if self.is_done() || now_s - self.last_sent_s < self.timeout_s {
            return Vec::new();
        }
        if self.retries >= self.max_retries {
            self.outcome = Some(Err(DownloadError::Timeout {
                waiting_for: self.what(),
                tries: self.retries + 1,
                timeout_s: self.timeout_s,
            }));
            self.waiting = Waiting::Done;
            return Vec::new();
        }
        self.retries += 1;
        self.re_requests += 1;
        self.last_sent_s = now_s;
        vec![self.request()]
    }
}

/// The downloaded items as route input: positions in degrees, labelled by seq; ArduPilot's
/// seq 0 (home) left out.
pub fn raw_items(items: &[MISSION_ITEM_INT_DATA], kind: Profile) -> Vec<RawItem> {
    items
        .iter()
        .filter(|it| !(kind == Profile::ArduPilot && it.seq == 0))
        .map(|it| {
            let frame = it.frame as u32;
            // Global frames carry 1e-7 degrees; local frames 1e-4 m; the MISSION frame plain
            // integers (MISSION_ITEM_INT's definition of x / y).
            let scale = match frame {
                0 | 3 | 5 | 6 | 10 | 11 => 1e-7,
                2 => 1.0,
                _ => 1e-4,
            };
            RawItem {
                command: it.command as u32,
                frame,
                params: [
                    it.param1 as f64,
                    it.param2 as f64,
                    it.param3 as f64,
                    it.param4 as f64,
                    it.x as f64 * scale,
                    it.y as f64 * scale,
                    it.z as f64,
                ],
                autocontinue: it.autocontinue != 0,
                label: format!("mission item seq {}", it.seq),
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::flight::goal::geo::{LatLon, MapProjection, PointNe};
    use crate::flight::goal::items::route_of_items;
    use crate::flight::goal::route::EndAction;
    use mavlink::dialects::ardupilotmega::{MavCmd, MavFrame, MISSION_COUNT_DATA};

    const AP: Target = Target {
        system: 1,
        component: 1,
    };
    const HOME: LatLon = LatLon {
        lat_deg: -35.363262,
        lon_deg: 149.165237,
    };

    fn wp(seq: u16, command: MavCmd, n: f64, e: f64) -> MISSION_ITEM_INT_DATA {
        let g = MapProjection::new(HOME).reproject(&PointNe::new(n, e));
        MISSION_ITEM_INT_DATA {
            seq,
            command,
            // What QGroundControl and MAVSDK send in MISSION_ITEM_INT (deprecated in favour of
            // frame 3, still the common one on the wire).
            #[allow(deprecated)]
            frame: MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
            x: (g.lat_deg * 1e7).round() as i32,
            y: (g.lon_deg * 1e7).round() as i32,
            z: 3.0,
            autocontinue: 1,
            mission_type: MISSION,
            ..Default::default()
        }
    }

    /// A scripted autopilot holding `items`: its answer to one of our messages.
    fn answer(items: &[MISSION_ITEM_INT_DATA], msg: &MavMessage) -> Option<MavMessage> {
        match msg {
            MavMessage::MISSION_REQUEST_LIST(_) => {
                Some(MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
                    count: items.len() as u16,
                    target_system: 255,
                    target_component: 191,
                    mission_type: MISSION,
                    opaque_id: 0,
                }))
            }
            MavMessage::MISSION_REQUEST_INT(r) => items
                .get(r.seq as usize)
                .map(|it| MavMessage::MISSION_ITEM_INT(it.clone())),
            _ => None,
        }
    }

    /// Runs a download against `items`, dropping the vehicle's answers whose index (in order
    /// of answers produced) is in `lost`; the clock advances 0.1 s per round. Returns the
    /// client and every message it sent.
    fn run(items: &[MISSION_ITEM_INT_DATA], lost: &[usize]) -> (MissionDownload, Vec<MavMessage>) {
        let mut d = MissionDownload::new(AP, MISSION_REQUEST_TIMEOUT_S, MISSION_MAX_RETRIES);
        let mut now = 0.0;
        let mut sent = d.start(now);
        let mut log = sent.clone();
        let mut answers = 0;
        while !d.is_done() && now < 120.0 {
            now += 0.1;
            let mut next = Vec::new();
            for m in &sent {
                if let Some(a) = answer(items, m) {
                    answers += 1;
                    if !lost.contains(&(answers - 1)) {
                        next.extend(d.on_message(AP.system, &a, now));
                    }
                }
            }
            next.extend(d.poll(now));
            log.extend(next.iter().cloned());
            sent = next;
        }
        (d, log)
    }

    fn mission() -> Vec<MISSION_ITEM_INT_DATA> {
        vec![
            wp(0, MavCmd::MAV_CMD_NAV_WAYPOINT, 0.0, 0.0),
            wp(1, MavCmd::MAV_CMD_NAV_TAKEOFF, 0.0, 0.0),
            wp(2, MavCmd::MAV_CMD_NAV_WAYPOINT, 20.0, 0.0),
            wp(3, MavCmd::MAV_CMD_NAV_WAYPOINT, 20.0, 20.0),
            // Land where it is: no position.
            MISSION_ITEM_INT_DATA {
                x: 0,
                y: 0,
                ..wp(4, MavCmd::MAV_CMD_NAV_LAND, 0.0, 0.0)
            },
        ]
    }

    #[test]
    fn a_clean_exchange_requests_each_seq_in_order_then_acks() {
        let (d, log) = run(&mission(), &[]);
        let items = d.outcome().unwrap().as_ref().unwrap();
        assert_eq!(items.len(), 5);
        assert!(matches!(log[0], MavMessage::MISSION_REQUEST_LIST(_)));
        let seqs: Vec<u16> = log
            .iter()
            .filter_map(|m| match m {
                MavMessage::MISSION_REQUEST_INT(r) => Some(r.seq),
                _ => None,
            })
            .collect();
        assert_eq!(seqs, vec![0, 1, 2, 3, 4]);
        assert!(
            matches!(log.last(), Some(MavMessage::MISSION_ACK(a)) if a.mavtype == MavMissionResult::MAV_MISSION_ACCEPTED)
        );
        assert_eq!(d.re_requests, 0);
    }

    #[test]
    fn lost_answers_are_re_requested_after_the_timeout() {
        // Lose the first MISSION_COUNT and the first answers for seq 2 and seq 3.
        let (d, log) = run(&mission(), &[0, 3, 5]);
        let items = d.outcome().unwrap().as_ref().unwrap();
        assert_eq!(
            items.iter().map(|i| i.seq).collect::<Vec<_>>(),
            vec![0, 1, 2, 3, 4]
        );
        assert_eq!(d.re_requests, 3);
        let lists = log
            .iter()
            .filter(|m| matches!(m, MavMessage::MISSION_REQUEST_LIST(_)))
            .count();
        assert_eq!(lists, 2);
    }

    #[test]
    fn a_silent_autopilot_ends_in_a_clear_timeout() {
        let mut d = MissionDownload::new(AP, 1.0, 2);
        d.start(0.0);
        let mut resent = 0;
        for k in 1..=50 {
            resent += d.poll(k as f64 * 0.25).len();
        }
        assert_eq!(resent, 2);
        let e = d.outcome().unwrap().as_ref().unwrap_err().to_string();
        assert!(
            e.contains("no MISSION_COUNT")
                && e.contains("3 requests")
                && e.contains("check the link"),
            "{e}"
        );
    }

    #[test]
    fn duplicates_strangers_and_other_mission_types_are_ignored() {
        let items = mission();
        let mut d = MissionDownload::new(AP, 1.5, 5);
        d.start(0.0);
        let count = answer(&items, &d.request()).unwrap();
        assert!(d.on_message(42, &count, 0.1).is_empty(), "another system");
        let out = d.on_message(1, &count, 0.1);
        assert!(matches!(
            out[0],
            MavMessage::MISSION_REQUEST_INT(MISSION_REQUEST_INT_DATA { seq: 0, .. })
        ));
        assert!(
            d.on_message(1, &count, 0.2).is_empty(),
            "a second COUNT is a late duplicate"
        );
        let mut fence = items[0].clone();
        fence.mission_type = MavMissionType::MAV_MISSION_TYPE_FENCE;
        assert!(d
            .on_message(1, &MavMessage::MISSION_ITEM_INT(fence), 0.2)
            .is_empty());
        assert!(
            d.on_message(1, &MavMessage::MISSION_ITEM_INT(items[3].clone()), 0.2)
                .is_empty(),
            "wrong seq"
        );
        let out = d.on_message(1, &MavMessage::MISSION_ITEM_INT(items[0].clone()), 0.3);
        assert!(matches!(
            out[0],
            MavMessage::MISSION_REQUEST_INT(MISSION_REQUEST_INT_DATA { seq: 1, .. })
        ));
    }

    #[test]
    fn a_vehicle_ack_mid_transfer_ends_it_with_its_result_and_an_empty_mission_acks_at_once() {
        let mut d = MissionDownload::new(AP, 1.5, 5);
        d.start(0.0);
        d.on_message(1, &answer(&mission(), &d.request()).unwrap(), 0.1);
        let nak = MavMessage::MISSION_ACK(MISSION_ACK_DATA {
            target_system: 255,
            target_component: 191,
            mavtype: MavMissionResult::MAV_MISSION_DENIED,
            mission_type: MISSION,
            opaque_id: 0,
        });
        d.on_message(1, &nak, 0.2);
        let e = d.outcome().unwrap().as_ref().unwrap_err().to_string();
        assert!(
            e.contains("MAV_MISSION_DENIED") && e.contains("seq 0 of 5"),
            "{e}"
        );
        let (d, log) = run(&[], &[]);
        assert!(d.outcome().unwrap().as_ref().unwrap().is_empty());
        assert!(matches!(log.last(), Some(MavMessage::MISSION_ACK(_))));
    }

    #[test]
    fn ardupilot_home_at_seq_0_is_not_a_waypoint_and_px4_seq_0_is() {
        let (d, _) = run(&mission(), &[]);
        let items = d.outcome().unwrap().as_ref().unwrap().clone();
        let m = MapProjection::new(HOME);
        let ap = route_of_items(
            &raw_items(&items, Profile::ArduPilot),
            &m,
            "the autopilot's mission",
            None,
        )
        .unwrap();
        assert_eq!(ap.waypoints.len(), 2);
        assert!(
            ap.waypoints[0].at.distance_m(&PointNe::new(20.0, 0.0)) < 0.02,
            "{:?}",
            ap.waypoints[0]
        );
        assert_eq!(ap.waypoints[0].label, "mission item seq 2");
        assert_eq!(ap.end, EndAction::Land);
        let raw = raw_items(&items, Profile::Px4);
        assert_eq!(raw.len(), 5);
        assert!((raw[2].params[4] - m.reproject(&PointNe::new(20.0, 0.0)).lat_deg).abs() < 1e-7);
    }
}
