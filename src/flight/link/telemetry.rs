//! The latest of everything the autopilot said, with receive times. Pure: `on_message(header,
//! msg, wall_s)`; the connection task calls it, the pilot reads it.
//!
//! Times: every method takes the wall clock (`wall_s`, the link's seconds) and keeps receive
//! times on the vehicle's clock ([`VehicleClock`], from the `time_boot_ms` the autopilot
//! streams; the wall clock while it is off or before the first stamp), except the HEARTBEAT's,
//! which stays on the wall clock: link loss is judged there (a dead vehicle's clock stops).
//!
//! Source filtering: only the autopilot counts — the system of the first autopilot HEARTBEAT
//! from component 1 (or the `--target-system` one), and only its component 1
//! ([`AUTOPILOT_COMPONENT_ID`]). Before that HEARTBEAT only HEARTBEATs are looked at. Anything
//! else (another system, another component of the vehicle, a rogue on the link) is ignored and
//! counted in [`Telemetry::ignored_foreign`]. On an unsigned link this cannot stop a sender
//! that spoofs the autopilot's own ids; signing can (docs/RELIABILITY.md).

use mavlink::dialects::ardupilotmega::MavMessage;
use mavlink::MavHeader;
use qavoid_sitl::contract::geometry::Vec3;
use qavoid_sitl::contract::profile::Profile;
use qavoid_sitl::contract::scan::Scan;

use super::clock::VehicleClock;
use super::codec::AUTOPILOT_COMPONENT_ID;
use super::lidar::ScanAssembler;
use crate::flight::ground::{GroundFilter, Tilt};
use crate::flight::link::codec;
use crate::flight::mission::{Inputs, VehicleStatus};
use crate::flight::pose::Pose;

/// The autopilot's identity, from its first HEARTBEAT.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct AutopilotId {
    pub system: u8,
    pub component: u8,
    pub kind: Profile,
}

/// Everything the pilot needs, latest first.
#[derive(Debug, Clone, Default)]
pub struct Telemetry {
    /// Only this system's messages count (`None`: the first autopilot heard).
    pub want_system: Option<u8>,
    pub autopilot: Option<AutopilotId>,
    pub status: VehicleStatus,
    pub custom_mode: u32,
    /// When the last autopilot HEARTBEAT arrived, seconds of the WALL clock (link loss).
    pub heartbeat_s: Option<f64>,
    /// The vehicle's clock (see the module doc); off until the flight turns it on.
    pub clock: VehicleClock,
    /// The vehicle's clock moved forward since the connection task last looked.
    pub clock_moved: bool,
    pub pos_ned_m: Option<Vec3>,
    pub vel_ned_mps: Option<Vec3>,
    pub position_s: Option<f64>,
    pub yaw_rad: Option<f64>,
    /// Roll and pitch from ATTITUDE, radians (the lidar's tilt, for [`Self::ground`]).
    pub roll_pitch_rad: Option<(f64, f64)>,
    pub attitude_s: Option<f64>,
    /// Leave out the returns of the tilted lidar that hit the ground (`crate::flight::ground`;
    /// `None`: keep every return).
    pub ground: Option<GroundFilter>,
    /// Returns left out by [`Self::ground`] since the start, counted once per lidar message.
    pub ground_dropped: u64,
    /// Whose lidar messages count (`qavoid fly --lidar-from`).
    pub lidar_from: LidarFrom,
    /// The vehicle's lidar messages left out by [`Self::lidar_from`] (the other lidar's).
    pub lidar_unread: u64,
    /// The vehicle's tilt when the newest lidar message arrived (the scan's own).
    lidar_tilt: Option<Tilt>,
    pub lidar: ScanAssembler,
    /// Messages by id seen since the start (for the stream check).
    pub counts: std::collections::BTreeMap<u32, u64>,
    /// The last COMMAND_ACK per command id: (result, when).
    pub acks: std::collections::BTreeMap<u32, (u32, f64)>,
    /// The last STATUSTEXT.
    pub last_text: Option<String>,
    /// Parameters the autopilot sent (PARAM_VALUE) by name, at most [`PARAMS_MAX`] (a ground
    /// station's full list must not grow it; `link::limits` asks for the few it needs).
    pub params: std::collections::BTreeMap<String, f32>,
    /// A new lidar message arrived since the pilot last looked (a decision point may be due).
    pub lidar_dirty: bool,
    /// Messages ignored because they came from another system or component than the
    /// autopilot's.
    pub ignored_foreign: u64,
    /// When the newest accepted lidar message was read off the link (the link's WALL clock,
    /// seconds): where the sense-to-act time of the decision it triggers starts.
    pub lidar_rx_s: Option<f64>,
    pub scan: Scan,
    /// The mission protocol's answers (MISSION_COUNT, MISSION_ITEM_INT, MISSION_ACK), oldest
    /// first, for the mission download to take (at most [`MISSION_INBOX_MAX`]: a download
    /// that is not running must not grow it).
    pub mission_inbox: Vec<MavMessage>,
    /// The last HOME_POSITION: (latitude, longitude) degrees and the home's local NED (north,
    /// east) metres, to place geodetic goals and mission items in the local frame.
    pub home: Option<HomeFix>,
}

