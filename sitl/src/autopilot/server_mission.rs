//! The server's side of the mission microservice: routes the mission messages of a link to the
//! pure [`super::super::mission_protocol::MissionProtocol`] and sends back what it answers
//! (replies on the asking link; re-requests and timeouts on the link of the transfer). A child
//! of `server.rs` so that file only carries the hooks.

use super::super::mav::MavMessage;
use super::super::mission_protocol::Peer;
use super::{LinkId, Server};

/// Whether `msg` belongs to the mission microservice, and to whom it is addressed.
#[allow(deprecated)] // MISSION_ITEM / MISSION_REQUEST / MISSION_SET_CURRENT: legacy, answered.
pub(super) fn mission_target(msg: &MavMessage) -> Option<(u8, u8)> {
    let t = match msg {
        MavMessage::MISSION_COUNT(m) => (m.target_system, m.target_component),
        MavMessage::MISSION_ITEM_INT(m) => (m.target_system, m.target_component),
        MavMessage::MISSION_ITEM(m) => (m.target_system, m.target_component),
        MavMessage::MISSION_REQUEST_LIST(m) => (m.target_system, m.target_component),
        MavMessage::MISSION_REQUEST_INT(m) => (m.target_system, m.target_component),
        MavMessage::MISSION_REQUEST(m) => (m.target_system, m.target_component),
        MavMessage::MISSION_ACK(m) => (m.target_system, m.target_component),
        MavMessage::MISSION_CLEAR_ALL(m) => (m.target_system, m.target_component),
        MavMessage::MISSION_SET_CURRENT(m) => (m.target_system, m.target_component),
        _ => return None,
    };
    Some(t)
}

impl Server {
    /// A mission message from (`sysid`, `compid`) on `link`, already addressed to us.
    pub(super) fn on_mission(
        &mut self,
        link: LinkId,
        sysid: u8,
        compid: u8,
        msg: &MavMessage,
        wall_s: f64,
    ) {
        let peer = Peer { sysid, compid };
        let out = self.mission.handle(peer, msg, wall_s);
        if self.mission.busy() {
            self.mission_link = Some(link);
        }
        for m in out {
            if matches!(m, MavMessage::STATUSTEXT(_)) {
                self.broadcast(&m);
            } else {
                self.reply(link, &m);
            }
        }
    }

    /// Re-requests and timeouts of the transfer in progress.
    pub(super) fn mission_tick(&mut self, wall_s: f64) {
        let out = self.mission.tick(wall_s);
        let link = self.mission_link;
        for m in out {
            match link {
                Some(l) if !matches!(m, MavMessage::STATUSTEXT(_)) => self.reply(l, &m),
                _ => self.broadcast(&m),
            }
        }
    }

    /// Home moved (arming): ArduPilot's mission item 0 follows it.
    pub(super) fn mission_home_moved(&mut self) {
        let home = self.logic.home_ned_m();
        self.mission.set_home(&self.cfg.home, home);
    }
}
