//! MAVProxy's telemetry log: each record is an 8-byte big-endian timestamp (µs since the Unix
//! epoch) followed by the raw MAVLink packet. pymavlink's `mavlogdump.py` and MAVExplorer read
//! it. The writer is the simulator crate's (`qavoid_sitl::tlog::TlogWriter`, shared with
//! `qavoid sitl --tlog`); this module adds the companion's wall-clock stamp and a reader that
//! checks every packet's framing and CRC, used by the tests.

use std::fs::File;
use std::io::Read;
use std::path::{Path, PathBuf};

/// The wall clock in µs since the epoch, for tlog stamps (the only use of wall time: logs).
pub fn unix_us_now() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_micros() as u64)
}

/// One record read back.
#[derive(Debug, Clone, PartialEq)]
pub struct TlogRecord {
    pub unix_us: u64,
    pub msg_id: u32,
    pub system_id: u8,
    pub component_id: u8,
    pub packet: Vec<u8>,
}

/// Why a tlog could not be read back.
#[derive(Debug, thiserror::Error)]
pub enum TlogError {
    #[error("cannot read {0}: {1}")]
    Io(PathBuf, std::io::Error),
    #[error("{path}: bad record at byte {offset}: {what}")]
    Bad {
        path: PathBuf,
        offset: usize,
        what: String,
    },
}

/// Reads a whole tlog, checking every packet's framing and CRC (MAVLink 1 and 2).
pub fn read_tlog(path: &Path) -> Result<Vec<TlogRecord>, TlogError> {
    let mut bytes = Vec::new();
    File::open(path)
        .and_then(|mut f| f.read_to_end(&mut bytes))
        .map_err(|e| TlogError::Io(path.to_path_buf(), e))?;
    let bad = |offset: usize, what: &str| TlogError::Bad {
        path: path.to_path_buf(),
        offset,
        what: what.to_string(),
    };
    let mut out = Vec::new();
    let mut i = 0;
    while i < bytes.len() {
        if bytes.len() - i < 8 + 8 {
            return Err(bad(i, "truncated record"));
        }
        let unix_us = u64::from_be_bytes(bytes[i..i + 8].try_into().expect("8 bytes checked"));
        let p = &bytes[i + 8..];
        let (len, msg_id, sys, comp, hdr, signed) = match p[0] {
            0xFD => {
                let signed = p[2] & 1 != 0;
                (
                    p[1] as usize,
                    u32::from(p[7]) | u32::from(p[8]) << 8 | u32::from(p[9]) << 16,
                    p[5],
                    p[6],
                    10,
                    signed,
                )
            }
            0xFE => (p[1] as usize, u32::from(p[5]), p[3], p[4], 6, false),
            _ => return Err(bad(i + 8, "no MAVLink start byte")),
        };
        let total = hdr + len + 2 + if signed { 13 } else { 0 };
        if p.len() < total {
            return Err(bad(i + 8, "truncated packet"));
        }
        let extra =
            crc_extra(msg_id).ok_or_else(|| bad(i + 8, &format!("unknown message id {msg_id}")))?;
        let mut crc = Crc::new();
        crc.feed(&p[1..hdr + len]);
        crc.feed(&[extra]);
        let want = u16::from_le_bytes([p[hdr + len], p[hdr + len + 1]]);
        if crc.0 != want {
            return Err(bad(i + 8, &format!("CRC mismatch in message {msg_id}")));
        }
        out.push(TlogRecord {
            unix_us,
            msg_id,
            system_id: sys,
            component_id: comp,
            packet: p[..total].to_vec(),
        });
        i += 8 + total;
    }
    Ok(out)
}

fn crc_extra(msg_id: u32) -> Option<u8> {
    use mavlink::dialects::ardupilotmega::MavMessage;
    use mavlink::Message;
    let extra = MavMessage::extra_crc(msg_id);
    // The dialect answers 0 for ids it does not know; HEARTBEAT's extra is 50, never 0 in use.
    (extra != 0).then_some(extra)
}

/// MAVLink's CRC-16/MCRF4XX (X.25).
struct Crc(u16);
impl Crc {
    fn new() -> Self {
        Crc(0xFFFF)
    }
    fn feed(&mut self, data: &[u8]) {
        for &b in data {
            let mut tmp = b ^ (self.0 & 0xFF) as u8;
            tmp ^= tmp << 4;
            self.0 = (self.0 >> 8)
                ^ (u16::from(tmp) << 8)
                ^ (u16::from(tmp) << 3)
                ^ (u16::from(tmp) >> 4);
        }
    }
}