/// Keep at most this many parameter values.
pub const PARAMS_MAX: usize = 64;

/// Keep at most this many mission-protocol messages waiting.
pub const MISSION_INBOX_MAX: usize = 64;

/// See [`Telemetry::home`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HomeFix {
    pub lat_deg: f64,
    pub lon_deg: f64,
    pub north_m: f64,
    pub east_m: f64,
}

impl Telemetry {
    pub fn new(want_system: Option<u8>) -> Self {
        Self {
            want_system,
            ..Self::default()
        }
    }

    /// Takes one message. Returns true when it was a lidar message that was accepted.
    pub fn on_message(&mut self, h: &MavHeader, msg: &MavMessage, wall_s: f64) -> bool {
        match self.source(h, msg) {
            Source::Autopilot => {}
            Source::Foreign => {
                self.ignored_foreign += 1;
                return false;
            }
            Source::NotYetIdentified => return false,
            Source::Unread => {
                self.lidar_unread += 1;
                return false;
            }
        }
        *self.counts.entry(msg_id(msg)).or_default() += 1;
        let stamp_ms = match msg {
            MavMessage::LOCAL_POSITION_NED(p) => Some(p.time_boot_ms),
            MavMessage::ATTITUDE(a) => Some(a.time_boot_ms),
            _ => None,
        };
        if let Some(ms) = stamp_ms {
            self.clock_moved |= self.clock.observe(ms, wall_s);
        }
        let now_s = self.clock.now_s(wall_s);
        match msg {
            MavMessage::HEARTBEAT(hb) => self.on_heartbeat(h, hb, wall_s),
            MavMessage::LOCAL_POSITION_NED(p) => {
                let pos = Vec3::new(f64::from(p.x), f64::from(p.y), f64::from(p.z));
                if pos.iter().all(|v| v.is_finite()) {
                    self.pos_ned_m = Some(pos);
                    self.vel_ned_mps =
                        Some(Vec3::new(f64::from(p.vx), f64::from(p.vy), f64::from(p.vz)));
                    self.position_s = Some(now_s);
                }
            }
            MavMessage::ATTITUDE(a) if a.yaw.is_finite() => {
                self.yaw_rad = Some(f64::from(a.yaw));
                self.roll_pitch_rad = Some((f64::from(a.roll), f64::from(a.pitch)));
                self.attitude_s = Some(now_s);
            }
            MavMessage::OBSTACLE_DISTANCE(od) => {
                let yaw = self.yaw_rad.unwrap_or(0.0);
                let added = self.lidar.add_obstacle_distance(od, yaw, now_s);
                return self.on_lidar(added);
            }
            MavMessage::DISTANCE_SENSOR(ds) => {
                let added = self.lidar.add_distance_sensor(ds, now_s);
                return self.on_lidar(added);
            }
            MavMessage::COMMAND_ACK(ack) => {
                self.acks
                    .insert(ack.command as u32, (ack.result as u32, now_s));
            }
            MavMessage::MISSION_COUNT(_)
            | MavMessage::MISSION_ITEM_INT(_)
            | MavMessage::MISSION_ACK(_) => {
                if self.mission_inbox.len() >= MISSION_INBOX_MAX {
                    self.mission_inbox.remove(0);
                }
                self.mission_inbox.push(msg.clone());
            }
            MavMessage::HOME_POSITION(h) if h.x.is_finite() && h.y.is_finite() => {
                self.home = Some(HomeFix {
                    lat_deg: h.latitude as f64 * 1e-7,
                    lon_deg: h.longitude as f64 * 1e-7,
                    north_m: h.x as f64,
                    east_m: h.y as f64,
                });
            }
            MavMessage::PARAM_VALUE(p) => {
                let bytes: Vec<u8> = p.param_id.iter().copied().take_while(|&b| b != 0).collect();
                let name = String::from_utf8_lossy(&bytes).into_owned();
                if self.params.len() < PARAMS_MAX || self.params.contains_key(&name) {
                    self.params.insert(name, p.param_value);
                }
            }
            MavMessage::STATUSTEXT(t) => {
                let bytes: Vec<u8> = t.text.iter().copied().take_while(|&b| b != 0).collect();
                self.last_text = Some(String::from_utf8_lossy(&bytes).into_owned());
            }
            _ => {}
        }
        false
    }

