//! The mission's safety rules as named timeouts with units (PX4's habit:
//! `RANGE_STREAM_TIMEOUT_US`), read by every phase.

/// No lidar message for this long: stop advancing and hold, seconds (PX4: 0.5 s).
pub const LIDAR_STALE_TIMEOUT_S: f64 = 0.5;
/// No autopilot HEARTBEAT for this long: the link is lost, stop commanding, seconds (MAVSDK: 3 s).
pub const HEARTBEAT_LOST_TIMEOUT_S: f64 = 3.0;
/// How long setpoints stream before arming and asking for OFFBOARD, seconds. PX4 itself only
/// needs one setpoint younger than COM_OF_LOSS_T (commander `offboardCheck.cpp`), and so does
/// the SITL; PX4's offboard docs still advise streaming for a while first (a lost first packet
/// or a slow link must not leave OFFBOARD refused), so the companion streams 1.5 s.
pub const OFFBOARD_PRESTREAM_S: f64 = 1.5;
/// Resend an unanswered mode / arm / take-off / land command after this long, seconds.
pub const COMMAND_RETRY_S: f64 = 1.0;
/// Setpoint stream period: 20 Hz, as MAVSDK (PX4 needs >= 2 Hz, the issue >= 10 Hz), seconds.
pub const SETPOINT_PERIOD_S: f64 = 0.05;
/// Give up waiting for lidar + position before take-off after this long, seconds.
pub const PREFLIGHT_TIMEOUT_S: f64 = 30.0;
/// What a pre-flight failure says when no lidar arrived (the flight command adds what
/// `--lidar-from` left out when it finds these words).
pub const NO_LIDAR: &str = "no lidar (OBSTACLE_DISTANCE / DISTANCE_SENSOR)";
/// Give up on take-off after this long (ArduPilot refuses NAV_TAKEOFF ~40 s after boot), seconds.
pub const TAKEOFF_TIMEOUT_S: f64 = 90.0;
/// Take-off is complete within this much of the target altitude, metres.
pub const TAKEOFF_ALT_TOL_M: f64 = 0.3;
/// Higher than this above the take-off point counts as airborne, metres.
pub const AIRBORNE_M: f64 = 0.3;
/// Give up waiting for the vehicle to confirm hold / land mode after this long, seconds.
pub const END_CONFIRM_TIMEOUT_S: f64 = 5.0;
/// Give up waiting for touchdown (disarm) after landing starts, seconds.
pub const LAND_TIMEOUT_S: f64 = 60.0;
