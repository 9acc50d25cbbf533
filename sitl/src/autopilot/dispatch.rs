//! The server's dispatch: what each received packet means and what it is answered with.
//! Signature check first ([`Server::admit`]), then "is it addressed to us"
//! ([`addressed_to_us`]), then the message: commands to the flight logic, setpoints, modes,
//! parameters, stream requests, time sync; mission messages to `mission_link`. Replies go through the transport; the messages they
//! carry are built by `telemetry`.

use super::codec::{self, Framer, Incoming};
use super::commands::{self, Request};
use super::flight::{Clock, FlightCommand};
use super::mission_link::mission_target;
use super::offboard;
use super::server::{view_of, Server};
use super::streams::Stream;
use super::telemetry;
use super::transport::{Inbound, LinkId};
use crate::contract::mav::{self, MavMessage, MavResult};
use crate::contract::signing::unix_now_us;
use crate::contract::Profile;

/// How often a rejected frame is logged: the first, then every this many (a flood of forged
/// frames cannot flood the log).
const REJECT_LOG_EVERY: u64 = 100;

/// What kind of request a target check is for (the rules differ, as on the real autopilots).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Addressed {
    /// COMMAND_LONG / COMMAND_INT with this command.
    Command(mav::MavCmd),
    /// SET_MODE (it has no target component).
    SetMode,
    /// SET_POSITION_TARGET_LOCAL_NED.
    Setpoint,
    /// PARAM_* and REQUEST_DATA_STREAM requests.
    Request,
}

/// Whether a request with these target ids is for us (system [`codec::SYSTEM_ID`], component
/// [`codec::COMPONENT_ID`]); `target_component` 0 means every component.
///
/// PX4 (mavlink_receiver.cpp `evaluate_target_ok`) obeys a command only when target_system is
/// its own id, except REQUEST_AUTOPILOT_CAPABILITIES and REQUEST_PROTOCOL_VERSION, which may be
/// broadcast (target_system 0, any component); its commander likewise ignores SET_MODE and
/// setpoints for another system. ArduPilot's routing treats target_system 0 as a broadcast that
/// every vehicle processes. Parameter and stream requests accept 0 on both (ground stations
/// broadcast them).
// The two broadcast commands are superseded by REQUEST_MESSAGE; old clients still send them.
#[allow(deprecated)]
pub fn addressed_to_us(
    profile: Profile,
    kind: Addressed,
    target_system: u8,
    target_component: u8,
) -> bool {
    let ours_or_broadcast = target_system == 0 || target_system == codec::SYSTEM_ID;
    let component_ok = target_component == 0 || target_component == codec::COMPONENT_ID;
    match (profile, kind) {
        (
            Profile::Px4,
            Addressed::Command(
                mav::MavCmd::MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES
                | mav::MavCmd::MAV_CMD_REQUEST_PROTOCOL_VERSION,
            ),
        ) => ours_or_broadcast,
        (Profile::Px4, Addressed::Command(_) | Addressed::Setpoint) => {
            target_system == codec::SYSTEM_ID && component_ok
        }
        (Profile::Px4, Addressed::SetMode) => target_system == codec::SYSTEM_ID,
        (_, Addressed::SetMode) => ours_or_broadcast,
        _ => ours_or_broadcast && component_ok,
    }
}

