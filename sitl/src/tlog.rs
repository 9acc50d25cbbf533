//! MAVProxy-format telemetry logs (`.tlog`): each record is an 8-byte big-endian timestamp in
//! microseconds since the Unix epoch, then one raw MAVLink packet (v1 or v2, signature included).
//! pymavlink's `mavlogdump.py` and MAVExplorer read these files.
//!
//! The writer is plain buffered std I/O (records are small; the server flushes on shutdown);
//! timestamps are arguments, so callers choose the clock.

use std::fs::File;
use std::io::{BufReader, BufWriter, Read, Write};
use std::path::{Path, PathBuf};

/// MAVLink 1 start byte.
pub const STX_V1: u8 = 0xFE;
/// MAVLink 2 start byte.
pub const STX_V2: u8 = 0xFD;
/// MAVLink 2 incompatibility flag: the packet carries a 13-byte signature.
const IFLAG_SIGNED: u8 = 0x01;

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
    /// The raw packet (parse with `mavlink::MavlinkReader` or [`crate::autopilot::codec`]).
    pub packet: Vec<u8>,
}

/// Reads records from a tlog file in order.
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

    #[test]
    fn packet_len_v1_v2_signed() {
        assert_eq!(packet_len(&[STX_V1, 9]), Some(17));
        assert_eq!(packet_len(&[STX_V2, 9, 0]), Some(21));
        assert_eq!(packet_len(&[STX_V2, 9, 1]), Some(34));
        assert_eq!(packet_len(&[STX_V2, 9]), None);
        assert_eq!(packet_len(&[0x00, 9, 0]), None);
    }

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
