//! MAVLink 2 message signing, shared by `qavoid sitl` and `qavoid fly`: the secret key (read from
//! a file, never logged), and a [`Signer`] / [`Verifier`] pair that work on raw MAVLink 2 frames.
//!
//! Why our own signer and verifier when rust-mavlink has `SigningData`: the crate's
//! `verify_signature` and `sign_message` read the system clock themselves, so replay and
//! staleness rules cannot be tested without waiting for real time, and they take a
//! `MAVLinkV2MessageRaw` while the SITL frames datagrams itself as byte slices. Here the time is
//! an argument (`now_unix_us`, microseconds since the Unix epoch) and frames are `&[u8]`; the
//! SHA-256-48 signature itself is the one the crate computes
//! (`MAVLinkV2MessageRaw::calculate_signature`), and the tests check both agree.
//!
//! The rules (mavlink.io, "Message Signing", accepting incoming packets), per logical stream
//! `(system id, component id, link id)`:
//! - an unsigned frame is rejected unless unsigned frames are allowed;
//! - a signed frame whose signature does not match is rejected;
//! - a timestamp not newer than the last one accepted on its stream is a replay: rejected;
//! - the first frame of a stream more than one minute behind the local timestamp (the larger of
//!   the clock and the newest accepted timestamp) is stale: rejected.
//!
//! Pure: no I/O apart from [`SigningKey::from_file`], no clock apart from [`unix_now_us`] (for
//! callers at the edge).

use std::collections::HashMap;
use std::fmt;
use std::path::{Path, PathBuf};

use mavlink::{MAVLinkV2MessageRaw, MavHeader, Message};
use sha2::{Digest, Sha256};

// MAVLink 1 frames (STX_V1) cannot be signed.
use crate::wire::{IFLAG_SIGNED, STX_V1, STX_V2};

/// Start byte + 9 header bytes.
const V2_HEADER_LEN: usize = 10;
const CHECKSUM_LEN: usize = 2;
/// Link id (1) + timestamp (6) + signature (6).
const SIGNATURE_BLOCK_LEN: usize = 13;
const SIGNATURE_VALUE_LEN: usize = 6;
/// The signature timestamp is 48 bits.
const TIMESTAMP_MAX: u64 = (1 << 48) - 1;
/// 2015-01-01T00:00:00Z in seconds since the Unix epoch: the signature timestamp's origin.
const SIGNING_EPOCH_UNIX_S: u64 = 1_420_070_400;
/// A new stream more than this far behind the local timestamp is stale (one minute, in the
/// timestamp's 10 µs units), as the MAVLink spec says.
pub const STALE_NEW_STREAM_TICKS: u64 = 60 * 100_000;
/// Largest file accepted as a key file: a key or a passphrase, never a big file read by mistake.
const KEY_FILE_MAX_BYTES: u64 = 4096;

/// A key file could not be used: which file and what is wrong. Never contains the key.
#[derive(Debug, thiserror::Error)]
pub enum SigningError {
    #[error("cannot read signing key file {path}: {source}")]
    Unreadable {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error(
        "signing key file {path} is empty: write 32 raw bytes, 64 hex characters or a passphrase"
    )]
    Empty { path: PathBuf },
    #[error("signing key file {path} holds {len} bytes: a key file is 32 raw bytes, 64 hex characters or a passphrase (at most {KEY_FILE_MAX_BYTES} bytes)")]
    TooLarge { path: PathBuf, len: u64 },
}

/// How a key was given (shown instead of the key).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum KeySource {
    /// 32 raw bytes.
    Raw,
    /// 64 hexadecimal characters.
    Hex,
    /// SHA-256 of a passphrase, as MAVProxy's `signing setup PASSPHRASE` derives it.
    Passphrase,
}

/// The 32-byte MAVLink 2 signing secret. `Debug` shows how it was given, never the bytes.
#[derive(Clone, PartialEq, Eq)]
pub struct SigningKey {
    bytes: [u8; 32],
    source: KeySource,
}

impl fmt::Debug for SigningKey {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("SigningKey")
            .field("bytes", &"<redacted>")
            .field("source", &self.source)
            .finish()
    }
}

