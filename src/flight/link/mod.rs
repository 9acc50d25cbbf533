//! MAVLink, the companion's only link to the vehicle.
//!
//! - [`clock`]: the vehicle's clock from the `time_boot_ms` it streams (pure): every flight
//!   timer runs on it, link loss on the wall clock.
//! - [`address`]: address strings (`udpin:0.0.0.0:14540`, `tcpout:...`, `serial:...`), validated.
//! - [`lidar`]: OBSTACLE_DISTANCE / DISTANCE_SENSOR -> the left-positive scan (pure).
//! - [`limits`]: the autopilot's speed and acceleration limits (PARAM_REQUEST_READ) and the
//!   cruise speed a table may fly under them.
//! - [`codec`]: setpoints, commands, modes, stream requests <-> MAVLink messages (pure).
//! - [`mission_download`]: the mission protocol's download, as a pure client (what to send next).
//! - [`mission_fetch`]: the tokio side of it: the home (HOME_POSITION) and the mission, over a link.
//! - [`telemetry`]: the latest pose / attitude / mode / armed / lidar with receive times (pure).
//! - [`connection`]: the tokio side: connect, receive task, 1 Hz HEARTBEAT, tlog tap.
//! - tlogs (MAVProxy format) are written and read back by `qavoid_sitl::contract::tlog`, stamped with
//!   `qavoid_sitl::contract::signing::unix_now_us`.
//! - [`pilot`]: drives the pure `mission` state machine over a connection.

pub mod address;
pub mod clock;
pub mod codec;
pub mod connection;
pub mod lidar;
pub mod limits;
pub mod mission_download;
pub mod mission_fetch;
pub mod pilot;
pub mod telemetry;
