//! Test fixtures for the simulator crate's tests and benches, the fuzz crate and the
//! companion's tests: MAVLink frame builders (plain and signed), the garbled-datagram generator
//! the robustness tests fire at a link, and the square test world. Behind the `fixtures` cargo
//! feature: no simulator part uses it, and a normal build does not contain it.
//!
//! Fixtures panic on bad input with a message naming it (they build known-good test data).

use std::path::Path;
use std::sync::Arc;

use mavlink::{MAVLinkV2MessageRaw, MavHeader};
use rand::Rng;

use crate::contract::config::parse_toml;
use crate::contract::mav::MavMessage;
use crate::contract::signing::{unix_now_us, Signer, SigningKey};
use crate::world::World;

/// An unsigned MAVLink 2 frame of `msg` from (`system_id`, `component_id`), sequence `sequence`.
pub fn frame(system_id: u8, component_id: u8, sequence: u8, msg: &MavMessage) -> Vec<u8> {
    let mut raw = MAVLinkV2MessageRaw::new();
    raw.serialize_message(
        MavHeader {
            system_id: system_id.into(),
            component_id,
            sequence,
        },
        msg,
    );
    raw.raw_bytes().to_vec()
}

/// Frames as a peer sends them: its own sequence counter, signed (on link `link_id`, stamped
/// with the wall clock) when it has a key, plain MAVLink 2 otherwise.
#[derive(Debug)]
pub struct FrameSender {
    seq: u8,
    signer: Option<Signer>,
}

impl FrameSender {
    pub fn new(key: Option<&SigningKey>, link_id: u8) -> Self {
        FrameSender {
            seq: 0,
            signer: key.map(|k| Signer::new(k, link_id)),
        }
    }

    /// The next frame of `msg` from (`system_id`, `component_id`).
    pub fn frame(&mut self, system_id: u8, component_id: u8, msg: &MavMessage) -> Vec<u8> {
        let header = MavHeader {
            system_id: system_id.into(),
            component_id,
            sequence: self.seq,
        };
        self.seq = self.seq.wrapping_add(1);
        match self.signer.as_mut() {
            Some(s) => {
                let mut out = Vec::new();
                s.encode(header, msg, unix_now_us(), &mut out);
                out
            }
            None => frame(system_id, component_id, header.sequence, msg),
        }
    }
}

/// One bad datagram, drawn from `rng`: random bytes, a truncated real frame, a real frame with
/// a byte flipped after its start marker (so its CRC or header breaks) and up to two more
/// overwritten, one of the CRC-valid `absurd` frames (skipped when `absurd` is empty), or a few
/// truncated real frames glued together. `real` must hold at least one frame of 2 bytes or more.
pub fn bad_datagram<R: Rng>(rng: &mut R, real: &[Vec<u8>], absurd: &[Vec<u8>]) -> Vec<u8> {
    assert!(
        real.iter().all(|f| f.len() >= 2) && !real.is_empty(),
        "bad_datagram needs real frames of at least 2 bytes to garble"
    );
    let pick = |rng: &mut R| real[rng.random_range(0..real.len())].clone();
    let kinds = if absurd.is_empty() { 4 } else { 5 };
    match rng.random_range(0..kinds) {
        0 => {
            let n = rng.random_range(0..300);
            (0..n).map(|_| rng.random()).collect()
        }
        1 => {
            let mut f = pick(rng);
            let keep = rng.random_range(0..f.len());
            f.truncate(keep);
            f
        }
        2 => {
            let mut f = pick(rng);
            // Always flip a byte after the start marker so the CRC (or the header) breaks.
            let i = rng.random_range(1..f.len());
            f[i] ^= rng.random_range(1..=255u8);
            for _ in 0..rng.random_range(0..3) {
                let j = rng.random_range(0..f.len());
                f[j] = rng.random();
            }
            f
        }
        3 if !absurd.is_empty() => absurd[rng.random_range(0..absurd.len())].clone(),
        _ => {
            let mut out = Vec::new();
            for _ in 0..rng.random_range(2..5) {
                let mut f = pick(rng);
                let keep = rng.random_range(1..f.len());
                f.truncate(keep);
                out.extend_from_slice(&f);
            }
            out
        }
    }
}

/// A wall 0.5 m thick and 6 m high just outside [`square_world`]'s west edge, as TOML.
pub const WEST_WALL: &str = r#"
[[obstacles]]
type = "wall"
from = [-15.25, -15.25]
to = [-15.25, 15.25]
thickness_m = 0.5
height_m = 6.0
"#;

/// A 30 x 30 m world named `name` (flown at 2.5 m, spawning within 1 m of the origin) with
/// `obstacles` (TOML: `[[obstacles]]` tables, or `obstacles = []`).
pub fn square_world(name: &str, obstacles: &str) -> Arc<World> {
    let text = format!(
        r#"
name = "{name}"
altitude_m = 2.5
bounds = {{ north_min_m = -15.0, north_max_m = 15.0, east_min_m = -15.0, east_max_m = 15.0 }}
spawn = {{ north_min_m = -1.0, north_max_m = 1.0, east_min_m = -1.0, east_max_m = 1.0 }}
{obstacles}"#
    );
    world_from_toml(&format!("{name}.toml"), &text)
}

/// A world parsed from TOML `text` (named `file` in errors) and validated.
pub fn world_from_toml(file: &str, text: &str) -> Arc<World> {
    let p = Path::new(file);
    let w: World = parse_toml(text, p).unwrap_or_else(|e| panic!("test world: {e}"));
    w.validate(p).unwrap_or_else(|e| panic!("test world: {e}"));
    Arc::new(w)
}
