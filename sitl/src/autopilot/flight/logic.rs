//! The flight logic's state machine ([`FlightLogic`]) and how it answers commands, modes and
//! setpoints; its control step is `step.rs`.

use mavlink::dialects::ardupilotmega::{
    MavLandedState, MavModeFlag, MavResult, MavSeverity, MavState,
};

use crate::autopilot::mission_exec::Leg;
use crate::autopilot::offboard::{parse_setpoint, ParsedSetpoint, SetpointReject, StreamMonitor};
use crate::autopilot::params::Params;
use crate::autopilot::profiles::rules;
use crate::contract::geometry::Vec3;
use crate::contract::modes::{Mode, ModeDecodeError};
use crate::contract::Profile;

use super::guidance::Guidance;
use super::takeoff;
use super::types::{
    boot_mode, notice, Clock, FlightCommand, FlightCounters, FlightSettings, Notice, VehicleView,
};

/// The autopilot's state machine.
#[derive(Debug, Clone)]
pub struct FlightLogic {
    pub(super) profile: Profile,
    pub params: Params,
    pub(super) settings: FlightSettings,
    pub(super) mode: Mode,
    pub(super) armed: bool,
    pub(super) crashed: bool,
    pub(super) failsafe: bool,
    pub(super) guidance: Guidance,
    pub(super) stream: StreamMonitor,
    /// The last accepted setpoint, whatever the mode (OFFBOARD starts from it).
    pub(super) last_setpoint: Option<ParsedSetpoint>,
    pub(super) armed_at_wall_s: Option<f64>,
    /// Simulated time of arming (ArduCopter's auto-disarm counts on its own clock).
    pub(super) armed_at_sim_s: Option<f64>,
    /// The vehicle was on the ground at the last update (ArduCopter's land_complete).
    pub(super) landed: bool,
    pub(super) took_off: bool,
    pub(super) touched_down_sim_s: Option<f64>,
    pub(super) boot_sim_s: f64,
    /// Home: where the vehicle booted, updated on every arming (as PX4 and ArduPilot do).
    pub(super) home_ned_m: Vec3,
    pub(super) last_sim_s: Option<f64>,
    pub(super) last_reject_notice_wall_s: f64,
    pub(super) notices: Vec<Notice>,
    pub counters: FlightCounters,
}

/// Within this of the take-off altitude counts as reached, metres.
pub(super) const TAKEOFF_REACHED_M: f64 = 0.15;
/// Horizontal distance to home at which RTL starts descending, metres.
pub(super) const RTL_ARRIVED_M: f64 = 0.3;

impl FlightLogic {
    /// A freshly booted autopilot (disarmed, in the profile's boot mode) at simulated time
    /// `boot_sim_s`, over a vehicle at `v`.
    pub fn new(params: Params, settings: FlightSettings, boot_sim_s: f64, v: &VehicleView) -> Self {
        let profile = params.profile();
        Self {
            profile,
            params,
            settings,
            mode: boot_mode(profile),
            armed: false,
            crashed: false,
            failsafe: false,
            guidance: Guidance::Hold {
                pos: v.pos_ned_m,
                yaw: v.yaw_rad,
            },
            stream: StreamMonitor::new(),
            last_setpoint: None,
            armed_at_wall_s: None,
            armed_at_sim_s: None,
            landed: true,
            took_off: false,
            touched_down_sim_s: None,
            boot_sim_s,
            home_ned_m: v.pos_ned_m,
            last_sim_s: None,
            last_reject_notice_wall_s: f64::NEG_INFINITY,
            notices: Vec::new(),
            counters: FlightCounters::default(),
        }
    }

    /// Back to the boot state (after a reboot command), keeping parameters and counters.
    pub fn reboot(&mut self, clock: Clock, v: &VehicleView) {
        let params = self.params.clone();
        let counters = self.counters;
        *self = FlightLogic::new(params, self.settings, clock.sim_s, v);
        self.counters = counters;
    }

