//! The tokio side of the link: connect by address string, a receive task that feeds
//! [`Telemetry`], a 1 Hz HEARTBEAT task (MAV_TYPE_ONBOARD_CONTROLLER, compid 191), and a tlog
//! tap recording every packet in and out byte for byte.
//!
//! Packets are read raw (so the tlog holds exactly what came in) and parsed here; outgoing
//! ones are serialised here (so the tlog holds exactly what went out) and sent raw.
//!
//! With a signing key ([`Link::open_signed`]) every frame sent is signed (link id
//! [`COMPANION_LINK_ID`]) and every frame received must pass our [`Verifier`] before
//! [`Telemetry`] sees it: unsigned, badly signed, replayed and stale telemetry is ignored and
//! counted ([`Link::signing_counts`]). rust-mavlink's own signing is left off so the tlog still
//! records what was rejected and the rules stay the ones `qavoid_sitl::contract::signing` tests.

use std::path::Path;
use std::sync::atomic::{AtomicU8, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::Duration;

use mavlink::dialects::ardupilotmega::MavMessage;
use mavlink::{
    AsyncConnection, AsyncMavConnection, MAVLinkMessageRaw, MAVLinkV2MessageRaw, MavHeader, Message,
};
use tokio::sync::Notify;
// Tokio's clock, not std's: the mission's timeouts (stale lidar, lost link) then run on a
// clock a test can pause and advance (`#[tokio::test(start_paused = true)]`).
use tokio::task::JoinHandle;
use tokio::time::Instant;

use super::address::Address;
use super::clock::VehicleClock;
use super::codec::{Target, AUTOPILOT_COMPONENT_ID, COMPANION_COMPONENT_ID};
use super::telemetry::{AutopilotId, Telemetry};
use crate::flight::link::codec;
use qavoid_sitl::contract::signing::{unix_now_us, Signer, SigningKey, Verifier, VerifyCounts};
use qavoid_sitl::contract::tlog::TlogWriter;

/// Our HEARTBEAT period, seconds (MAVLink: 1 Hz).
pub const HEARTBEAT_PERIOD_S: f64 = 1.0;
/// Wait this long for the autopilot's first HEARTBEAT before giving up, seconds.
pub const HEARTBEAT_WAIT_TIMEOUT_S: f64 = 30.0;
/// Wait this long for each requested stream to show up, seconds.
pub const STREAM_CHECK_TIMEOUT_S: f64 = 5.0;
/// The link id in our signatures (one link per companion process).
pub const COMPANION_LINK_ID: u8 = 0;
/// A rejected frame is logged the first time and then every this many times.
const REJECT_LOG_EVERY: u64 = 100;

/// What went wrong on the link.
#[derive(Debug, thiserror::Error)]
pub enum LinkError {
    #[error("cannot open MAVLink connection {address}: {source} (is the address right, the port free, the device present?)")]
    Connect {
        address: String,
        #[source]
        source: std::io::Error,
    },
    #[error("no autopilot HEARTBEAT on {address} within {timeout_s} s: is the autopilot (or SITL) running and sending to this address? (PX4 SITL sends to udpin:0.0.0.0:14540; ArduPilot SITL listens on tcpout:127.0.0.1:5760)")]
    NoHeartbeat { address: String, timeout_s: f64 },
    #[error("cannot send on {address}: {message}")]
    Send { address: String, message: String },
    #[error("cannot create tlog {path}: {source}")]
    Tlog {
        path: String,
        #[source]
        source: qavoid_sitl::contract::tlog::TlogError,
    },
    #[error("the vehicle's limits: {message}")]
    Limits { message: String },
    #[error("cannot create the decision log {path}: {source}")]
    DecisionLog {
        path: String,
        #[source]
        source: std::io::Error,
    },
}

/// Shared state between the tasks and the pilot.
pub struct Shared {
    pub telemetry: Mutex<Telemetry>,
    /// Woken when an accepted lidar message arrives (a decision point may be due).
    pub lidar_notify: Notify,
    /// Woken on every message.
    pub any_notify: Notify,
    /// Woken when the vehicle's clock moves forward (`link::clock`): the pilot steps the
    /// mission then, so its timers keep the vehicle's time at any SITL speed-up.
    pub clock_notify: Notify,
    tlog: Mutex<Option<TlogWriter>>,
    /// Checks received frames (with a key).
    verifier: Mutex<Option<Verifier>>,
    t0: Instant,
}

impl Shared {
    /// Seconds since the link opened: the WALL clock (the telemetry turns it into the
    /// vehicle's, `Telemetry::vehicle_now_s`).
    pub fn now_s(&self) -> f64 {
        self.t0.elapsed().as_secs_f64()
    }

    /// The telemetry, locked (short critical sections only).
    pub fn telemetry(&self) -> MutexGuard<'_, Telemetry> {
        // A poisoned lock means a task panicked while updating telemetry: the data is still
        // plain values, so keep flying on it rather than crash the companion.
        self.telemetry.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// As [`Link::signing_counts`].
    pub fn signing_counts(&self) -> Option<VerifyCounts> {
        let g = self.verifier.lock().unwrap_or_else(|p| p.into_inner());
        g.as_ref().map(Verifier::counts)
    }

    /// With a key: whether `frame` carries a good signature (a rejection is counted and
    /// logged now and then, never with the key). Without: true.
    fn admit(&self, frame: &[u8], sys: u32, comp: u8, msg_id: u32) -> bool {
        let mut g = self.verifier.lock().unwrap_or_else(|p| p.into_inner());
        let Some(v) = g.as_mut() else {
            return true;
        };
        match v.verify(frame, unix_now_us()) {
            Ok(_) => true,
            Err(why) => {
                let c = v.counts();
                let n = c.unsigned + c.bad_signature + c.replayed + c.stale + c.malformed;
                if n == 1 || n.is_multiple_of(REJECT_LOG_EVERY) {
                    tracing::warn!(
                        "ignored a frame from system {sys} component {comp} (message {msg_id}): {why} ({n} rejected so far: {} unsigned, {} bad signature, {} replayed, {} stale)",
                        c.unsigned, c.bad_signature, c.replayed, c.stale
                    );
                }
                false
            }
        }
    }

    fn tlog_write(&self, bytes: &[u8]) {
        let mut g = self.tlog.lock().unwrap_or_else(|p| p.into_inner());
        if let Some(w) = g.as_mut() {
            if let Err(e) = w.write_packet(unix_now_us(), bytes) {
                tracing::warn!("tlog {}: {e}; not logging any more", w.path().display());
                *g = None;
            }
        }
    }
}

/// An open link to one vehicle.
pub struct Link {
    conn: Arc<AsyncConnection<MavMessage>>,
    pub shared: Arc<Shared>,
    address: String,
    system_id: u8,
    seq: AtomicU8,
    /// Signs what we send (with a key).
    signer: Mutex<Option<Signer>>,
    tasks: Vec<JoinHandle<()>>,
}

impl Link {
    /// Opens `address`, starts the receive task and (when `tlog` is given) the tlog tap.
    /// `want_system`: only listen to this autopilot system id (`None`: the first heard).
    pub async fn open(
        address: &Address,
        system_id: u8,
        want_system: Option<u8>,
        tlog: Option<&Path>,
    ) -> Result<Arc<Link>, LinkError> {
        Link::open_signed(address, system_id, want_system, tlog, None).await
    }

    /// As [`Link::open`]; with `signing` every frame sent is signed and only frames with a good
    /// signature reach the telemetry.
    pub async fn open_signed(
        address: &Address,
        system_id: u8,
        want_system: Option<u8>,
        tlog: Option<&Path>,
        signing: Option<&SigningKey>,
    ) -> Result<Arc<Link>, LinkError> {
        let addr = address.to_mavlink_string();
        let conn = mavlink::connect_async::<MavMessage>(&addr)
            .await
            .map_err(|source| LinkError::Connect {
                address: addr.clone(),
                source,
            })?;
        let tlog = match tlog {
            Some(p) => {
                if let Some(dir) = p.parent().filter(|d| !d.as_os_str().is_empty()) {
                    // A failure here surfaces as the create error just below.
                    let _ = std::fs::create_dir_all(dir);
                }
                Some(TlogWriter::create(p).map_err(|source| LinkError::Tlog {
                    path: p.display().to_string(),
                    source,
                })?)
            }
            None => None,
        };
        let mut telemetry = Telemetry::new(want_system);
        telemetry.clock = VehicleClock::vehicle();
        let shared = Arc::new(Shared {
            telemetry: Mutex::new(telemetry),
            lidar_notify: Notify::new(),
            any_notify: Notify::new(),
            clock_notify: Notify::new(),
            tlog: Mutex::new(tlog),
            verifier: Mutex::new(signing.map(|k| Verifier::new(k, false))),
            t0: Instant::now(),
        });
        let conn = Arc::new(conn);
        let mut link = Link {
            conn: conn.clone(),
            shared: shared.clone(),
            address: addr,
            system_id,
            seq: AtomicU8::new(0),
            signer: Mutex::new(signing.map(|k| Signer::new(k, COMPANION_LINK_ID))),
            tasks: Vec::new(),
        };
        link.tasks.push(tokio::spawn(receive_task(conn, shared)));
        Ok(Arc::new(link))
    }

    pub fn address(&self) -> &str {
        &self.address
    }

    /// Serialises `msg` with our header, records it in the tlog, sends it.
    pub async fn send(&self, msg: &MavMessage) -> Result<(), LinkError> {
        let header = MavHeader {
            system_id: u32::from(self.system_id),
            component_id: COMPANION_COMPONENT_ID,
            sequence: self.seq.fetch_add(1, Ordering::Relaxed),
        };
        let mut raw = MAVLinkV2MessageRaw::new();
        {
            let mut signer = self.signer.lock().unwrap_or_else(|p| p.into_inner());
            match signer.as_mut() {
                Some(s) => {
                    raw.serialize_message_for_signing(header, msg);
                    s.sign_raw(&mut raw, unix_now_us());
                }
                None => raw.serialize_message(header, msg),
            }
        }
        self.shared.tlog_write(raw.raw_bytes());
        self.conn
            .send_raw(&MAVLinkMessageRaw::V2(raw))
            .await
            .map(|_| ())
            .map_err(|e| LinkError::Send {
                address: self.address.clone(),
                message: e.to_string(),
            })
    }

    /// Starts the 1 Hz HEARTBEAT task. With `udpin` the first ones go nowhere until the
    /// autopilot has spoken (rust-mavlink has no peer yet); that is expected.
    pub fn start_heartbeat(self: &Arc<Self>) -> JoinHandle<()> {
        let me = Arc::downgrade(self);
        tokio::spawn(async move {
            let mut tick = tokio::time::interval(Duration::from_secs_f64(HEARTBEAT_PERIOD_S));
            loop {
                tick.tick().await;
                let Some(link) = me.upgrade() else { return };
                if let Err(e) = link.send(&codec::companion_heartbeat()).await {
                    tracing::debug!("heartbeat: {e}");
                }
            }
        })
    }

    /// Waits for the autopilot's HEARTBEAT, saying so every few seconds.
    pub async fn wait_autopilot(&self, timeout_s: f64) -> Result<AutopilotId, LinkError> {
        let deadline = Instant::now() + Duration::from_secs_f64(timeout_s);
        let mut next_note = Instant::now() + Duration::from_secs(3);
        loop {
            if let Some(id) = self.shared.telemetry().autopilot {
                return Ok(id);
            }
            let now = Instant::now();
            if now >= deadline {
                return Err(LinkError::NoHeartbeat {
                    address: self.address.clone(),
                    timeout_s,
                });
            }
            if now >= next_note {
                tracing::info!("waiting for an autopilot HEARTBEAT on {} ...", self.address);
                next_note = now + Duration::from_secs(5);
            }
            let _ = tokio::time::timeout(
                Duration::from_millis(200),
                self.shared.any_notify.notified(),
            )
            .await;
        }
    }

    /// Requests the streams the companion needs (SET_MESSAGE_INTERVAL) and waits until the
    /// ones it cannot fly without arrive. Returns the names of those still missing.
    pub async fn request_streams(&self, target: Target) -> Result<Vec<&'static str>, LinkError> {
        for (id, _, interval_us) in codec::STREAMS {
            self.send(&codec::set_message_interval(target, id, interval_us))
                .await?;
        }
        let deadline = Instant::now() + Duration::from_secs_f64(STREAM_CHECK_TIMEOUT_S);
        let mut last_request = Instant::now();
        loop {
            let missing = {
                let t = self.shared.telemetry();
                let has = |id: u32| t.counts.get(&id).copied().unwrap_or(0) > 0;
                let mut m = Vec::new();
                if !has(32) {
                    m.push("LOCAL_POSITION_NED");
                }
                if !has(30) {
                    m.push("ATTITUDE");
                }
                if !has(330) && !has(132) {
                    m.push("OBSTACLE_DISTANCE or DISTANCE_SENSOR");
                }
                m
            };
            if missing.is_empty() || Instant::now() >= deadline {
                return Ok(missing);
            }
            if last_request.elapsed() > Duration::from_secs(1) {
                // A lost request (UDP) is simply asked again.
                for (id, _, interval_us) in codec::STREAMS {
                    self.send(&codec::set_message_interval(target, id, interval_us))
                        .await?;
                }
                last_request = Instant::now();
            }
            let _ = tokio::time::timeout(
                Duration::from_millis(100),
                self.shared.any_notify.notified(),
            )
            .await;
        }
    }

    /// The autopilot as a command target.
    pub fn target_of(id: &AutopilotId) -> Target {
        Target {
            system: id.system,
            component: AUTOPILOT_COMPONENT_ID,
        }
    }

    /// What the signature check accepted and rejected so far, by reason (`None`: unsigned
    /// link).
    pub fn signing_counts(&self) -> Option<VerifyCounts> {
        self.shared.signing_counts()
    }

    /// Flushes the tlog; returns how many records it holds.
    pub fn flush_tlog(&self) -> Option<u64> {
        let mut g = self.shared.tlog.lock().unwrap_or_else(|p| p.into_inner());
        let w = g.as_mut()?;
        if let Err(e) = w.flush() {
            tracing::warn!("tlog {}: {e}", w.path().display());
        }
        Some(w.records())
    }
}

