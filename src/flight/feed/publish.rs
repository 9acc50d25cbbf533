//! The flying loop's end of the monitor: a [`Publisher`], a non-blocking push into a bounded
//! queue that drops the oldest sample when full, thinned to [`PUBLISH_PERIOD_S`], with no tokio
//! and no I/O, so a slow or vanished browser can never slow the loop. The monitor thread
//! (`crate::monitor::hub`) drains the queue. The lock is held only for a push or a swap of the queue.

use std::collections::VecDeque;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};

use super::sample::{EventView, Sample};

/// The publisher hands on at most one sample per this period (20 Hz), seconds.
pub const PUBLISH_PERIOD_S: f64 = 0.05;
/// Samples waiting for the monitor thread; past this the oldest is dropped.
pub const QUEUE_CAPACITY: usize = 64;
/// Events and latencies a publisher holds between two samples (a burst past this keeps the
/// newest).
const PENDING_MAX: usize = 256;

/// What the monitor counts (all tabs together), for the page, the tests and the bench.
#[derive(Debug, Default)]
pub struct Counters {
    /// Samples the publisher handed on.
    pub published: AtomicU64,
    /// Samples dropped because the queue was full (the monitor thread fell behind).
    pub dropped_queue: AtomicU64,
    /// Frames encoded and broadcast.
    pub frames: AtomicU64,
    /// Frames clients skipped because they lagged (slow tab, stuck socket).
    pub skipped_lag: AtomicU64,
    /// Clients connected now, and ever.
    pub clients_now: AtomicU64,
    pub clients_total: AtomicU64,
}

impl Counters {
    pub fn get(c: &AtomicU64) -> u64 {
        c.load(Ordering::Relaxed)
    }
    pub fn add(c: &AtomicU64, n: u64) {
        c.fetch_add(n, Ordering::Relaxed);
    }
}

/// The samples waiting for the monitor thread.
#[derive(Debug, Default)]
pub struct Queue {
    pub samples: VecDeque<Sample>,
}

/// A poisoned lock only means another thread panicked while holding it; the queue is still
/// consistent (every operation on it is a push or a pop), so carry on with it.
pub fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|e| e.into_inner())
}

/// The flying loop's end: cheap to call every loop; never blocks on a browser.
#[derive(Debug)]
pub struct Publisher {
    queue: Arc<Mutex<Queue>>,
    counters: Arc<Counters>,
    last_s: f64,
    events: Vec<EventView>,
    latency_us: Vec<f64>,
}

impl Publisher {
    /// A publisher into `queue`, counting in `counters`.
    pub fn new(queue: Arc<Mutex<Queue>>, counters: Arc<Counters>) -> Self {
        Self {
            queue,
            counters,
            last_s: f64::NEG_INFINITY,
            events: Vec::new(),
            latency_us: Vec::new(),
        }
    }

    /// Is a sample due at `now_s` (or is there an event to tell)? Build the sample only then.
    pub fn due(&self, now_s: f64) -> bool {
        now_s - self.last_s >= PUBLISH_PERIOD_S || !self.events.is_empty()
    }

    /// Notes an event for the next sample.
    pub fn event(&mut self, e: EventView) {
        if self.events.len() >= PENDING_MAX {
            self.events.remove(0);
        }
        self.events.push(e);
    }

    /// Notes a sense-to-act time for the next sample, microseconds.
    pub fn latency(&mut self, us: f64) {
        if self.latency_us.len() >= PENDING_MAX {
            self.latency_us.remove(0);
        }
        self.latency_us.push(us);
    }

    /// Hands `s` on (with the events and latencies noted since the last one); drops the
    /// oldest queued sample if the monitor thread is behind. Never waits for a browser.
    pub fn publish(&mut self, mut s: Sample) {
        self.last_s = s.t_s;
        s.events.append(&mut self.events);
        s.sense_to_act_us.append(&mut self.latency_us);
        let mut q = lock(&self.queue);
        if q.samples.len() >= QUEUE_CAPACITY {
            q.samples.pop_front();
            Counters::add(&self.counters.dropped_queue, 1);
        }
        q.samples.push_back(s);
        drop(q);
        Counters::add(&self.counters.published, 1);
    }

    pub fn counters(&self) -> &Arc<Counters> {
        &self.counters
    }
}