    pub fn profile(&self) -> Profile {
        self.profile
    }
    pub fn mode(&self) -> Mode {
        self.mode
    }
    pub fn armed(&self) -> bool {
        self.armed
    }
    pub fn crashed(&self) -> bool {
        self.crashed
    }
    pub fn failsafe(&self) -> bool {
        self.failsafe
    }
    /// The home point (local NED): RTL returns here; HOME_POSITION reports it.
    pub fn home_ned_m(&self) -> Vec3 {
        self.home_ned_m
    }

    /// The estimator has an absolute horizontal position (GPS healthy, EKF POS_HORIZ_ABS).
    pub fn ekf_ready(&self, clock: Clock) -> bool {
        clock.sim_s - self.boot_sim_s >= self.params.ekf_ready_s(self.settings.px4_ekf_ready_s)
    }

    /// Pre-arm checks pass (SYS_STATUS PREARM_CHECK healthy). Stays true while armed and flying
    /// so MAVSDK's `is_armable` does not flicker.
    pub fn armable(&self, clock: Clock) -> bool {
        !self.crashed && self.ekf_ready(clock)
    }

    /// Takes the STATUSTEXTs produced since the last call.
    pub fn take_notices(&mut self) -> Vec<Notice> {
        std::mem::take(&mut self.notices)
    }

    /// HEARTBEAT custom_mode, base_mode, system_status.
    pub fn heartbeat(&self) -> (u32, MavModeFlag, MavState) {
        let mut base = MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED;
        if self.profile == Profile::Px4 {
            base |= self.mode.px4_base_mode();
        }
        if self.profile == Profile::ArduPilot {
            // ArduCopter always reports stabilize + manual input; guided for autonomous modes.
            base |= MavModeFlag::MAV_MODE_FLAG_STABILIZE_ENABLED
                | MavModeFlag::MAV_MODE_FLAG_MANUAL_INPUT_ENABLED;
            if matches!(
                self.mode,
                Mode::Guided | Mode::Rtl | Mode::Land | Mode::Mission
            ) {
                base |= MavModeFlag::MAV_MODE_FLAG_GUIDED_ENABLED;
            }
        }
        if self.armed {
            base |= MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED;
        }
        // ArduCopter: STANDBY until it leaves the ground, armed or not (`vehicle_system_status`
        // in `ArduCopter/GCS_MAVLink_Copter.cpp`: land_complete ? STANDBY : ACTIVE).
        let airborne = self.profile == Profile::Px4 || !self.landed;
        let status = if self.crashed || self.failsafe {
            MavState::MAV_STATE_CRITICAL
        } else if self.armed && airborne {
            MavState::MAV_STATE_ACTIVE
        } else {
            MavState::MAV_STATE_STANDBY
        };
        (self.mode.custom_mode(self.profile), base, status)
    }

    /// EXTENDED_SYS_STATE landed state.
    pub fn landed_state(&self, v: &VehicleView) -> MavLandedState {
        match self.guidance {
            _ if !self.armed => MavLandedState::MAV_LANDED_STATE_ON_GROUND,
            Guidance::Climb {
                then_return: false, ..
            } if self.is_taking_off() => MavLandedState::MAV_LANDED_STATE_TAKEOFF,
            Guidance::Descend { .. } if !v.on_ground => MavLandedState::MAV_LANDED_STATE_LANDING,
            _ if v.on_ground => MavLandedState::MAV_LANDED_STATE_ON_GROUND,
            _ => MavLandedState::MAV_LANDED_STATE_IN_AIR,
        }
    }

    pub(super) fn is_taking_off(&self) -> bool {
        matches!(self.mode, Mode::Takeoff | Mode::Guided)
            && matches!(
                self.guidance,
                Guidance::Climb {
                    then_return: false,
                    ..
                }
            )
    }

