//! What the flight logic reads and says: the two clocks, the vehicle as the logic sees it, the
//! commands it obeys, what it actuates, its STATUSTEXT notices, settings and counters. Plain
//! data, apart from the logic that uses it.

use mavlink::dialects::ardupilotmega::MavSeverity;

use crate::autopilot::offboard::Pose;
use crate::contract::geometry::Vec3;
use crate::contract::modes::Mode;
use crate::contract::Profile;
use crate::state::Setpoint;

/// Both clocks, seconds since the server started.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Clock {
    /// Simulated time.
    pub sim_s: f64,
    /// Wall-clock time (tokio's clock, so a test may pause it; the companion's link tests do).
    pub wall_s: f64,
}

/// What the logic knows of the vehicle: the *estimate* (what a real autopilot has), plus the
/// sim's ground-contact and crash flags (a real one has a land detector and a crash detector).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VehicleView {
    pub pos_ned_m: Vec3,
    pub vel_ned_mps: Vec3,
    pub yaw_rad: f64,
    pub on_ground: bool,
    pub crashed: bool,
}

impl VehicleView {
    pub(super) fn pose(&self) -> Pose {
        Pose {
            pos_ned_m: self.pos_ned_m,
            yaw_rad: self.yaw_rad,
        }
    }
}

/// What the sim should do this control step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Actuation {
    /// Motors spinning. False when disarmed, crashed, or armed but idling on the ground.
    pub motors_on: bool,
    /// What the controller tracks (meaningful when `motors_on`).
    pub setpoint: Setpoint,
}

/// A flight command decoded from COMMAND_LONG / COMMAND_INT / SET_MODE.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum FlightCommand {
    Arm {
        force: bool,
    },
    Disarm {
        force: bool,
    },
    /// NAV_TAKEOFF param 7 as sent (PX4: AMSL metres; ArduPilot: metres above home); NaN =
    /// "use the default" (MIS_TAKEOFF_ALT).
    Takeoff {
        param7: f32,
    },
    Land,
    ReturnToLaunch,
    /// DO_SET_MODE p1, p2, p3.
    SetMode {
        base: f32,
        custom: f32,
        sub: f32,
    },
    /// SET_MODE message: packed custom mode.
    SetModePacked {
        custom_mode: u32,
    },
    /// PREFLIGHT_REBOOT_SHUTDOWN p1 = 1: restart on the spawn pose (only when disarmed).
    Reboot,
    /// MAV_CMD_MISSION_START: switch to AUTO.MISSION / AUTO and fly the stored mission.
    MissionStart,
}

/// A STATUSTEXT the server should send.
#[derive(Debug, Clone, PartialEq)]
pub struct Notice {
    pub severity: MavSeverity,
    pub text: String,
}

/// Settings of the logic that are not MAVLink parameters (from the profile file).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FlightSettings {
    /// Home altitude AMSL, metres (PX4's NAV_TAKEOFF altitude is AMSL).
    pub home_alt_m: f64,
    /// PX4's estimator warm-up, simulated seconds (ArduPilot's is the SIM_EKF_READY_S param).
    pub px4_ekf_ready_s: f64,
}

impl Default for FlightSettings {
    fn default() -> Self {
        Self {
            home_alt_m: 0.0,
            px4_ekf_ready_s: 1.0,
        }
    }
}

/// Counters the server adds to its run statistics.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct FlightCounters {
    pub setpoints_accepted: u64,
    pub setpoints_rejected: u64,
    pub collisions: u64,
    pub failsafes: u64,
}

/// A STATUSTEXT notice.
pub(super) fn notice(severity: MavSeverity, text: impl Into<String>) -> Notice {
    Notice {
        severity,
        text: text.into(),
    }
}

/// The mode each firmware boots in: PX4 Hold (no RC: QGroundControl shows "Hold"), ArduCopter
/// STABILIZE.
pub fn boot_mode(profile: Profile) -> Mode {
    crate::autopilot::profiles::rules(profile).boot_mode()
}

/// The mode after an automatic landing disarms: PX4 stays in its land mode family (Hold);
/// ArduPilot stays in LAND.
pub(super) fn boot_mode_after_land(profile: Profile) -> Mode {
    crate::autopilot::profiles::rules(profile).mode_after_land()
}
