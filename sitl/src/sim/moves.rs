//! What an event-based move for the trainer is judged by and how it ends ([`super::Sim::fly_to`]).

use crate::contract::geometry::Vec3;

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
