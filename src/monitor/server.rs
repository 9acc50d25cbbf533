//! The monitor's web server, on a thread of its own (its own current-thread runtime): the
//! flying loop's thread never encodes JSON or writes to a socket for a browser.
//!
//! Routes, all GET, none that commands anything (read-only by design: no handler reaches the
//! vehicle, and what a client sends on its WebSocket is read only to notice it closing):
//! - `/`, `/monitor.js`, `/monitor.css`: the page, embedded in the binary (works offline);
//! - `/ws`: WebSocket: the scene, the thinned history, then every frame. The page uses it
//!   (browsers cap HTTP/1 connections at 6 per host, so 10 tabs on server-sent events would
//!   stall; WebSockets are not counted against that cap);
//! - `/events`: the same messages as server-sent events, for `curl -N` and scripts;
//! - `/scene.json`, `/history.json`: snapshots.
//!
//! Built on axum (tokio's HTTP/WebSocket stack). It binds loopback by default and warns when
//! bound elsewhere; the WebSocket refuses pages from another origin (a web site open in the
//! same browser cannot read the flight).

use std::net::{SocketAddr, ToSocketAddrs};
use std::sync::Arc;
use std::time::Duration;

use axum::extract::ws::{Message, WebSocket, WebSocketUpgrade};
use axum::extract::State;
use axum::http::{header, HeaderMap, StatusCode};
use axum::response::sse::{Event as SseEvent, KeepAlive, Sse};
use axum::response::{IntoResponse, Response};
use axum::routing::get;
use axum::Router;
use tokio::sync::broadcast::error::RecvError;

use super::frame::{Decoder, Scene};
use super::hub::{Hub, Snapshot};
use crate::flight::feed::publish::{Counters, Publisher, PUBLISH_PERIOD_S};

/// `--monitor` without a value.
pub const DEFAULT_ADDR: &str = "127.0.0.1:8080";
/// A client whose socket takes longer than this to take one frame has gone: drop it.
const SEND_TIMEOUT_S: f64 = 5.0;
/// After the flight ends, the last frames still go out for this long, seconds.
const LINGER_S: f64 = 0.3;

const INDEX_HTML: &str = include_str!("../../assets/monitor/index.html");
const MONITOR_JS: &str = include_str!("../../assets/monitor/monitor.js");
const MONITOR_CSS: &str = include_str!("../../assets/monitor/monitor.css");

#[derive(Debug, thiserror::Error)]
pub enum MonitorError {
    #[error(
        "--monitor {text}: {reason} (expected HOST:PORT, e.g. 127.0.0.1:8080, or a port alone)"
    )]
    Addr { text: String, reason: String },
    #[error(
        "--monitor {addr}: cannot listen there: {source} (is another program using the port? \
         pick another with --monitor HOST:PORT, or port 0 for a free one)"
    )]
    Bind {
        addr: SocketAddr,
        source: std::io::Error,
    },
    #[error("cannot start the monitor thread: {0}")]
    Thread(std::io::Error),
}

/// Parses `--monitor`'s value: `HOST:PORT` (an IP or `localhost`), or a port alone
/// (loopback).
pub fn parse_addr(text: &str) -> Result<SocketAddr, MonitorError> {
    let bad = |reason: &str| MonitorError::Addr {
        text: text.to_string(),
        reason: reason.to_string(),
    };
    let t = text.trim();
    if let Ok(port) = t.trim_start_matches(':').parse::<u16>() {
        return Ok(SocketAddr::from(([127, 0, 0, 1], port)));
    }
    if let Ok(a) = t.parse::<SocketAddr>() {
        return Ok(a);
    }
    match t.rsplit_once(':') {
        Some(("localhost", port)) => port
            .parse::<u16>()
            .map(|p| SocketAddr::from(([127, 0, 0, 1], p)))
            .map_err(|_| bad("the port is not a number in 0..65535")),
        Some((host, port)) if !host.is_empty() => {
            if port.parse::<u16>().is_err() {
                return Err(bad("the port is not a number in 0..65535"));
            }
            // A host name: resolve it once (no network beyond the resolver's own).
            t.to_socket_addrs()
                .ok()
                .and_then(|mut a| a.next())
                .ok_or_else(|| bad("the host is not an IP address or a name this machine knows"))
        }
        _ => Err(bad("no port")),
    }
}

