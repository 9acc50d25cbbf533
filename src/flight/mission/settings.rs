//! The flight-side settings of a paper config ([`FlightSettings`]): collision distance, the
//! shield's threshold, reach tolerances and the move timeout, and the mission a world implies.

use std::path::Path;

use qavoid_sitl::contract::config::ConfigError;
use qavoid_sitl::contract::profile::Profile;

use super::config::MissionConfig;
use crate::config::PaperConfig;
use crate::flight::safety::Fence;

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

    /// The mission of flying with these settings, as the demo does: take off to `altitude_m`,
    /// `max_decisions` decisions with the shield on inside `fence`, then land. The autopilot
    /// kind is a placeholder until the HEARTBEAT says which it is. (A world's mission:
    /// [`crate::offline::env::mission_in`].)
    pub fn mission_at(
        &self,
        altitude_m: f64,
        fence: Option<Fence>,
        max_decisions: Option<u32>,
    ) -> MissionConfig {
        MissionConfig {
            autopilot: Profile::Px4,
            altitude_m,
            max_decisions,
            max_duration_s: None,
            arm: true,
            land_at_end: true,
            shield: true,
            collision_distance_m: self.collision_distance_m,
            shield_distance_m: self.shield_distance_m,
            side_clearance_m: None,
            fence,
            reach_pos_m: self.reach_pos_m,
            reach_yaw_deg: self.reach_yaw_deg,
            move_timeout_s: self.move_timeout_s,
            cruise: None,
        }
    }
}
