//! The live flight monitor: a page served by the binary itself (embedded, works offline) that
//! shows a flight as it happens or as a tlog replays: the map (world, path, vehicle, returns,
//! geofence), the scan with the paper's zones and bins, the state's Q-values and the action
//! chosen (and overridden), mode, link, lidar age, sense-to-act times, and a time slider.
//!
//! - [`sample`]: what the loop publishes ([`Sample`], [`EventView`]; the flight side: it
//!   names nothing of the simulator beyond its contract); pure.
//! - [`publish`]: the loop's end, [`Publisher`]: a bounded, drop-oldest, non-blocking push.
//! - [`frame`]: what the page is sent ([`Frame`], [`Scene`]) and the [`Decoder`]; pure.
//! - [`hub`]: the monitor thread's end: frames, the thinned history, the broadcast to tabs.
//! - [`server`]: the HTTP/WebSocket server on its own thread ([`Monitor`]).
//! - [`tap`]: MAVLink packets (a tlog, the SITL's stream) -> samples, through the companion's
//!   own telemetry.
//!
//! Read-only by design: nothing here can reach the vehicle.

pub mod frame;
pub mod hub;
pub mod publish;
pub mod sample;
pub mod server;
pub mod tap;

pub use frame::{Decoder, Frame, Scene, Source, WorldView};
pub use publish::{Counters, Publisher};
pub use sample::{EventView, Sample};
pub use server::{parse_addr, Monitor, MonitorError, DEFAULT_ADDR};
