//! The Q-table as a flight [`Policy`]: the only touch point between flying and the learning
//! code. Perception and action geometry come from the table's own training config (the SAME
//! perception as training, whatever `configs/paper.toml` says today); the flight settings
//! (collision distance, reach tolerances, move timeout) from the config file when one is given,
//! else from the table too.

use std::path::Path;

use qavoid_sitl::config::ConfigError;
use qavoid_sitl::lidar::Scan;

use qavoid_sitl::world::World;

use super::{AutopilotKind, Candidate, Fence, MissionConfig, Policy, Pose, Proposal};
use crate::agent::{Action, ActionConfig, QTable, QTableError};
use crate::config::{PaperConfig, PerceptionConfig};
use crate::perception::state_of;

/// The flight-side settings of a paper config.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FlightSettings {
    /// The paper's collision distance, metres.
    pub collision_distance_m: f64,
    /// The shield's threshold, metres (the collision distance unless the user asks otherwise:
    /// `qavoid fly --shield-distance-m`).
    pub shield_distance_m: f64,
    pub reach_pos_m: f64,
    pub reach_yaw_deg: f64,
    pub move_timeout_s: f64,
}

impl FlightSettings {
    pub fn of(c: &PaperConfig) -> Self {
        Self {
            collision_distance_m: c.reward.d_collision_m,
            shield_distance_m: c.reward.d_collision_m,
            reach_pos_m: c.sim.tolerance_pos_m,
            reach_yaw_deg: c.sim.tolerance_yaw_deg,
            move_timeout_s: c.sim.move_timeout_s,
        }
    }

    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        Ok(Self::of(&PaperConfig::load(path)?))
    }

    /// The mission of flying `world` with these settings, as the demo does: take off to the
    /// world's altitude, `max_decisions` decisions with the shield on inside the world's bounds,
    /// then land. The autopilot kind is a placeholder until the HEARTBEAT says which it is.
    pub fn mission_in(&self, world: &World, max_decisions: Option<u32>) -> MissionConfig {
        MissionConfig {
            autopilot: AutopilotKind::Px4,
            altitude_m: world.altitude_m,
            max_decisions,
            max_duration_s: None,
            arm: true,
            land_at_end: true,
            shield: true,
            collision_distance_m: self.collision_distance_m,
            shield_distance_m: self.shield_distance_m,
            fence: Some(Fence::of_bounds(&world.bounds)),
            reach_pos_m: self.reach_pos_m,
            reach_yaw_deg: self.reach_yaw_deg,
            move_timeout_s: self.move_timeout_s,
        }
    }
}

/// The greedy Q-policy (forward first on ties), with the other actions as fallbacks in
/// order of value for the shield and the geofence.
#[derive(Debug, Clone)]
pub struct QPolicy {
    pub table: QTable,
    perception: PerceptionConfig,
    actions: ActionConfig,
}

impl QPolicy {
    pub fn new(table: QTable) -> Self {
        let perception = table.meta.config.perception.clone();
        let actions = table.meta.config.actions.clone();
        Self {
            table,
            perception,
            actions,
        }
    }

    pub fn load(path: &Path) -> Result<Self, QTableError> {
        Ok(Self::new(QTable::load(path)?))
    }

    /// The training config the table carries.
    pub fn config(&self) -> &PaperConfig {
        &self.table.meta.config
    }

    /// Actions best first: the greedy one (forward first on ties), then by value.
    pub fn ranked(row: &[f64; 3]) -> [Action; 3] {
        let greedy_first = |a: &Action, b: &Action| {
            row[b.index()]
                .total_cmp(&row[a.index()])
                .then(a.index().cmp(&b.index()))
        };
        let mut all = Action::ALL;
        all.sort_by(greedy_first);
        all
    }
}

impl Policy for QPolicy {
    fn propose(&mut self, scan: &Scan, pose: &Pose) -> Proposal {
        let s = state_of(scan, &self.perception);
        let ranked = Self::ranked(self.table.row(s));
        debug_assert_eq!(ranked[0], self.table.greedy(s));
        Proposal {
            state_id: s.id(),
            candidates: ranked
                .iter()
                .map(|a| {
                    let (pos, yaw) = a.next_pose(pose.pos_ned_m, pose.yaw_rad, &self.actions);
                    Candidate {
                        action: a.name(),
                        next: Pose {
                            pos_ned_m: pos,
                            yaw_rad: yaw,
                        },
                    }
                })
                .collect(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ranking_is_greedy_first_and_forward_first_on_ties() {
        use Action::*;
        assert_eq!(QPolicy::ranked(&[0.0, 0.0, 0.0]), [Forward, Left, Right]);
        assert_eq!(QPolicy::ranked(&[0.1, 0.5, 0.5]), [Left, Right, Forward]);
        assert_eq!(QPolicy::ranked(&[-1.0, -2.0, 3.0]), [Right, Forward, Left]);
    }
}
