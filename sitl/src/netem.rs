//! A UDP link impairment proxy, like Linux `netem` but in-process and portable: it sits between
//! side A (e.g. the companion) and side B (e.g. the SITL) and drops, delays, jitters,
//! duplicates, reorders or cuts datagrams, per direction, from a seed.
//!
//! ```text
//!  A peer  ──▶  [listen socket]  ──(A→B model)──▶  [upstream socket]  ──▶  forward address (B)
//!  A peer  ◀──  (last A peer)    ◀──(B→A model)──  [upstream socket]  ◀──  replies from B
//! ```
//!
//! Two layers: [`LinkModel`] decides each datagram's fate (pure, seeded: the same seed and the
//! same sequence of datagrams give the same decisions), and [`LinkProxy`] does the I/O on tokio
//! (timing is real time, so when a delayed datagram leaves is only as exact as the scheduler).
//!
//! Bounded everywhere: each direction holds at most [`ProxyConfig::queue_cap`] delayed
//! datagrams; a datagram arriving to a full queue is dropped and counted.
//!
//! In a test (the companion sends to `proxy.local_addr`, the SITL listens on 14540):
//!
//! ```no_run
//! # async fn f() -> Result<(), qavoid_sitl::netem::NetemError> {
//! use qavoid_sitl::netem::{Impairment, LinkProxy, ProxyConfig};
//! let lossy = Impairment { loss: 0.2, delay_ms: 100.0, jitter_ms: 100.0, ..Default::default() };
//! let cfg = ProxyConfig::new(([127, 0, 0, 1], 0).into(), ([127, 0, 0, 1], 14540).into())
//!     .with_both(lossy);
//! let proxy = LinkProxy::bind(cfg).await?.spawn();
//! // ... fly through proxy.local_addr, then cut the link for 3 s:
//! proxy.handle.cut(true);
//! tokio::time::sleep(std::time::Duration::from_secs(3)).await;
//! proxy.handle.cut(false);
//! let stats = proxy.stop().await;
//! assert!(stats.a_to_b.dropped_cut <= stats.a_to_b.received);
//! # Ok(()) }
//! ```

use std::cmp::Reverse;
use std::collections::BinaryHeap;
use std::fmt;
use std::future::Future;
use std::net::SocketAddr;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Duration;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use tokio::net::UdpSocket;
use tokio::time::Instant;

/// Largest loss, duplication and reordering probability (1 = every datagram).
const PROB_MAX: f64 = 1.0;
/// Largest delay, jitter and reordering hold, ms: a "link" slower than this is a cut.
pub const DELAY_MAX_MS: f64 = 10_000.0;
/// Largest delayed-datagram queue per direction.
pub const QUEUE_CAP_MAX: usize = 1 << 16;
/// UDP datagrams are at most this long.
const DATAGRAM_MAX: usize = 65_536;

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

/// One copy of a datagram to send, `delay` after it arrived.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Delivery {
    pub delay: Duration,
    /// Held back so later datagrams overtake it.
    pub reordered: bool,
}

/// What happens to one datagram.
#[derive(Debug, Clone, PartialEq)]
pub enum Fate {
    Lost,
    /// One copy, or two when duplicated.
    Send(Vec<Delivery>),
}

/// One direction's decisions: pure and seeded. Every datagram draws the same number of random
/// numbers whatever its fate, so changing one probability does not reshuffle the others'
/// decisions for the same seed.
#[derive(Debug, Clone)]
pub struct LinkModel {
    imp: Impairment,
    rng: ChaCha8Rng,
}

impl LinkModel {
    pub fn new(imp: Impairment, seed: u64) -> Self {
        Self {
            imp,
            rng: ChaCha8Rng::seed_from_u64(seed),
        }
    }

    /// The fate of the next datagram.
    pub fn decide(&mut self) -> Fate {
        let u_loss: f64 = self.rng.random();
        let u_dup: f64 = self.rng.random();
        let copies = [self.draw_copy(), self.draw_copy()];
        if u_loss < self.imp.loss {
            return Fate::Lost;
        }
        let n = if u_dup < self.imp.duplicate { 2 } else { 1 };
        Fate::Send(copies[..n].to_vec())
    }