impl Server {
    /// Frames what a reader forwarded and acts on every packet that passes [`Server::admit`].
    pub(super) fn on_inbound(&mut self, inb: Inbound, wall_s: f64) {
        match inb {
            Inbound::Udp { link, from, bytes } => {
                if self.verifier.is_none() {
                    self.links.set_udp_remote(link, from);
                }
                let mut framer = Framer::new();
                framer.push(&bytes);
                while let Some(p) = framer.next_packet() {
                    if self.admit(&p) {
                        // Replies go to whoever sent the last frame we accept.
                        self.links.set_udp_remote(link, from);
                        self.on_packet(LinkId::Udp(link), p, wall_s);
                    }
                }
                framer.clear_partial();
                self.stats.bad_packets += framer.bad_packets;
            }
            Inbound::TcpData { id, bytes } => {
                if !self.links.tcp_push(id, &bytes) {
                    return;
                }
                // The client is looked up again per packet: handling one may not remove it, but
                // the borrow of the links must end before `on_packet` takes `self`.
                loop {
                    let (p, bad) = self.links.tcp_next_packet(id);
                    self.stats.bad_packets += bad;
                    match p {
                        Some(p) => {
                            if self.admit(&p) {
                                self.on_packet(LinkId::Tcp(id), p, wall_s);
                            }
                        }
                        None => break,
                    }
                }
            }
            Inbound::TcpClosed { id } => {
                self.links.remove_tcp(id);
            }
        }
    }

    /// With a key: whether the frame's signature is good (a rejected frame is counted by the
    /// verifier, logged now and then, written to the tlog, and never acted on). Without: true.
    pub(super) fn admit(&mut self, p: &Incoming) -> bool {
        let Some(v) = self.verifier.as_mut() else {
            return true;
        };
        match v.verify(&p.packet, unix_now_us()) {
            Ok(_) => true,
            Err(why) => {
                let c = v.counts();
                let rejected = c.unsigned + c.bad_signature + c.replayed + c.stale + c.malformed;
                if rejected == 1 || rejected.is_multiple_of(REJECT_LOG_EVERY) {
                    tracing::warn!(
                        "ignored a frame from system {} component {} (message {}): {why} ({rejected} rejected so far: {} unsigned, {} bad signature, {} replayed, {} stale, {} malformed)",
                        p.system_id, p.component_id, p.msg_id,
                        c.unsigned, c.bad_signature, c.replayed, c.stale, c.malformed
                    );
                }
                self.links.tlog_write(&p.packet, self.vehicle.time_s());
                false
            }
        }
    }

    /// Whether a request is for us ([`addressed_to_us`]); counts the ones that are not.
    fn for_us(&mut self, kind: Addressed, target_system: u8, target_component: u8) -> bool {
        let ok = addressed_to_us(self.cfg.profile, kind, target_system, target_component);
        if !ok {
            self.stats.misaddressed += 1;
            if self.stats.misaddressed == 1
                || self.stats.misaddressed.is_multiple_of(REJECT_LOG_EVERY)
            {
                tracing::info!(
                    "ignored {kind:?} addressed to system {target_system} component {target_component} ({} so far)",
                    self.stats.misaddressed
                );
            }
        }
        ok
    }