    /// A HEARTBEAT: the first autopilot's identifies it (its system is then the only one
    /// listened to); the autopilot's sets the mode, the arming and the link's last sign of life.
    fn on_heartbeat(
        &mut self,
        h: &MavHeader,
        hb: &mavlink::dialects::ardupilotmega::HEARTBEAT_DATA,
        wall_s: f64,
    ) {
        let Some(kind) = codec::autopilot_kind(hb.autopilot) else {
            return; // a GCS or another companion
        };
        if h.component_id != AUTOPILOT_COMPONENT_ID {
            return;
        }
        match self.autopilot {
            None => {
                let Ok(system) = u8::try_from(h.system_id) else {
                    return; // MAVLink 1 ids are u8; nobody flies > 255 here
                };
                self.autopilot = Some(AutopilotId {
                    system,
                    component: h.component_id,
                    kind,
                });
                self.want_system = Some(system);
            }
            Some(a) if u32::from(a.system) != h.system_id => return,
            Some(_) => {}
        }
        self.custom_mode = hb.custom_mode;
        self.status = VehicleStatus {
            companion_mode: codec::is_companion_mode(kind, hb.custom_mode),
            armed: codec::is_armed(hb),
            mode_name: codec::mode_name(kind, hb.custom_mode),
        };
        self.heartbeat_s = Some(wall_s);
    }

    /// A lidar message added to the scan (`true`: a decision may be due) or refused (warned).
    fn on_lidar(&mut self, added: Result<(), super::lidar::LidarReject>) -> bool {
        match added {
            Ok(()) => {
                self.lidar_dirty = true;
                self.lidar_tilt = self.tilt_now();
                true
            }
            Err(e) => {
                warn_rejected(&self.lidar, &e);
                false
            }
        }
    }

    /// Who sent a message: the autopilot (the wanted system's component 1), someone else, or
    /// possibly the autopilot before its HEARTBEAT identified it (then only the HEARTBEAT is
    /// looked at; the rest waits, uncounted, for the system to be known). A lidar message
    /// (OBSTACLE_DISTANCE, DISTANCE_SENSOR) also counts as the vehicle's from the autopilot's
    /// system's peripheral component (MAV_COMP_ID_PERIPHERAL, 158): a sensor of the vehicle
    /// that talks MAVLink itself (such as `qavoid lidar-sim`) reaches the companion through the
    /// autopilot's forwarding with its own component id. Any other component stays foreign
    /// (a rogue component 2 of the same system is not believed).
    fn source(&self, h: &MavHeader, msg: &MavMessage) -> Source {
        let lidar = matches!(
            msg,
            MavMessage::OBSTACLE_DISTANCE(_) | MavMessage::DISTANCE_SENSOR(_)
        );
        let sensor = h.component_id == PERIPHERAL_COMPONENT_ID && lidar;
        if h.component_id != AUTOPILOT_COMPONENT_ID && !sensor {
            return Source::Foreign;
        }
        let wanted = match self.lidar_from {
            LidarFrom::Any => true,
            LidarFrom::Autopilot => !sensor,
            LidarFrom::Sensor => sensor,
        };
        if let Some(s) = self.want_system {
            if h.system_id != u32::from(s) {
                return Source::Foreign;
            }
        }
        if lidar && !wanted {
            return Source::Unread;
        }
        if self.autopilot.is_some() || matches!(msg, MavMessage::HEARTBEAT(_)) {
            Source::Autopilot
        } else {
            Source::NotYetIdentified
        }
    }

    /// The time now on the vehicle's clock (the wall clock while it is off), seconds.
    pub fn vehicle_now_s(&self, wall_s: f64) -> f64 {
        self.clock.now_s(wall_s)
    }

