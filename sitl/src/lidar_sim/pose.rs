//! The vehicle's pose as a real autopilot reports it (HEARTBEAT identifies it, then
//! LOCAL_POSITION_NED and ATTITUDE of that system's component 1), kept from the
//! messages as they arrive. Pure: the arrival time is an argument.

use mavlink::MavHeader;

use crate::contract::geometry::{quat_from_rpy, Quat, Vec3};
use crate::contract::mav::{MavAutopilot, MavMessage};
use crate::contract::Profile;

/// The autopilot's component id (MAV_COMP_ID_AUTOPILOT1): the pose is read from it only.
const AUTOPILOT_COMPONENT_ID: u8 = 1;

/// The pose the lidar is cast from, in the autopilot's local frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VehiclePose {
    /// LOCAL_POSITION_NED, metres, relative to the autopilot's local (EKF) origin.
    pub pos_local_ned_m: Vec3,
    /// ATTITUDE's roll, pitch and yaw as body FRD -> NED.
    pub att: Quat,
    /// LOCAL_POSITION_NED's `time_boot_ms`: the vehicle's clock, stamped on the scan.
    pub time_boot_ms: u32,
}

/// Which autopilot talks, and its newest pose.
#[derive(Debug, Clone, Default)]
pub struct PoseTracker {
    autopilot: Option<(u32, Profile)>,
    /// Position, time_boot_ms, arrival (seconds of the caller's clock).
    position: Option<(Vec3, u32, f64)>,
    /// Attitude and arrival.
    attitude: Option<(Quat, f64)>,
    /// Messages taken from the autopilot (after it was identified).
    pub messages: u64,
}

impl PoseTracker {
    pub fn new() -> Self {
        Self::default()
    }

    /// Takes one message received at `now_s`. The first HEARTBEAT of a PX4 or ArduPilot
    /// component 1 names the system; everything else from other systems or components (a GCS,
    /// another lidar, ourselves echoed back) is ignored.
    pub fn on_message(&mut self, h: &MavHeader, msg: &MavMessage, now_s: f64) {
        if h.component_id != AUTOPILOT_COMPONENT_ID {
            return;
        }
        if self.autopilot.is_none() {
            if let MavMessage::HEARTBEAT(hb) = msg {
                let kind = match hb.autopilot {
                    MavAutopilot::MAV_AUTOPILOT_PX4 => Profile::Px4,
                    MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA => Profile::ArduPilot,
                    _ => return,
                };
                self.autopilot = Some((h.system_id, kind));
            }
            return;
        }
        if Some(h.system_id) != self.system() {
            return;
        }
        self.messages += 1;
        match msg {
            MavMessage::LOCAL_POSITION_NED(p) => {
                let pos = Vec3::new(f64::from(p.x), f64::from(p.y), f64::from(p.z));
                if pos.iter().all(|v| v.is_finite()) {
                    self.position = Some((pos, p.time_boot_ms, now_s));
                }
            }
            MavMessage::ATTITUDE(a) => {
                let (r, p, y) = (f64::from(a.roll), f64::from(a.pitch), f64::from(a.yaw));
                if r.is_finite() && p.is_finite() && y.is_finite() {
                    self.attitude = Some((quat_from_rpy(r, p, y), now_s));
                }
            }
            _ => {}
        }
    }

    /// The autopilot's system id, once its HEARTBEAT arrived.
    pub fn system(&self) -> Option<u32> {
        self.autopilot.map(|(s, _)| s)
    }

    /// The firmware the HEARTBEAT named.
    pub fn autopilot(&self) -> Option<Profile> {
        self.autopilot.map(|(_, k)| k)
    }

    /// The newest pose, once both halves arrived.
    pub fn pose(&self) -> Option<VehiclePose> {
        let (pos, t_ms, _) = self.position?;
        let (att, _) = self.attitude?;
        Some(VehiclePose {
            pos_local_ned_m: pos,
            att,
            time_boot_ms: t_ms,
        })
    }

