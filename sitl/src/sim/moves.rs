//! Event-based moves for the trainer: fly to a pose until reached, timed out or in contact
//! ([`Sim::fly_to`]), or be put there ([`Sim::teleport`]).

use crate::contract::geometry::{wrap_pi, yaw_of, Vec3};

use super::{Setpoint, Sim};

/// When a next pose counts as reached (SPEC: 0.15 m and 5°).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tolerance {
    pub pos_m: f64,
    pub yaw_deg: f64,
}

impl Default for Tolerance {
    fn default() -> Self {
        Self {
            pos_m: 0.15,
            yaw_deg: 5.0,
        }
    }
}

/// How an event-based move ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MoveResult {
    Reached,
    TimedOut,
    Contact,
}

/// The outcome of [`Sim::fly_to`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MoveOutcome {
    pub result: MoveResult,
    /// Simulated time the move took, seconds.
    pub time_s: f64,
}

pub(super) fn finite_pose(p: &Vec3, yaw_rad: f64) -> bool {
    p.iter().all(|v| v.is_finite()) && yaw_rad.is_finite()
}

impl Sim {
    /// Event-based move for the trainer: track the pose until reached (`tol`, judged on the
    /// estimate as a real vehicle would), `timeout_s` elapsed, or physical contact. The vehicle
    /// must be armed (a disarmed vehicle simply times out); a crashed one returns `Contact` at
    /// once.
    pub fn fly_to(
        &mut self,
        pos_ned_m: Vec3,
        yaw_rad: f64,
        tol: &Tolerance,
        timeout_s: f64,
    ) -> MoveOutcome {
        if self.crashed {
            return MoveOutcome {
                result: MoveResult::Contact,
                time_s: 0.0,
            };
        }
        if !finite_pose(&pos_ned_m, yaw_rad) {
            // Cannot be reached; flying towards it would poison the controller.
            return MoveOutcome {
                result: MoveResult::TimedOut,
                time_s: 0.0,
            };
        }
        self.set_setpoint(Setpoint {
            pos_ned_m: Some(pos_ned_m),
            yaw_rad: Some(yaw_rad),
            ..Setpoint::default()
        });
        let dt = self.config.physics_dt_s;
        let max_steps = (timeout_s / dt).ceil().max(0.0) as u64;
        let tol_yaw = tol.yaw_deg.to_radians();
        let contacts0 = self.contacts;
        let mut n = 0u64;
        loop {
            let est = self.estimate();
            // Position first: the heading (trigonometry) is only worked out once close.
            if (est.pos_ned_m - pos_ned_m).norm_squared() <= tol.pos_m * tol.pos_m
                && wrap_pi(yaw_of(&est.att) - yaw_rad).abs() <= tol_yaw
            {
                return MoveOutcome {
                    result: MoveResult::Reached,
                    time_s: n as f64 * dt,
                };
            }
            if n >= max_steps {
                return MoveOutcome {
                    result: MoveResult::TimedOut,
                    time_s: n as f64 * dt,
                };
            }
            self.step();
            n += 1;
            if self.contacts > contacts0 {
                return MoveOutcome {
                    result: MoveResult::Contact,
                    time_s: n as f64 * dt,
                };
            }
        }
    }

    /// Puts the vehicle at a pose, level and at rest, hovering and holding it (kinematic
    /// fidelity: an ideal controller). The path is not swept: contact is judged at the new
    /// pose only (a teleport into an obstacle is a crash). Keeps the armed state.
    pub fn teleport(&mut self, pos_ned_m: Vec3, yaw_rad: f64) {
        if !finite_pose(&pos_ned_m, yaw_rad) {
            tracing::warn!(?pos_ned_m, yaw_rad, "teleport to a non-finite pose ignored");
            return;
        }
        let w = if self.armed {
            self.config.vehicle.hover_motor_speed_radps()
        } else {
            0.0
        };
        self.quad.place(pos_ned_m, yaw_rad, w);
        self.local_steps = 0;
        self.hold_here();
        self.contact_margin_m = f64::NEG_INFINITY;
        self.update_contact();
    }
}
