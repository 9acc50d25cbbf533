//! The hub between a flying loop and the browsers. The loop holds a [`Publisher`]
//! (`crate::flight::feed::publish`: a non-blocking, bounded, drop-oldest push). The monitor thread's
//! [`Hub::pump`] drains it: decodes, encodes JSON, keeps a
//! bounded thinned history (a new tab can scrub back over the whole flight) and broadcasts each
//! frame; a client that lags more than [`CLIENT_BACKLOG`] frames skips to the newest.

use std::collections::VecDeque;
use std::sync::{Arc, Mutex};

use super::frame::{Decoder, Scene};
use crate::flight::feed::publish::{lock, Counters, Publisher, Queue};
use crate::flight::feed::sample::EventView;
use crate::flight::summary::Thinned;

/// Frames a client may fall behind before it skips to the newest.
pub const CLIENT_BACKLOG: usize = 32;
/// Frames kept for the time slider, thinned over the whole flight.
pub const HISTORY_FRAMES: usize = 1200;
/// Events kept for a new tab (the newest).
pub const HISTORY_EVENTS: usize = 200;
/// What a new tab is sent before the live frames: the scene, the thinned history, the
/// newest events. Shared between the pump and the connections (the monitor thread only).
#[derive(Debug)]
pub struct Snapshot {
    /// `{"type":"scene",...}`.
    pub scene: Arc<str>,
    pub history: Thinned<Arc<str>>,
    pub events: VecDeque<EventView>,
}

