//! The MAVLink autopilot: the built-in simulator served like a PX4 or ArduPilot SITL.
//!
//! # Layout
//! - flight modes and their PX4 / ArduCopter encodings, the dialect ([`mav`]) and [`Profile`]
//!   are the contract's ([`crate::contract`]).
//! - [`params`]: the parameter subset the logic reads, with its wire encoding (pure).
//! - [`offboard`]: SET_POSITION_TARGET_LOCAL_NED rules and the setpoint-stream monitor (pure).
//! - [`mission_items`], [`mission_protocol`], [`mission_exec`]: mission items and their checks,
//!   the mission microservice per profile, the AUTO mission sequencer (pure).
//! - [`flight`]: arming, modes, take-off / land / RTL, failsafes, collisions (pure, clocks as
//!   arguments).
//!
//! - [`profiles`]: each firmware's identity and fixed answers, one file per profile.
//! - [`streams`]: which telemetry is due when, on simulated time (pure).
//! - [`commands`]: COMMAND_LONG / COMMAND_INT -> requests (pure).
//! - [`codec`]: framing, packets, OBSTACLE_DISTANCE / DISTANCE_SENSOR from a scan, geodesy.
//! - [`config`]: profile files (`configs/autopilot/*.toml`) and [`ServerConfig`].
//! - [`vehicle`]: what the server needs of the simulator ([`vehicle::Vehicle`]).
//! - [`telemetry`]: every message sent, built from a snapshot of logic and vehicle (pure).
//! - `dispatch`: what each received packet means (signature, addressing, message) and its reply.
//! - `mission_link`: the server's side of the mission microservice (routes mission messages,
//!   re-requests on the transfer's link, the AUTO run handed to the flight logic).
//! - `transport`: the UDP links and TCP clients, reader and writer tasks, the tlog, signing.
//! - [`server`]: the loop: binds, steps the vehicle in simulated time, sends what is due, stops.
//!
//! Nothing here but `server` and `transport` touch tokio or sockets. Behaviour, ports and the time rule:
//! `docs/SITL.md`.

pub mod codec;
pub mod commands;
pub mod config;
mod dispatch;
pub mod error;
pub mod flight;
pub mod mission_exec;
pub mod mission_items;
mod mission_link;
pub mod mission_protocol;
pub mod offboard;
pub mod params;
pub mod profiles;
pub mod server;
pub mod streams;
pub mod telemetry;
mod transport;
pub mod vehicle;

/// Which firmware the autopilot imitates: defined in the contract (the companion's link reads it).
pub use crate::contract::profile::Profile;
pub use codec::GeoPoint;
pub use config::{Behaviour, ServerConfig, Spawn, UdpLinkConfig};
pub use dispatch::{addressed_to_us, Addressed};
pub use error::AutopilotError;
pub use server::{Endpoints, LinkEndpoint, RunStats, Server};

use std::future::Future;
use std::sync::Arc;

use crate::sim::SimConfig;
use crate::world::World;

/// Binds and serves until `shutdown` completes (the library form of `qavoid sitl`).
pub async fn run(
    config: ServerConfig,
    world: Arc<World>,
    sim: SimConfig,
    shutdown: impl Future<Output = ()>,
) -> Result<RunStats, AutopilotError> {
    Server::bind(config, world, sim).await?.run(shutdown).await
}

/// The MAVLink dialect used on every link (it lives in the contract: [`crate::contract::wire`]).
pub use crate::contract::wire::mav;