    // SET_MODE and REQUEST_DATA_STREAM: superseded, still sent by pymavlink / MAVProxy. Each arm
    // reads "which message", then "is it addressed to us": kept as two steps on purpose.
    #[allow(deprecated, clippy::collapsible_match)]
    fn on_packet(&mut self, link: LinkId, p: Incoming, wall_s: f64) {
        self.stats.packets_received += 1;
        self.links.tlog_write(&p.packet, self.vehicle.time_s());
        let Some(msg) = p.message else {
            // CRC-valid but undecodable: a command our dialect cannot name still gets its ACK.
            if let Some(cmd) = codec::raw_command_number(p.msg_id, &p.payload) {
                self.stats.commands += 1;
                let t = self.vehicle.time_s();
                self.links
                    .reply_raw_ack(link, cmd, MavResult::MAV_RESULT_UNSUPPORTED, t);
            }
            return;
        };
        let clock = self.clock(wall_s);
        if let Some((ts, tc)) = mission_target(&msg) {
            if self.for_us(Addressed::Request, ts, tc) {
                self.on_mission(link, p.system_id, p.component_id, &msg, wall_s);
            }
            return;
        }
        match msg {
            MavMessage::COMMAND_LONG(c) => {
                if self.for_us(
                    Addressed::Command(c.command),
                    c.target_system,
                    c.target_component,
                ) {
                    let r = commands::decode_long(&c);
                    self.on_command(link, c.command, r, wall_s);
                }
            }
            MavMessage::COMMAND_INT(c) => {
                if self.for_us(
                    Addressed::Command(c.command),
                    c.target_system,
                    c.target_component,
                ) {
                    let r = commands::decode_int(&c);
                    self.on_command(link, c.command, r, wall_s);
                }
            }
            MavMessage::SET_POSITION_TARGET_LOCAL_NED(s) => {
                if self.for_us(Addressed::Setpoint, s.target_system, s.target_component) {
                    let view = view_of(self.vehicle.as_ref());
                    let _ = self.logic.setpoint(&s, clock, &view);
                }
            }
            MavMessage::SET_POSITION_TARGET_GLOBAL_INT(g) => {
                if self.for_us(Addressed::Setpoint, g.target_system, g.target_component) {
                    self.on_global_setpoint(&g, clock);
                }
            }
            MavMessage::SET_MODE(s) => {
                if self.for_us(Addressed::SetMode, s.target_system, 0) {
                    self.on_set_mode(link, s.custom_mode, clock);
                }
            }
            MavMessage::PARAM_REQUEST_LIST(r) => {
                if self.for_us(Addressed::Request, r.target_system, r.target_component) {
                    for i in 0..self.logic.params.len() {
                        let m = telemetry::param_value(&self.logic.params, i);
                        self.reply(link, &m);
                    }
                }
            }
            MavMessage::PARAM_REQUEST_READ(r) => {
                if self.for_us(Addressed::Request, r.target_system, r.target_component) {
                    self.on_param_read(link, &r);
                }
            }
            MavMessage::PARAM_SET(s) => {
                if self.for_us(Addressed::Request, s.target_system, s.target_component) {
                    self.on_param_set(link, &s);
                }
            }
            MavMessage::TIMESYNC(t) => {
                if t.tc1 == 0 {
                    let now_ns = (self.vehicle.time_s() * 1e9) as i64;
                    let m = MavMessage::TIMESYNC(mav::TIMESYNC_DATA {
                        tc1: now_ns,
                        ts1: t.ts1,
                        target_system: p.system_id,
                        target_component: p.component_id,
                    });
                    self.reply(link, &m);
                }
            }
            MavMessage::REQUEST_DATA_STREAM(r) => {
                if self.for_us(Addressed::Request, r.target_system, r.target_component) {
                    self.request_data_stream(
                        r.req_stream_id as u8,
                        r.req_message_rate,
                        r.start_stop,
                    );
                }
            }
            _ => {}
        }
    }

    /// SET_POSITION_TARGET_GLOBAL_INT: the local point it names, handed on as a local setpoint.
    fn on_global_setpoint(&mut self, g: &mav::SET_POSITION_TARGET_GLOBAL_INT_DATA, clock: Clock) {
        let home = self.logic.home_ned_m();
        match offboard::global_to_local(g, &self.cfg.home, home) {
            Ok(s) => {
                let view = view_of(self.vehicle.as_ref());
                let _ = self.logic.setpoint(&s, clock, &view);
            }
            Err(_) => self.logic.counters.setpoints_rejected += 1,
        }
    }

    /// SET_MODE (packed custom mode): ArduPilot answers it with a DO_SET_MODE ACK, PX4 does not.
    fn on_set_mode(&mut self, link: LinkId, custom_mode: u32, clock: Clock) {
        let view = view_of(self.vehicle.as_ref());
        let r = self
            .logic
            .command(FlightCommand::SetModePacked { custom_mode }, clock, &view);
        if self.cfg.profile == Profile::ArduPilot {
            self.reply(link, &ack(mav::MavCmd::MAV_CMD_DO_SET_MODE, r));
        }
        self.after_mode_change();
    }

    /// PARAM_REQUEST_READ by index (>= 0) or by name: the PARAM_VALUE, or nothing if unknown.
    fn on_param_read(&mut self, link: LinkId, r: &mav::PARAM_REQUEST_READ_DATA) {
        let idx = if r.param_index >= 0 {
            Some(r.param_index as usize).filter(|i| *i < self.logic.params.len())
        } else {
            self.logic.params.index_of(&param_name(&r.param_id))
        };
        if let Some(i) = idx {
            let m = telemetry::param_value(&self.logic.params, i);
            self.reply(link, &m);
        }
    }

