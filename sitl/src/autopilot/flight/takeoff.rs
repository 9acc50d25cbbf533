//! NAV_TAKEOFF as each firmware answers it: PX4 (AMSL altitude, MIS_TAKEOFF_ALT minimum,
//! AUTO.TAKEOFF then Hold) and ArduCopter (GUIDED only, armed, landed, EKF ready; metres above
//! home; FAILED otherwise, `ArduCopter/GCS_MAVLink_Copter.cpp` / `mode_guided.cpp`). A part of
//! [`FlightLogic`] kept in its own file so the state machine's file stays readable.

use mavlink::dialects::ardupilotmega::{MavResult, MavSeverity};

use super::guidance::Guidance;
use super::types::notice;
use super::{Clock, FlightLogic, VehicleView, MAX_TAKEOFF_ALT_M};
use crate::contract::modes::Mode;
use crate::contract::Profile;

impl FlightLogic {
    pub(super) fn takeoff(&mut self, param7: f32, clock: Clock, v: &VehicleView) -> MavResult {
        if !self.armed || self.crashed {
            self.notices.push(notice(
                MavSeverity::MAV_SEVERITY_WARNING,
                "Takeoff denied: disarmed",
            ));
            return self.refused();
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
                self.guidance = Guidance::climb_to(v, alt, false);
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
                self.guidance = Guidance::climb_to(v, alt, false);
                self.notices
                    .push(notice(MavSeverity::MAV_SEVERITY_INFO, "Takeoff started"));
                MavResult::MAV_RESULT_ACCEPTED
            }
        }
    }
}
