//! One decision of a design in the environment, shared by training and evaluation: the pose
//! the agent knows, the scan as the vehicle delivers it, and flying a [`Choice`] (with the
//! shield also watching during a physics move, at the lidar's rate, as flight does).

use qavoid_sitl::lidar::Scan;
use qavoid_sitl::math::Vec3;

use crate::agent::Action;
use crate::config::Fidelity;
use crate::design::policy::Choice;
use crate::design::{ActionDesign, SensorView};
use crate::env::{Env, MoveWatch, Step};
use crate::faults::LIDAR_PERIOD_S;
use crate::mission::{shield_blocked, Pose};

/// The pose the agent plans from: the estimate, at the world's altitude.
pub fn agent_pose(env: &Env) -> Pose {
    let (p, yaw_rad) = env.estimate_pose();
    Pose {
        pos_ned_m: Vec3::new(p.x, p.y, -env.world().altitude_m),
        yaw_rad,
    }
}

/// What one flown choice did.
#[derive(Debug, Clone, Copy)]
pub struct Flown {
    pub step: Step,
    /// The column flown (`None`: the shield's turn in place).
    pub col: Option<usize>,
    /// Shield interventions: a changed choice, plus a stop during the move.
    pub interventions: u32,
}

/// Flies `choice` (`fidelity`: the environment's, for the watch); with `shield_m`, a physics
/// move is also watched and stopped when the way ahead closes (on the delivered scan).
pub fn fly(
    env: &mut Env,
    actions: &ActionDesign,
    choice: Choice,
    fidelity: Fidelity,
    shield_m: Option<f64>,
    view: &mut SensorView,
) -> Flown {
    let (col, next, mut interventions, class) = match choice {
        Choice::Move {
            col,
            next,
            overridden,
        } => (
            Some(col),
            next,
            overridden as u32,
            actions.reward_class(col),
        ),
        // The reward sees a left turn; the move is the flight's turn in place.
        Choice::TurnInPlace(next) => (None, next, 1, Action::Left),
    };
    let step = match (shield_m, fidelity) {
        (Some(d), Fidelity::Physics) => {
            let alt = env.world().altitude_m;
            let stops = &mut interventions;
            let mut on_sample = |_t_s: f64, truth: &Scan, (p, yaw_rad): (Vec3, f64)| {
                let now = Pose {
                    pos_ned_m: Vec3::new(p.x, p.y, -alt),
                    yaw_rad,
                };
                let stop = shield_blocked(view.deliver(truth), &now, &next, d).is_some();
                *stops += stop as u32;
                stop
            };
            env.step_to(
                next.pos_ned_m,
                next.yaw_rad,
                class,
                Some(MoveWatch {
                    period_s: LIDAR_PERIOD_S,
                    on_sample: &mut on_sample,
                }),
            )
        }
        _ => env.step_to(next.pos_ned_m, next.yaw_rad, class, None),
    };
    Flown {
        step,
        col,
        interventions,
    }
}
