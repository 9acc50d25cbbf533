//! MAVProxy-format telemetry logs (`.tlog`): each record is an 8-byte big-endian timestamp in
//! microseconds since the Unix epoch, then one raw MAVLink packet (v1 or v2, signature included).
//! pymavlink's `mavlogdump.py` and MAVExplorer read these files.
//!
//! The writer is plain buffered std I/O (records are small; the server flushes on shutdown);
//! timestamps are arguments, so callers choose the clock.

use std::fs::File;
use std::io::{BufReader, BufWriter, Read, Write};
use std::path::{Path, PathBuf};

use crate::wire::{packet_len, STX_V2};

/// A tlog error: which file, what happened.
#[derive(Debug, thiserror::Error)]
pub enum TlogError {
    #[error("tlog {path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("tlog {path}: record at byte {offset} is not a MAVLink packet (byte 0x{byte:02x})")]
    BadRecord {
        path: PathBuf,
        offset: u64,
        byte: u8,
    },
    #[error("tlog {path}: truncated record at byte {offset}")]
    Truncated { path: PathBuf, offset: u64 },
    #[error("tlog {path}: the packet at byte {offset} (message {msg_id}) fails its CRC")]
    BadCrc {
        path: PathBuf,
        offset: u64,
        msg_id: u32,
    },
    #[error("tlog {path}: the packet at byte {offset} is message {msg_id}, which the ardupilotmega dialect does not know (its CRC cannot be checked)")]
    UnknownMessage {
        path: PathBuf,
        offset: u64,
        msg_id: u32,
    },
}

/// Appends records to a tlog file.
pub struct TlogWriter {
    path: PathBuf,
    out: BufWriter<File>,
    records: u64,
}

impl TlogWriter {
    /// Creates (truncates) `path`.
    pub fn create(path: &Path) -> Result<TlogWriter, TlogError> {
        let file = File::create(path).map_err(|source| TlogError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Ok(TlogWriter {
            path: path.to_path_buf(),
            out: BufWriter::with_capacity(64 * 1024, file),
            records: 0,
        })
    }

    /// Writes one record: `timestamp_us` since the epoch, then the packet bytes as sent.
    pub fn write_packet(&mut self, timestamp_us: u64, packet: &[u8]) -> Result<(), TlogError> {
        let r = self
            .out
            .write_all(&timestamp_us.to_be_bytes())
            .and_then(|_| self.out.write_all(packet));
        r.map_err(|source| TlogError::Io {
            path: self.path.clone(),
            source,
        })?;
        self.records += 1;
        Ok(())
    }

    pub fn records(&self) -> u64 {
        self.records
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Flushes buffered records to the file.
    pub fn flush(&mut self) -> Result<(), TlogError> {
        self.out.flush().map_err(|source| TlogError::Io {
            path: self.path.clone(),
            source,
        })
    }
}

impl Drop for TlogWriter {
    fn drop(&mut self) {
        // Best effort: `flush()` is the checked path; a drop must not panic.
        let _ = self.out.flush();
    }
}

/// One record read back.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TlogRecord {
    pub timestamp_us: u64,
    /// The raw packet (parse with `mavlink::MavlinkReader`).
    pub packet: Vec<u8>,
}

impl TlogRecord {
    /// MAVLink 2 header length (MAVLink 1: 6).
    fn header_len(&self) -> usize {
        if self.packet[0] == STX_V2 {
            10
        } else {
            6
        }
    }

    /// The message id.
    pub fn msg_id(&self) -> u32 {
        let p = &self.packet;
        if p[0] == STX_V2 {
            u32::from(p[7]) | u32::from(p[8]) << 8 | u32::from(p[9]) << 16
        } else {
            u32::from(p[5])
        }
    }

    /// The sender's system id.
    pub fn system_id(&self) -> u8 {
        self.packet[if self.packet[0] == STX_V2 { 5 } else { 3 }]
    }