    pub(super) fn set_mode(&mut self, mode: Mode, v: &VehicleView) {
        if mode != self.mode {
            self.notices.push(notice(
                MavSeverity::MAV_SEVERITY_INFO,
                format!("Mode: {}", mode.name(self.profile)),
            ));
        }
        self.mode = mode;
        self.failsafe = false;
        let hold = Guidance::Hold {
            pos: v.pos_ned_m,
            yaw: v.yaw_rad,
        };
        self.guidance = match mode {
            // Mission: the server's sequencer sets each leg (`fly_mission_leg`).
            Mode::Manual
            | Mode::Altitude
            | Mode::Stabilized
            | Mode::Position
            | Mode::Hold
            | Mode::Brake
            | Mode::Guided
            | Mode::Mission => hold,
            Mode::Takeoff => Guidance::climb_to(v, self.params.takeoff_alt_m(), false),
            Mode::Land => Guidance::Descend {
                xy: [v.pos_ned_m.x, v.pos_ned_m.y],
                z_sp: v.pos_ned_m.z,
                yaw: v.yaw_rad,
            },
            Mode::Rtl => {
                let alt = self.params.rtl_alt_m().max(-v.pos_ned_m.z);
                Guidance::climb_to(v, alt, true)
            }
            Mode::Offboard => match self.last_setpoint {
                Some(sp) => Guidance::External {
                    sp,
                    at_wall_s: self.stream.last_s().unwrap_or(0.0),
                },
                None => hold,
            },
        };
    }

    /// The answer to a command whose precondition fails: PX4 DENIED; ArduCopter FAILED (its
    /// arming, take-off, disarm and mode handlers answer MAV_RESULT_FAILED,
    /// `ArduCopter/GCS_MAVLink_Copter.cpp`, `libraries/GCS_MAVLink/GCS_Common.cpp`).
    fn refused(&self) -> MavResult {
        rules(self.profile).refused()
    }

    fn needs_position(mode: Mode) -> bool {
        matches!(
            mode,
            Mode::Position
                | Mode::Hold
                | Mode::Brake
                | Mode::Guided
                | Mode::Mission
                | Mode::Rtl
                | Mode::Takeoff
                | Mode::Offboard
        )
    }

    fn request_mode(
        &mut self,
        decoded: Result<Mode, ModeDecodeError>,
        clock: Clock,
        v: &VehicleView,
    ) -> MavResult {
        let mode = match decoded {
            Ok(m) if m.exists_in(self.profile) => m,
            _ => {
                self.notices.push(notice(
                    MavSeverity::MAV_SEVERITY_WARNING,
                    "Mode not available",
                ));
                return self.refused();
            }
        };
        if mode == self.mode && !self.failsafe {
            return MavResult::MAV_RESULT_ACCEPTED;
        }
        if self.crashed {
            return self.refused();
        }
        // ArduCopter checks a mode's position needs only when armed (`Copter::set_mode` in
        // `ArduCopter/mode.cpp`: ignore_checks = !armed); the check bites at arming instead.
        let checked = self.profile == Profile::Px4 || self.armed;
        if checked && Self::needs_position(mode) && !self.ekf_ready(clock) {
            self.notices.push(notice(
                MavSeverity::MAV_SEVERITY_WARNING,
                format!(
                    "Mode change to {} failed: requires position",
                    mode.name(self.profile)
                ),
            ));
            return self.refused();
        }
        match mode {
            // PX4 offboardCheck.cpp: one setpoint younger than COM_OF_LOSS_T is enough. Only
            // an armed vehicle is held to it: "Always allow mode change while disarmed"
            // (`src/modules/commander/UserModeIntention.cpp`); disarmed, the missing signal
            // bites at arming instead (`modeCheck.cpp`, "No offboard signal").
            Mode::Offboard
                if self.armed
                    && !self
                        .stream
                        .fresh(clock.wall_s, self.params.offboard_loss_s()) =>
            {
                self.notices.push(notice(
                    MavSeverity::MAV_SEVERITY_WARNING,
                    "Switching to Offboard is currently not available: no setpoint stream",
                ));
                return MavResult::MAV_RESULT_DENIED;
            }
            Mode::Manual | Mode::Stabilized if self.armed && !v.on_ground => {
                return MavResult::MAV_RESULT_DENIED
            }
            Mode::Takeoff if !self.armed => return MavResult::MAV_RESULT_DENIED,
            _ => {}
        }
        self.set_mode(mode, v);
        MavResult::MAV_RESULT_ACCEPTED
    }