impl SigningKey {
    /// A key from its 32 bytes.
    pub fn from_bytes(bytes: [u8; 32]) -> Self {
        Self {
            bytes,
            source: KeySource::Raw,
        }
    }

    /// SHA-256 of the passphrase, as MAVProxy's `signing setup` does (so a MAVProxy or
    /// ArduPilot set up with the same passphrase shares the key).
    pub fn from_passphrase(passphrase: &str) -> Self {
        Self::hash_passphrase(passphrase.as_bytes())
    }

    fn hash_passphrase(passphrase: &[u8]) -> Self {
        let digest = Sha256::digest(passphrase);
        let mut bytes = [0u8; 32];
        bytes.copy_from_slice(&digest);
        Self {
            bytes,
            source: KeySource::Passphrase,
        }
    }

    /// Reads a key file: exactly 32 bytes are the key itself; otherwise 64 hexadecimal
    /// characters (whitespace and newlines ignored) are the key in hex; anything else is a
    /// passphrase (one trailing newline removed) hashed with SHA-256.
    ///
    /// A 32-character passphrase saved without a newline is therefore read as a raw key: save
    /// passphrases with a trailing newline (as `echo` does).
    pub fn from_file(path: &Path) -> Result<SigningKey, SigningError> {
        let unreadable = |source| SigningError::Unreadable {
            path: path.to_path_buf(),
            source,
        };
        let len = std::fs::metadata(path).map_err(unreadable)?.len();
        if len > KEY_FILE_MAX_BYTES {
            return Err(SigningError::TooLarge {
                path: path.to_path_buf(),
                len,
            });
        }
        let data = std::fs::read(path).map_err(unreadable)?;
        Self::from_file_bytes(&data).ok_or_else(|| SigningError::Empty {
            path: path.to_path_buf(),
        })
    }

    /// The key a key file's contents give, `None` when nothing is left to use (empty, or only
    /// a newline).
    fn from_file_bytes(data: &[u8]) -> Option<SigningKey> {
        if data.len() == 32 {
            let mut bytes = [0u8; 32];
            bytes.copy_from_slice(data);
            return Some(Self::from_bytes(bytes));
        }
        let compact: Vec<u8> = data
            .iter()
            .copied()
            .filter(|b| !b.is_ascii_whitespace())
            .collect();
        if compact.len() == 64 && compact.iter().all(u8::is_ascii_hexdigit) {
            let mut bytes = [0u8; 32];
            for (i, pair) in compact.chunks_exact(2).enumerate() {
                bytes[i] = (hex_value(pair[0]) << 4) | hex_value(pair[1]);
            }
            return Some(Self {
                bytes,
                source: KeySource::Hex,
            });
        }
        let passphrase = data
            .strip_suffix(b"\r\n")
            .or_else(|| data.strip_suffix(b"\n"))
            .unwrap_or(data);
        if passphrase.is_empty() {
            return None;
        }
        Some(Self::hash_passphrase(passphrase))
    }

    /// The secret bytes (for a connection's signing setup; never log them).
    pub fn as_bytes(&self) -> &[u8; 32] {
        &self.bytes
    }

    /// How the key was given.
    pub fn source(&self) -> KeySource {
        self.source
    }

    /// First 4 bytes of SHA-256(key), hex: lets a user check both sides hold the same key
    /// without printing it.
    pub fn fingerprint(&self) -> String {
        let digest = Sha256::digest(self.bytes);
        digest[..4].iter().map(|b| format!("{b:02x}")).collect()
    }

    /// The rust-mavlink signing configuration for a connection (`setup_signing(Some(..))`).
    pub fn to_mavlink_config(
        &self,
        link_id: u8,
        sign_outgoing: bool,
        allow_unsigned: bool,
    ) -> mavlink::SigningConfig {
        mavlink::SigningConfig::new(self.bytes, link_id, sign_outgoing, allow_unsigned)
    }
}

/// The value of an ASCII hex digit (the caller checked it is one).
fn hex_value(c: u8) -> u8 {
    match c {
        b'0'..=b'9' => c - b'0',
        b'a'..=b'f' => c - b'a' + 10,
        _ => c - b'A' + 10,
    }
}