    /// The sender's component id.
    pub fn component_id(&self) -> u8 {
        self.packet[if self.packet[0] == STX_V2 { 6 } else { 4 }]
    }

    /// Whether the packet's CRC is right for its message (`None`: a message id the
    /// ardupilotmega dialect does not know, so its CRC_EXTRA is unknown).
    pub fn crc_ok(&self) -> Option<bool> {
        use mavlink::Message;
        let id = self.msg_id();
        // The dialect answers 0 for ids it does not know; no known message has extra 0 in use.
        let extra = crate::wire::mav::MavMessage::extra_crc(id);
        if extra == 0 {
            return None;
        }
        let end = self.header_len() + self.packet[1] as usize;
        let want = u16::from_le_bytes([self.packet[end], self.packet[end + 1]]);
        Some(mavlink::calculate_crc(&self.packet[1..end], extra) == want)
    }
}

/// Reads a whole tlog and checks every packet's framing and CRC (MAVLink 1 and 2): what a
/// test or a log tool wants before trusting a flight's record.
pub fn read_checked(path: &Path) -> Result<Vec<TlogRecord>, TlogError> {
    let mut out = Vec::new();
    let mut offset = 0u64;
    for r in TlogReader::open(path)? {
        let r = r?;
        let at = offset + 8;
        offset += 8 + r.packet.len() as u64;
        match r.crc_ok() {
            Some(true) => out.push(r),
            Some(false) => {
                return Err(TlogError::BadCrc {
                    path: path.to_path_buf(),
                    offset: at,
                    msg_id: r.msg_id(),
                })
            }
            None => {
                return Err(TlogError::UnknownMessage {
                    path: path.to_path_buf(),
                    offset: at,
                    msg_id: r.msg_id(),
                })
            }
        }
    }
    Ok(out)
}

/// Reads records from a tlog file in order (framing only; [`read_checked`] also checks CRCs).
pub struct TlogReader {
    path: PathBuf,
    input: BufReader<File>,
    offset: u64,
}

impl TlogReader {
    pub fn open(path: &Path) -> Result<TlogReader, TlogError> {
        let file = File::open(path).map_err(|source| TlogError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Ok(TlogReader {
            path: path.to_path_buf(),
            input: BufReader::new(file),
            offset: 0,
        })
    }

    /// The next record; `Ok(None)` at a clean end of file.
    pub fn next_record(&mut self) -> Result<Option<TlogRecord>, TlogError> {
        let io = |path: &Path, source| TlogError::Io {
            path: path.to_path_buf(),
            source,
        };
        let start = self.offset;
        let mut ts = [0u8; 8];
        match read_full(&mut self.input, &mut ts).map_err(|e| io(&self.path, e))? {
            0 => return Ok(None),
            8 => {}
            _ => {
                return Err(TlogError::Truncated {
                    path: self.path.clone(),
                    offset: start,
                })
            }
        }
        let mut head = [0u8; 3];
        if read_full(&mut self.input, &mut head).map_err(|e| io(&self.path, e))? < 3 {
            return Err(TlogError::Truncated {
                path: self.path.clone(),
                offset: start,
            });
        }
        let len = packet_len(&head).ok_or(TlogError::BadRecord {
            path: self.path.clone(),
            offset: start + 8,
            byte: head[0],
        })?;
        let mut packet = vec![0u8; len];
        packet[..3].copy_from_slice(&head);
        if read_full(&mut self.input, &mut packet[3..]).map_err(|e| io(&self.path, e))? < len - 3 {
            return Err(TlogError::Truncated {
                path: self.path.clone(),
                offset: start,
            });
        }
        self.offset += 8 + len as u64;
        Ok(Some(TlogRecord {
            timestamp_us: u64::from_be_bytes(ts),
            packet,
        }))
    }
}

impl Iterator for TlogReader {
    type Item = Result<TlogRecord, TlogError>;
    fn next(&mut self) -> Option<Self::Item> {
        self.next_record().transpose()
    }
}

/// Reads until `buf` is full or EOF; returns the bytes read.
fn read_full<R: Read>(r: &mut R, buf: &mut [u8]) -> std::io::Result<usize> {
    let mut n = 0;
    while n < buf.len() {
        match r.read(&mut buf[n..]) {
            Ok(0) => break,
            Ok(k) => n += k,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => return Err(e),
        }
    }
    Ok(n)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::wire::STX_V1;

    #[test]
    fn write_then_read_round_trips() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("t.tlog");
        let a = vec![STX_V2, 1, 0, 0, 1, 1, 0, 0, 0, 0x99, 0xAA, 0xBB, 0xCC];
        let b = vec![STX_V1, 0, 7, 1, 1, 0, 0x12, 0x34];
        {
            let mut w = TlogWriter::create(&p).unwrap();
            w.write_packet(1_000_000, &a).unwrap();
            w.write_packet(2_000_001, &b).unwrap();
            w.flush().unwrap();
            assert_eq!(w.records(), 2);
        }
        let bytes = std::fs::read(&p).unwrap();
        assert_eq!(&bytes[..8], &1_000_000u64.to_be_bytes());
        let recs: Vec<_> = TlogReader::open(&p)
            .unwrap()
            .collect::<Result<_, _>>()
            .unwrap();
        assert_eq!(recs.len(), 2);
        assert_eq!(recs[0].packet, a);
        assert_eq!(recs[1].timestamp_us, 2_000_001);
        assert_eq!(recs[1].packet, b);
    }