    fn arm(&mut self, clock: Clock, v: &VehicleView) -> MavResult {
        if self.armed {
            return MavResult::MAV_RESULT_ACCEPTED;
        }
        let reason = if self.crashed {
            Some("crash detected, reboot required")
        } else if !v.on_ground {
            Some("vehicle not landed")
        } else if self.profile == Profile::Px4 && !self.ekf_ready(clock) {
            Some("estimator not ready")
        } else if self.mode == Mode::Offboard
            && !self
                .stream
                .fresh(clock.wall_s, self.params.offboard_loss_s())
        {
            // PX4 `HealthAndArmingChecks/checks/modeCheck.cpp`: OFFBOARD without a setpoint
            // younger than COM_OF_LOSS_T is an arming check failure.
            Some("No offboard signal")
        } else if Self::needs_position(self.mode) && !self.ekf_ready(clock) {
            // ArduCopter arms early only in a mode without position (STABILIZE); in GUIDED,
            // LOITER, ... "PreArm: Need Position Estimate" (`ArduCopter/AP_Arming.cpp`).
            Some("Need Position Estimate")
        } else {
            None
        };
        if let Some(r) = reason {
            let text = rules(self.profile).arming_denied(r);
            self.notices
                .push(notice(MavSeverity::MAV_SEVERITY_CRITICAL, text));
            return self.refused();
        }
        self.armed = true;
        self.home_ned_m = v.pos_ned_m;
        self.armed_at_wall_s = Some(clock.wall_s);
        self.armed_at_sim_s = Some(clock.sim_s);
        self.took_off = false;
        self.touched_down_sim_s = None;
        // PX4 in AUTO.TAKEOFF (a NAV_TAKEOFF accepted while disarmed) climbs once armed.
        if self.mode != Mode::Takeoff {
            self.guidance = Guidance::Hold {
                pos: v.pos_ned_m,
                yaw: v.yaw_rad,
            };
        }
        if self.mode == Mode::Offboard {
            if let Some(sp) = self.last_setpoint {
                self.guidance = Guidance::External {
                    sp,
                    at_wall_s: self.stream.last_s().unwrap_or(clock.wall_s),
                };
            }
        }
        self.notices
            .push(notice(MavSeverity::MAV_SEVERITY_INFO, "Armed"));
        MavResult::MAV_RESULT_ACCEPTED
    }

    pub(super) fn disarm(&mut self, why: &str) {
        if self.armed {
            self.armed = false;
            self.armed_at_wall_s = None;
            self.armed_at_sim_s = None;
            self.touched_down_sim_s = None;
            self.notices.push(notice(
                MavSeverity::MAV_SEVERITY_INFO,
                format!("Disarmed{why}"),
            ));
        }
    }

    /// NAV_TAKEOFF: judged by `takeoff::judge`, applied here.
    fn takeoff(&mut self, param7: f32, clock: Clock, v: &VehicleView) -> MavResult {
        let ask = takeoff::TakeoffAsk {
            profile: self.profile,
            params: &self.params,
            home_alt_m: self.settings.home_alt_m,
            armed: self.armed,
            crashed: self.crashed,
            mode: self.mode,
            ekf_ready: self.ekf_ready(clock),
            on_ground: v.on_ground,
            took_off: self.took_off,
            param7,
        };
        match takeoff::judge(&ask, &mut self.notices) {
            takeoff::Takeoff::Refused(r) => r,
            takeoff::Takeoff::Climb { alt_m } => {
                if self.profile == Profile::Px4 {
                    self.mode = Mode::Takeoff;
                    self.failsafe = false;
                }
                self.guidance = Guidance::climb_to(v, alt_m, false);
                MavResult::MAV_RESULT_ACCEPTED
            }
        }
    }

