//! The live flight monitor: a page served by the binary itself (embedded, works offline) that
//! shows a flight as it happens or as a tlog replays: the map (world, path, vehicle, returns,
//! geofence), the scan with the paper's zones and bins, the state's Q-values and the action
//! chosen (and overridden), mode, link, lidar age, sense-to-act times, and a time slider.
//!
//! What the flight loop publishes (`Sample`, `EventView`) and its end of the queue
//! (`Publisher`: a bounded, drop-oldest, non-blocking push) are the flight's, in
//! `crate::flight::feed`: the flight imports nothing of the monitor.
//!
//! - [`frame`]: what the page is sent ([`Frame`], [`Scene`]) and the [`Decoder`]; pure.
//! - [`hub`]: the monitor thread's end: frames, the thinned history, the broadcast to tabs.
//! - [`server`]: the HTTP/WebSocket server on its own thread ([`Monitor`]).
//! - [`tap`]: MAVLink packets (a tlog, the SITL's stream) -> samples, through the companion's
//!   own telemetry.
//!
//! Read-only by design: nothing here can reach the vehicle. Its own room, beside `flight` and
//! `offline`: it shows a flight (live, replayed or simulated) and may name the simulator's world.

pub mod frame;
pub mod hub;
pub mod server;
pub mod tap;

pub use frame::{Decoder, Frame, Scene, Source, WorldView};
pub use server::{parse_addr, Monitor, MonitorError, DEFAULT_ADDR};
