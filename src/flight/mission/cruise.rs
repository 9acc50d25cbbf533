//! Cruise flight's exchange between the mission and a cruise rule (a leaf: the policy trait
//! and the mission both name it): what the rule sees each decision ([`CruiseView`]), what it
//! answers ([`CruiseDecision`]: a heading and a speed, from the one decision rule
//! `safety::choose_cruise`), what a table was trained for ([`CruiseSpec`]) and how the mission
//! cruises on this vehicle ([`CruiseSettings`]). The moving target the answer is flown as is
//! `mission::target`; why position + velocity: docs/FLYING.md, "Cruise setpoints".
//!
//! What the vehicle allows ([`CruiseSettings::vehicle_max_mps`], from its own parameters): the
//! commanded speed is capped there; a vehicle that keeps flying far below the commanded speed
//! (wind, a slow controller) slows the flight down ([`LAG_FRACTION`], [`LAG_DECISIONS`]).

use crate::flight::sense::sector_map::YawSweep;
use qavoid_sitl::contract::geometry::Vec3;
use qavoid_sitl::contract::scan::Scan;

use crate::flight::pose::Pose;

/// Decide every this long in cruise flight by default, seconds of vehicle time (10 Hz).
pub const CRUISE_DECISION_PERIOD_S: f64 = 0.1;
/// A vehicle flying below this fraction of the commanded speed along the heading lags.
pub const LAG_FRACTION: f64 = 0.5;
/// After this many lagging decisions in a row the flight slows down: the command is capped at
/// the speed the vehicle achieves divided by [`LAG_FRACTION`] (never below [`LAG_MIN_MPS`]).
pub const LAG_DECISIONS: u32 = 10;
/// The slowest the lag rule caps the speed at, m/s.
pub const LAG_MIN_MPS: f64 = 0.5;

/// What a cruise rule answers at a decision: the command and what the decision log says.
#[derive(Debug, Clone, PartialEq)]
pub struct CruiseDecision {
    /// The heading to travel along, NED (clockwise from north), radians.
    pub heading_rad: f64,
    /// The ground speed to travel at, m/s (0: brake and hold).
    pub speed_mps: f64,
    /// The state the table saw (its own numbering).
    pub state_id: u32,
    /// The table's choice and what was flown (they differ when the shield overrode it).
    pub greedy_action: &'static str,
    pub action: &'static str,
    pub shield_override: bool,
    pub fence_override: bool,
    /// How the yaw swings about the travel until the next decision (zero: yaw along it; a
    /// table reading coarse sectors through its sector map sweeps them).
    pub yaw_sweep: YawSweep,
}

/// What a cruise table was trained for (from the table: `Policy::cruise_spec`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CruiseSpec {
    /// The decision period it was trained at, seconds.
    pub decision_period_s: f64,
    /// The fastest it commands, m/s.
    pub cruise_speed_mps: f64,
    /// The deceleration its brake model trusts the vehicle with, m/s².
    pub brake_decel_mps2: f64,
    /// The ramp it speeds up along, m/s² (0: a step; `CruiseDesign::ramp_mps2`).
    pub ramp_mps2: f64,
}

/// How a mission cruises (`None` in [`super::MissionConfig::cruise`]: stop-and-go).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CruiseSettings {
    /// Decide every this long, seconds of vehicle time.
    pub decision_period_s: f64,
    /// The fastest the vehicle may be asked to fly, m/s: its own limit (ArduPilot
    /// WPNAV_SPEED, PX4 MPC_XY_VEL_MAX), read before arming (`link::limits`).
    pub vehicle_max_mps: f64,
    /// The vehicle's horizontal acceleration limit, m/s² (ArduPilot WPNAV_ACCEL, PX4
    /// MPC_ACC_HOR): a table whose brake trusts more is refused before arming.
    pub vehicle_accel_mps2: f64,
    /// The table's speed-up ramp, m/s² (0: a step), flown as trained.
    pub ramp_mps2: f64,
}

/// What a cruise rule needs each decision: the latest scan, pose and velocity, the time.
#[derive(Debug, Clone, Copy)]
pub struct CruiseView<'a> {
    pub scan: &'a Scan,
    pub pose: &'a Pose,
    /// The vehicle's velocity (LOCAL_POSITION_NED), m/s; zero when the vehicle sent none.
    pub vel_ned_mps: Vec3,
    /// The lidar's tilt, when known (what the brake can see ahead).
    pub tilt: Option<crate::flight::ground::Tilt>,
    /// The vehicle's clock, seconds.
    pub now_s: f64,
    /// The vehicle's horizontal acceleration limit, m/s², as read before arming
    /// ([`CruiseSettings::vehicle_accel_mps2`]); `None`: unknown.
    pub vehicle_accel_mps2: Option<f64>,
}
