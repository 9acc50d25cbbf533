//! MAVProxy's telemetry log: each record is an 8-byte big-endian timestamp (µs since the Unix
//! epoch) followed by the raw MAVLink packet. pymavlink's `mavlogdump.py` and MAVExplorer read
//! it. The writer is the simulator crate's (`qavoid_sitl::tlog::TlogWriter`, shared with
//! `qavoid sitl --tlog`), and so is the reader that checks every packet's framing and CRC
//! (`qavoid_sitl::tlog::read_checked`); this module adds the companion's wall-clock stamp.

/// The wall clock in µs since the epoch, for tlog stamps (the only use of wall time: logs).
pub fn unix_us_now() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_micros() as u64)
}
