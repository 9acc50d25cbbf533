//! The server's side of the mission microservice: routes the mission messages of a link to the
//! pure [`MissionProtocol`] and sends back what it answers (replies on the asking link;
//! re-requests and timeouts on the link of the transfer), and flies the stored mission in AUTO
//! (the [`MissionExec`] sequencer's legs handed to the flight logic). A sibling of `dispatch`
//! (which routes mission messages here) so `server.rs` only carries the hooks.

use super::flight::FlightCommand;
use super::mission_exec::{ExecView, Leg, MissionExec, MissionRun};
use super::mission_protocol::{MissionProtocol, MissionStatus, Peer};
use super::server::{view_of, Server};
use super::transport::LinkId;
use crate::contract::mav::{MavMessage, MavResult, MissionState};
use crate::contract::modes::Mode;
use crate::contract::Profile;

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
        #[allow(deprecated)] // MISSION_SET_CURRENT: legacy, still sent by ground stations.
        if matches!(msg, MavMessage::MISSION_SET_CURRENT(_)) {
            self.mission_done = None;
        }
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

impl Server {
    /// What MISSION_CURRENT says now: ACTIVE while a mission is flown in AUTO; COMPLETE once
    /// its last item is done (or, PX4, handed to RTL), and on after the mode changed, until a
    /// new upload, a new current item or a new start; else NOT_STARTED (NO_MISSION when
    /// empty). MAVSDK's `is_mission_finished` reads this state when it is not UNKNOWN.
    pub(super) fn mission_status(&self) -> MissionStatus {
        let complete = self.mission_done == Some(self.mission.revision());
        let state = match &self.mission_run {
            Some(r) if r.exec.finished() => MissionState::MISSION_STATE_COMPLETE,
            Some(_) => MissionState::MISSION_STATE_ACTIVE,
            None if complete => MissionState::MISSION_STATE_COMPLETE,
            None => MissionState::MISSION_STATE_NOT_STARTED,
        };
        self.mission.status(state)
    }

    /// Before each control step in AUTO.MISSION / AUTO (armed): steps the sequencer, hands a
    /// new leg to the flight logic, sends MISSION_ITEM_REACHED for each reached item and
    /// MISSION_CURRENT when the current item changes (the stream sends it periodically too).
    pub(super) fn mission_control(&mut self, wall_s: f64) {
        if self.logic.mode() != Mode::Mission || !self.logic.armed() {
            self.mission_run = None;
            return;
        }
        let revision = self.mission.revision();
        if self
            .mission_run
            .as_ref()
            .is_none_or(|r| r.revision != revision)
        {
            self.mission_run = Some(MissionRun {
                exec: MissionExec::new(self.cfg.profile, self.mission.current_seq()),
                revision,
                leg: None,
            });
            self.mission_done = None;
        }
        let items = self.mission.mission();
        let view = view_of(self.vehicle.as_ref());
        let ev = ExecView {
            pos_ned_m: view.pos_ned_m,
            on_ground: view.on_ground,
        };
        let home = self.logic.home_ned_m();
        let now_s = self.vehicle.time_s();
        let run = self.mission_run.as_mut().expect("set above");
        let step = run.exec.step(&items, &self.cfg.home, home, &ev, now_s);
        let new_leg = (run.leg != Some(step.leg)).then_some(step.leg);
        run.leg = Some(step.leg);
        match new_leg {
            // PX4 hands an RTL item to its RTL mode (AUTO.RTL in the HEARTBEAT), so no
            // MISSION_ITEM_REACHED comes for it: MAVSDK's mission plugin counts on that
            // (`mission_impl.cpp`, is_mission_finished: "we never receive a reached when RTL is
            // initiated after a mission").
            Some(Leg::ReturnToLaunch) if self.cfg.profile == Profile::Px4 => {
                self.mission_done = Some(revision);
                let clock = self.clock(wall_s);
                self.logic
                    .command(FlightCommand::ReturnToLaunch, clock, &view);
                self.after_mode_change();
            }
            Some(leg) => self.logic.fly_mission_leg(leg, &view),
            None => {}
        }
        for seq in step.reached {
            self.broadcast(&MissionProtocol::item_reached(seq));
        }
        if step.finished {
            self.mission_done = Some(revision);
        }
        if step.current_seq != self.mission.current_seq()
            && self.mission.set_current(step.current_seq)
        {
            let m = self
                .mission
                .mission_current(MissionState::MISSION_STATE_ACTIVE);
            self.broadcast(&m);
        }
    }

    /// MAV_CMD_DO_SET_MISSION_CURRENT: ACCEPTED (and MISSION_CURRENT) when `seq` is in the
    /// mission; the AUTO run restarts there.
    pub(super) fn set_mission_current(
        &mut self,
        seq: u16,
        follow_up: &mut Vec<MavMessage>,
    ) -> MavResult {
        if self.mission.set_current(seq) {
            self.mission_run = None;
            self.mission_done = None;
            follow_up.push(
                self.mission
                    .mission_current(MissionState::MISSION_STATE_NOT_STARTED),
            );
            MavResult::MAV_RESULT_ACCEPTED
        } else {
            MavResult::MAV_RESULT_DENIED
        }
    }
}
