//! The MAVLink wire itself: the dialect every link speaks and the frame layout facts (start
//! bytes, how long a packet is) that the framer, the tlog and the signer all read. Pure.

/// The MAVLink dialect used on every link (ardupilotmega includes all common messages).
pub use mavlink::dialects::ardupilotmega as mav;

/// MAVLink 1 start byte.
pub const STX_V1: u8 = 0xFE;
/// MAVLink 2 start byte.
pub const STX_V2: u8 = 0xFD;
/// MAVLink 2 incompatibility flag: the packet carries a 13-byte signature.
pub const IFLAG_SIGNED: u8 = 0x01;

/// OBSTACLE_DISTANCE's sector layout, agreed between the autopilot and the companion: 72
/// sectors of 5°, element i covers clockwise angles [5i, 5i + 5) from forward, its direction is
/// the centre 2.5 + 5i.
pub const OBSTACLE_DISTANCE_SECTORS: usize = 72;
/// The width of one OBSTACLE_DISTANCE sector, degrees.
pub const OBSTACLE_DISTANCE_SECTOR_DEG: f64 = 5.0;

/// The total length of the packet starting at `buf[0]`, if `buf` holds enough of its header to
/// tell (`None`: need more bytes, or `buf[0]` is not a start byte).
pub fn packet_len(buf: &[u8]) -> Option<usize> {
    match *buf.first()? {
        STX_V1 => Some(6 + *buf.get(1)? as usize + 2),
        STX_V2 => {
            let payload = *buf.get(1)? as usize;
            let signed = *buf.get(2)? & IFLAG_SIGNED != 0;
            Some(10 + payload + 2 + if signed { 13 } else { 0 })
        }
        _ => None,
    }
}

/// A COMMAND_LONG payload: `command` with its seven parameters `p` (MAVLink's param1..param7,
/// in order) to `target_system` / `target_component`, confirmation 0. One builder for the
/// companion, the simulator's tests and the peers' fixtures, so the parameter order is written
/// once.
pub fn command_long_data(
    command: mav::MavCmd,
    p: [f32; 7],
    target_system: u8,
    target_component: u8,
) -> mav::COMMAND_LONG_DATA {
    mav::COMMAND_LONG_DATA {
        command,
        param1: p[0],
        param2: p[1],
        param3: p[2],
        param4: p[3],
        param5: p[4],
        param6: p[5],
        param7: p[6],
        target_system,
        target_component,
        confirmation: 0,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn packet_len_v1_v2_signed() {
        assert_eq!(packet_len(&[STX_V1, 9]), Some(17));
        assert_eq!(packet_len(&[STX_V2, 9, 0]), Some(21));
        assert_eq!(packet_len(&[STX_V2, 9, 1]), Some(34));
        assert_eq!(packet_len(&[STX_V2, 9]), None);
        assert_eq!(packet_len(&[0x00, 9, 0]), None);
    }
}
