//! Our types <-> MAVLink messages: packet framing (decode a byte stream into CRC-checked
//! messages, encode MAVLink 2 packets), the lidar scan as OBSTACLE_DISTANCE / DISTANCE_SENSOR,
//! and geodetic conversions for GLOBAL_POSITION_INT. Pure (no I/O).

use mavlink::{MAVLinkV2MessageRaw, MavHeader, MavlinkReader, Message};

use crate::contract::geometry::Vec3;
use crate::contract::mav::{
    self, MavDistanceSensor, MavFrame, MavMessage, MavSensorOrientation, DISTANCE_SENSOR_DATA,
    OBSTACLE_DISTANCE_DATA,
};
use crate::contract::scan::Scan;
use crate::contract::wire::packet_len;

/// Our system and component ids (MAVSDK takes armed state and mode from compid 1 only).
pub const SYSTEM_ID: u8 = 1;
pub const COMPONENT_ID: u8 = 1;

/// One received packet.
#[derive(Debug, Clone)]
pub struct Incoming {
    pub system_id: u8,
    pub component_id: u8,
    pub msg_id: u32,
    /// The decoded message, or `None` when the CRC is fine but the content is not decodable in
    /// our dialect (e.g. a COMMAND_LONG with a command number the dialect does not know).
    pub message: Option<MavMessage>,
    /// The payload as received (MAVLink 2 trims trailing zeros).
    pub payload: Vec<u8>,
    /// The whole packet, for the tlog.
    pub packet: Vec<u8>,
}

/// Splits a byte stream into packets: keeps partial packets between pushes (TCP), skips
/// garbage and CRC failures (counted).
#[derive(Debug, Default)]
pub struct Framer {
    buf: Vec<u8>,
    /// Packets dropped: bad CRC, unknown message id, garbage before a start byte.
    pub bad_packets: u64,
}

impl Framer {
    pub fn new() -> Self {
        Self::default()
    }

    /// Appends received bytes.
    pub fn push(&mut self, bytes: &[u8]) {
        self.buf.extend_from_slice(bytes);
    }

    /// Drops an incomplete packet left over (a UDP datagram never continues in the next one).
    pub fn clear_partial(&mut self) {
        if !self.buf.is_empty() {
            self.bad_packets += 1;
            self.buf.clear();
        }
    }

    /// The next complete, CRC-valid packet, if any.
    pub fn next_packet(&mut self) -> Option<Incoming> {
        loop {
            // Resynchronise on a start byte.
            match self.buf.iter().position(|b| *b == 0xFD || *b == 0xFE) {
                Some(0) => {}
                Some(k) => {
                    self.buf.drain(..k);
                    self.bad_packets += 1;
                }
                None => {
                    if !self.buf.is_empty() {
                        self.bad_packets += 1;
                        self.buf.clear();
                    }
                    return None;
                }
            }
            let len = packet_len(&self.buf)?;
            if self.buf.len() < len {
                return None;
            }
            let packet: Vec<u8> = self.buf[..len].to_vec();
            let mut reader = MavlinkReader::new(&packet[..]);
            match reader.read_any_raw_message::<MavMessage>() {
                Ok(raw) => {
                    self.buf.drain(..len);
                    let message =
                        MavMessage::parse(raw.version(), raw.message_id(), raw.payload()).ok();
                    return Some(Incoming {
                        system_id: raw.system_id() as u8,
                        component_id: raw.component_id(),
                        msg_id: raw.message_id(),
                        message,
                        payload: raw.payload().to_vec(),
                        packet,
                    });
                }
                Err(_) => {
                    // Not a packet here (bad CRC or unknown id): skip the start byte, resync.
                    self.buf.drain(..1);
                    self.bad_packets += 1;
                }
            }
        }
    }
}

/// Encodes MAVLink 2 packets for one link (its own sequence counter).
#[derive(Debug, Default)]
pub struct Encoder {
    seq: u8,
}

impl Encoder {
    pub fn new() -> Self {
        Self::default()
    }

    /// Appends the packet for `msg` to `out`.
    pub fn encode(&mut self, msg: &MavMessage, out: &mut Vec<u8>) {
        let header = MavHeader {
            system_id: SYSTEM_ID.into(),
            component_id: COMPONENT_ID,
            sequence: self.seq,
        };
        self.seq = self.seq.wrapping_add(1);
        let mut raw = MAVLinkV2MessageRaw::new();
        raw.serialize_message(header, msg);
        out.extend_from_slice(raw.raw_bytes());
    }

