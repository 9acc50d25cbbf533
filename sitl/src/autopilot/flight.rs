//! The flight logic: arming, modes, take-off / land / RTL sequences, offboard and guided
//! setpoints, failsafes, collision handling. PURE: it reads a [`VehicleView`] and two clocks
//! ([`Clock`]: simulated and wall seconds) and says what the motors and the controller should do
//! ([`Actuation`]) plus STATUSTEXT notices. The server (`server.rs`) owns the I/O and the `Sim`.
//!
//! The time rule (docs/SITL.md): whatever waits for the *client* (offboard stream priming and
//! loss, ArduPilot's velocity-target timeout, the auto-disarm that waits for a take-off command)
//! runs on the wall clock, so a client streaming at 20 Hz of its own clock flies at any speedup;
//! whatever the *vehicle* does by itself (climb and descent speeds, EKF warm-up, disarm after
//! landing, telemetry rates) runs on simulated time.

use mavlink::dialects::ardupilotmega::{
    MavLandedState, MavModeFlag, MavResult, MavSeverity, MavState,
};

use super::offboard::{parse_setpoint, ParsedSetpoint, Pose, SetpointReject, StreamMonitor};
use super::params::Params;
use crate::contract::geometry::Vec3;
use crate::contract::modes::{Mode, ModeDecodeError};
use crate::contract::Profile;
use crate::state::Setpoint;

/// Both clocks, seconds since the server started.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Clock {
    /// Simulated time.
    pub sim_s: f64,
    /// Wall-clock time (tokio's clock: paused in tests).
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
    fn pose(&self) -> Pose {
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
    /// How long setpoints must stream before OFFBOARD is allowed, wall seconds.
    pub offboard_prime_s: f64,
    /// PX4's estimator warm-up, simulated seconds (ArduPilot's is the SIM_EKF_READY_S param).
    pub px4_ekf_ready_s: f64,
}

impl Default for FlightSettings {
    fn default() -> Self {
        Self {
            home_alt_m: 0.0,
            offboard_prime_s: 1.0,
            px4_ekf_ready_s: 1.0,
        }
    }
}

/// What the vehicle is tracking.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Guidance {
    /// Hold a point (on the ground: idle).
    Hold { pos: Vec3, yaw: f64 },
    /// Climb from `z_sp` towards `z_goal` at a ramp, above (x, y).
    Climb {
        xy: [f64; 2],
        z_sp: f64,
        z_goal: f64,
        yaw: f64,
        then_return: bool,
    },
    /// Fly horizontally to `goal` at a ramp, then land (RTL's return leg).
    Return { sp: Vec3, goal: [f64; 2], yaw: f64 },
    /// Descend to the ground at the landing speed.
    Descend { xy: [f64; 2], z_sp: f64, yaw: f64 },
    /// A client's setpoint (OFFBOARD / GUIDED), accepted at `at_wall_s`.
    External { sp: ParsedSetpoint, at_wall_s: f64 },
}

/// Counters the server adds to its run statistics.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct FlightCounters {
    pub setpoints_accepted: u64,
    pub setpoints_rejected: u64,
    pub collisions: u64,
    pub failsafes: u64,
}

/// The autopilot's state machine.
#[derive(Debug, Clone)]
pub struct FlightLogic {
    profile: Profile,
    pub params: Params,
    settings: FlightSettings,
    mode: Mode,
    armed: bool,
    crashed: bool,
    failsafe: bool,
    guidance: Guidance,
    stream: StreamMonitor,
    /// The last accepted setpoint, whatever the mode (PX4 primes on it).
    last_setpoint: Option<ParsedSetpoint>,
    armed_at_wall_s: Option<f64>,
    took_off: bool,
    touched_down_sim_s: Option<f64>,
    boot_sim_s: f64,
    /// Home: where the vehicle booted, updated on every arming (as PX4 and ArduPilot do).
    home_ned_m: Vec3,
    last_sim_s: Option<f64>,
    last_reject_notice_wall_s: f64,
    notices: Vec<Notice>,
    pub counters: FlightCounters,
}

fn notice(severity: MavSeverity, text: impl Into<String>) -> Notice {
    Notice {
        severity,
        text: text.into(),
    }
}

/// Largest take-off altitude above home a NAV_TAKEOFF may ask for, metres. Beyond it (or at
/// ±infinity) the command is refused with the vehicle untouched: 1e9 m is garbage, not a goal.
/// (A finite PX4 altitude *below* home is not garbage: PX4 flies its minimum instead.)
pub const MAX_TAKEOFF_ALT_M: f64 = 1000.0;

