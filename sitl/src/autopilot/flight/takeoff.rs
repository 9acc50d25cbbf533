//! NAV_TAKEOFF as each firmware answers it: PX4 (AMSL altitude, MIS_TAKEOFF_ALT minimum,
//! AUTO.TAKEOFF then Hold, also selected while disarmed; DENIED otherwise) and ArduCopter (GUIDED only, armed, landed, EKF
//! ready; metres above home; FAILED otherwise, `ArduCopter/GCS_MAVLink_Copter.cpp` /
//! `mode_guided.cpp`). PURE: what the flight logic knows goes in ([`TakeoffAsk`]), the answer
//! comes out ([`Takeoff`]); `FlightLogic::takeoff` applies it.

use mavlink::dialects::ardupilotmega::{MavResult, MavSeverity};

use super::types::{notice, Notice};
use crate::autopilot::params::Params;
use crate::contract::modes::Mode;
use crate::contract::Profile;

/// Largest take-off altitude above home a NAV_TAKEOFF may ask for, metres. Beyond it (or at
/// ±infinity) the command is refused with the vehicle untouched: 1e9 m is garbage, not a goal.
/// (A finite PX4 altitude *below* home is not garbage: PX4 flies its minimum instead.)
pub const MAX_TAKEOFF_ALT_M: f64 = 1000.0;

/// What a NAV_TAKEOFF is judged on.
pub(super) struct TakeoffAsk<'a> {
    pub profile: Profile,
    pub params: &'a Params,
    /// Home's altitude AMSL, metres (PX4's param7 is AMSL).
    pub home_alt_m: f64,
    pub armed: bool,
    pub crashed: bool,
    pub mode: Mode,
    pub ekf_ready: bool,
    pub on_ground: bool,
    pub took_off: bool,
    pub param7: f32,
}

/// The answer to a NAV_TAKEOFF.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum Takeoff {
    /// Refused with this COMMAND_ACK result (the notice says why).
    Refused(MavResult),
    /// Climb above the current point to `alt_m` above home (PX4 enters AUTO.TAKEOFF).
    Climb { alt_m: f64 },
}

/// Judges a NAV_TAKEOFF; notices (why refused, minimum altitude used, started) go to `notices`.
pub(super) fn judge(a: &TakeoffAsk, notices: &mut Vec<Notice>) -> Takeoff {
    let refused = match a.profile {
        Profile::Px4 => MavResult::MAV_RESULT_DENIED,
        Profile::ArduPilot => MavResult::MAV_RESULT_FAILED,
    };
    // PX4 accepts it disarmed too: it selects AUTO.TAKEOFF and climbs once armed (seen on its
    // SITL, tests/peers/px4_fidelity_probe.py); ArduCopter refuses.
    if a.crashed || (!a.armed && a.profile == Profile::ArduPilot) {
        notices.push(notice(
            MavSeverity::MAV_SEVERITY_WARNING,
            "Takeoff denied: disarmed",
        ));
        return Takeoff::Refused(refused);
    }
    let param7 = a.param7;
    let rel_m = match a.profile {
        Profile::Px4 => param7 as f64 - a.home_alt_m,
        Profile::ArduPilot => param7 as f64,
    };
    if param7.is_infinite() || (param7.is_finite() && rel_m.abs() > MAX_TAKEOFF_ALT_M) {
        notices.push(notice(
            MavSeverity::MAV_SEVERITY_WARNING,
            format!("Takeoff denied: altitude {param7} out of range"),
        ));
        return Takeoff::Refused(refused);
    }
    match a.profile {
        Profile::Px4 => {
            if !a.ekf_ready {
                return Takeoff::Refused(refused);
            }
            let min_alt = a.params.takeoff_alt_m();
            let alt_m = if param7.is_finite() && rel_m >= min_alt {
                rel_m
            } else {
                if param7.is_finite() {
                    notices.push(notice(
                        MavSeverity::MAV_SEVERITY_WARNING,
                        format!("Using minimum takeoff altitude: {min_alt:.2} m"),
                    ));
                }
                min_alt
            };
            notices.push(notice(MavSeverity::MAV_SEVERITY_INFO, "Takeoff"));
            Takeoff::Climb { alt_m }
        }
        Profile::ArduPilot => {
            let why = if a.mode != Mode::Guided {
                Some("not in GUIDED")
            } else if !a.ekf_ready {
                Some("need position estimate")
            } else if !a.on_ground || a.took_off {
                Some("already flying")
            } else if param7.is_finite() && param7 <= 0.0 {
                Some("altitude must be > 0")
            } else {
                None
            };
            if let Some(why) = why {
                notices.push(notice(
                    MavSeverity::MAV_SEVERITY_WARNING,
                    format!("Takeoff failed: {why}"),
                ));
                return Takeoff::Refused(refused);
            }
            let alt_m = if param7.is_finite() {
                param7 as f64
            } else {
                a.params.takeoff_alt_m()
            };
            notices.push(notice(MavSeverity::MAV_SEVERITY_INFO, "Takeoff started"));
            Takeoff::Climb { alt_m }
        }
    }
}