    fn draw_copy(&mut self) -> Delivery {
        let u_jitter: f64 = self.rng.random();
        let z: f64 = StandardNormal.sample(&mut self.rng);
        let u_reorder: f64 = self.rng.random();
        let imp = &self.imp;
        let jitter_ms = match imp.jitter_dist {
            JitterDist::Uniform => (2.0 * u_jitter - 1.0) * imp.jitter_ms,
            JitterDist::Normal => z * imp.jitter_ms,
        };
        let reordered = u_reorder < imp.reorder;
        let hold_ms = if reordered { imp.reorder_hold_ms } else { 0.0 };
        let ms = (imp.delay_ms + jitter_ms).max(0.0) + hold_ms;
        Delivery {
            delay: Duration::from_secs_f64(ms / 1000.0),
            reordered,
        }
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

/// The proxy's configuration (validated by [`LinkProxy::bind`]).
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

#[derive(Debug, Default)]
struct DirCounters {
    received: AtomicU64,
    forwarded: AtomicU64,
    dropped_loss: AtomicU64,
    dropped_cut: AtomicU64,
    dropped_queue_full: AtomicU64,
    dropped_no_peer: AtomicU64,
    duplicated: AtomicU64,
    reordered: AtomicU64,
    send_errors: AtomicU64,
}

impl DirCounters {
    fn snapshot(&self) -> DirStats {
        let g = |a: &AtomicU64| a.load(Ordering::Relaxed);
        DirStats {
            received: g(&self.received),
            forwarded: g(&self.forwarded),
            dropped_loss: g(&self.dropped_loss),
            dropped_cut: g(&self.dropped_cut),
            dropped_queue_full: g(&self.dropped_queue_full),
            dropped_no_peer: g(&self.dropped_no_peer),
            duplicated: g(&self.duplicated),
            reordered: g(&self.reordered),
            send_errors: g(&self.send_errors),
        }
    }
}

fn inc(a: &AtomicU64) {
    a.fetch_add(1, Ordering::Relaxed);
}

#[derive(Debug, Default)]
struct Shared {
    cut_a_to_b: AtomicBool,
    cut_b_to_a: AtomicBool,
    a_to_b: DirCounters,
    b_to_a: DirCounters,
    stray: AtomicU64,
}

impl Shared {
    fn dir(&self, d: Direction) -> (&AtomicBool, &DirCounters) {
        match d {
            Direction::AToB => (&self.cut_a_to_b, &self.a_to_b),
            Direction::BToA => (&self.cut_b_to_a, &self.b_to_a),
        }
    }
}

/// Controls a running proxy from outside: cut and restore the link, read the counters.
#[derive(Debug, Clone)]
pub struct ProxyHandle {
    shared: Arc<Shared>,
}

impl ProxyHandle {
    /// Cuts (`true`: every datagram both ways is dropped, including those already delayed) or
    /// restores the link.
    pub fn cut(&self, cut: bool) {
        self.cut_direction(Direction::AToB, cut);
        self.cut_direction(Direction::BToA, cut);
    }

    /// Cuts or restores one direction only (an asymmetric link).
    pub fn cut_direction(&self, d: Direction, cut: bool) {
        self.shared.dir(d).0.store(cut, Ordering::Relaxed);
    }

    pub fn is_cut(&self, d: Direction) -> bool {
        self.shared.dir(d).0.load(Ordering::Relaxed)
    }

    pub fn stats(&self) -> ProxyStats {
        ProxyStats {
            a_to_b: self.shared.a_to_b.snapshot(),
            b_to_a: self.shared.b_to_a.snapshot(),
            stray: self.shared.stray.load(Ordering::Relaxed),
        }
    }
}

/// A datagram waiting for its time. Ordered by due time, then arrival order (stable).
#[derive(Debug, PartialEq, Eq, PartialOrd, Ord)]
struct Pending {
    due: Instant,
    order: u64,
    bytes: Vec<u8>,
}

/// One direction's delay line.
struct DelayLine {
    dir: Direction,
    model: LinkModel,
    in_order: bool,
    queue: BinaryHeap<Reverse<Pending>>,
    cap: usize,
    /// Non-reordered copies leave in arrival order (a link's queue does not reorder by jitter
    /// alone): each is due no earlier than the previous one.
    last_in_order_due: Option<Instant>,
    next_order: u64,
}

impl DelayLine {
    fn new(dir: Direction, imp: Impairment, seed: u64, cap: usize) -> Self {
        Self {
            dir,
            model: LinkModel::new(imp, seed),
            in_order: imp.in_order,
            queue: BinaryHeap::new(),
            cap,
            last_in_order_due: None,
            next_order: 0,
        }
    }

    fn admit(&mut self, bytes: &[u8], now: Instant, shared: &Shared) {
        let (cut, c) = shared.dir(self.dir);
        inc(&c.received);
        if cut.load(Ordering::Relaxed) {
            inc(&c.dropped_cut);
            return;
        }
        let copies = match self.model.decide() {
            Fate::Lost => {
                inc(&c.dropped_loss);
                return;
            }
            Fate::Send(copies) => copies,
        };
        for (i, copy) in copies.iter().enumerate() {
            if self.queue.len() >= self.cap {
                inc(&c.dropped_queue_full);
                continue;
            }
            if i > 0 {
                inc(&c.duplicated);
            }
            let mut due = now + copy.delay;
            if copy.reordered {
                inc(&c.reordered);
            } else if self.in_order {
                if let Some(last) = self.last_in_order_due {
                    due = due.max(last);
                }
                self.last_in_order_due = Some(due);
            }
            self.queue.push(Reverse(Pending {
                due,
                order: self.next_order,
                bytes: bytes.to_vec(),
            }));
            self.next_order += 1;
        }
    }

    fn next_due(&self) -> Option<Instant> {
        self.queue.peek().map(|p| p.0.due)
    }

    /// Pops the datagrams due at `now`.
    fn pop_due(&mut self, now: Instant) -> Vec<Vec<u8>> {
        let mut out = Vec::new();
        while self.queue.peek().is_some_and(|p| p.0.due <= now) {
            if let Some(Reverse(p)) = self.queue.pop() {
                out.push(p.bytes);
            }
        }
        out
    }
}

/// A bound proxy, ready to [`run`](LinkProxy::run).
pub struct LinkProxy {
    cfg: ProxyConfig,
    listen: UdpSocket,
    upstream: UdpSocket,
    shared: Arc<Shared>,
}

impl LinkProxy {
    /// Validates `cfg` and binds the listen socket and an upstream socket on an ephemeral port
    /// (loopback when the forward address is loopback).
    pub async fn bind(cfg: ProxyConfig) -> Result<LinkProxy, NetemError> {
        cfg.validate()?;
        let listen = UdpSocket::bind(cfg.listen)
            .await
            .map_err(|source| NetemError::Bind {
                addr: cfg.listen,
                source,
            })?;
        let up_addr: SocketAddr = match cfg.forward {
            SocketAddr::V4(a) if a.ip().is_loopback() => ([127, 0, 0, 1], 0).into(),
            SocketAddr::V4(_) => ([0, 0, 0, 0], 0).into(),
            SocketAddr::V6(a) if a.ip().is_loopback() => (std::net::Ipv6Addr::LOCALHOST, 0).into(),
            SocketAddr::V6(_) => (std::net::Ipv6Addr::UNSPECIFIED, 0).into(),
        };
        let upstream = UdpSocket::bind(up_addr)
            .await
            .map_err(|source| NetemError::Bind {
                addr: up_addr,
                source,
            })?;
        Ok(Self {
            cfg,
            listen,
            upstream,
            shared: Arc::new(Shared::default()),
        })
    }

    /// Where side A sends to.
    pub fn local_addr(&self) -> SocketAddr {
        self.listen.local_addr().unwrap_or(self.cfg.listen)
    }

    /// The address side B sees datagrams come from.
    pub fn upstream_addr(&self) -> Option<SocketAddr> {
        self.upstream.local_addr().ok()
    }

    pub fn handle(&self) -> ProxyHandle {
        ProxyHandle {
            shared: self.shared.clone(),
        }
    }

    /// Runs the proxy on the current tokio runtime until [`RunningProxy::stop`] (or until the
    /// returned value is dropped): the form tests use.
    pub fn spawn(self) -> RunningProxy {
        let local_addr = self.local_addr();
        let handle = self.handle();
        let (stop, stopped) = tokio::sync::oneshot::channel::<()>();
        let task = tokio::spawn(self.run(async {
            // Either a stop request or the sender dropped: both end the relay.
            let _ = stopped.await;
        }));
        RunningProxy {
            local_addr,
            handle,
            stop,
            task,
        }
    }

    /// Relays until `shutdown` completes, then returns the counters. Datagrams still delayed
    /// at shutdown are discarded.
    pub async fn run(self, shutdown: impl Future<Output = ()>) -> ProxyStats {
        let Self {
            cfg,
            listen,
            upstream,
            shared,
        } = self;
        // Two independent streams from one seed (B→A's is the seed's neighbour).
        let mut ab = DelayLine::new(Direction::AToB, cfg.a_to_b, cfg.seed, cfg.queue_cap);
        let mut ba = DelayLine::new(
            Direction::BToA,
            cfg.b_to_a,
            cfg.seed ^ 0x9E37_79B9_7F4A_7C15,
            cfg.queue_cap,
        );
        let mut peer_a: Option<SocketAddr> = None;
        let mut buf_a = vec![0u8; DATAGRAM_MAX];
        let mut buf_b = vec![0u8; DATAGRAM_MAX];
        tokio::pin!(shutdown);
        loop {
            let next = match (ab.next_due(), ba.next_due()) {
                (Some(x), Some(y)) => Some(x.min(y)),
                (x, y) => x.or(y),
            };
            let timer = async {
                match next {
                    Some(t) => tokio::time::sleep_until(t).await,
                    None => std::future::pending().await,
                }
            };
            tokio::select! {
                _ = &mut shutdown => break,
                r = listen.recv_from(&mut buf_a) => {
                    // Errors (e.g. ICMP unreachable reported late) do not stop a relay.
                    if let Ok((n, from)) = r {
                        peer_a = Some(from);
                        ab.admit(&buf_a[..n], Instant::now(), &shared);
                    }
                }
                r = upstream.recv_from(&mut buf_b) => {
                    if let Ok((n, from)) = r {
                        if from == cfg.forward {
                            ba.admit(&buf_b[..n], Instant::now(), &shared);
                        } else {
                            inc(&shared.stray);
                        }
                    }
                }
                _ = timer => {}
            }
            let now = Instant::now();
            release(&mut ab, now, &shared, &upstream, Some(cfg.forward)).await;
            release(&mut ba, now, &shared, &listen, peer_a).await;
        }
        ProxyHandle { shared }.stats()
    }
}

/// A proxy running on a tokio task (from [`LinkProxy::spawn`]).
#[derive(Debug)]
pub struct RunningProxy {
    /// Where side A sends to.
    pub local_addr: SocketAddr,
    pub handle: ProxyHandle,
    stop: tokio::sync::oneshot::Sender<()>,
    task: tokio::task::JoinHandle<ProxyStats>,
}

impl RunningProxy {
    /// Stops the relay and returns its final counters (the last snapshot if the task failed).
    pub async fn stop(self) -> ProxyStats {
        let _ = self.stop.send(());
        let fallback = self.handle.stats();
        self.task.await.unwrap_or(fallback)
    }
}

/// Sends one direction's due datagrams to `to` (dropped, counted, when cut or no peer yet).
async fn release(
    line: &mut DelayLine,
    now: Instant,
    shared: &Shared,
    socket: &UdpSocket,
    to: Option<SocketAddr>,
) {
    let (cut, c) = shared.dir(line.dir);
    for bytes in line.pop_due(now) {
        if cut.load(Ordering::Relaxed) {
            inc(&c.dropped_cut);
            continue;
        }
        let Some(to) = to else {
            inc(&c.dropped_no_peer);
            continue;
        };
        match socket.send_to(&bytes, to).await {
            Ok(_) => inc(&c.forwarded),
            Err(_) => inc(&c.send_errors),
        }
    }
}

#[cfg(test)]
mod tests;