    /// A COMMAND_ACK for a command number our dialect cannot name (so `MavCmd` cannot hold it):
    /// built byte by byte, CRC with COMMAND_ACK's extra byte.
    pub fn encode_ack_raw(&mut self, command: u16, result: u8, out: &mut Vec<u8>) {
        let ack_id = 77u32;
        let extra = MavMessage::extra_crc(ack_id);
        let payload = [command.to_le_bytes()[0], command.to_le_bytes()[1], result];
        let mut frame = vec![
            0xFD,
            payload.len() as u8,
            0,
            0,
            self.seq,
            SYSTEM_ID,
            COMPONENT_ID,
            ack_id as u8,
            0,
            0,
        ];
        self.seq = self.seq.wrapping_add(1);
        frame.extend_from_slice(&payload);
        let crc = mavlink::calculate_crc(&frame[1..], extra);
        frame.extend_from_slice(&crc.to_le_bytes());
        out.extend_from_slice(&frame);
    }
}

/// The command number in a raw COMMAND_LONG (76) or COMMAND_INT (75) payload (MAVLink 2 trims
/// trailing zeros: missing bytes are zero).
pub fn raw_command_number(msg_id: u32, payload: &[u8]) -> Option<u16> {
    let offset = match msg_id {
        76 => 28,
        75 => 28,
        _ => return None,
    };
    let lo = payload.get(offset).copied().unwrap_or(0);
    let hi = payload.get(offset + 1).copied().unwrap_or(0);
    Some(u16::from_le_bytes([lo, hi]))
}

/// OBSTACLE_DISTANCE's sector layout: the contract's (72 sectors of 5°, clockwise from forward).
pub use crate::contract::wire::{
    OBSTACLE_DISTANCE_SECTORS as SECTORS, OBSTACLE_DISTANCE_SECTOR_DEG as SECTOR_DEG,
};
pub const MIN_DISTANCE_CM: u16 = 10;

/// The scan as OBSTACLE_DISTANCE: body FRD frame, clockwise, cm, nearest return per sector,
/// `max_distance + 1` for nothing in range, never 0 (ArduPilot drops zeros); UINT16_MAX where
/// no beam of the sector fell (a scan coarser than 5°).
pub fn obstacle_distance(scan: &Scan, time_usec: u64) -> OBSTACLE_DISTANCE_DATA {
    let max_cm = (scan.max_range_m * 100.0).round().clamp(1.0, 65_533.0) as u16;
    let mut nearest: [Option<f64>; SECTORS] = [None; SECTORS];
    let mut seen = [false; SECTORS];
    for b in &scan.beams {
        let cw = (-b.angle_deg).rem_euclid(360.0);
        let i = ((cw / SECTOR_DEG).floor() as usize).min(SECTORS - 1);
        seen[i] = true;
        if let Some(r) = b.range_m {
            if r.is_finite() && r < scan.max_range_m {
                nearest[i] = Some(nearest[i].map_or(r, |n: f64| n.min(r)));
            }
        }
    }
    let mut distances = [u16::MAX; SECTORS];
    for i in 0..SECTORS {
        if seen[i] {
            distances[i] = match nearest[i] {
                Some(r) => ((r * 100.0).round().max(1.0) as u16).min(max_cm),
                None => max_cm + 1,
            };
        }
    }
    OBSTACLE_DISTANCE_DATA {
        time_usec,
        distances,
        min_distance: MIN_DISTANCE_CM,
        max_distance: max_cm,
        sensor_type: MavDistanceSensor::MAV_DISTANCE_SENSOR_LASER,
        increment: SECTOR_DEG as u8,
        increment_f: SECTOR_DEG as f32,
        angle_offset: (SECTOR_DEG / 2.0) as f32,
        frame: MavFrame::MAV_FRAME_BODY_FRD,
    }
}