/// The signature timestamp (10 µs units since 2015-01-01 UTC, 48 bits) for a Unix time in µs;
/// 0 before 2015.
pub fn signing_timestamp(now_unix_us: u64) -> u64 {
    (now_unix_us.saturating_sub(SIGNING_EPOCH_UNIX_S * 1_000_000) / 10).min(TIMESTAMP_MAX)
}

/// The system clock in µs since the Unix epoch, for callers at the I/O edge (0 if the clock is
/// before 1970).
pub fn unix_now_us() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_micros() as u64)
        .unwrap_or(0)
}

/// SHA-256-48 over key + the frame without its 6 signature bytes (header, payload, CRC, link
/// id, timestamp), as the spec defines it.
fn signature_of(key: &[u8; 32], signed_part: &[u8]) -> [u8; SIGNATURE_VALUE_LEN] {
    let mut h = Sha256::new();
    h.update(key);
    h.update(signed_part);
    let digest = h.finalize();
    let mut out = [0u8; SIGNATURE_VALUE_LEN];
    out.copy_from_slice(&digest[..SIGNATURE_VALUE_LEN]);
    out
}

/// Why a frame could not be signed.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum FrameError {
    #[error("not a MAVLink 2 frame (start byte {0:#04x})")]
    NotV2(u8),
    #[error("frame of {len} bytes is shorter than its header says ({expected})")]
    Truncated { len: usize, expected: usize },
    #[error("frame is already signed")]
    AlreadySigned,
    #[error("frame has unsupported incompatibility flags {0:#04x}")]
    UnsupportedFlags(u8),
}

/// Signs outgoing MAVLink 2 frames on one link: a 48-bit timestamp in 10 µs units since
/// 2015-01-01 UTC, strictly increasing per signer even if the clock steps back or many frames
/// leave within 10 µs.
#[derive(Debug, Clone)]
pub struct Signer {
    key: SigningKey,
    link_id: u8,
    last_timestamp: u64,
}

impl Signer {
    pub fn new(key: &SigningKey, link_id: u8) -> Self {
        Self {
            key: key.clone(),
            link_id,
            last_timestamp: 0,
        }
    }

    /// Starts after a timestamp used before (e.g. one persisted across restarts, as the spec
    /// asks of systems without a clock).
    pub fn with_last_timestamp(mut self, last_timestamp: u64) -> Self {
        self.last_timestamp = last_timestamp.min(TIMESTAMP_MAX);
        self
    }

    /// The timestamp of the last frame signed (0 before the first).
    pub fn last_timestamp(&self) -> u64 {
        self.last_timestamp
    }

    fn next_timestamp(&mut self, now_unix_us: u64) -> u64 {
        // Saturates at the 48-bit limit (year 2104): frames then repeat the last timestamp and
        // receivers reject them as replays, which fails safe.
        let t = signing_timestamp(now_unix_us)
            .max(self.last_timestamp.saturating_add(1))
            .min(TIMESTAMP_MAX);
        self.last_timestamp = t;
        t
    }

    /// Encodes `msg` as a signed MAVLink 2 frame and appends it to `out`.
    pub fn encode<M: Message>(
        &mut self,
        header: MavHeader,
        msg: &M,
        now_unix_us: u64,
        out: &mut Vec<u8>,
    ) {
        let mut raw = MAVLinkV2MessageRaw::new();
        raw.serialize_message_for_signing(header, msg);
        self.sign_raw(&mut raw, now_unix_us);
        out.extend_from_slice(raw.raw_bytes());
    }

    /// Fills the signature block of a frame serialized with
    /// `MAVLinkV2MessageRaw::serialize_message_for_signing` (signed flag set). A frame without
    /// the signed flag is left as it is.
    pub fn sign_raw(&mut self, raw: &mut MAVLinkV2MessageRaw, now_unix_us: u64) {
        if raw.incompatibility_flags() & IFLAG_SIGNED == 0 {
            return;
        }
        let t = self.next_timestamp(now_unix_us);
        *raw.signature_link_id_mut() = self.link_id;
        raw.signature_timestamp_bytes_mut()
            .copy_from_slice(&t.to_le_bytes()[..6]);
        let mut sig = [0u8; SIGNATURE_VALUE_LEN];
        raw.calculate_signature(&self.key.bytes, &mut sig);
        raw.signature_value_mut().copy_from_slice(&sig);
    }