    /// The pose (LOCAL_POSITION_NED + ATTITUDE yaw) and the age of its older half, seconds of
    /// the vehicle's clock.
    pub fn pose(&self, wall_s: f64) -> Option<(Pose, f64)> {
        let now_s = self.vehicle_now_s(wall_s);
        let (p, tp, y, ty) = (
            self.pos_ned_m?,
            self.position_s?,
            self.yaw_rad?,
            self.attitude_s?,
        );
        Some((
            Pose {
                pos_ned_m: p,
                yaw_rad: y,
            },
            now_s - tp.min(ty),
        ))
    }

    /// Rebuilds the merged scan (call before [`Self::inputs`]), without the ground returns
    /// when [`Self::ground`] is on (judged by the tilt the newest lidar message came with).
    pub fn refresh_scan(&mut self, wall_s: f64) -> bool {
        let now_s = self.vehicle_now_s(wall_s);
        let fresh = std::mem::take(&mut self.lidar_dirty);
        let mut s = std::mem::take(&mut self.scan);
        let ok = self.lidar.scan(now_s, &mut s);
        if let (Some(g), Some(tilt)) = (self.ground, self.lidar_tilt) {
            let dropped = g.apply(&mut s, &tilt) as u64;
            if fresh {
                self.ground_dropped += dropped;
            }
        }
        self.scan = s;
        ok
    }

    /// The tilt now (latest ATTITUDE and position), if both are known.
    fn tilt_now(&self) -> Option<Tilt> {
        let ((roll_rad, pitch_rad), p) = (self.roll_pitch_rad?, self.pos_ned_m?);
        Some(Tilt {
            roll_rad,
            pitch_rad,
            height_m: -p.z,
        })
    }

    /// The mission's view at `wall_s` (after [`Self::refresh_scan`]): times on the vehicle's
    /// clock, the HEARTBEAT's age on the wall clock.
    pub fn inputs(&self, wall_s: f64, interrupt: bool) -> Inputs<'_> {
        let now_s = self.vehicle_now_s(wall_s);
        let scan_age = self.lidar.age_s(now_s);
        Inputs {
            now_s,
            heartbeat_age_s: self.heartbeat_s.map(|t| wall_s - t),
            vehicle: &self.status,
            pose: self.pose(wall_s),
            vel_ned_mps: self.vel_ned_mps,
            tilt: self.tilt_now(),
            scan: match scan_age {
                Some(age) if !self.scan.beams.is_empty() => Some((&self.scan, age)),
                _ => None,
            },
            interrupt,
        }
    }
}

/// Who sent a message, as [`Telemetry::on_message`] judges it.
enum Source {
    Autopilot,
    Foreign,
    NotYetIdentified,
    /// The vehicle's, but a lidar [`Telemetry::lidar_from`] leaves out.
    Unread,
}

/// Whose lidar messages a flight reads. A vehicle can carry two: the autopilot's proximity
/// (ArduPilot's 8 DISTANCE_SENSOR sectors from its own lidar) and a lidar that speaks MAVLink
/// itself (OBSTACLE_DISTANCE from component 158, forwarded by the autopilot). Read together
/// they would overwrite each other's sectors, so a flight with both names one.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum LidarFrom {
    /// Either (a vehicle with one lidar).
    #[default]
    Any,
    /// Only the autopilot's own (component 1).
    Autopilot,
    /// Only the vehicle's MAVLink sensor (component 158).
    Sensor,
}

impl LidarFrom {
    /// Its value of `qavoid fly --lidar-from`.
    pub fn flag_value(self) -> &'static str {
        match self {
            LidarFrom::Any => "any",
            LidarFrom::Autopilot => "autopilot",
            LidarFrom::Sensor => "sensor",
        }
    }
}

/// MAV_COMP_ID_PERIPHERAL: the component a vehicle's own MAVLink sensor speaks as.
const PERIPHERAL_COMPONENT_ID: u8 = 158;

fn warn_rejected(asm: &ScanAssembler, e: &super::lidar::LidarReject) {
    // The first and then every 100th, so a bad sensor cannot flood the terminal.
    if asm.rejected == 1 || asm.rejected.is_multiple_of(100) {
        tracing::warn!("lidar message rejected ({} so far): {e}", asm.rejected);
    }
}

/// The message id of a message.
pub fn msg_id(m: &MavMessage) -> u32 {
    use mavlink::Message;
    m.message_id()
}

#[cfg(test)]
mod tests {
    use super::*;
    use mavlink::dialects::ardupilotmega as mav;

