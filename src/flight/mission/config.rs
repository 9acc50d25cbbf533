//! What a mission is asked to do: which autopilot, how high, how long, which safety rules
//! (validated by the command before). Apart from the state machine so that the settings
//! builder (`settings`) and the machine (`mod.rs`) both read it without importing each other.

use qavoid_sitl::contract::profile::Profile;

use super::cruise::CruiseSettings;
use crate::flight::safety::{Fence, SafetyRules};

/// The mission's settings (validated by the command before).
#[derive(Debug, Clone, PartialEq)]
pub struct MissionConfig {
    /// Which autopilot is on the other end (from its HEARTBEAT): the contract's profile.
    pub autopilot: Profile,
    /// Take-off altitude above the local origin, metres.
    pub altitude_m: f64,
    /// Stop after this many decisions.
    pub max_decisions: Option<u32>,
    /// Stop after this long in the avoidance loop, seconds.
    pub max_duration_s: Option<f64>,
    /// Arm the vehicle (false: wait for the pilot to arm it).
    pub arm: bool,
    pub land_at_end: bool,
    pub shield: bool,
    /// The paper's collision distance, metres (1.2).
    pub collision_distance_m: f64,
    /// The shield's threshold, metres: a return nearer than this ahead blocks a move. The
    /// paper's collision distance by default; larger keeps a margin (docs/RESULTS.md, "Shield
    /// threshold"). Only the shield reads it; eq. 12 stays at `collision_distance_m`.
    pub shield_distance_m: f64,
    /// The shield's side rule (`--shield-side-m`, [`crate::flight::safety::side_blocked`]): no
    /// move may pass a return nearer than this in any direction; `None`: off.
    pub side_clearance_m: Option<f64>,
    pub fence: Option<Fence>,
    /// A pose counts as reached within this, metres / degrees (0.15 m, 5°).
    pub reach_pos_m: f64,
    pub reach_yaw_deg: f64,
    /// Decide again after this long even if the pose is not reached, seconds (5).
    pub move_timeout_s: f64,
    /// Cruise flight (a cruise table): decisions at a fixed rate while moving. `None`: the
    /// paper's stop-and-go (decide, reach the pose, decide again).
    pub cruise: Option<CruiseSettings>,
}

impl MissionConfig {
    /// The safety rules this mission decides under (the shield only when it is on).
    pub fn safety_rules(&self) -> SafetyRules {
        SafetyRules {
            shield_distance_m: self.shield.then_some(self.shield_distance_m),
            fence: self.fence,
            side_clearance_m: self.side_clearance_m.filter(|_| self.shield),
        }
    }
}
