//! The proxy's configuration and what it reports: each direction's impairment, the limits
//! every value is checked against, the errors, and the per-direction counters as read out.

use std::fmt;
use std::net::SocketAddr;

/// Largest loss, duplication and reordering probability (1 = every datagram).
const PROB_MAX: f64 = 1.0;
/// Largest delay, jitter and reordering hold, ms: a "link" slower than this is a cut.
pub const DELAY_MAX_MS: f64 = 10_000.0;
/// Largest delayed-datagram queue per direction.
pub const QUEUE_CAP_MAX: usize = 1 << 16;
/// UDP datagrams are at most this long.
pub(super) const DATAGRAM_MAX: usize = 65_536;

/// A proxy could not be set up or run.
#[derive(Debug, thiserror::Error)]
pub enum NetemError {
    #[error("netem: `{field}` = {value}: {allowed}")]
    Invalid {
        field: String,
        value: String,
        allowed: String,
    },
    #[error("netem: cannot bind {addr}: {source}")]
    Bind {
        addr: SocketAddr,
        #[source]
        source: std::io::Error,
    },
}

/// How the jitter is drawn around the base delay.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum JitterDist {
    /// Uniform in `delay ± jitter`.
    #[default]
    Uniform,
    /// Normal with mean `delay` and standard deviation `jitter`.
    Normal,
}

/// One direction's impairments. Delays below zero (from jitter) become zero.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Impairment {
    /// Probability a datagram is lost, 0..=1.
    pub loss: f64,
    /// Base one-way delay added, ms.
    pub delay_ms: f64,
    /// Jitter around the base delay, ms (half-width for uniform, sigma for normal).
    pub jitter_ms: f64,
    pub jitter_dist: JitterDist,
    /// Probability a datagram is sent twice (each copy with its own delay), 0..=1.
    pub duplicate: f64,
    /// Probability a datagram is held back by `reorder_hold_ms` more, so later ones overtake it.
    pub reorder: f64,
    /// Extra hold of a reordered datagram, ms.
    pub reorder_hold_ms: f64,
    /// `true` (default): jitter alone never reorders; a datagram leaves no earlier than the
    /// one that arrived before it, as on a radio link's queue. Under jitter much larger than
    /// the gap between datagrams, latencies then skew towards `delay + jitter`. `false`: each
    /// datagram's delay is independent and jitter reorders (like Linux netem).
    pub in_order: bool,
}

impl Default for Impairment {
    /// A clean link (reordering, when switched on, holds a datagram 30 ms).
    fn default() -> Self {
        Self {
            loss: 0.0,
            delay_ms: 0.0,
            jitter_ms: 0.0,
            jitter_dist: JitterDist::Uniform,
            duplicate: 0.0,
            reorder: 0.0,
            reorder_hold_ms: 30.0,
            in_order: true,
        }
    }
}

impl Impairment {
    /// Checks every field's range; `direction` names the field in the error ("a_to_b.loss").
    pub fn validate(&self, direction: &str) -> Result<(), NetemError> {
        let check = |name: &str, v: f64, max: f64, unit: &str| {
            if v.is_finite() && (0.0..=max).contains(&v) {
                Ok(())
            } else {
                Err(NetemError::Invalid {
                    field: format!("{direction}.{name}"),
                    value: v.to_string(),
                    allowed: format!("must be within 0..={max}{unit}"),
                })
            }
        };
        check("loss", self.loss, PROB_MAX, " (a probability)")?;
        check("duplicate", self.duplicate, PROB_MAX, " (a probability)")?;
        check("reorder", self.reorder, PROB_MAX, " (a probability)")?;
        check("delay_ms", self.delay_ms, DELAY_MAX_MS, " ms")?;
        check("jitter_ms", self.jitter_ms, DELAY_MAX_MS, " ms")?;
        check("reorder_hold_ms", self.reorder_hold_ms, DELAY_MAX_MS, " ms")?;
        Ok(())
    }
}

/// Which way a datagram goes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Direction {
    /// From side A (the listen socket's peers) to the forward address.
    AToB,
    /// From the forward address back to the last A peer.
    BToA,
}

/// The proxy's configuration (validated by `LinkProxy::bind`).
#[derive(Debug, Clone, PartialEq)]
pub struct ProxyConfig {
    /// Where side A sends to.
    pub listen: SocketAddr,
    /// Side B: where datagrams from A go, and the only address replies are taken from.
    pub forward: SocketAddr,
    pub a_to_b: Impairment,
    pub b_to_a: Impairment,
    /// Seed of both directions' decisions.
    pub seed: u64,
    /// Most delayed datagrams held per direction; more are dropped (counted).
    pub queue_cap: usize,
}

impl ProxyConfig {
    /// A clean proxy between `listen` and `forward` (add impairments to the fields).
    pub fn new(listen: SocketAddr, forward: SocketAddr) -> Self {
        Self {
            listen,
            forward,
            a_to_b: Impairment::default(),
            b_to_a: Impairment::default(),
            seed: 0,
            queue_cap: 1024,
        }
    }

    /// The same impairment both ways.
    pub fn with_both(mut self, imp: Impairment) -> Self {
        self.a_to_b = imp;
        self.b_to_a = imp;
        self
    }

    pub fn validate(&self) -> Result<(), NetemError> {
        self.a_to_b.validate("a_to_b")?;
        self.b_to_a.validate("b_to_a")?;
        if !(1..=QUEUE_CAP_MAX).contains(&self.queue_cap) {
            return Err(NetemError::Invalid {
                field: "queue_cap".into(),
                value: self.queue_cap.to_string(),
                allowed: format!("must be within 1..={QUEUE_CAP_MAX} datagrams"),
            });
        }
        Ok(())
    }
}

/// One direction's counters (a snapshot).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct DirStats {
    /// Datagrams received on this direction's input.
    pub received: u64,
    /// Datagrams sent out (duplicates count twice).
    pub forwarded: u64,
    /// Lost by the loss model.
    pub dropped_loss: u64,
    /// Dropped because the link was cut (on arrival or when due).
    pub dropped_cut: u64,
    /// Dropped because the delay queue was full.
    pub dropped_queue_full: u64,
    /// B→A only: replies dropped because no A peer had sent anything yet.
    pub dropped_no_peer: u64,
    /// Extra copies made.
    pub duplicated: u64,
    /// Copies held back to be overtaken.
    pub reordered: u64,
    /// Sends the OS refused.
    pub send_errors: u64,
}

/// Both directions' counters.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ProxyStats {
    pub a_to_b: DirStats,
    pub b_to_a: DirStats,
    /// Datagrams on the upstream socket from an address other than the forward address
    /// (ignored).
    pub stray: u64,
}

impl fmt::Display for DirStats {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "received {}, forwarded {}, lost {}, cut {}, queue full {}, duplicated {}, reordered {}",
            self.received,
            self.forwarded,
            self.dropped_loss,
            self.dropped_cut,
            self.dropped_queue_full,
            self.duplicated,
            self.reordered
        )?;
        if self.dropped_no_peer > 0 {
            write!(f, ", no peer {}", self.dropped_no_peer)?;
        }
        if self.send_errors > 0 {
            write!(f, ", send errors {}", self.send_errors)?;
        }
        Ok(())
    }
}

impl fmt::Display for ProxyStats {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(f, "A->B: {}", self.a_to_b)?;
        write!(f, "B->A: {}", self.b_to_a)?;
        if self.stray > 0 {
            write!(f, "\nstray datagrams ignored: {}", self.stray)?;
        }
        Ok(())
    }
}