    fn h(system_id: u32, component_id: u8) -> MavHeader {
        MavHeader {
            system_id,
            component_id,
            sequence: 0,
        }
    }

    fn px4_heartbeat() -> MavMessage {
        MavMessage::HEARTBEAT(mav::HEARTBEAT_DATA {
            autopilot: mav::MavAutopilot::MAV_AUTOPILOT_PX4,
            mavtype: mav::MavType::MAV_TYPE_QUADROTOR,
            ..Default::default()
        })
    }

    fn position(x: f32) -> MavMessage {
        MavMessage::LOCAL_POSITION_NED(mav::LOCAL_POSITION_NED_DATA {
            x,
            ..Default::default()
        })
    }

    #[test]
    fn only_the_autopilots_system_and_component_are_listened_to() {
        // GIVEN telemetry that has not heard an autopilot yet
        let mut t = Telemetry::new(None);
        // WHEN a position arrives before any HEARTBEAT, and a GCS-like component 190 speaks
        t.on_message(&h(1, 1), &position(5.0), 0.0);
        t.on_message(&h(255, 190), &px4_heartbeat(), 0.0);
        // THEN neither is taken; only the other component counts as foreign
        assert_eq!(t.pos_ned_m, None);
        assert_eq!(t.autopilot, None);
        assert_eq!(t.ignored_foreign, 1);
        // WHEN system 1's autopilot (component 1) sends its HEARTBEAT and a position
        t.on_message(&h(1, 1), &px4_heartbeat(), 0.1);
        t.on_message(&h(1, 1), &position(1.0), 0.1);
        // THEN it is the autopilot and its position is taken
        assert_eq!(t.autopilot.map(|a| a.system), Some(1));
        assert_eq!(t.pos_ned_m.map(|p| p.x), Some(1.0));
        // WHEN system 2 and component 2 of system 1 send positions and heartbeats
        t.on_message(&h(2, 1), &position(9.0), 0.2);
        t.on_message(&h(1, 2), &position(9.0), 0.2);
        t.on_message(&h(2, 1), &px4_heartbeat(), 0.2);
        // THEN nothing changes and all three are counted
        assert_eq!(t.pos_ned_m.map(|p| p.x), Some(1.0));
        assert_eq!(t.autopilot.map(|a| a.system), Some(1));
        assert_eq!(t.ignored_foreign, 4);
    }

    #[test]
    fn a_lidar_of_the_autopilots_peripheral_component_is_taken_and_nothing_else_is() {
        // GIVEN PX4 system 4 identified
        let mut t = Telemetry::new(None);
        t.on_message(&h(4, 1), &px4_heartbeat(), 0.0);
        let od = |near_cm: u16| {
            let mut d = [801u16; 72];
            d[0] = near_cm;
            MavMessage::OBSTACLE_DISTANCE(crate::offline::fixtures::sitl_obstacle_distance(1, d))
        };
        // WHEN a peripheral of system 4 (compid 158, `qavoid lidar-sim` forwarded by PX4)
        // sends a scan, and the same from system 5 and from component 2 of system 4, and a
        // position from component 158
        assert!(t.on_message(&h(4, 158), &od(300), 0.1));
        assert!(!t.on_message(&h(5, 158), &od(100), 0.1));
        assert!(!t.on_message(&h(4, 2), &od(100), 0.1));
        t.on_message(&h(4, 158), &position(9.0), 0.1);
        // THEN system 4's peripheral scan is the lidar's, the rest is foreign
        t.refresh_scan(0.1);
        let nearest = t
            .scan
            .beams
            .iter()
            .filter_map(|b| b.range_m)
            .fold(f64::MAX, f64::min);
        assert!((nearest - 3.0).abs() < 1e-9, "{nearest}");
        assert_eq!(t.pos_ned_m, None);
        assert_eq!(t.ignored_foreign, 3);
    }

