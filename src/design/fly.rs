//! One decision of a design in the environment, shared by training and evaluation: the pose
//! the agent knows, the scan as the vehicle delivers it, and flying a [`Decision`] of
//! [`crate::safety::choose`] (with the shield also watching during a physics move, at the
//! lidar's rate, as flight does).

use qavoid_sitl::contract::geometry::Vec3;
use qavoid_sitl::contract::scan::Scan;

use crate::agent::actions::Action;
use crate::config::Fidelity;
use crate::design::actions::ActionDesign;
use crate::design::view::SensorView;
use crate::env::{Env, MoveWatch, Step};
use crate::faults::LIDAR_PERIOD_S;
use crate::pose::Pose;
use crate::safety::{Decision, SafetyRules};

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

/// Flies `decision` (`fidelity`: the environment's, for the watch); with a shield in `rules`,
/// a physics move is also watched and stopped when the way ahead closes (on the delivered
/// scan).
pub fn fly(
    env: &mut Env,
    actions: &ActionDesign,
    decision: &Decision,
    fidelity: Fidelity,
    rules: &SafetyRules,
    view: &mut SensorView,
) -> Flown {
    let next = decision.next;
    let col = decision.action.map(|a| a.index);
    // A changed choice (or the turn in place) is one intervention.
    let mut interventions =
        (col.is_none() || decision.shield_override() || decision.fence_override()) as u32;
    // The reward sees a left turn for the turn in place (the move is the flight's).
    let class = col.map_or(Action::Left, |c| actions.reward_class(c));
    let step = match (rules.shield_distance_m, fidelity) {
        (Some(_), Fidelity::Physics) => {
            let alt = env.world().altitude_m;
            let stops = &mut interventions;
            let mut on_sample = |_t_s: f64, truth: &Scan, (p, yaw_rad): (Vec3, f64)| {
                let now = Pose {
                    pos_ned_m: Vec3::new(p.x, p.y, -alt),
                    yaw_rad,
                };
                let stop = rules
                    .stop_during_move(view.deliver(truth), &now, &next)
                    .is_some();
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
