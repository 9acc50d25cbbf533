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

mod config;
mod model;
mod proxy;
pub use config::{
    DirStats, Direction, Impairment, JitterDist, NetemError, ProxyConfig, ProxyStats, DELAY_MAX_MS,
    QUEUE_CAP_MAX,
};
pub use model::{Delivery, Fate, LinkModel};
pub use proxy::{LinkProxy, ProxyHandle, RunningProxy};

#[cfg(test)]
mod tests;
