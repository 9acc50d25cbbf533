//! Pre-flight and take-off, per autopilot: wait for lidar and position (and a sensor the
//! table can read), then PX4: stream, arm, OFFBOARD; ArduPilot: GUIDED, arm, NAV_TAKEOFF.

use qavoid_sitl::contract::geometry::Vec3;

use super::machine::{Mission, Phase};
use super::rules::*;
use super::types::{Command, Event, Inputs, Outcome, Output};
use crate::flight::policy::proposal::Policy;
use crate::flight::pose::Pose;
use qavoid_sitl::contract::profile::Profile;

impl Mission {
    pub(super) fn preflight(
        &mut self,
        inp: &Inputs,
        policy: &mut dyn Policy,
        out: &mut Vec<Output>,
    ) {
        let now = inp.now_s;
        let pose_ok = matches!(inp.pose, Some((_, age)) if age <= LIDAR_STALE_TIMEOUT_S * 2.0);
        if pose_ok && Self::lidar_fresh(inp) {
            // The sensor the vehicle sends must be one the table can read: refused on the
            // ground, before arming (a table trained on finer sectors than these).
            let (scan, _) = inp.scan.expect("lidar_fresh checked it is Some");
            if let Err(why) = policy.check_scan(scan) {
                self.finish(
                    Outcome::Failed {
                        reason: format!("pre-flight: {why}"),
                    },
                    out,
                );
                return;
            }
            if let Some(message) = policy.scan_warning(scan) {
                out.push(Output::Event(Event::Warning {
                    message: format!("pre-flight: {message}"),
                }));
            }
            let (pose, _) = inp.pose.expect("pose_ok checked it is Some");
            self.origin = Some(pose);
            let alt_target = Pose {
                pos_ned_m: Vec3::new(pose.pos_ned_m.x, pose.pos_ned_m.y, -self.cfg.altitude_m),
                yaw_rad: pose.yaw_rad,
            };
            if self.cfg.autopilot == Profile::Px4 {
                self.set_target(alt_target, now);
            } else {
                self.target = Some(alt_target);
            }
            self.enter(Phase::Takeoff, now, out);
            self.takeoff(inp, out);
        } else if now - self.phase_since_s > PREFLIGHT_TIMEOUT_S {
            const NO_POSITION: &str = "no position (LOCAL_POSITION_NED + ATTITUDE)";
            let what = match (pose_ok, Self::lidar_fresh(inp)) {
                (false, false) => format!("{NO_POSITION} and {NO_LIDAR}"),
                (false, true) => NO_POSITION.to_string(),
                _ => NO_LIDAR.to_string(),
            };
            self.finish(
                Outcome::Failed {
                    reason: format!("pre-flight: {what} within {PREFLIGHT_TIMEOUT_S} s"),
                },
                out,
            );
        }
    }

    pub(super) fn takeoff(&mut self, inp: &Inputs, out: &mut Vec<Output>) {
        let now = inp.now_s;
        let v = inp.vehicle;
        let Some((pose, _)) = inp.pose else { return };
        let origin = self.origin.unwrap_or(pose);
        let climbed_m = origin.pos_ned_m.z - pose.pos_ned_m.z;
        let alt_err_m = (-pose.pos_ned_m.z - self.cfg.altitude_m).abs();
        if now - self.phase_since_s > TAKEOFF_TIMEOUT_S {
            let reason = format!(
                "take-off did not complete within {TAKEOFF_TIMEOUT_S} s (mode {}, {}, altitude {:.1} m of {:.1} m)",
                v.mode_name,
                if v.armed { "armed" } else { "disarmed" },
                -pose.pos_ned_m.z,
                self.cfg.altitude_m
            );
            if self.in_control {
                self.command(Command::Hold, now, out);
            }
            self.finish(Outcome::Failed { reason }, out);
            return;
        }
        match self.cfg.autopilot {
            Profile::Px4 => {
                // Stream first (PX4 refuses OFFBOARD without a fresh setpoint), then arm,
                // then OFFBOARD.
                self.stream(now, out);
                if now - self.phase_since_s >= OFFBOARD_PRESTREAM_S {
                    if !v.armed && self.cfg.arm && !self.in_control {
                        self.command(Command::Arm, now, out);
                    }
                    if v.armed && !v.companion_mode {
                        self.command(Command::SetCompanionMode, now, out);
                    }
                }
                if v.companion_mode && v.armed {
                    self.in_control = true;
                }
            }
            Profile::ArduPilot => {
                // GUIDED first (and again if the RC mode switch overrode it), arm, then
                // NAV_TAKEOFF until the vehicle climbs: it is refused until the EKF is ready,
                // and ArduPilot disarms itself ~10 s after arming on the ground.
                // A vehicle found armed, in GUIDED and already up (a companion restarted in
                // flight) counts as airborne: ArduCopter refuses NAV_TAKEOFF in the air, and the
                // climb from the origin (taken where it hovers) would never come.
                let found_flying = v.armed
                    && v.companion_mode
                    && -origin.pos_ned_m.z > AIRBORNE_M + TAKEOFF_ALT_TOL_M;
                let airborne = climbed_m > AIRBORNE_M || found_flying;
                if !v.companion_mode && !self.in_control {
                    self.command(Command::SetCompanionMode, now, out);
                } else if !v.armed && !airborne && self.cfg.arm && !self.in_control {
                    self.command(Command::Arm, now, out);
                } else if v.companion_mode && v.armed && !airborne {
                    self.command(
                        Command::Takeoff {
                            altitude_m: self.cfg.altitude_m,
                        },
                        now,
                        out,
                    );
                }
                if v.companion_mode && v.armed && airborne {
                    if found_flying {
                        // Take it over where it hovers and fly to the flight's altitude.
                        if !self.in_control {
                            let here = Pose {
                                pos_ned_m: Vec3::new(
                                    pose.pos_ned_m.x,
                                    pose.pos_ned_m.y,
                                    -self.cfg.altitude_m,
                                ),
                                yaw_rad: pose.yaw_rad,
                            };
                            self.set_target(here, now);
                        }
                        self.stream(now, out);
                    }
                    self.in_control = true;
                }
            }
        }
        if self.in_control && alt_err_m < TAKEOFF_ALT_TOL_M {
            self.target = None;
            self.avoid_since_s = now;
            self.last_pos = Some(pose.pos_ned_m);
            self.enter(Phase::Avoid, now, out);
            // Hold here first, so the stream never pauses between take-off and the first move.
            self.set_target(pose, now);
            self.target_since_s = f64::NEG_INFINITY;
        }
    }
}
