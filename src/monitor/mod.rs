//! The live flight monitor: a page served by the binary itself (embedded, works offline) that
//! shows a flight as it happens or as a tlog replays: the map (world, path, vehicle, returns,
//! geofence), the scan with the paper's zones and bins, the state's Q-values and the action
//! chosen (and overridden), mode, link, lidar age, sense-to-act times, and a time slider.
//!
//! - [`frame`]: what the loop publishes ([`Sample`]) and what the page is sent ([`Frame`],
//!   [`Scene`]); pure.
//! - [`hub`]: the bounded, drop-oldest path from the loop to the tabs, and the history.
//! - [`server`]: the HTTP/WebSocket server on its own thread ([`Monitor`]).
//! - [`tap`]: MAVLink packets (a tlog, the SITL's stream) -> samples, through the companion's
//!   own telemetry.
//!
//! Read-only by design: nothing here can reach the vehicle.

pub mod frame;
pub mod hub;
pub mod server;
pub mod tap;

pub use frame::{Decoder, EventView, Frame, Sample, Scene, Source, WorldView};
pub use hub::{Counters, Publisher};
pub use server::{parse_addr, Monitor, MonitorError, DEFAULT_ADDR};
