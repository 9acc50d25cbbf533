//! The proxy's I/O on tokio: the shared cut switches and counters, the per-direction delay
//! lines, the sockets and the task that moves datagrams between them.

use std::cmp::Reverse;
use std::collections::BinaryHeap;
use std::future::Future;
use std::net::SocketAddr;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;

use tokio::net::UdpSocket;
use tokio::time::Instant;

use super::config::{
    DirStats, Direction, Impairment, NetemError, ProxyConfig, ProxyStats, DATAGRAM_MAX,
};
use super::model::{Fate, LinkModel};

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
pub(super) struct Shared {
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
pub(super) struct DelayLine {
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
    pub(super) fn new(dir: Direction, imp: Impairment, seed: u64, cap: usize) -> Self {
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

    pub(super) fn admit(&mut self, bytes: &[u8], now: Instant, shared: &Shared) {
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
    pub(super) fn pop_due(&mut self, now: Instant) -> Vec<Vec<u8>> {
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
