//! One decision in the environment, shared by training and every evaluation (random starts,
//! suites, goals): the pose the agent knows, the scan as the vehicle delivers it (and, in
//! evaluation, under sensor faults: [`MoveSensor`]), and flying a [`Decision`] of
//! [`crate::flight::safety::choose`] (with the shield also watching during a physics move, at the
//! lidar's rate, as flight does). The one place that counts the shield's interventions.

use qavoid_sitl::contract::geometry::Vec3;
use qavoid_sitl::contract::scan::Scan;

use crate::config::Fidelity;
use crate::flight::policy::action_design::ActionDesign;
use crate::flight::policy::actions::Action;
use crate::flight::pose::Pose;
use crate::flight::safety::{Decision, SafetyRules};
use crate::offline::env::{Env, MoveWatch, Step};
use crate::offline::faults::{LidarFaults, LIDAR_PERIOD_S};
use crate::offline::view::SensorView;

/// The pose the agent plans from: the estimate, at the world's altitude.
pub fn agent_pose(env: &Env) -> Pose {
    let (p, yaw_rad) = env.estimate_pose();
    Pose::at_altitude(p, yaw_rad, env.world().altitude_m)
}

/// What the companion sees of the true scan during a move.
pub trait MoveSensor {
    /// The true scan at `t_s` as the companion reads it.
    fn see<'a>(&'a mut self, t_s: f64, truth: &'a Scan) -> &'a Scan;
    /// Whether a move must be watched even with the shield off (e.g. a view stale by
    /// seconds needs the scans of the move).
    fn needs_watch(&self) -> bool {
        false
    }
}

/// The scan as the vehicle delivers it (the table's sensor layout).
impl MoveSensor for SensorView {
    fn see<'a>(&'a mut self, _t_s: f64, truth: &'a Scan) -> &'a Scan {
        self.deliver(truth)
    }
}

/// The scan as delivered, then under evaluation's sensor faults.
pub struct Faulted<'v> {
    pub view: &'v mut SensorView,
    pub lidar: &'v mut LidarFaults,
}

impl MoveSensor for Faulted<'_> {
    fn see<'a>(&'a mut self, t_s: f64, truth: &'a Scan) -> &'a Scan {
        let Faulted { view, lidar } = self;
        lidar.during_move(view.deliver(truth), t_s)
    }
    fn needs_watch(&self) -> bool {
        self.lidar.needs_move_captures()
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
/// a physics move is also watched and stopped when the way ahead closes (on what `sensor`
/// sees). An intervention is a decision the rules changed (a skipped move or the turn in
/// place), plus each stop during a move.
pub fn fly(
    env: &mut Env,
    actions: &ActionDesign,
    decision: &Decision,
    fidelity: Fidelity,
    rules: &SafetyRules,
    sensor: &mut dyn MoveSensor,
) -> Flown {
    let next = decision.next;
    let col = decision.action.map(|a| a.index);
    // A changed choice (or the turn in place) is one intervention.
    let mut interventions =
        (col.is_none() || decision.shield_override() || decision.fence_override()) as u32;
    // The reward sees a left turn for the turn in place (the move is the flight's).
    let class = col.map_or(Action::Left, |c| actions.reward_class(c));
    let watch = rules.shield_distance_m.is_some() || sensor.needs_watch();
    let step = match (watch, fidelity) {
        (true, Fidelity::Physics) => {
            let alt = env.world().altitude_m;
            let stops = &mut interventions;
            let mut on_sample = |t_s: f64, truth: &Scan, (p, yaw_rad): (Vec3, f64)| {
                let now = Pose::at_altitude(p, yaw_rad, alt);
                let stop = rules
                    .stop_during_move(sensor.see(t_s, truth), &now, &next)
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