    /// Seconds since the older half of the pose arrived (`None`: no pose yet).
    pub fn age_s(&self, now_s: f64) -> Option<f64> {
        let (_, _, tp) = self.position?;
        let (_, ta) = self.attitude?;
        Some(now_s - tp.min(ta))
    }

    /// What is still missing for a pose, in the order it is needed (empty: a pose is there).
    pub fn missing(&self) -> Vec<&'static str> {
        if self.autopilot.is_none() {
            return vec!["HEARTBEAT from a PX4 or ArduPilot autopilot (component 1)"];
        }
        let mut m = Vec::new();
        if self.position.is_none() {
            m.push("LOCAL_POSITION_NED");
        }
        if self.attitude.is_none() {
            m.push("ATTITUDE");
        }
        m
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::contract::mav;

    fn h(system_id: u32, component_id: u8) -> MavHeader {
        MavHeader {
            system_id,
            component_id,
            sequence: 0,
        }
    }

    fn heartbeat(autopilot: MavAutopilot) -> MavMessage {
        MavMessage::HEARTBEAT(mav::HEARTBEAT_DATA {
            autopilot,
            ..Default::default()
        })
    }

    fn position(x: f32, y: f32, z: f32) -> MavMessage {
        MavMessage::LOCAL_POSITION_NED(mav::LOCAL_POSITION_NED_DATA {
            time_boot_ms: 1234,
            x,
            y,
            z,
            ..Default::default()
        })
    }

    fn attitude(yaw: f32) -> MavMessage {
        MavMessage::ATTITUDE(mav::ATTITUDE_DATA {
            yaw,
            ..Default::default()
        })
    }

    #[test]
    fn the_pose_comes_from_the_autopilot_that_said_heartbeat_first() {
        // GIVEN a tracker and a pose sent before any HEARTBEAT
        let mut t = PoseTracker::new();
        t.on_message(&h(4, 1), &position(9.0, 9.0, -9.0), 0.0);
        assert_eq!(t.missing().len(), 1, "{:?}", t.missing());
        // WHEN PX4 (system 4) identifies itself and a GCS (system 255) and a peripheral of
        // system 4 send poses too
        t.on_message(
            &h(255, 190),
            &heartbeat(MavAutopilot::MAV_AUTOPILOT_INVALID),
            0.1,
        );
        t.on_message(&h(4, 1), &heartbeat(MavAutopilot::MAV_AUTOPILOT_PX4), 0.2);
        assert_eq!(t.missing(), vec!["LOCAL_POSITION_NED", "ATTITUDE"]);
        t.on_message(&h(4, 1), &position(1.0, 2.0, -3.0), 0.3);
        t.on_message(&h(4, 158), &position(7.0, 7.0, -7.0), 0.35);
        t.on_message(&h(5, 1), &attitude(1.0), 0.35);
        assert_eq!(t.missing(), vec!["ATTITUDE"]);
        t.on_message(&h(4, 1), &attitude(0.5), 0.4);
        // THEN the pose is system 4's, component 1's
        let p = t.pose().expect("a pose");
        assert_eq!(t.system(), Some(4));
        assert_eq!(t.autopilot(), Some(Profile::Px4));
        assert_eq!(p.pos_local_ned_m, Vec3::new(1.0, 2.0, -3.0));
        assert_eq!(p.time_boot_ms, 1234);
        assert!((crate::contract::geometry::yaw_of(&p.att) - 0.5).abs() < 1e-6);
        assert!((t.age_s(1.0).unwrap() - 0.7).abs() < 1e-9);
        assert!(t.missing().is_empty());
    }

    #[test]
    fn non_finite_values_never_become_the_pose() {
        let mut t = PoseTracker::new();
        t.on_message(
            &h(1, 1),
            &heartbeat(MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA),
            0.0,
        );
        t.on_message(&h(1, 1), &position(f32::NAN, 0.0, 0.0), 0.1);
        t.on_message(&h(1, 1), &attitude(f32::INFINITY), 0.1);
        assert_eq!(t.missing(), vec!["LOCAL_POSITION_NED", "ATTITUDE"]);
        assert_eq!(t.autopilot(), Some(Profile::ArduPilot));
    }
}
