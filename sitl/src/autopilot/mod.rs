//! The MAVLink autopilot: the built-in simulator served like a PX4 or ArduPilot SITL.
//!
//! # Layout
//! - [`modes`]: flight modes and their PX4 / ArduCopter encodings (pure).
//! - [`params`]: the parameter subset the logic reads, with its wire encoding (pure).
//! - [`offboard`]: SET_POSITION_TARGET_LOCAL_NED rules and the setpoint-stream monitor (pure).
//! - [`flight`]: arming, modes, take-off / land / RTL, failsafes, collisions (pure, clocks as
//!   arguments).
//!
//! - [`streams`]: which telemetry is due when, on simulated time (pure).
//! - [`commands`]: COMMAND_LONG / COMMAND_INT -> requests (pure).
//! - [`codec`]: framing, packets, OBSTACLE_DISTANCE / DISTANCE_SENSOR from a scan, geodesy.
//! - [`config`]: profile files (`configs/autopilot/*.toml`) and [`ServerConfig`].
//! - [`vehicle`]: what the server needs of the simulator ([`vehicle::Vehicle`]).
//! - [`server`]: the tokio I/O: sockets, the stepping loop, shutdown.
//!
//! Nothing here but `server` touches tokio or sockets. Behaviour, ports and the time rule:
//! `docs/SITL.md`.

pub mod codec;
pub mod commands;
pub mod config;
pub mod flight;
pub mod modes;
pub mod offboard;
pub mod params;
pub mod server;
pub mod streams;
pub mod vehicle;

pub use codec::GeoPoint;
pub use config::{Behaviour, ServerConfig, Spawn, UdpLinkConfig};
pub use server::{addressed_to_us, Addressed, Endpoints, LinkEndpoint, RunStats, Server};

use std::future::Future;
use std::sync::Arc;

use crate::sim::SimConfig;
use crate::world::World;

/// Why the autopilot could not start or stopped.
#[derive(Debug, thiserror::Error)]
pub enum AutopilotError {
    #[error("cannot bind {addr}: {source} (is another SITL running on this instance? try --instance N or a port flag)")]
    Bind {
        addr: std::net::SocketAddr,
        #[source]
        source: std::io::Error,
    },
    #[error(transparent)]
    Config(#[from] crate::config::ConfigError),
    #[error(transparent)]
    Tlog(#[from] crate::tlog::TlogError),
    #[error("spawn pose (north {north_m} m, east {east_m} m) is inside or touching an obstacle: choose another with --spawn")]
    SpawnBlocked { north_m: f64, east_m: f64 },
}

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

/// Which firmware the autopilot imitates on the wire.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Profile {
    /// PX4: UDP links like its SITL, OFFBOARD mode, bytewise parameters, OBSTACLE_DISTANCE.
    Px4,
    /// ArduCopter: TCP like its SITL's SERIAL0, GUIDED mode, streams only on request.
    #[serde(rename = "ardupilot")]
    ArduPilot,
}

impl std::str::FromStr for Profile {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s.to_ascii_lowercase().as_str() {
            "px4" => Ok(Profile::Px4),
            "ardupilot" | "arducopter" | "apm" => Ok(Profile::ArduPilot),
            other => Err(format!("unknown profile `{other}`: use px4 or ardupilot")),
        }
    }
}

impl std::fmt::Display for Profile {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Profile::Px4 => "px4",
            Profile::ArduPilot => "ardupilot",
        })
    }
}