/// Within this of the take-off altitude counts as reached, metres.
const TAKEOFF_REACHED_M: f64 = 0.15;
/// Horizontal distance to home at which RTL starts descending, metres.
const RTL_ARRIVED_M: f64 = 0.3;
/// Below this altitude a hold / setpoint target on the ground means "stay idle", metres.
const IDLE_ALT_M: f64 = 0.2;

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
            stream: StreamMonitor::new(settings.offboard_prime_s),
            last_setpoint: None,
            armed_at_wall_s: None,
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
        if self.profile == Profile::ArduPilot {
            // ArduCopter always reports stabilize + manual input; guided for autonomous modes.
            base |= MavModeFlag::MAV_MODE_FLAG_STABILIZE_ENABLED
                | MavModeFlag::MAV_MODE_FLAG_MANUAL_INPUT_ENABLED;
            if matches!(self.mode, Mode::Guided | Mode::Rtl | Mode::Land) {
                base |= MavModeFlag::MAV_MODE_FLAG_GUIDED_ENABLED;
            }
        }
        if self.armed {
            base |= MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED;
        }
        let status = if self.crashed || self.failsafe {
            MavState::MAV_STATE_CRITICAL
        } else if self.armed {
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

    fn is_taking_off(&self) -> bool {
        matches!(self.mode, Mode::Takeoff | Mode::Guided)
            && matches!(
                self.guidance,
                Guidance::Climb {
                    then_return: false,
                    ..
                }
            )
    }

    fn set_mode(&mut self, mode: Mode, v: &VehicleView) {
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
            Mode::Manual | Mode::Position | Mode::Hold | Mode::Brake | Mode::Guided => hold,
            Mode::Takeoff => self.climb_to(v, self.params.takeoff_alt_m(), false),
            Mode::Land => Guidance::Descend {
                xy: [v.pos_ned_m.x, v.pos_ned_m.y],
                z_sp: v.pos_ned_m.z,
                yaw: v.yaw_rad,
            },
            Mode::Rtl => {
                let alt = self.params.rtl_alt_m().max(-v.pos_ned_m.z);
                self.climb_to(v, alt, true)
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

    fn climb_to(&self, v: &VehicleView, alt_m: f64, then_return: bool) -> Guidance {
        Guidance::Climb {
            xy: [v.pos_ned_m.x, v.pos_ned_m.y],
            z_sp: v.pos_ned_m.z,
            z_goal: -alt_m,
            yaw: v.yaw_rad,
            then_return,
        }
    }

    fn needs_position(mode: Mode) -> bool {
        matches!(
            mode,
            Mode::Position
                | Mode::Hold
                | Mode::Brake
                | Mode::Guided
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
                return MavResult::MAV_RESULT_DENIED;
            }
        };
        if mode == self.mode && !self.failsafe {
            return MavResult::MAV_RESULT_ACCEPTED;
        }
        if self.crashed {
            return MavResult::MAV_RESULT_DENIED;
        }
        if Self::needs_position(mode) && !self.ekf_ready(clock) {
            self.notices.push(notice(
                MavSeverity::MAV_SEVERITY_WARNING,
                format!(
                    "Mode change to {} failed: requires position",
                    mode.name(self.profile)
                ),
            ));
            return MavResult::MAV_RESULT_DENIED;
        }
        match mode {
            Mode::Offboard if !self.stream.primed(clock.wall_s) => {
                self.notices.push(notice(
                    MavSeverity::MAV_SEVERITY_WARNING,
                    "Switching to Offboard is currently not available: no setpoint stream",
                ));
                return MavResult::MAV_RESULT_DENIED;
            }
            Mode::Manual if self.armed && !v.on_ground => return MavResult::MAV_RESULT_DENIED,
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
            // ArduPilot arms before its EKF has an absolute position (seen on a real SITL);
            // the trap is that NAV_TAKEOFF then fails.
            Some("estimator not ready")
        } else {
            None
        };
        if let Some(r) = reason {
            self.notices.push(notice(
                MavSeverity::MAV_SEVERITY_CRITICAL,
                format!("Arming denied: {r}"),
            ));
            return MavResult::MAV_RESULT_DENIED;
        }
        self.armed = true;
        self.home_ned_m = v.pos_ned_m;
        self.armed_at_wall_s = Some(clock.wall_s);
        self.took_off = false;
        self.touched_down_sim_s = None;
        self.guidance = Guidance::Hold {
            pos: v.pos_ned_m,
            yaw: v.yaw_rad,
        };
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

    fn disarm(&mut self, why: &str) {
        if self.armed {
            self.armed = false;
            self.armed_at_wall_s = None;
            self.touched_down_sim_s = None;
            self.notices.push(notice(
                MavSeverity::MAV_SEVERITY_INFO,
                format!("Disarmed{why}"),
            ));
        }
    }

    fn takeoff(&mut self, param7: f32, clock: Clock, v: &VehicleView) -> MavResult {
        if !self.armed || self.crashed {
            self.notices.push(notice(
                MavSeverity::MAV_SEVERITY_WARNING,
                "Takeoff denied: disarmed",
            ));
            return MavResult::MAV_RESULT_DENIED;
        }
        let rel_m = match self.profile {
            Profile::Px4 => param7 as f64 - self.settings.home_alt_m,
            Profile::ArduPilot => param7 as f64,
        };
        if param7.is_infinite() || (param7.is_finite() && rel_m.abs() > MAX_TAKEOFF_ALT_M) {
            self.notices.push(notice(
                MavSeverity::MAV_SEVERITY_WARNING,
                format!("Takeoff denied: altitude {param7} out of range"),
            ));
            return match self.profile {
                Profile::Px4 => MavResult::MAV_RESULT_DENIED,
                Profile::ArduPilot => MavResult::MAV_RESULT_FAILED,
            };
        }
        match self.profile {
            Profile::Px4 => {
                if !self.ekf_ready(clock) {
                    return MavResult::MAV_RESULT_DENIED;
                }
                let min_alt = self.params.takeoff_alt_m();
                let alt = if param7.is_finite() {
                    let rel = param7 as f64 - self.settings.home_alt_m;
                    if rel < min_alt {
                        self.notices.push(notice(
                            MavSeverity::MAV_SEVERITY_WARNING,
                            format!("Using minimum takeoff altitude: {min_alt:.2} m"),
                        ));
                        min_alt
                    } else {
                        rel
                    }
                } else {
                    min_alt
                };
                self.mode = Mode::Takeoff;
                self.failsafe = false;
                self.guidance = self.climb_to(v, alt, false);
                self.notices
                    .push(notice(MavSeverity::MAV_SEVERITY_INFO, "Takeoff"));
                MavResult::MAV_RESULT_ACCEPTED
            }
            Profile::ArduPilot => {
                let fail = |s: &mut Self, why: &str| {
                    s.notices.push(notice(
                        MavSeverity::MAV_SEVERITY_WARNING,
                        format!("Takeoff failed: {why}"),
                    ));
                    MavResult::MAV_RESULT_FAILED
                };
                if self.mode != Mode::Guided {
                    return fail(self, "not in GUIDED");
                }
                if !self.ekf_ready(clock) {
                    return fail(self, "need position estimate");
                }
                if !v.on_ground || self.took_off {
                    return fail(self, "already flying");
                }
                let alt = if param7.is_finite() && param7 > 0.0 {
                    param7 as f64
                } else if param7.is_finite() {
                    return fail(self, "altitude must be > 0");
                } else {
                    self.params.takeoff_alt_m()
                };
                self.guidance = self.climb_to(v, alt, false);
                self.notices
                    .push(notice(MavSeverity::MAV_SEVERITY_INFO, "Takeoff started"));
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
                    MavResult::MAV_RESULT_DENIED
                } else {
                    self.disarm(if force { " (forced)" } else { "" });
                    MavResult::MAV_RESULT_ACCEPTED
                }
            }
            FlightCommand::Takeoff { param7 } => self.takeoff(param7, clock, v),
            FlightCommand::Land => self.request_mode(Ok(Mode::Land), clock, v),
            FlightCommand::ReturnToLaunch => self.request_mode(Ok(Mode::Rtl), clock, v),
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

    fn offboard_loss(&mut self, v: &VehicleView) {
        let action = self.params.offboard_loss_action();
        let (mode, name) = match action {
            3 => (Some(Mode::Rtl), "Return"),
            4 => (Some(Mode::Land), "Land"),
            5 => (Some(Mode::Hold), "Hold"),
            6 | 7 => (None, "Disarm"),
            _ => (Some(Mode::Position), "Position"),
        };
        self.counters.failsafes += 1;
        self.notices.push(notice(
            MavSeverity::MAV_SEVERITY_WARNING,
            format!("Failsafe: offboard signal lost, activating {name}"),
        ));
        match mode {
            Some(m) => self.set_mode(m, v),
            None => self.disarm(" (failsafe)"),
        }
        self.failsafe = true;
    }

    /// One control step at `clock`: failsafes, sequences, auto-disarm. Returns what the sim
    /// should do until the next call.
    pub fn update(&mut self, clock: Clock, v: &VehicleView) -> Actuation {
        let dt = self
            .last_sim_s
            .map(|t| (clock.sim_s - t).clamp(0.0, 0.1))
            .unwrap_or(0.0);
        self.last_sim_s = Some(clock.sim_s);

        if v.crashed && !self.crashed {
            self.crashed = true;
            self.counters.collisions += 1;
            self.notices.push(notice(
                MavSeverity::MAV_SEVERITY_CRITICAL,
                // <= 50 characters: the STATUSTEXT field.
                format!(
                    "Collision: crashed at N {:.1} E {:.1} alt {:.1} m",
                    v.pos_ned_m.x, v.pos_ned_m.y, -v.pos_ned_m.z
                ),
            ));
            self.disarm(" (crash)");
        }
        let idle = Actuation {
            motors_on: false,
            setpoint: Setpoint {
                pos_ned_m: Some(v.pos_ned_m),
                yaw_rad: Some(v.yaw_rad),
                ..Default::default()
            },
        };
        if !self.armed || self.crashed {
            return idle;
        }

        if !v.on_ground {
            self.took_off = true;
            self.touched_down_sim_s = None;
        }
        // Auto-disarm: armed but never took off (waits for the client: wall clock).
        let climbing = matches!(self.guidance, Guidance::Climb { .. });
        if !self.took_off && !climbing && v.on_ground {
            let wants_up = matches!(self.guidance, Guidance::External { sp, .. }
                if self.profile == Profile::Px4 && Self::external_lifts(&sp, v));
            if let (Some(limit), Some(at)) =
                (self.params.disarm_preflight_s(), self.armed_at_wall_s)
            {
                if !wants_up && clock.wall_s - at > limit {
                    self.disarm(": not taken off");
                    return idle;
                }
            }
        }
        // Landed after flying: disarm after the land delay (the vehicle's own: sim time).
        if self.took_off && v.on_ground && !climbing {
            let since = *self.touched_down_sim_s.get_or_insert(clock.sim_s);
            if let Some(limit) = self.params.disarm_land_s() {
                if clock.sim_s - since >= limit {
                    self.disarm(": landed");
                    if matches!(self.mode, Mode::Land | Mode::Rtl | Mode::Takeoff) {
                        self.mode = boot_mode_after_land(self.profile);
                        self.guidance = Guidance::Hold {
                            pos: v.pos_ned_m,
                            yaw: v.yaw_rad,
                        };
                    }
                    return idle;
                }
            }
        }
        // Offboard loss (waits for the client: wall clock).
        if self.mode == Mode::Offboard
            && self
                .stream
                .lost(clock.wall_s, self.params.offboard_loss_s())
        {
            self.offboard_loss(v);
            if !self.armed {
                return idle;
            }
        }

        let act = self.guide(dt, clock, v);
        // Armed on the ground with nothing asking to lift: spool idle (motors stopped here).
        if v.on_ground && !self.lifting(&act.setpoint, v) {
            return Actuation {
                motors_on: false,
                ..act
            };
        }
        act
    }

    fn external_lifts(sp: &ParsedSetpoint, v: &VehicleView) -> bool {
        let s = &sp.setpoint;
        s.pos_ned_m
            .is_some_and(|p| -p.z > IDLE_ALT_M && p.z < v.pos_ned_m.z - 0.05)
            || s.vel_ned_mps.is_some_and(|vel| vel.z < -0.05)
            || s.acc_ned_mps2.is_some_and(|a| a.z < -0.05)
    }

    fn lifting(&self, sp: &Setpoint, v: &VehicleView) -> bool {
        match self.guidance {
            Guidance::Climb { .. } => true,
            Guidance::External { sp: ext, .. } => {
                // ArduPilot GUIDED does not take off on a setpoint: NAV_TAKEOFF first.
                self.profile == Profile::Px4 && Self::external_lifts(&ext, v)
            }
            Guidance::Return { .. } => true,
            Guidance::Hold { .. } | Guidance::Descend { .. } => sp
                .pos_ned_m
                .is_some_and(|p| -p.z > IDLE_ALT_M && p.z < v.pos_ned_m.z - 0.05),
        }
    }

    fn guide(&mut self, dt: f64, clock: Clock, v: &VehicleView) -> Actuation {
        let on = |setpoint: Setpoint| Actuation {
            motors_on: true,
            setpoint,
        };
        match self.guidance {
            Guidance::Hold { pos, yaw } => on(Setpoint {
                pos_ned_m: Some(pos),
                yaw_rad: Some(yaw),
                ..Default::default()
            }),
            Guidance::Climb {
                xy,
                z_sp,
                z_goal,
                yaw,
                then_return,
            } => {
                let speed = if then_return {
                    self.params.climb_speed_mps()
                } else {
                    self.params.takeoff_speed_mps()
                };
                let z_next = if z_goal < z_sp {
                    (z_sp - speed * dt).max(z_goal)
                } else {
                    (z_sp + speed * dt).min(z_goal)
                };
                let done = (z_next - z_goal).abs() < 1e-9
                    && (v.pos_ned_m.z - z_goal).abs() < TAKEOFF_REACHED_M;
                if done {
                    let pos = Vec3::new(xy[0], xy[1], z_goal);
                    if then_return {
                        self.guidance = Guidance::Return {
                            sp: pos,
                            goal: [self.home_ned_m.x, self.home_ned_m.y],
                            yaw,
                        };
                    } else {
                        self.notices
                            .push(notice(MavSeverity::MAV_SEVERITY_INFO, "Takeoff complete"));
                        self.guidance = Guidance::Hold { pos, yaw };
                        if self.mode == Mode::Takeoff {
                            self.mode = Mode::Hold;
                        }
                    }
                } else {
                    self.guidance = Guidance::Climb {
                        xy,
                        z_sp: z_next,
                        z_goal,
                        yaw,
                        then_return,
                    };
                }
                let climbing = (z_next - z_goal).abs() > 1e-9;
                on(Setpoint {
                    pos_ned_m: Some(Vec3::new(xy[0], xy[1], z_next)),
                    vel_ned_mps: Some(Vec3::new(
                        0.0,
                        0.0,
                        if climbing {
                            -speed.copysign(z_sp - z_goal)
                        } else {
                            0.0
                        },
                    )),
                    yaw_rad: Some(yaw),
                    ..Default::default()
                })
            }
            Guidance::Return { sp, goal, yaw } => {
                let to = nalgebra::Vector2::new(goal[0] - sp.x, goal[1] - sp.y);
                let step = self.params.cruise_mps() * dt;
                let next = if to.norm() <= step {
                    Vec3::new(goal[0], goal[1], sp.z)
                } else {
                    let d = to.normalize() * step;
                    Vec3::new(sp.x + d.x, sp.y + d.y, sp.z)
                };
                let horiz =
                    nalgebra::Vector2::new(goal[0] - v.pos_ned_m.x, goal[1] - v.pos_ned_m.y);
                if next.x == goal[0] && next.y == goal[1] && horiz.norm() < RTL_ARRIVED_M {
                    self.guidance = Guidance::Descend {
                        xy: goal,
                        z_sp: sp.z,
                        yaw,
                    };
                } else {
                    self.guidance = Guidance::Return {
                        sp: next,
                        goal,
                        yaw,
                    };
                }
                on(Setpoint {
                    pos_ned_m: Some(next),
                    yaw_rad: Some(yaw),
                    ..Default::default()
                })
            }
            Guidance::Descend { xy, z_sp, yaw } => {
                let speed = self.params.land_speed_mps();
                // The ramp never runs more than a metre below the vehicle (it is on the floor).
                let z_next = (z_sp + speed * dt).min(v.pos_ned_m.z + 1.0);
                self.guidance = Guidance::Descend {
                    xy,
                    z_sp: z_next,
                    yaw,
                };
                on(Setpoint {
                    pos_ned_m: Some(Vec3::new(xy[0], xy[1], z_next)),
                    vel_ned_mps: Some(Vec3::new(0.0, 0.0, speed)),
                    yaw_rad: Some(yaw),
                    ..Default::default()
                })
            }
            Guidance::External { sp, at_wall_s } => {
                // ArduPilot: a velocity / acceleration target stops after GUID_TIMEOUT.
                if self.profile == Profile::ArduPilot
                    && sp.velocity_only
                    && clock.wall_s - at_wall_s > self.params.guided_timeout_s()
                {
                    self.guidance = Guidance::Hold {
                        pos: v.pos_ned_m,
                        yaw: v.yaw_rad,
                    };
                    return self.guide(dt, clock, v);
                }
                let mut s = sp.setpoint;
                let vmax = self.params.xy_vel_max_mps();
                if let Some(vel) = s.vel_ned_mps.as_mut() {
                    let h = (vel.x * vel.x + vel.y * vel.y).sqrt();
                    if h > vmax {
                        vel.x *= vmax / h;
                        vel.y *= vmax / h;
                    }
                }
                if s.yaw_rad.is_none() && s.yaw_rate_radps.is_none() {
                    s.yaw_rad = Some(v.yaw_rad);
                }
                on(s)
            }
        }
    }
}

/// The mode each firmware boots in: PX4 Hold (no RC: QGroundControl shows "Hold"), ArduCopter
/// STABILIZE.
pub fn boot_mode(profile: Profile) -> Mode {
    match profile {
        Profile::Px4 => Mode::Hold,
        Profile::ArduPilot => Mode::Manual,
    }
}

/// The mode after an automatic landing disarms: PX4 stays in its land mode family (Hold);
/// ArduPilot stays in LAND.
fn boot_mode_after_land(profile: Profile) -> Mode {
    match profile {
        Profile::Px4 => Mode::Hold,
        Profile::ArduPilot => Mode::Land,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mavlink::dialects::ardupilotmega::{
        MavFrame, PositionTargetTypemask, SET_POSITION_TARGET_LOCAL_NED_DATA,
    };

    fn ground() -> VehicleView {
        VehicleView {
            pos_ned_m: Vec3::new(0.0, 0.0, 0.0),
            vel_ned_mps: Vec3::zeros(),
            yaw_rad: 0.0,
            on_ground: true,
            crashed: false,
        }
    }
    fn air(z: f64) -> VehicleView {
        VehicleView {
            pos_ned_m: Vec3::new(0.0, 0.0, z),
            on_ground: false,
            ..ground()
        }
    }
    fn at(sim_s: f64, wall_s: f64) -> Clock {
        Clock { sim_s, wall_s }
    }
    fn px4() -> FlightLogic {
        FlightLogic::new(
            Params::defaults(Profile::Px4),
            FlightSettings::default(),
            0.0,
            &ground(),
        )
    }
    fn ap() -> FlightLogic {
        FlightLogic::new(
            Params::defaults(Profile::ArduPilot),
            FlightSettings::default(),
            0.0,
            &ground(),
        )
    }
    fn sp(x: f32, y: f32, z: f32) -> SET_POSITION_TARGET_LOCAL_NED_DATA {
        SET_POSITION_TARGET_LOCAL_NED_DATA {
            x,
            y,
            z,
            type_mask: PositionTargetTypemask::from_bits_retain(0x09F8),
            coordinate_frame: MavFrame::MAV_FRAME_LOCAL_NED,
            ..Default::default()
        }
    }
    const OFFBOARD: FlightCommand = FlightCommand::SetMode {
        base: 1.0,
        custom: 6.0,
        sub: 0.0,
    };

    #[test]
    fn px4_arming_waits_for_the_estimator_and_ground() {
        let mut f = px4();
        assert_eq!(
            f.command(FlightCommand::Arm { force: false }, at(0.5, 0.5), &ground()),
            MavResult::MAV_RESULT_DENIED
        );
        assert_eq!(
            f.command(
                FlightCommand::Arm { force: false },
                at(2.0, 2.0),
                &air(-5.0)
            ),
            MavResult::MAV_RESULT_DENIED
        );
        assert_eq!(
            f.command(FlightCommand::Arm { force: false }, at(2.0, 2.0), &ground()),
            MavResult::MAV_RESULT_ACCEPTED
        );
        assert!(f.armed());
        assert_eq!(f.heartbeat().1.bits(), 129);
    }

    #[test]
    fn disarm_in_air_needs_force() {
        let mut f = px4();
        f.command(FlightCommand::Arm { force: false }, at(2.0, 2.0), &ground());
        assert_eq!(
            f.command(
                FlightCommand::Disarm { force: false },
                at(3.0, 3.0),
                &air(-3.0)
            ),
            MavResult::MAV_RESULT_DENIED
        );
        assert!(f.armed());
        assert_eq!(
            f.command(
                FlightCommand::Disarm { force: true },
                at(3.0, 3.0),
                &air(-3.0)
            ),
            MavResult::MAV_RESULT_ACCEPTED
        );
        assert!(!f.armed());
    }

    #[test]
    fn px4_takeoff_nan_uses_mis_takeoff_alt_and_ends_in_hold() {
        // GIVEN an armed PX4 with MIS_TAKEOFF_ALT = 4
        let mut f = px4();
        f.params.set("MIS_TAKEOFF_ALT", 4.0).unwrap();
        f.command(FlightCommand::Arm { force: false }, at(2.0, 2.0), &ground());
        // WHEN NAV_TAKEOFF comes with NaN altitude (as MAVSDK sends it)
        let r = f.command(
            FlightCommand::Takeoff { param7: f32::NAN },
            at(2.0, 2.0),
            &ground(),
        );
        assert_eq!(r, MavResult::MAV_RESULT_ACCEPTED);
        assert_eq!(f.mode(), Mode::Takeoff);
        // THEN the ramp climbs towards 4 m, motors on
        let mut z_sp = 0.0;
        for k in 1..=500 {
            let a = f.update(at(2.0 + 0.01 * k as f64, 2.0 + 0.01 * k as f64), &ground());
            z_sp = a.setpoint.pos_ned_m.unwrap().z;
            assert!(a.motors_on);
        }
        assert!((z_sp + 4.0).abs() < 1e-9, "{z_sp}");
        // AND reaching it switches to Hold
        f.update(at(8.0, 8.0), &air(-4.0));
        assert_eq!(f.mode(), Mode::Hold);
    }

    #[test]
    fn offboard_is_refused_without_a_stream_and_accepted_after() {
        let mut f = px4();
        f.command(FlightCommand::Arm { force: false }, at(2.0, 2.0), &ground());
        assert_eq!(
            f.command(OFFBOARD, at(2.0, 2.0), &ground()),
            MavResult::MAV_RESULT_DENIED
        );
        for k in 0..=24 {
            let t = 2.0 + 0.05 * k as f64;
            f.setpoint(&sp(0.0, 0.0, -2.0), at(t, t), &ground())
                .unwrap();
        }
        assert_eq!(
            f.command(OFFBOARD, at(3.2, 3.2), &ground()),
            MavResult::MAV_RESULT_ACCEPTED
        );
        let a = f.update(at(3.21, 3.21), &ground());
        assert!(a.motors_on, "a setpoint above ground lifts off in OFFBOARD");
        assert_eq!(a.setpoint.pos_ned_m, Some(Vec3::new(0.0, 0.0, -2.0)));
    }

    #[test]
    fn offboard_loss_falls_back_per_com_obl_rc_act_on_the_wall_clock() {
        let mut f = px4();
        f.params.set("COM_OBL_RC_ACT", 4.0).unwrap(); // Land
        f.command(FlightCommand::Arm { force: false }, at(2.0, 2.0), &ground());
        for k in 0..=24 {
            let t = 2.0 + 0.05 * k as f64;
            f.setpoint(&sp(0.0, 0.0, -2.0), at(t, t), &ground())
                .unwrap();
        }
        f.command(OFFBOARD, at(3.2, 3.2), &ground());
        // Much simulated time passes (speedup), little wall time: no failsafe.
        f.update(at(50.0, 3.9), &air(-2.0));
        assert_eq!(f.mode(), Mode::Offboard);
        // 1 s of wall time without setpoints: Land, failsafe flagged, STATUSTEXT.
        f.update(at(51.0, 4.3), &air(-2.0));
        assert_eq!(f.mode(), Mode::Land);
        assert!(f.failsafe());
        assert_eq!(f.heartbeat().2, MavState::MAV_STATE_CRITICAL);
        assert!(f
            .take_notices()
            .iter()
            .any(|n| n.text.contains("offboard signal lost")));
    }

    #[test]
    fn setpoints_do_not_act_outside_offboard() {
        let mut f = px4();
        f.command(FlightCommand::Arm { force: false }, at(2.0, 2.0), &ground());
        f.setpoint(&sp(9.0, 9.0, -9.0), at(2.0, 2.0), &ground())
            .unwrap();
        let a = f.update(at(2.01, 2.01), &ground());
        assert!(!a.motors_on);
    }

    #[test]
    fn ardupilot_takeoff_refused_before_ekf_ready_and_disarms_if_idle() {
        // GIVEN ArduPilot with a 5 s EKF warm-up, armed in GUIDED at t = 1 s... GUIDED needs
        // position, so it is refused first
        let mut f = ap();
        assert_eq!(
            f.command(
                FlightCommand::SetMode {
                    base: 1.0,
                    custom: 4.0,
                    sub: 0.0
                },
                at(1.0, 1.0),
                &ground()
            ),
            MavResult::MAV_RESULT_DENIED
        );
        assert_eq!(
            f.command(FlightCommand::Arm { force: false }, at(1.0, 1.0), &ground()),
            MavResult::MAV_RESULT_ACCEPTED
        );
        // WHEN take-off is asked in STABILIZE: FAILED
        assert_eq!(
            f.command(
                FlightCommand::Takeoff { param7: 3.0 },
                at(1.5, 1.5),
                &ground()
            ),
            MavResult::MAV_RESULT_FAILED
        );
        // AND after 10 s of wall time without taking off it disarms
        f.update(at(11.5, 11.5), &ground());
        assert!(!f.armed());
        // WHEN the EKF is ready, GUIDED + arm + take-off works
        assert_eq!(
            f.command(
                FlightCommand::SetMode {
                    base: 1.0,
                    custom: 4.0,
                    sub: 0.0
                },
                at(12.0, 12.0),
                &ground()
            ),
            MavResult::MAV_RESULT_ACCEPTED
        );
        f.command(
            FlightCommand::Arm { force: false },
            at(12.0, 12.0),
            &ground(),
        );
        assert_eq!(
            f.command(
                FlightCommand::Takeoff { param7: 3.0 },
                at(12.0, 12.0),
                &ground()
            ),
            MavResult::MAV_RESULT_ACCEPTED
        );
        assert_eq!(f.heartbeat().0, 4);
    }

    #[test]
    fn ardupilot_velocity_target_times_out_after_3s() {
        let mut f = ap();
        let c = at(6.0, 6.0);
        f.command(
            FlightCommand::SetMode {
                base: 1.0,
                custom: 4.0,
                sub: 0.0,
            },
            c,
            &ground(),
        );
        f.command(FlightCommand::Arm { force: false }, c, &ground());
        f.command(FlightCommand::Takeoff { param7: 3.0 }, c, &ground());
        for k in 1..=300 {
            let t = 6.0 + 0.01 * k as f64;
            f.update(at(t, t), &air(-3.0));
        }
        assert!(!f.is_taking_off(), "take-off complete");
        let mut vel = sp(0.0, 0.0, 0.0);
        vel.type_mask = PositionTargetTypemask::from_bits_retain(0x0DC7);
        vel.vx = 1.0;
        f.setpoint(&vel, at(9.0, 9.0), &air(-3.0)).unwrap();
        let a = f.update(at(9.1, 9.1), &air(-3.0));
        assert_eq!(a.setpoint.vel_ned_mps, Some(Vec3::new(1.0, 0.0, 0.0)));
        let b = f.update(at(12.2, 12.2), &air(-3.0));
        assert_eq!(b.setpoint.vel_ned_mps, None, "stopped: holding position");
        assert!(b.setpoint.pos_ned_m.is_some());
    }

    #[test]
    fn collision_disarms_counts_and_says_so() {
        let mut f = px4();
        f.command(FlightCommand::Arm { force: false }, at(2.0, 2.0), &ground());
        f.command(
            FlightCommand::Takeoff { param7: f32::NAN },
            at(2.0, 2.0),
            &ground(),
        );
        let mut v = air(-2.0);
        v.crashed = true;
        let a = f.update(at(4.0, 4.0), &v);
        assert!(!a.motors_on && !f.armed() && f.crashed());
        assert_eq!(f.counters.collisions, 1);
        assert!(f
            .take_notices()
            .iter()
            .any(|n| n.text.starts_with("Collision")));
        // A crashed vehicle cannot be armed until rebooted.
        assert_eq!(
            f.command(FlightCommand::Arm { force: false }, at(5.0, 5.0), &ground()),
            MavResult::MAV_RESULT_DENIED
        );
        f.update(at(6.0, 6.0), &v);
        assert_eq!(f.counters.collisions, 1, "counted once");
    }

    #[test]
    fn land_disarms_after_touchdown_in_sim_time() {
        let mut f = px4();
        f.command(FlightCommand::Arm { force: false }, at(2.0, 2.0), &ground());
        f.command(
            FlightCommand::Takeoff { param7: f32::NAN },
            at(2.0, 2.0),
            &ground(),
        );
        f.update(at(3.0, 3.0), &air(-2.5));
        f.command(FlightCommand::Land, at(3.0, 3.0), &air(-2.5));
        assert_eq!(
            f.landed_state(&air(-2.0)),
            MavLandedState::MAV_LANDED_STATE_LANDING
        );
        f.update(at(10.0, 10.0), &ground());
        assert!(f.armed());
        f.update(at(12.1, 10.1), &ground());
        assert!(!f.armed());
    }
}
