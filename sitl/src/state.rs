//! The state types the simulator's parts hand each other: what the controller is asked to track
//! ([`Setpoint`]), the ground truth ([`BodyState`]) and what the controller sees ([`Estimate`]).
//! They sit below the `sim` facade so that dynamics, estimator and control, which `sim` is built
//! from, never import the facade. Plain data, no I/O.

use crate::contract::geometry::{Quat, Vec3};

/// What the controller is asked to track. Unset fields are `None` (NaN only in the MAVLink
/// codec). Position with optional velocity/acceleration feed-forward; or velocity only.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Setpoint {
    pub pos_ned_m: Option<Vec3>,
    pub vel_ned_mps: Option<Vec3>,
    pub acc_ned_mps2: Option<Vec3>,
    pub yaw_rad: Option<f64>,
    pub yaw_rate_radps: Option<f64>,
}

/// Ground-truth rigid-body state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BodyState {
    pub pos_ned_m: Vec3,
    pub vel_ned_mps: Vec3,
    /// Body FRD -> NED.
    pub att: Quat,
    /// Body rates, FRD, rad/s.
    pub rate_frd_radps: Vec3,
}

/// What the controller (and the MAVLink telemetry) sees: truth plus configured noise and drift.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Estimate {
    pub pos_ned_m: Vec3,
    pub vel_ned_mps: Vec3,
    pub att: Quat,
    pub rate_frd_radps: Vec3,
}

impl Setpoint {
    /// The same setpoint with every non-finite field unset.
    pub fn finite_only(self) -> Setpoint {
        let v = |x: Option<Vec3>| x.filter(|v| v.iter().all(|c| c.is_finite()));
        let f = |x: Option<f64>| x.filter(|c| c.is_finite());
        Setpoint {
            pos_ned_m: v(self.pos_ned_m),
            vel_ned_mps: v(self.vel_ned_mps),
            acc_ned_mps2: v(self.acc_ned_mps2),
            yaw_rad: f(self.yaw_rad),
            yaw_rate_radps: f(self.yaw_rate_radps),
        }
    }
}