impl Drop for Link {
    fn drop(&mut self) {
        for t in &self.tasks {
            t.abort();
        }
        let _ = self.flush_tlog();
    }
}

async fn receive_task(conn: Arc<AsyncConnection<MavMessage>>, shared: Arc<Shared>) {
    let mut errors = 0u64;
    loop {
        let raw = match conn.recv_raw().await {
            Ok(r) => r,
            Err(e) => {
                errors += 1;
                if errors == 1 || errors.is_multiple_of(100) {
                    tracing::debug!("MAVLink receive error ({errors} so far): {e}");
                }
                // A closed TCP stream errors at once: do not spin.
                tokio::time::sleep(Duration::from_millis(20)).await;
                continue;
            }
        };
        // The instant the frame was read off the socket: where sense-to-act starts.
        let rx_s = shared.now_s();
        let bytes = match &raw {
            MAVLinkMessageRaw::V1(m) => m.raw_bytes(),
            MAVLinkMessageRaw::V2(m) => m.raw_bytes(),
        };
        shared.tlog_write(bytes);
        if !shared.admit(bytes, raw.system_id(), raw.component_id(), raw.message_id()) {
            continue;
        }
        let Ok(msg) = MavMessage::parse(raw.version(), raw.message_id(), raw.payload()) else {
            continue;
        };
        let header = MavHeader {
            system_id: raw.system_id(),
            component_id: raw.component_id(),
            sequence: raw.sequence(),
        };
        let (lidar, ticked) = {
            let mut t = shared.telemetry();
            let lidar = t.on_message(&header, &msg, rx_s);
            if lidar {
                t.lidar_rx_s = Some(rx_s);
            }
            (lidar, std::mem::take(&mut t.clock_moved))
        };
        if lidar {
            shared.lidar_notify.notify_one();
        }
        if ticked {
            shared.clock_notify.notify_one();
        }
        shared.any_notify.notify_waiters();
    }
}