    /// Signs an unsigned MAVLink 2 frame given as bytes (e.g. one built byte by byte): sets the
    /// signed flag, recomputes the CRC with the message's `extra_crc` (the flag is covered by
    /// the CRC) and appends link id, timestamp and signature. Bytes after the frame are ignored.
    pub fn sign_frame(
        &mut self,
        frame: &[u8],
        extra_crc: u8,
        now_unix_us: u64,
    ) -> Result<Vec<u8>, FrameError> {
        let layout = FrameLayout::parse(frame)?;
        if layout.signed {
            return Err(FrameError::AlreadySigned);
        }
        let body_end = V2_HEADER_LEN + layout.payload_len;
        let mut out = Vec::with_capacity(body_end + CHECKSUM_LEN + SIGNATURE_BLOCK_LEN);
        out.extend_from_slice(&frame[..body_end]);
        out[2] |= IFLAG_SIGNED;
        let crc = mavlink::calculate_crc(&out[1..body_end], extra_crc);
        out.extend_from_slice(&crc.to_le_bytes());
        let t = self.next_timestamp(now_unix_us);
        out.push(self.link_id);
        out.extend_from_slice(&t.to_le_bytes()[..6]);
        let sig = signature_of(&self.key.bytes, &out);
        out.extend_from_slice(&sig);
        Ok(out)
    }
}

/// Where the parts of a MAVLink 2 frame are.
struct FrameLayout {
    payload_len: usize,
    signed: bool,
    /// Whole frame length, signature included when signed.
    len: usize,
}

impl FrameLayout {
    fn parse(frame: &[u8]) -> Result<Self, FrameError> {
        let Some(&stx) = frame.first() else {
            return Err(FrameError::Truncated {
                len: 0,
                expected: V2_HEADER_LEN,
            });
        };
        if stx != STX_V2 {
            return Err(FrameError::NotV2(stx));
        }
        if frame.len() < V2_HEADER_LEN {
            return Err(FrameError::Truncated {
                len: frame.len(),
                expected: V2_HEADER_LEN,
            });
        }
        let flags = frame[2];
        // Any flag we do not know changes the frame layout (the spec: reject).
        if flags & !IFLAG_SIGNED != 0 {
            return Err(FrameError::UnsupportedFlags(flags));
        }
        let signed = flags & IFLAG_SIGNED != 0;
        let payload_len = frame[1] as usize;
        let len = V2_HEADER_LEN
            + payload_len
            + CHECKSUM_LEN
            + if signed { SIGNATURE_BLOCK_LEN } else { 0 };
        if frame.len() < len {
            return Err(FrameError::Truncated {
                len: frame.len(),
                expected: len,
            });
        }
        Ok(Self {
            payload_len,
            signed,
            len,
        })
    }
}

/// A frame the verifier accepted.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Accepted {
    /// Signed with our key, on `link_id`, at `timestamp` (10 µs since 2015-01-01).
    Signed { link_id: u8, timestamp: u64 },
    /// Unsigned, and unsigned frames are allowed.
    Unsigned,
}

/// Why the verifier rejected a frame. Never contains the key.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum Rejected {
    #[error("unsigned frame while signing is required")]
    Unsigned,
    #[error("bad signature")]
    BadSignature,
    #[error("replayed or old timestamp {timestamp} (last accepted on this stream {last})")]
    Replayed { timestamp: u64, last: u64 },
    #[error("stale timestamp {timestamp} opens a stream more than a minute behind {local}")]
    Stale { timestamp: u64, local: u64 },
    #[error("malformed frame: {0}")]
    Malformed(FrameError),
}

/// How many frames the verifier accepted and rejected, by reason (for the SITL's counters).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct VerifyCounts {
    pub accepted_signed: u64,
    pub accepted_unsigned: u64,
    pub unsigned: u64,
    pub bad_signature: u64,
    pub replayed: u64,
    pub stale: u64,
    pub malformed: u64,
}

