//! What the vehicle tracks ([`Guidance`]): a held point, a take-off or RTL climb, RTL's return
//! leg, a descent, a client's setpoint; how a mode or a mission leg starts one, and whether it
//! lifts the vehicle off the ground. The flight logic steps it each control step.

use crate::autopilot::flight::types::VehicleView;
use crate::autopilot::mission_exec::Leg;
use crate::autopilot::offboard::ParsedSetpoint;
use crate::contract::geometry::Vec3;
use crate::contract::Profile;
use crate::state::Setpoint;

/// Below this altitude a hold / setpoint target on the ground means "stay idle", metres.
const IDLE_ALT_M: f64 = 0.2;

/// What the vehicle is tracking.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum Guidance {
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

impl Guidance {
    /// Climb from where the vehicle is to `alt_m` above the origin (take-off; RTL's first leg
    /// with `then_return`).
    pub(super) fn climb_to(v: &VehicleView, alt_m: f64, then_return: bool) -> Guidance {
        Guidance::Climb {
            xy: [v.pos_ned_m.x, v.pos_ned_m.y],
            z_sp: v.pos_ned_m.z,
            z_goal: -alt_m,
            yaw: v.yaw_rad,
            then_return,
        }
    }

    /// What a mission leg asks for (`rtl_alt_m`: RTL_RETURN_ALT / RTL_ALT, metres).
    pub(super) fn for_leg(leg: Leg, v: &VehicleView, rtl_alt_m: f64) -> Guidance {
        let yaw = v.yaw_rad;
        match leg {
            Leg::Takeoff { xy_ned_m, down_m } => Guidance::Climb {
                xy: xy_ned_m,
                z_sp: v.pos_ned_m.z,
                z_goal: down_m,
                yaw,
                then_return: false,
            },
            // The position controller limits the horizontal speed (MPC_XY_VEL_MAX).
            Leg::GoTo { pos_ned_m } => Guidance::Hold {
                pos: pos_ned_m,
                yaw,
            },
            Leg::Land { xy_ned_m } => Guidance::Descend {
                xy: xy_ned_m,
                z_sp: v.pos_ned_m.z,
                yaw,
            },
            Leg::ReturnToLaunch => Guidance::climb_to(v, rtl_alt_m.max(-v.pos_ned_m.z), true),
            Leg::Hold => Guidance::Hold {
                pos: v.pos_ned_m,
                yaw,
            },
        }
    }

    /// Whether tracking `sp` (what this guidance produced) takes the landed vehicle off the
    /// ground; if not, the motors idle.
    pub(super) fn lifting(&self, profile: Profile, sp: &Setpoint, v: &VehicleView) -> bool {
        match self {
            Guidance::Climb { .. } => true,
            Guidance::External { sp: ext, .. } => {
                // ArduPilot GUIDED does not take off on a setpoint: NAV_TAKEOFF first.
                profile == Profile::Px4 && external_lifts(ext, v)
            }
            Guidance::Return { .. } => true,
            Guidance::Hold { .. } | Guidance::Descend { .. } => sp
                .pos_ned_m
                .is_some_and(|p| -p.z > IDLE_ALT_M && p.z < v.pos_ned_m.z - 0.05),
        }
    }
}

/// Whether a client's setpoint asks to climb off the ground (PX4 takes off on it).
pub(super) fn external_lifts(sp: &ParsedSetpoint, v: &VehicleView) -> bool {
    let s = &sp.setpoint;
    s.pos_ned_m
        .is_some_and(|p| -p.z > IDLE_ALT_M && p.z < v.pos_ned_m.z - 0.05)
        || s.vel_ned_mps.is_some_and(|vel| vel.z < -0.05)
        || s.acc_ned_mps2.is_some_and(|a| a.z < -0.05)
}