    #[test]
    fn read_checked_accepts_real_packets_and_names_a_bad_crc() {
        use crate::wire::mav::{MavMessage, HEARTBEAT_DATA};
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("crc.tlog");
        // A real MAVLink 2 packet from system 1, component 1, as the autopilot sends.
        let header = mavlink::MavHeader {
            system_id: 1,
            component_id: 1,
            sequence: 0,
        };
        let mut raw = mavlink::MAVLinkV2MessageRaw::new();
        raw.serialize_message(header, &MavMessage::HEARTBEAT(HEARTBEAT_DATA::default()));
        let pkt = raw.raw_bytes().to_vec();
        {
            let mut w = TlogWriter::create(&p).unwrap();
            w.write_packet(1, &pkt).unwrap();
            w.write_packet(2, &pkt).unwrap();
            w.flush().unwrap();
        }
        let recs = read_checked(&p).unwrap();
        assert_eq!(recs.len(), 2);
        assert_eq!((recs[0].msg_id(), recs[0].system_id()), (0, 1));
        // One payload byte of the second record flipped: its CRC fails, named by offset.
        let mut bytes = std::fs::read(&p).unwrap();
        let second = 8 + pkt.len() + 8;
        bytes[second + 10] ^= 0x40;
        std::fs::write(&p, &bytes).unwrap();
        let e = read_checked(&p).unwrap_err();
        assert!(matches!(e, TlogError::BadCrc { msg_id: 0, .. }), "{e}");
        assert!(e.to_string().contains(&format!("byte {second}")), "{e}");
    }

    #[test]
    fn garbage_and_truncation_name_the_offset() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("bad.tlog");
        let mut bytes = 5u64.to_be_bytes().to_vec();
        bytes.extend_from_slice(&[0x42, 1, 2]);
        std::fs::write(&p, &bytes).unwrap();
        let e = TlogReader::open(&p).unwrap().next_record().unwrap_err();
        assert!(e.to_string().contains("byte 8"), "{e}");
        let mut t = 5u64.to_be_bytes().to_vec();
        t.extend_from_slice(&[STX_V2, 9, 0, 1]);
        std::fs::write(&p, &t).unwrap();
        assert!(matches!(
            TlogReader::open(&p).unwrap().next_record(),
            Err(TlogError::Truncated { .. })
        ));
    }
}