/// Checks incoming frames against the key, per `(system id, component id, link id)` stream.
///
/// Streams are only remembered for frames with a good signature, so a sender without the key
/// cannot grow the table.
#[derive(Debug, Clone)]
pub struct Verifier {
    key: SigningKey,
    allow_unsigned: bool,
    /// Last accepted timestamp per (sysid, compid, link id).
    streams: HashMap<(u8, u8, u8), u64>,
    /// Newest accepted timestamp (the spec's local timestamp follows accepted packets).
    newest_accepted: u64,
    counts: VerifyCounts,
}

impl Verifier {
    pub fn new(key: &SigningKey, allow_unsigned: bool) -> Self {
        Self {
            key: key.clone(),
            allow_unsigned,
            streams: HashMap::new(),
            newest_accepted: 0,
            counts: VerifyCounts::default(),
        }
    }

    /// Counts so far.
    pub fn counts(&self) -> VerifyCounts {
        self.counts
    }

    /// Checks one frame (MAVLink 1 or 2, starting at `frame[0]`; bytes after it are ignored)
    /// at the local time `now_unix_us`. The CRC is not checked here (the framer does; the
    /// signature covers the CRC bytes).
    pub fn verify(&mut self, frame: &[u8], now_unix_us: u64) -> Result<Accepted, Rejected> {
        let r = self.check(frame, now_unix_us);
        let c = &mut self.counts;
        match &r {
            Ok(Accepted::Signed { .. }) => c.accepted_signed += 1,
            Ok(Accepted::Unsigned) => c.accepted_unsigned += 1,
            Err(Rejected::Unsigned) => c.unsigned += 1,
            Err(Rejected::BadSignature) => c.bad_signature += 1,
            Err(Rejected::Replayed { .. }) => c.replayed += 1,
            Err(Rejected::Stale { .. }) => c.stale += 1,
            Err(Rejected::Malformed(_)) => c.malformed += 1,
        }
        r
    }

    /// As [`Verifier::verify`] on a rust-mavlink raw frame.
    pub fn verify_raw(
        &mut self,
        raw: &MAVLinkV2MessageRaw,
        now_unix_us: u64,
    ) -> Result<Accepted, Rejected> {
        self.verify(raw.raw_bytes(), now_unix_us)
    }

    fn unsigned(&self) -> Result<Accepted, Rejected> {
        if self.allow_unsigned {
            Ok(Accepted::Unsigned)
        } else {
            Err(Rejected::Unsigned)
        }
    }

    fn check(&mut self, frame: &[u8], now_unix_us: u64) -> Result<Accepted, Rejected> {
        if frame.first() == Some(&STX_V1) {
            return self.unsigned();
        }
        let layout = FrameLayout::parse(frame).map_err(Rejected::Malformed)?;
        if !layout.signed {
            return self.unsigned();
        }
        let frame = &frame[..layout.len];
        let block = V2_HEADER_LEN + layout.payload_len + CHECKSUM_LEN;
        let link_id = frame[block];
        let mut ts = [0u8; 8];
        ts[..6].copy_from_slice(&frame[block + 1..block + 7]);
        let timestamp = u64::from_le_bytes(ts);
        let stream = (frame[5], frame[6], link_id);
        let local = signing_timestamp(now_unix_us).max(self.newest_accepted);
        match self.streams.get(&stream) {
            Some(&last) if timestamp <= last => {
                return Err(Rejected::Replayed { timestamp, last });
            }
            Some(_) => {}
            None if timestamp.saturating_add(STALE_NEW_STREAM_TICKS) < local => {
                return Err(Rejected::Stale { timestamp, local });
            }
            None => {}
        }
        let sig_start = layout.len - SIGNATURE_VALUE_LEN;
        let expected = signature_of(&self.key.bytes, &frame[..sig_start]);
        // Not constant-time: the 48-bit value leaks nothing useful over a radio link and a
        // forger learns only that a guess failed.
        if expected[..] != frame[sig_start..] {
            return Err(Rejected::BadSignature);
        }
        self.streams.insert(stream, timestamp);
        self.newest_accepted = self.newest_accepted.max(timestamp);
        Ok(Accepted::Signed { link_id, timestamp })
    }
}

#[cfg(test)]
mod tests;