/// ArduPilot-style proximity: one DISTANCE_SENSOR per 45° body sector (ids 10..=17, orientation
/// 0..=7 = forward then clockwise; sector k covers clockwise [45k - 22.5, 45k + 22.5)), as
/// ArduCopter sends its 360° lidar (`AP_Proximity` / `GCS_MAVLINK::send_proximity`): no upward
/// sensor, horizontal_fov 0 (unset), as seen on ArduCopter 4.7. cm; nothing in range =
/// `max_distance + 1`.
pub fn distance_sensors(scan: &Scan, time_boot_ms: u32) -> Vec<DISTANCE_SENSOR_DATA> {
    let max_cm = (scan.max_range_m * 100.0).round().clamp(1.0, 65_533.0) as u16;
    let mut nearest: [Option<f64>; 8] = [None; 8];
    for b in &scan.beams {
        let cw = (-b.angle_deg + 22.5).rem_euclid(360.0);
        let k = ((cw / 45.0).floor() as usize).min(7);
        if let Some(r) = b.range_m {
            if r.is_finite() && r < scan.max_range_m {
                nearest[k] = Some(nearest[k].map_or(r, |n: f64| n.min(r)));
            }
        }
    }
    let orient = [
        MavSensorOrientation::MAV_SENSOR_ROTATION_NONE,
        MavSensorOrientation::MAV_SENSOR_ROTATION_YAW_45,
        MavSensorOrientation::MAV_SENSOR_ROTATION_YAW_90,
        MavSensorOrientation::MAV_SENSOR_ROTATION_YAW_135,
        MavSensorOrientation::MAV_SENSOR_ROTATION_YAW_180,
        MavSensorOrientation::MAV_SENSOR_ROTATION_YAW_225,
        MavSensorOrientation::MAV_SENSOR_ROTATION_YAW_270,
        MavSensorOrientation::MAV_SENSOR_ROTATION_YAW_315,
    ];
    let one = |id: u8, o: MavSensorOrientation, r: Option<f64>| DISTANCE_SENSOR_DATA {
        time_boot_ms,
        min_distance: MIN_DISTANCE_CM,
        max_distance: max_cm,
        current_distance: r.map_or(max_cm + 1, |r| {
            ((r * 100.0).round().max(1.0) as u16).min(max_cm)
        }),
        mavtype: MavDistanceSensor::MAV_DISTANCE_SENSOR_LASER,
        id,
        orientation: o,
        covariance: 0,
        horizontal_fov: 0.0,
        vertical_fov: 0.0,
        quaternion: [0.0; 4],
        signal_quality: 0,
    };
    (0..8)
        .map(|k| one(10 + k as u8, orient[k], nearest[k]))
        .collect()
}

/// The geodetic position of the local NED origin (PX4's EKF origin).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GeoPoint {
    pub lat_deg: f64,
    pub lon_deg: f64,
    /// Metres above mean sea level.
    pub alt_m: f64,
}

/// WGS-84 equatorial radius, metres (flat-earth offsets are exact enough over a few km).
const EARTH_RADIUS_M: f64 = 6_378_137.0;

impl GeoPoint {
    /// The point at a local NED offset (metres) from this origin: (lat_deg, lon_deg, alt_amsl_m).
    pub fn offset(&self, ned_m: &Vec3) -> (f64, f64, f64) {
        let lat = self.lat_deg + (ned_m.x / EARTH_RADIUS_M).to_degrees();
        let lon = self.lon_deg
            + (ned_m.y / (EARTH_RADIUS_M * self.lat_deg.to_radians().cos())).to_degrees();
        (lat, lon, self.alt_m - ned_m.z)
    }

    /// The inverse of [`GeoPoint::offset`] horizontally: metres north and east of this origin
    /// of the point at (`lat_deg`, `lon_deg`) (mission items arrive in degrees).
    pub fn north_east_of(&self, lat_deg: f64, lon_deg: f64) -> (f64, f64) {
        let north_m = (lat_deg - self.lat_deg).to_radians() * EARTH_RADIUS_M;
        let east_m = (lon_deg - self.lon_deg).to_radians()
            * EARTH_RADIUS_M
            * self.lat_deg.to_radians().cos();
        (north_m, east_m)
    }
}

/// Degrees to MAVLink's 1e7 integer degrees.
pub fn deg_e7(deg: f64) -> i32 {
    (deg * 1e7).round() as i32
}

/// A STATUSTEXT (text cut to the 50-byte field).
pub fn statustext(severity: mav::MavSeverity, text: &str) -> MavMessage {
    let mut bytes = [0u8; 50];
    let t = text.as_bytes();
    let n = t.len().min(50);
    bytes[..n].copy_from_slice(&t[..n]);
    MavMessage::STATUSTEXT(mav::STATUSTEXT_DATA {
        severity,
        text: bytes.into(),
        id: 0,
        chunk_seq: 0,
    })
}