    /// PARAM_SET: a refusal gets a STATUSTEXT; either way the PARAM_VALUE now in force answers.
    fn on_param_set(&mut self, link: LinkId, s: &mav::PARAM_SET_DATA) {
        let name = param_name(&s.param_id);
        if let Some(v) = self.logic.params.decode(&name, s.param_value) {
            let res = self.logic.params.set(&name, v);
            if let Err(e) = &res {
                let t = codec::statustext(mav::MavSeverity::MAV_SEVERITY_WARNING, &e.to_string());
                self.reply(link, &t);
            }
            // PARAM_VALUE with the value now in force (the old one on failure).
            if let Some(i) = self.logic.params.index_of(&name) {
                let m = telemetry::param_value(&self.logic.params, i);
                self.reply(link, &m);
            }
        }
    }

    /// ArduPilot's legacy stream groups (MAVProxy and older GCSs use them).
    fn request_data_stream(&mut self, group: u8, rate_hz: u16, start: u8) {
        use Stream::*;
        let members: &[Stream] = match group {
            0 => &[
                SysStatus,
                ExtendedSysState,
                GpsRawInt,
                LocalPositionNed,
                GlobalPositionInt,
                Attitude,
                Altitude,
                MissionCurrent,
                VfrHud,
                SystemTime,
                BatteryStatus,
                EkfStatusReport,
                DistanceSensor,
                ObstacleDistance,
            ],
            // EXTENDED_STATUS carries MISSION_CURRENT (MSG_CURRENT_WAYPOINT) on ArduCopter
            // (`ArduCopter/GCS_MAVLink_Copter.cpp`, STREAM_EXTENDED_STATUS_msgs).
            1 | 2 => &[SysStatus, ExtendedSysState, GpsRawInt, MissionCurrent],
            6 => &[LocalPositionNed, GlobalPositionInt],
            10 => &[Attitude],
            // EXTRA2 / EXTRA3 as ArduCopter groups them (STREAM_EXTRA2_msgs, STREAM_EXTRA3_msgs).
            11 => &[VfrHud, Altitude],
            12 => &[EkfStatusReport, DistanceSensor, SystemTime, BatteryStatus],
            _ => &[],
        };
        let now = self.vehicle.time_s();
        let us = if start == 0 || rate_hz == 0 {
            -1.0
        } else {
            1e6 / rate_hz as f32
        };
        for s in members {
            if self.streams.available(*s) {
                let _ = self.streams.set_interval(s.msg_id(), us, now);
            }
        }
    }