#[derive(Clone)]
struct AppState {
    snapshot: Arc<std::sync::Mutex<Snapshot>>,
    tx: tokio::sync::broadcast::Sender<Arc<str>>,
    counters: Arc<Counters>,
}

impl AppState {
    fn snapshot(&self) -> std::sync::MutexGuard<'_, Snapshot> {
        self.snapshot.lock().unwrap_or_else(|e| e.into_inner())
    }
}

/// A running monitor. Dropping it (or [`Monitor::stop`]) sends the last frames and closes it.
pub struct Monitor {
    addr: SocketAddr,
    counters: Arc<Counters>,
    stop: Option<tokio::sync::oneshot::Sender<()>>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Monitor {
    /// Binds `addr` (refusing at once if it cannot) and serves on a thread of its own. The
    /// scene's actions and perception are the decoder's (its table's). The returned publisher
    /// is the flying loop's end.
    pub fn start(
        addr: SocketAddr,
        scene: &Scene,
        decoder: Decoder,
    ) -> Result<(Monitor, Publisher), MonitorError> {
        let listener = std::net::TcpListener::bind(addr)
            .and_then(|l| l.set_nonblocking(true).map(|()| l))
            .map_err(|source| MonitorError::Bind { addr, source })?;
        let addr = listener
            .local_addr()
            .map_err(|source| MonitorError::Bind { addr, source })?;
        if !addr.ip().is_loopback() {
            tracing::warn!(
                "the monitor listens on {addr}, not on loopback: anyone who can reach this \
                 address can watch the flight (it cannot command it)"
            );
        }
        // The page reads the state and the Q-row the way the decoder's table does.
        let scene = Scene {
            actions: decoder.actions(),
            perception: decoder.perception().cloned(),
            ..scene.clone()
        };
        let mut hub = Hub::new(&scene, decoder);
        let publisher = hub.publisher();
        let counters = hub.counters.clone();
        let state = AppState {
            snapshot: hub.snapshot.clone(),
            tx: hub.tx.clone(),
            counters: counters.clone(),
        };
        let (stop_tx, stop_rx) = tokio::sync::oneshot::channel::<()>();
        let thread = std::thread::Builder::new()
            .name("monitor".into())
            .spawn(move || {
                let rt = match tokio::runtime::Builder::new_current_thread()
                    .enable_all()
                    .build()
                {
                    Ok(rt) => rt,
                    Err(e) => {
                        tracing::error!("the monitor cannot start its runtime: {e}");
                        return;
                    }
                };
                rt.block_on(async move {
                    let listener = match tokio::net::TcpListener::from_std(listener) {
                        Ok(l) => l,
                        Err(e) => {
                            tracing::error!("the monitor cannot listen on {addr}: {e}");
                            return;
                        }
                    };
                    let serve = axum::serve(listener, router(state));
                    let pump = async move {
                        let mut tick =
                            tokio::time::interval(Duration::from_secs_f64(PUBLISH_PERIOD_S));
                        tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
                        tokio::pin!(stop_rx);
                        loop {
                            tokio::select! {
                                _ = tick.tick() => { hub.pump(); }
                                _ = &mut stop_rx => break,
                            }
                        }
                        hub.pump();
                        tokio::time::sleep(Duration::from_secs_f64(LINGER_S)).await;
                    };
                    tokio::select! {
                        r = serve => if let Err(e) = r {
                            tracing::error!("the monitor on {addr} stopped: {e}");
                        },
                        () = pump => {}
                    }
                });
            })
            .map_err(MonitorError::Thread)?;
        tracing::info!("monitor: http://{addr}/ (read-only)");
        Ok((
            Monitor {
                addr,
                counters,
                stop: Some(stop_tx),
                thread: Some(thread),
            },
            publisher,
        ))
    }

    /// Where it listens (the real port when started on port 0).
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    pub fn counters(&self) -> &Arc<Counters> {
        &self.counters
    }

    /// Sends what is queued, then closes every connection.
    pub fn stop(mut self) {
        self.shutdown();
    }

    fn shutdown(&mut self) {
        if let Some(s) = self.stop.take() {
            let _ = s.send(());
        }
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

impl Drop for Monitor {
    fn drop(&mut self) {
        self.shutdown();
    }
}

fn router(state: AppState) -> Router {
    Router::new()
        .route(
            "/",
            get(|| async { page(INDEX_HTML, "text/html; charset=utf-8") }),
        )
        .route(
            "/monitor.js",
            get(|| async { page(MONITOR_JS, "text/javascript; charset=utf-8") }),
        )
        .route(
            "/monitor.css",
            get(|| async { page(MONITOR_CSS, "text/css; charset=utf-8") }),
        )
        .route("/ws", get(ws))
        .route("/events", get(sse))
        .route("/scene.json", get(scene_json))
        .route("/history.json", get(history_json))
        .with_state(state)
}

fn page(body: &'static str, content_type: &'static str) -> Response {
    (
        [
            (header::CONTENT_TYPE, content_type),
            (header::CACHE_CONTROL, "no-store"),
        ],
        body,
    )
        .into_response()
}

fn json(body: String) -> Response {
    ([(header::CONTENT_TYPE, "application/json")], body).into_response()
}

async fn scene_json(State(s): State<AppState>) -> Response {
    let msg = s.snapshot().scene.clone();
    json(msg.to_string())
}

async fn history_json(State(s): State<AppState>) -> Response {
    let msg = s.snapshot().history_message();
    json(msg)
}

/// The messages a new client starts with (after subscribing, so nothing falls in between;
/// the page drops a frame it already has by its `seq`).
fn opening(s: &AppState) -> [String; 2] {
    let snap = s.snapshot();
    [snap.scene.to_string(), snap.history_message()]
}

/// Is the page that opens the WebSocket served by us? A browser always sends `Origin`; a
/// page from another site would name its own. Tools (no `Origin`) are let in.
fn same_origin(headers: &HeaderMap) -> bool {
    let Some(origin) = headers.get(header::ORIGIN).and_then(|o| o.to_str().ok()) else {
        return true;
    };
    let host = headers
        .get(header::HOST)
        .and_then(|h| h.to_str().ok())
        .unwrap_or("");
    origin
        .strip_prefix("http://")
        .is_some_and(|o| !host.is_empty() && o == host)
}

async fn ws(State(s): State<AppState>, headers: HeaderMap, up: WebSocketUpgrade) -> Response {
    if !same_origin(&headers) {
        return (
            StatusCode::FORBIDDEN,
            "the monitor's stream is only for its own page",
        )
            .into_response();
    }
    up.on_upgrade(move |socket| client(s, socket))
}

struct ClientGuard(Arc<Counters>);
impl ClientGuard {
    fn new(c: &Arc<Counters>) -> Self {
        c.clients_now
            .fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        c.clients_total
            .fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        Self(c.clone())
    }
}
impl Drop for ClientGuard {
    fn drop(&mut self) {
        self.0
            .clients_now
            .fetch_sub(1, std::sync::atomic::Ordering::Relaxed);
    }
}

async fn client(s: AppState, mut socket: WebSocket) {
    let _guard = ClientGuard::new(&s.counters);
    let mut rx = s.tx.subscribe();
    let timeout = Duration::from_secs_f64(SEND_TIMEOUT_S);
    for m in opening(&s) {
        if !matches!(
            tokio::time::timeout(timeout, socket.send(Message::Text(m.into()))).await,
            Ok(Ok(()))
        ) {
            return;
        }
    }
    loop {
        tokio::select! {
            m = rx.recv() => match m {
                Ok(m) => {
                    let sent = tokio::time::timeout(timeout, socket.send(Message::Text(m.to_string().into()))).await;
                    if !matches!(sent, Ok(Ok(()))) {
                        return; // gone, or too slow to take one frame: drop it
                    }
                }
                Err(RecvError::Lagged(n)) => {
                    s.counters.skipped_lag.fetch_add(n, std::sync::atomic::Ordering::Relaxed);
                }
                Err(RecvError::Closed) => return,
            },
            // Read-only: what a client says is never acted on; this only notices it closing.
            r = socket.recv() => match r {
                Some(Ok(Message::Close(_))) | None | Some(Err(_)) => return,
                Some(Ok(_)) => {}
            },
        }
    }
}

async fn sse(
    State(s): State<AppState>,
) -> Sse<impl futures_util::Stream<Item = Result<SseEvent, std::convert::Infallible>>> {
    let _guard = ClientGuard::new(&s.counters);
    let rx = s.tx.subscribe();
    let [scene, history] = opening(&s);
    let start = futures_util::stream::iter([
        Ok(SseEvent::default().event("scene").data(scene)),
        Ok(SseEvent::default().event("history").data(history)),
    ]);
    let live = futures_util::stream::unfold((rx, s, _guard), |(mut rx, s, g)| async move {
        loop {
            match rx.recv().await {
                Ok(m) => {
                    let kind = if m.starts_with(r#"{"type":"scene""#) {
                        "scene"
                    } else {
                        "frame"
                    };
                    let ev = SseEvent::default().event(kind).data(&*m);
                    return Some((Ok(ev), (rx, s, g)));
                }
                Err(RecvError::Lagged(n)) => {
                    s.counters
                        .skipped_lag
                        .fetch_add(n, std::sync::atomic::Ordering::Relaxed);
                }
                Err(RecvError::Closed) => return None,
            }
        }
    });
    Sse::new(futures_util::StreamExt::chain(start, live)).keep_alive(KeepAlive::default())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn monitor_addresses_parse_with_loopback_for_a_bare_port() {
        assert_eq!(parse_addr(DEFAULT_ADDR).unwrap().port(), 8080);
        assert_eq!(
            parse_addr("9000").unwrap(),
            SocketAddr::from(([127, 0, 0, 1], 9000))
        );
        assert_eq!(
            parse_addr(":0").unwrap(),
            SocketAddr::from(([127, 0, 0, 1], 0))
        );
        assert_eq!(
            parse_addr("localhost:81").unwrap(),
            SocketAddr::from(([127, 0, 0, 1], 81))
        );
        assert!(parse_addr("0.0.0.0:8080").unwrap().ip().is_unspecified());
        for bad in ["", "host", "127.0.0.1:99999", "127.0.0.1:x"] {
            let e = parse_addr(bad).unwrap_err().to_string();
            assert!(e.starts_with(&format!("--monitor {bad}:")), "{e}");
        }
    }

    #[test]
    fn the_websocket_takes_only_our_own_page() {
        let mut h = HeaderMap::new();
        h.insert(header::HOST, "127.0.0.1:8080".parse().unwrap());
        assert!(same_origin(&h), "a tool without Origin");
        h.insert(header::ORIGIN, "http://127.0.0.1:8080".parse().unwrap());
        assert!(same_origin(&h));
        h.insert(header::ORIGIN, "http://evil.example".parse().unwrap());
        assert!(!same_origin(&h));
    }

    #[test]
    fn a_taken_port_is_refused_with_the_address() {
        let taken = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
        let addr = taken.local_addr().unwrap();
        let scene = Scene::new(super::super::frame::Source::Fly, "t");
        let e = Monitor::start(addr, &scene, Decoder::new(None))
            .err()
            .expect("the port is taken");
        let text = e.to_string();
        assert!(
            text.contains(&addr.to_string()) && text.contains("another"),
            "{text}"
        );
    }
}