/// A text of any length as PX4 and ArduPilot send it: one STATUSTEXT (id 0) when it fits the
/// 50-byte field, else 50-byte chunks sharing the nonzero `id`, `chunk_seq` 0, 1, ..., the last
/// one shorter than 50 bytes (an empty one follows a text that fills its last chunk exactly),
/// so a client reassembles the whole text (`libraries/GCS_MAVLink/GCS_Common.cpp`,
/// `GCS::send_textv`; PX4 `src/modules/mavlink/streams/STATUSTEXT.hpp`). At most 20 chunks
/// (1000 bytes) go out: a runaway text is cut there.
pub fn statustext_chunks(severity: mav::MavSeverity, text: &str, id: u16) -> Vec<MavMessage> {
    const MAX_CHUNKS: usize = 20;
    let t = text.as_bytes();
    if t.len() <= 50 {
        return vec![statustext(severity, text)];
    }
    let id = id.max(1);
    let mut out = Vec::new();
    for (i, start) in (0..=t.len()).step_by(50).take(MAX_CHUNKS).enumerate() {
        let end = (start + 50).min(t.len());
        let mut bytes = [0u8; 50];
        bytes[..end - start].copy_from_slice(&t[start..end]);
        out.push(MavMessage::STATUSTEXT(mav::STATUSTEXT_DATA {
            severity,
            text: bytes.into(),
            id,
            chunk_seq: i as u8,
        }));
        if end - start < 50 {
            break;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::contract::scan::Beam;

    #[test]
    fn long_texts_go_out_in_chunks_a_client_can_join() {
        let sev = mav::MavSeverity::MAV_SEVERITY_WARNING;
        let join = |ms: &[MavMessage]| {
            let mut all = Vec::new();
            for (i, m) in ms.iter().enumerate() {
                let MavMessage::STATUSTEXT(t) = m else {
                    panic!("not STATUSTEXT")
                };
                assert_eq!(usize::from(t.chunk_seq), i);
                all.extend(t.text.iter().take_while(|b| **b != 0));
            }
            String::from_utf8(all).unwrap()
        };
        // GIVEN a short text THEN one message, id 0
        let one = statustext_chunks(sev, "Armed", 7);
        assert_eq!(one.len(), 1);
        assert!(matches!(&one[0], MavMessage::STATUSTEXT(t) if t.id == 0));
        // GIVEN 68 characters THEN two chunks with the same nonzero id that join to the text
        let long = "Switching to Offboard is currently not available: no setpoint stream";
        let two = statustext_chunks(sev, long, 7);
        assert_eq!(two.len(), 2);
        assert!(two
            .iter()
            .all(|m| matches!(m, MavMessage::STATUSTEXT(t) if t.id == 7)));
        assert_eq!(join(&two), long);
        // GIVEN exactly 100 bytes THEN an empty third chunk ends it
        let hundred = "x".repeat(100);
        let three = statustext_chunks(sev, &hundred, 0);
        assert_eq!(three.len(), 3);
        assert_eq!(join(&three), hundred);
        // AND a runaway text stops at 20 chunks
        assert_eq!(statustext_chunks(sev, &"y".repeat(5000), 1).len(), 20);
    }

    fn scan_with(hits: &[(f64, f64)]) -> Scan {
        // 360 one-degree beams, left-positive, wrapped to (-180, 180]
        let beams = (0..360)
            .map(|i| {
                let a = crate::contract::geometry::wrap_180(i as f64);
                let r = hits
                    .iter()
                    .find(|(ang, _)| (crate::contract::geometry::wrap_180(*ang - a)).abs() < 0.5)
                    .map(|h| h.1);
                Beam {
                    angle_deg: a,
                    range_m: r,
                }
            })
            .collect();
        Scan {
            beams,
            max_range_m: 8.0,
        }
    }

    #[test]
    fn obstacle_on_the_left_lands_in_the_270_degree_sectors() {
        // GIVEN returns at 3.0 m from beams 88..=92° left of the heading
        let hits: Vec<_> = (88..=92).map(|a| (a as f64, 3.0)).collect();
        let od = obstacle_distance(&scan_with(&hits), 0);
        // THEN clockwise 268..=272: sectors 53 (265-270) and 54 (270-275)
        assert_eq!(od.distances[53], 300);
        assert_eq!(od.distances[54], 300);
        // AND the right side and the front are free (max + 1)
        assert_eq!(od.distances[18], 801);
        assert_eq!(od.distances[0], 801);
        assert_eq!(od.max_distance, 800);
        assert_eq!(od.min_distance, 10);
        assert_eq!(od.increment_f, 5.0);
        assert_eq!(od.angle_offset, 2.5);
        assert_eq!(od.frame, MavFrame::MAV_FRAME_BODY_FRD);
        assert!(od.distances.iter().all(|d| *d != 0));
    }

    #[test]
    fn touching_is_1cm_not_0_and_coarse_scans_mark_unknown() {
        let od = obstacle_distance(&scan_with(&[(0.0, 0.001)]), 0);
        assert_eq!(od.distances[0], 1);
        // 36 beams of 10°: every other sector has no beam at all -> UINT16_MAX
        let beams = (0..36)
            .map(|i| Beam {
                angle_deg: crate::contract::geometry::wrap_180(i as f64 * 10.0),
                range_m: None,
            })
            .collect();
        let od = obstacle_distance(
            &Scan {
                beams,
                max_range_m: 8.0,
            },
            0,
        );
        assert_eq!(od.distances[0], 801);
        assert_eq!(od.distances[1], u16::MAX);
    }

    #[test]
    fn distance_sensor_sectors_are_clockwise() {
        // left (+90 left) = clockwise 270 = orientation 6 (YAW_270), id 16
        let ds = distance_sensors(&scan_with(&[(90.0, 2.0)]), 0);
        assert_eq!(
            ds.len(),
            8,
            "the eight sectors, no upward sensor (as ArduCopter)"
        );
        assert!(ds.iter().all(|d| d.horizontal_fov == 0.0));
        assert_eq!(ds[6].current_distance, 200);
        assert_eq!(
            ds[6].orientation,
            MavSensorOrientation::MAV_SENSOR_ROTATION_YAW_270
        );
        assert_eq!(ds[2].current_distance, 801);
    }

    #[test]
    fn framer_decodes_encoded_packets_and_skips_garbage() {
        let mut enc = Encoder::new();
        let mut bytes = vec![0x00, 0x13, 0x37];
        enc.encode(
            &statustext(mav::MavSeverity::MAV_SEVERITY_INFO, "hello"),
            &mut bytes,
        );
        let mut corrupt = Vec::new();
        enc.encode(
            &statustext(mav::MavSeverity::MAV_SEVERITY_INFO, "bad"),
            &mut corrupt,
        );
        let n = corrupt.len();
        corrupt[n - 1] ^= 0xFF;
        bytes.extend_from_slice(&corrupt);
        enc.encode(
            &statustext(mav::MavSeverity::MAV_SEVERITY_INFO, "world"),
            &mut bytes,
        );
        let mut f = Framer::new();
        // fed in two pieces, like TCP
        let (a, b) = bytes.split_at(10);
        f.push(a);
        assert!(f.next_packet().is_none());
        f.push(b);
        let p1 = f.next_packet().unwrap();
        let p2 = f.next_packet().unwrap();
        assert!(f.next_packet().is_none());
        let text = |p: &Incoming| match &p.message {
            Some(MavMessage::STATUSTEXT(s)) => {
                s.text.to_str().unwrap().trim_end_matches('\0').to_string()
            }
            other => panic!("{other:?}"),
        };
        assert_eq!(text(&p1), "hello");
        assert_eq!(text(&p2), "world");
        assert!(f.bad_packets >= 2);
        assert_eq!(p1.system_id, 1);
    }

    #[test]
    fn raw_ack_for_an_unknown_command_has_a_valid_crc() {
        let mut enc = Encoder::new();
        let mut bytes = Vec::new();
        enc.encode_ack_raw(31999, 3, &mut bytes);
        let mut f = Framer::new();
        f.push(&bytes);
        let p = f.next_packet().expect("valid packet");
        assert_eq!(p.msg_id, 77);
        assert_eq!(raw_command_number(76, &[0; 28]), Some(0));
    }

    #[test]
    fn geo_offset_moves_north_and_up() {
        let o = GeoPoint {
            lat_deg: 47.0,
            lon_deg: 8.0,
            alt_m: 500.0,
        };
        let (lat, lon, alt) = o.offset(&Vec3::new(111.32, 0.0, -10.0));
        assert!((lat - 47.001).abs() < 1e-5, "{lat}");
        assert_eq!(lon, 8.0);
        assert_eq!(alt, 510.0);
    }
}
