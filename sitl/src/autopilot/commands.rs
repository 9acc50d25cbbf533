//! COMMAND_LONG / COMMAND_INT -> what the autopilot should do. Every command gets a
//! COMMAND_ACK; the ones not listed here are UNSUPPORTED. Pure.

use super::flight::FlightCommand;
use crate::contract::mav::{MavCmd, COMMAND_INT_DATA, COMMAND_LONG_DATA};

/// The magic param2 of COMPONENT_ARM_DISARM that forces (dis)arming.
pub const FORCE_ARM_MAGIC: f32 = 21196.0;

/// A decoded command.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Request {
    Flight(FlightCommand),
    /// SET_MESSAGE_INTERVAL: message id, interval µs (-1 off, 0 default).
    SetMessageInterval {
        msg_id: u32,
        interval_us: f32,
    },
    /// REQUEST_MESSAGE (and the older REQUEST_AUTOPILOT_CAPABILITIES): send it once.
    RequestMessage {
        msg_id: u32,
    },
    /// MAV_CMD_DO_SET_MISSION_CURRENT p1 = the item to fly next.
    SetMissionCurrent {
        seq: u16,
    },
    /// Not supported here: ACK UNSUPPORTED.
    Unsupported,
}

/// The seven parameters of a command, COMMAND_INT's x / y / z folded in as p5..p7.
fn decode(cmd: MavCmd, p: [f32; 7]) -> Request {
    use FlightCommand as F;
    match cmd {
        MavCmd::MAV_CMD_COMPONENT_ARM_DISARM => {
            let force = p[1] == FORCE_ARM_MAGIC;
            if p[0] == 1.0 {
                Request::Flight(F::Arm { force })
            } else if p[0] == 0.0 {
                Request::Flight(F::Disarm { force })
            } else {
                Request::Unsupported
            }
        }
        MavCmd::MAV_CMD_NAV_TAKEOFF => Request::Flight(F::Takeoff { param7: p[6] }),
        MavCmd::MAV_CMD_NAV_LAND => Request::Flight(F::Land),
        MavCmd::MAV_CMD_NAV_RETURN_TO_LAUNCH => Request::Flight(F::ReturnToLaunch),
        MavCmd::MAV_CMD_MISSION_START => Request::Flight(F::MissionStart),
        MavCmd::MAV_CMD_DO_SET_MISSION_CURRENT if (0.0..65535.0).contains(&p[0]) => {
            Request::SetMissionCurrent { seq: p[0] as u16 }
        }
        MavCmd::MAV_CMD_DO_SET_MODE => Request::Flight(F::SetMode {
            base: p[0],
            custom: p[1],
            sub: p[2],
        }),
        MavCmd::MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN if p[0] == 1.0 => Request::Flight(F::Reboot),
        MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL if p[0].is_finite() && p[0] >= 0.0 => {
            Request::SetMessageInterval {
                msg_id: p[0] as u32,
                interval_us: p[1],
            }
        }
        MavCmd::MAV_CMD_REQUEST_MESSAGE if p[0].is_finite() && p[0] >= 0.0 => {
            Request::RequestMessage {
                msg_id: p[0] as u32,
            }
        }
        // Superseded by REQUEST_MESSAGE, still sent by older MAVSDK and QGroundControl.
        #[allow(deprecated)]
        MavCmd::MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES => Request::RequestMessage { msg_id: 148 },
        _ => Request::Unsupported,
    }
}

pub fn decode_long(c: &COMMAND_LONG_DATA) -> Request {
    decode(
        c.command,
        [
            c.param1, c.param2, c.param3, c.param4, c.param5, c.param6, c.param7,
        ],
    )
}

pub fn decode_int(c: &COMMAND_INT_DATA) -> Request {
    decode(
        c.command,
        [
            c.param1, c.param2, c.param3, c.param4, c.x as f32, c.y as f32, c.z,
        ],
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn long(cmd: MavCmd, p: [f32; 7]) -> COMMAND_LONG_DATA {
        crate::contract::wire::command_long_data(cmd, p, 0, 0)
    }

    #[test]
    fn arm_disarm_and_force() {
        let arm = long(
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        );
        assert_eq!(
            decode_long(&arm),
            Request::Flight(FlightCommand::Arm { force: false })
        );
        let kill = long(
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            [0.0, 21196.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        );
        assert_eq!(
            decode_long(&kill),
            Request::Flight(FlightCommand::Disarm { force: true })
        );
    }

    #[test]
    fn takeoff_keeps_nan_and_int_folds_z() {
        let t = long(
            MavCmd::MAV_CMD_NAV_TAKEOFF,
            [0.0, 0.0, 0.0, f32::NAN, f32::NAN, f32::NAN, f32::NAN],
        );
        match decode_long(&t) {
            Request::Flight(FlightCommand::Takeoff { param7 }) => assert!(param7.is_nan()),
            other => panic!("{other:?}"),
        }
        let i = COMMAND_INT_DATA {
            command: MavCmd::MAV_CMD_NAV_TAKEOFF,
            z: 5.0,
            ..Default::default()
        };
        assert_eq!(
            decode_int(&i),
            Request::Flight(FlightCommand::Takeoff { param7: 5.0 })
        );
    }

    #[test]
    fn unknown_is_unsupported() {
        let c = long(MavCmd::MAV_CMD_NAV_GUIDED_ENABLE, [1.0; 7]);
        assert_eq!(decode_long(&c), Request::Unsupported);
        let r = long(
            MavCmd::MAV_CMD_REQUEST_MESSAGE,
            [242.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        );
        assert_eq!(decode_long(&r), Request::RequestMessage { msg_id: 242 });
    }
}