    /// Handles a flight command; the result goes into COMMAND_ACK. `Reboot` returns ACCEPTED
    /// when the server should reset the sim (it then calls [`FlightLogic::reboot`]).
    pub fn command(&mut self, cmd: FlightCommand, clock: Clock, v: &VehicleView) -> MavResult {
        match cmd {
            FlightCommand::Arm { .. } => self.arm(clock, v),
            FlightCommand::Disarm { force } => {
                if !self.armed {
                    MavResult::MAV_RESULT_ACCEPTED
                } else if !v.on_ground && !force {
                    self.notices.push(notice(
                        MavSeverity::MAV_SEVERITY_CRITICAL,
                        "Disarming denied: not landed",
                    ));
                    self.refused()
                } else {
                    self.disarm(if force { " (forced)" } else { "" });
                    MavResult::MAV_RESULT_ACCEPTED
                }
            }
            FlightCommand::Takeoff { param7 } => self.takeoff(param7, clock, v),
            FlightCommand::Land => self.request_mode(Ok(Mode::Land), clock, v),
            FlightCommand::ReturnToLaunch => self.request_mode(Ok(Mode::Rtl), clock, v),
            FlightCommand::MissionStart => self.request_mode(Ok(Mode::Mission), clock, v),
            FlightCommand::SetMode { base, custom, sub } => {
                let m = Mode::from_set_mode(self.profile, base, custom, sub);
                self.request_mode(m, clock, v)
            }
            FlightCommand::SetModePacked { custom_mode } => {
                let m = Mode::from_custom_mode(self.profile, custom_mode);
                self.request_mode(m, clock, v)
            }
            FlightCommand::Reboot => {
                if self.armed && !self.crashed {
                    MavResult::MAV_RESULT_DENIED
                } else {
                    MavResult::MAV_RESULT_ACCEPTED
                }
            }
        }
    }

    /// A SET_POSITION_TARGET_LOCAL_NED arrived. Accepted setpoints feed the stream monitor and
    /// act only in OFFBOARD (PX4) / GUIDED (ArduPilot).
    pub fn setpoint(
        &mut self,
        m: &mavlink::dialects::ardupilotmega::SET_POSITION_TARGET_LOCAL_NED_DATA,
        clock: Clock,
        v: &VehicleView,
    ) -> Result<(), SetpointReject> {
        let parsed = match parse_setpoint(self.profile, m, &v.pose()) {
            Ok(p) => p,
            Err(e) => {
                self.counters.setpoints_rejected += 1;
                if clock.wall_s - self.last_reject_notice_wall_s >= 1.0 {
                    self.last_reject_notice_wall_s = clock.wall_s;
                    self.notices.push(notice(
                        MavSeverity::MAV_SEVERITY_WARNING,
                        format!("Setpoint rejected: {e}"),
                    ));
                }
                return Err(e);
            }
        };
        self.counters.setpoints_accepted += 1;
        self.stream.record(clock.wall_s);
        self.last_setpoint = Some(parsed);
        let acts = match self.profile {
            Profile::Px4 => self.mode == Mode::Offboard,
            // GUIDED ignores targets while a take-off climbs (ArduPilot finishes it first).
            Profile::ArduPilot => self.mode == Mode::Guided && !self.is_taking_off(),
        };
        if acts && !self.crashed {
            self.guidance = Guidance::External {
                sp: parsed,
                at_wall_s: clock.wall_s,
            };
        }
        Ok(())
    }

    /// AUTO.MISSION / AUTO: fly `leg` of the mission (the sequencer in `mission_exec.rs` says
    /// which; call it when the leg changes). Ignored in other modes, disarmed or crashed.
    pub fn fly_mission_leg(&mut self, leg: Leg, v: &VehicleView) {
        if self.mode == Mode::Mission && self.armed && !self.crashed {
            self.guidance = Guidance::for_leg(leg, v, self.params.rtl_alt_m());
        }
    }
}
