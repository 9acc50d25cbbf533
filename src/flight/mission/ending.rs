//! The end of a flight: stop where the vehicle is, then hold (PX4: AUTO.LOITER; ArduPilot
//! holds its last GUIDED target) or land and wait for touchdown.

use super::machine::{Mission, Phase};
use super::rules::*;
use super::types::{Command, Event, Inputs, Outcome, Output};
use qavoid_sitl::contract::profile::Profile;

impl Mission {
    pub(super) fn begin_end(
        &mut self,
        interrupted: bool,
        land: bool,
        inp: &Inputs,
        out: &mut Vec<Output>,
    ) {
        let now = inp.now_s;
        if let Some((pose, _)) = inp.pose {
            if self.in_control {
                // Stop where we are before handing over.
                self.set_target(pose, now);
                self.stream(now, out);
            }
        }
        self.enter(Phase::Ending { land, interrupted }, now, out);
        self.ending(land, interrupted, inp, out);
    }

    pub(super) fn ending(
        &mut self,
        land: bool,
        interrupted: bool,
        inp: &Inputs,
        out: &mut Vec<Output>,
    ) {
        let now = inp.now_s;
        let v = inp.vehicle;
        let waited = now - self.phase_since_s;
        if !land {
            match self.cfg.autopilot {
                Profile::ArduPilot => {
                    // GUIDED holds the last position target without a stream.
                    self.in_control = false;
                    self.finish(
                        Outcome::Completed {
                            interrupted,
                            landed: false,
                        },
                        out,
                    );
                }
                Profile::Px4 => {
                    // OFFBOARD would fail over 1 s after our stream stops: hand over to Hold.
                    if v.companion_mode && waited < END_CONFIRM_TIMEOUT_S {
                        self.in_control = false;
                        self.stream(now, out);
                        self.command(Command::Hold, now, out);
                    } else {
                        if v.companion_mode {
                            out.push(Output::Event(Event::Warning {
                                message: format!(
                                    "the vehicle did not leave OFFBOARD for Hold within {END_CONFIRM_TIMEOUT_S} s; its offboard-loss failsafe will take over"
                                ),
                            }));
                        }
                        self.finish(
                            Outcome::Completed {
                                interrupted,
                                landed: false,
                            },
                            out,
                        );
                    }
                }
            }
            return;
        }
        self.in_control = false;
        if v.companion_mode && v.armed {
            if waited > END_CONFIRM_TIMEOUT_S {
                self.finish(
                    Outcome::Failed {
                        reason: format!(
                            "the vehicle did not switch to land within {END_CONFIRM_TIMEOUT_S} s (still {})",
                            v.mode_name
                        ),
                    },
                    out,
                );
                return;
            }
            if self.cfg.autopilot == Profile::Px4 {
                self.stream(now, out);
            }
            self.command(Command::Land, now, out);
        } else if !v.armed {
            self.finish(
                Outcome::Completed {
                    interrupted,
                    landed: true,
                },
                out,
            );
        } else if waited > LAND_TIMEOUT_S {
            self.finish(
                Outcome::Failed {
                    reason: format!("no touchdown (disarm) within {LAND_TIMEOUT_S} s of landing"),
                },
                out,
            );
        }
    }
}