    fn on_command(&mut self, link: LinkId, cmd: mav::MavCmd, r: Request, wall_s: f64) {
        self.stats.commands += 1;
        let clock = self.clock(wall_s);
        let view = view_of(self.vehicle.as_ref());
        let mut follow_up: Vec<MavMessage> = Vec::new();
        let result = match r {
            Request::Flight(fc) => {
                let res = self.logic.command(fc, clock, &view);
                if res == MavResult::MAV_RESULT_ACCEPTED {
                    if fc == FlightCommand::Reboot {
                        let s = self.spawn;
                        self.vehicle
                            .reset_landed(s.north_m, s.east_m, s.yaw_deg.to_radians());
                        let v = view_of(self.vehicle.as_ref());
                        self.logic.reboot(self.clock(wall_s), &v);
                        follow_up.push(codec::statustext(
                            mav::MavSeverity::MAV_SEVERITY_INFO,
                            "Rebooted: vehicle reset to the spawn pose",
                        ));
                    }
                    follow_up.push(self.heartbeat());
                }
                res
            }
            Request::SetMessageInterval {
                msg_id,
                interval_us,
            } => match self.streams.set_interval(msg_id, interval_us, clock.sim_s) {
                Ok(_) => MavResult::MAV_RESULT_ACCEPTED,
                // What each answers for a message it cannot stream (the fidelity probes):
                // PX4 FAILED (its stream lookup fails), ArduCopter DENIED.
                Err(_) if self.cfg.profile == Profile::Px4 => MavResult::MAV_RESULT_FAILED,
                Err(_) => MavResult::MAV_RESULT_DENIED,
            },
            Request::RequestMessage { msg_id } => match self.one_shot(msg_id, wall_s) {
                Some(ms) => {
                    follow_up.extend(ms);
                    MavResult::MAV_RESULT_ACCEPTED
                }
                None => MavResult::MAV_RESULT_DENIED,
            },
            Request::SetMissionCurrent { seq } => self.set_mission_current(seq, &mut follow_up),
            Request::Unsupported => MavResult::MAV_RESULT_UNSUPPORTED,
        };
        self.reply(link, &ack(cmd, result));
        for m in follow_up {
            if matches!(m, MavMessage::HEARTBEAT(_) | MavMessage::STATUSTEXT(_)) {
                self.broadcast(&m);
            } else {
                self.reply(link, &m);
            }
        }
    }

    /// The messages a REQUEST_MESSAGE for `msg_id` sends, `None` if we cannot send it.
    fn one_shot(&mut self, msg_id: u32, wall_s: f64) -> Option<Vec<MavMessage>> {
        match msg_id {
            148 => Some(vec![self.autopilot_version()]),
            242 => Some(vec![self.home_position()]),
            0 => Some(vec![self.heartbeat()]),
            id => {
                let s = Stream::from_msg_id(id)?;
                if !self.streams.available(s) {
                    return None;
                }
                Some(self.build(s, wall_s))
            }
        }
    }
}

fn ack(command: mav::MavCmd, result: MavResult) -> MavMessage {
    MavMessage::COMMAND_ACK(mav::COMMAND_ACK_DATA {
        command,
        result,
        ..Default::default()
    })
}

fn param_name(id: &mavlink::types::CharArray<16>) -> String {
    let bytes: &[u8] = &id[..];
    let end = bytes.iter().position(|b| *b == 0).unwrap_or(bytes.len());
    String::from_utf8_lossy(&bytes[..end]).into_owned()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::contract::mav::MavCmd;

    #[test]
    #[allow(deprecated)]
    fn px4_obeys_only_its_own_system_and_ardupilot_also_broadcasts() {
        let arm = Addressed::Command(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM);
        let caps = Addressed::Command(MavCmd::MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES);
        for p in [Profile::Px4, Profile::ArduPilot] {
            // GIVEN either profile: our system and component (or all components) are obeyed
            assert!(addressed_to_us(p, arm, 1, 1));
            assert!(addressed_to_us(p, arm, 1, 0));
            assert!(addressed_to_us(p, Addressed::Setpoint, 1, 0));
            assert!(addressed_to_us(p, Addressed::SetMode, 1, 0));
            // AND another system or another component never is
            for kind in [arm, Addressed::Setpoint, Addressed::Request] {
                assert!(!addressed_to_us(p, kind, 2, 1), "{p} {kind:?}");
                assert!(!addressed_to_us(p, kind, 1, 2), "{p} {kind:?}");
            }
            assert!(!addressed_to_us(p, Addressed::SetMode, 7, 0));
            // AND broadcast capability requests and parameter requests are answered
            assert!(addressed_to_us(p, caps, 0, 0));
            assert!(addressed_to_us(p, Addressed::Request, 0, 0));
        }
        // THEN broadcast commands, modes and setpoints: PX4 ignores them, ArduPilot obeys
        for kind in [arm, Addressed::Setpoint, Addressed::SetMode] {
            assert!(!addressed_to_us(Profile::Px4, kind, 0, 0), "{kind:?}");
            assert!(addressed_to_us(Profile::ArduPilot, kind, 0, 0), "{kind:?}");
        }
    }
}
