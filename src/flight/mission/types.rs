//! What goes in and out of the mission state machine: the link's view ([`Inputs`]), the
//! commands, events and setpoints it asks for ([`Output`]), how a flight ended ([`Outcome`])
//! and its counters ([`MissionStats`]). Plain data.

use qavoid_sitl::contract::geometry::Vec3;
use qavoid_sitl::contract::scan::Scan;

use super::record::DecisionRecord;
use crate::flight::policy::cruise::CruiseSetpoint;
use crate::flight::pose::Pose;

/// What the autopilot's last HEARTBEAT said.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct VehicleStatus {
    /// In the mode a companion commands: PX4 OFFBOARD, ArduPilot GUIDED.
    pub companion_mode: bool,
    pub armed: bool,
    /// The mode, readable ("OFFBOARD", "AUTO.LOITER", "GUIDED", "LAND", ...).
    pub mode_name: String,
}

/// What the link saw, at `now_s`.
#[derive(Debug, Clone, Copy)]
pub struct Inputs<'a> {
    /// The vehicle's clock (`link::clock`), seconds: every timer of the mission runs on it.
    pub now_s: f64,
    /// Seconds since the last autopilot HEARTBEAT on the WALL clock (`None`: never): link
    /// loss is judged there, as a dead vehicle's clock stops.
    pub heartbeat_age_s: Option<f64>,
    pub vehicle: &'a VehicleStatus,
    /// The pose (LOCAL_POSITION_NED + ATTITUDE yaw) and its age, seconds.
    pub pose: Option<(Pose, f64)>,
    /// The velocity of LOCAL_POSITION_NED (north, east, down), m/s.
    pub vel_ned_mps: Option<Vec3>,
    /// The lidar's tilt (ATTITUDE's roll and pitch, the height), when both are known: what
    /// the cruise brake can see ahead of a tilted vehicle.
    pub tilt: Option<crate::flight::ground::Tilt>,
    /// The merged lidar scan and the age of its newest message, seconds.
    pub scan: Option<(&'a Scan, f64)>,
    /// Ctrl-C was pressed.
    pub interrupt: bool,
}

/// A command for the autopilot; the codec encodes it per autopilot.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub enum Command {
    Arm,
    /// PX4: OFFBOARD; ArduPilot: GUIDED.
    SetCompanionMode,
    /// ArduPilot NAV_TAKEOFF to this altitude above home, metres.
    Takeoff {
        altitude_m: f64,
    },
    /// PX4: AUTO.LOITER (ArduPilot holds its last GUIDED target by itself).
    Hold,
    /// PX4: AUTO.LAND; ArduPilot: LAND.
    Land,
}

/// Something worth a log line.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
#[serde(tag = "event", rename_all = "snake_case")]
pub enum Event {
    Phase {
        phase: &'static str,
    },
    Decision(Box<DecisionRecord>),
    /// The shield stopped a move in progress.
    ShieldStop {
        nearest_m: f64,
        angle_deg: f64,
    },
    /// A setpoint would have left the geofence: the decision was skipped, or a hold clamped.
    FenceStop,
    LidarStale {
        age_s: f64,
    },
    LidarBack,
    LinkLost {
        age_s: f64,
    },
    LinkBack,
    Warning {
        message: String,
    },
    /// Goal progress from the policy (a waypoint reached, the route done, unreachable): the
    /// driver also sends it to the ground station as STATUSTEXT.
    Progress {
        message: String,
    },
}

/// What the mission asks the driver to do.
#[derive(Debug, Clone, PartialEq)]
pub enum Output {
    /// Send SET_POSITION_TARGET_LOCAL_NED (position + yaw).
    Setpoint(Pose),
    /// Send SET_POSITION_TARGET_LOCAL_NED (position + velocity feed-forward + yaw): cruise.
    Cruise(CruiseSetpoint),
    Command(Command),
    Event(Event),
}

/// How the flight ended.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub enum Outcome {
    /// Flew the asked number of decisions (or duration, or was interrupted) and held / landed.
    Completed { interrupted: bool, landed: bool },
    /// Someone else took control: the mission stopped commanding.
    Yielded { reason: String },
    /// Could not start or continue (no lidar, take-off refused, ...).
    Failed { reason: String },
}

/// Counters for the end-of-flight summary.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct MissionStats {
    pub decisions: u32,
    pub shield_interventions: u32,
    pub fence_interventions: u32,
    pub lidar_stale_events: u32,
    pub link_losses: u32,
    pub move_timeouts: u32,
    /// Horizontal distance flown in the avoidance loop, metres.
    pub distance_m: f64,
    /// Time spent in the avoidance loop, seconds of the vehicle's clock (the mean speed is
    /// [`MissionStats::mean_speed_mps`]).
    pub avoid_time_s: f64,
    /// Cruise decisions at which the vehicle lagged so far behind its target that the flight
    /// was slowed down (`mission::cruise::LAG_DECISIONS`).
    pub lag_slowdowns: u32,
}

impl MissionStats {
    /// Distance over time in the avoidance loop, m/s (`None` before any time passed).
    pub fn mean_speed_mps(&self) -> Option<f64> {
        (self.avoid_time_s > 0.0).then(|| self.distance_m / self.avoid_time_s)
    }
}