impl Snapshot {
    /// `{"type":"history","frames":[...],"events":[...]}`.
    pub fn history_message(&self) -> String {
        let mut out = String::from(r#"{"type":"history","frames":["#);
        for (i, f) in self.history.iter().enumerate() {
            if i > 0 {
                out.push(',');
            }
            out.push_str(f);
        }
        out.push_str(r#"],"events":"#);
        out.push_str(&serde_json::to_string(&self.events).unwrap_or_else(|_| "[]".into()));
        out.push('}');
        out
    }
}

/// The scene as the message a tab is sent.
pub fn scene_message(scene: &Scene) -> Arc<str> {
    let json = serde_json::to_string(scene).unwrap_or_else(|_| "null".into());
    format!(r#"{{"type":"scene","scene":{json}}}"#).into()
}

/// `{"type":"frame","frame":{...}}` (`None`, logged: the frame would not encode).
fn frame_message(frame: &super::frame::Frame) -> Option<Arc<str>> {
    match serde_json::to_string(frame) {
        Ok(json) => Some(format!(r#"{{"type":"frame","frame":{json}}}"#).into()),
        Err(e) => {
            tracing::warn!("monitor: frame {} not encoded: {e}", frame.seq);
            None
        }
    }
}

/// The monitor thread's end.
pub struct Hub {
    queue: Arc<Mutex<Queue>>,
    pub counters: Arc<Counters>,
    decoder: Decoder,
    pub snapshot: Arc<Mutex<Snapshot>>,
    /// Frame JSON (`{"type":"frame","frame":{...}}`) to every connected tab.
    pub tx: tokio::sync::broadcast::Sender<Arc<str>>,
}

impl Hub {
    pub fn new(scene: &Scene, decoder: Decoder) -> Self {
        let (tx, _) = tokio::sync::broadcast::channel(CLIENT_BACKLOG);
        Self {
            queue: Arc::default(),
            counters: Arc::default(),
            decoder,
            snapshot: Arc::new(Mutex::new(Snapshot {
                scene: scene_message(scene),
                history: Thinned::new(HISTORY_FRAMES),
                events: VecDeque::new(),
            })),
            tx,
        }
    }

    /// A publisher for the flying loop (one per loop).
    pub fn publisher(&self) -> Publisher {
        Publisher::new(self.queue.clone(), self.counters.clone())
    }

    /// Samples waiting.
    pub fn queued(&self) -> usize {
        lock(&self.queue).samples.len()
    }

    /// Turns every waiting sample into a frame: history, events, broadcast. Returns how
    /// many. Sending never waits: tabs that lag skip frames (broadcast drops their oldest).
    pub fn pump(&mut self) -> usize {
        let samples = std::mem::take(&mut lock(&self.queue).samples);
        let n = samples.len();
        for s in samples {
            let mut frame = self.decoder.frame(s);
            let Some(msg) = frame_message(&frame) else {
                continue;
            };
            // The history's copy without the (cumulative) histogram: its size stays that of
            // a frame however long the flight.
            frame.latency = None;
            let Some(kept) = frame_message(&frame) else {
                continue;
            };
            {
                let mut snap = lock(&self.snapshot);
                snap.history.push(kept);
                for e in &frame.events {
                    if snap.events.len() >= HISTORY_EVENTS {
                        snap.events.pop_front();
                    }
                    snap.events.push_back(e.clone());
                }
            }
            // No receiver (no tab open) is fine: the frame is in the history.
            let _ = self.tx.send(msg);
            Counters::add(&self.counters.frames, 1);
        }
        n
    }

    /// Replaces the scene (tabs connecting from now on get the new one; open tabs get it now).
    pub fn set_scene(&mut self, scene: &Scene) {
        let msg = scene_message(scene);
        lock(&self.snapshot).scene = msg.clone();
        let _ = self.tx.send(msg);
    }
}

#[cfg(test)]
mod tests {
    use super::super::frame::Source;
    use super::*;
    use crate::flight::feed::publish::{PUBLISH_PERIOD_S, QUEUE_CAPACITY};
    use crate::flight::feed::sample::Sample;

    fn sample(t_s: f64) -> Sample {
        Sample {
            t_s,
            mode: "OFFBOARD".into(),
            ..Sample::default()
        }
    }

    fn hub() -> Hub {
        Hub::new(&Scene::new(Source::Fly, "test"), Decoder::new(None))
    }

    #[test]
    fn the_queue_is_bounded_and_drops_the_oldest() {
        // GIVEN a hub whose thread is not pumping
        let hub = hub();
        let mut p = hub.publisher();
        // WHEN 1000 samples are published
        for i in 0..1000 {
            p.publish(sample(i as f64));
        }
        // THEN only the newest QUEUE_CAPACITY wait, and the rest are counted as dropped
        assert_eq!(hub.queued(), QUEUE_CAPACITY);
        assert_eq!(Counters::get(&hub.counters.published), 1000);
        assert_eq!(
            Counters::get(&hub.counters.dropped_queue),
            (1000 - QUEUE_CAPACITY) as u64
        );
        let oldest = lock(&hub.queue).samples.front().map(|s| s.t_s);
        assert_eq!(oldest, Some((1000 - QUEUE_CAPACITY) as f64));
    }

    #[test]
    fn a_lagging_client_skips_to_the_newest_and_a_vanished_one_blocks_nothing() {
        // GIVEN two tabs: one that reads nothing, one that is dropped at once
        let mut hub = hub();
        let mut p = hub.publisher();
        let mut slow = hub.tx.subscribe();
        drop(hub.tx.subscribe());
        // WHEN 10 times the backlog of frames are published and pumped
        let n = CLIENT_BACKLOG * 10;
        for i in 0..n {
            p.publish(sample(i as f64));
            assert_eq!(hub.pump(), 1);
        }
        // THEN the slow tab is told it lagged, then gets the newest CLIENT_BACKLOG frames
        match slow.try_recv() {
            Err(tokio::sync::broadcast::error::TryRecvError::Lagged(k)) => {
                assert_eq!(k as usize, n - CLIENT_BACKLOG)
            }
            other => panic!("expected a lag, got {other:?}"),
        }
        let mut got = Vec::new();
        while let Ok(m) = slow.try_recv() {
            got.push(m);
        }
        assert_eq!(got.len(), CLIENT_BACKLOG);
        let last: serde_json::Value = serde_json::from_str(got.last().unwrap()).unwrap();
        assert_eq!(last["frame"]["seq"], n as u64);
        assert!(
            last["frame"]["latency"].is_object(),
            "live frames carry the histogram"
        );
        assert_eq!(Counters::get(&hub.counters.frames), n as u64);
    }

    #[test]
    fn the_history_is_bounded_and_keeps_events_and_the_newest_frame() {
        // GIVEN a long flight with an event every 100 samples
        let mut hub = hub();
        let mut p = hub.publisher();
        let n = HISTORY_FRAMES * 5;
        for i in 0..n {
            if i % 100 == 0 {
                p.event(EventView {
                    t_s: i as f64,
                    kind: "shield",
                    text: format!("stop {i}"),
                });
            }
            p.publish(sample(i as f64));
            hub.pump();
        }
        // THEN the history holds at most its capacity, spread from the first frame to the last
        let snap = lock(&hub.snapshot);
        assert!(snap.history.len() <= HISTORY_FRAMES + 1);
        let msg: serde_json::Value = serde_json::from_str(&snap.history_message()).unwrap();
        let frames = msg["frames"].as_array().unwrap();
        assert_eq!(frames.first().unwrap()["frame"]["seq"], 1);
        assert_eq!(frames.last().unwrap()["frame"]["seq"], n as u64);
        // AND its frames carry no histogram (cumulative: it would grow with the flight)
        assert!(frames.iter().all(|f| f["frame"].get("latency").is_none()));
        // AND the events are all there (fewer than HISTORY_EVENTS), each once
        assert_eq!(msg["events"].as_array().unwrap().len(), n / 100);
        assert_eq!(msg["events"][0]["kind"], "shield");
    }

    #[test]
    fn the_publisher_thins_to_its_period_but_never_holds_back_an_event() {
        let hub = hub();
        let mut p = hub.publisher();
        assert!(p.due(0.0));
        p.publish(sample(0.0));
        assert!(!p.due(0.01));
        assert!(p.due(PUBLISH_PERIOD_S));
        p.event(EventView {
            t_s: 0.02,
            kind: "shield",
            text: "stop".into(),
        });
        assert!(p.due(0.02));
        p.latency(42.0);
        p.publish(sample(0.02));
        let q = lock(&hub.queue);
        let s = q.samples.back().unwrap();
        assert_eq!(s.events.len(), 1);
        assert_eq!(s.sense_to_act_us, vec![42.0]);
    }
}
