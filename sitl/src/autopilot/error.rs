//! Why the autopilot could not start or stopped: its own file so that the server (a part) names it
//! without importing the `autopilot` facade.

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
    Config(#[from] crate::contract::config::ConfigError),
    #[error(transparent)]
    Tlog(#[from] crate::contract::tlog::TlogError),
    #[error("spawn pose (north {north_m} m, east {east_m} m) is inside or touching an obstacle: choose another with --spawn")]
    SpawnBlocked { north_m: f64, east_m: f64 },
}