    #[test]
    fn lidar_from_keeps_one_of_two_lidars() {
        // GIVEN ArduPilot system 1 whose proximity says 2 m ahead (DISTANCE_SENSOR, forward) and
        // a MAVLink lidar of the same vehicle (component 158) that says 3 m ahead
        let ds = MavMessage::DISTANCE_SENSOR(mav::DISTANCE_SENSOR_DATA {
            min_distance: 20,
            max_distance: 1600,
            current_distance: 200,
            orientation: mav::MavSensorOrientation::MAV_SENSOR_ROTATION_NONE,
            ..Default::default()
        });
        let mut d = [801u16; 72];
        d[0] = 300;
        let od =
            MavMessage::OBSTACLE_DISTANCE(crate::offline::fixtures::sitl_obstacle_distance(1, d));
        let nearest = |from: LidarFrom| {
            let mut t = Telemetry::new(None);
            t.lidar_from = from;
            t.on_message(&h(1, 1), &px4_heartbeat(), 0.0);
            let taken = [
                t.on_message(&h(1, 1), &ds, 0.1),
                t.on_message(&h(1, 158), &od, 0.1),
            ];
            t.refresh_scan(0.1);
            let m = t
                .scan
                .beams
                .iter()
                .filter_map(|b| b.range_m)
                .fold(f64::MAX, f64::min);
            (taken, m, t.lidar_unread, t.ignored_foreign)
        };
        // WHEN only the sensor is read THEN the 2 m sector never enters the scan
        let (taken, m, unread, foreign) = nearest(LidarFrom::Sensor);
        assert_eq!((taken, unread, foreign), ([false, true], 1, 0));
        assert!((m - 3.0).abs() < 1e-9, "{m}");
        // WHEN only the autopilot's THEN the 3 m scan never does
        let (taken, m, unread, foreign) = nearest(LidarFrom::Autopilot);
        assert_eq!((taken, unread, foreign), ([true, false], 1, 0));
        assert!((m - 2.0).abs() < 1e-9, "{m}");
        // WHEN either (the default) THEN both are taken
        let (taken, _, unread, foreign) = nearest(LidarFrom::Any);
        assert_eq!((taken, unread, foreign), ([true, true], 0, 0));
    }

    #[test]
    fn a_return_of_the_pitched_lidar_from_the_floor_is_left_out_when_the_rule_is_on() {
        // GIVEN 2 m up, pitched 20° nose down (the floor is 5.85 m along the forward beam),
        // a return there ahead (sector 0, 2.5° right) and one as far behind (sector 36)
        let frame = |t: &mut Telemetry| {
            t.on_message(&h(1, 1), &px4_heartbeat(), 0.0);
            t.on_message(
                &h(1, 1),
                &MavMessage::LOCAL_POSITION_NED(mav::LOCAL_POSITION_NED_DATA {
                    z: -2.0,
                    ..Default::default()
                }),
                0.0,
            );
            t.on_message(
                &h(1, 1),
                &MavMessage::ATTITUDE(mav::ATTITUDE_DATA {
                    pitch: (-20f32).to_radians(),
                    ..Default::default()
                }),
                0.0,
            );
            let mut d = [801u16; 72];
            d[0] = 585;
            d[36] = 585;
            let od = crate::offline::fixtures::sitl_obstacle_distance(1, d);
            t.on_message(&h(1, 1), &MavMessage::OBSTACLE_DISTANCE(od), 0.0);
            t.refresh_scan(0.0);
            t.scan
                .beams
                .iter()
                .filter_map(|b| b.range_m.map(|r| (b.angle_deg, r)))
                .collect::<Vec<_>>()
        };
        // WHEN the rule is off, both returns are seen
        let mut off = Telemetry::new(None);
        assert_eq!(frame(&mut off).len(), 2);
        // WHEN it is on at 0.5 m, the one ahead is left out (unknown: 71 beams), the one
        // behind (the beam points up) stays, and the drop is counted
        let mut on = Telemetry::new(None);
        on.ground = Some(GroundFilter { clearance_m: 0.5 });
        let seen = frame(&mut on);
        assert_eq!(seen, vec![(177.5, 5.85)], "{seen:?}");
        assert_eq!(on.scan.beams.len(), 71);
        assert_eq!(on.ground_dropped, 1);
    }

    #[test]
    fn a_target_system_ignores_an_earlier_autopilot_of_another_system() {
        // GIVEN --target-system 3 and an autopilot HEARTBEAT from system 1 first
        let mut t = Telemetry::new(Some(3));
        t.on_message(&h(1, 1), &px4_heartbeat(), 0.0);
        assert_eq!(t.autopilot, None);
        // WHEN system 3 speaks
        t.on_message(&h(3, 1), &px4_heartbeat(), 0.1);
        // THEN it is the one listened to
        assert_eq!(t.autopilot.map(|a| a.system), Some(3));
        assert_eq!(t.ignored_foreign, 1);
    }
}
