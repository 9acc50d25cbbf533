//! Test fixtures of the companion, one home for what its unit tests, integration tests and
//! benches build again and again: a lidar frame in our SITL's OBSTACLE_DISTANCE layout, an
//! all-clear scan, the test mission's settings, a scripted policy, a [`Mission`] brought
//! to its avoidance loop to take one decision, and an empty design table of a config. Not part of the API (`#[doc(hidden)]`): it
//! sits in the library because tests, benches and the library's own unit tests all see it.
//!
//! Pure helpers: no clock, no sockets, no randomness.

use mavlink::dialects::ardupilotmega::{MavFrame, OBSTACLE_DISTANCE_DATA};
use qavoid_sitl::contract::geometry::{wrap_180, wrap_pi, Vec3};
use qavoid_sitl::contract::profile::Profile;
use qavoid_sitl::contract::scan::{Beam, Scan};
use qavoid_sitl::world::{Obstacle, Rect, World};

use crate::flight::mission::{
    DecisionRecord, Event, Inputs, Mission, MissionConfig, Output, VehicleStatus,
};
use crate::flight::policy::actions::Action;
use crate::flight::policy::proposal::{Candidate, Policy, Proposal};
use crate::flight::policy::table::{DesignMeta, DesignTable};
use crate::flight::pose::Pose;
use crate::offline::train::long_flight::LongFlightConfig;

/// OBSTACLE_DISTANCE in our SITL's layout (PX4's): 72 sectors of 5° clockwise from the
/// heading, centres from 2.5°, in cm from 10 to 800 with 801 meaning "free", body FRD.
pub fn sitl_obstacle_distance(time_usec: u64, distances: [u16; 72]) -> OBSTACLE_DISTANCE_DATA {
    OBSTACLE_DISTANCE_DATA {
        time_usec,
        distances,
        min_distance: 10,
        max_distance: 800,
        increment: 5,
        increment_f: 5.0,
        angle_offset: 2.5,
        frame: MavFrame::MAV_FRAME_BODY_FRD,
        ..Default::default()
    }
}

/// A 72-beam scan (every 5°, left positive) with no return at all, 8 m range.
pub fn open_scan() -> Scan {
    Scan {
        beams: (0..72)
            .map(|i| Beam {
                angle_deg: wrap_180(i as f64 * 5.0),
                range_m: None,
            })
            .collect(),
        max_range_m: 8.0,
    }
}

/// The test mission: `autopilot`, 2 m altitude, 5 decisions then hold, shield on at the
/// paper's 1.2 m, no fence, the paper's reach tolerances (0.15 m, 5°) and 5 s move timeout.
/// Tests change what they need with `MissionConfig { .., ..mission_config(kind) }`.
pub fn mission_config(autopilot: Profile) -> MissionConfig {
    MissionConfig {
        autopilot,
        altitude_m: 2.0,
        max_decisions: Some(5),
        max_duration_s: None,
        arm: true,
        land_at_end: false,
        shield: true,
        collision_distance_m: 1.2,
        shield_distance_m: 1.2,
        side_clearance_m: None,
        fence: None,
        reach_pos_m: 0.15,
        reach_yaw_deg: 5.0,
        move_timeout_s: 5.0,
        cruise: None,
    }
}

/// The scripted moves: `action` from `pose` as 1 m along the new heading, turning 45° for a
/// diagonal (NED yaw grows clockwise: left is -45°).
pub fn step(pose: &Pose, action: Action) -> Candidate {
    let turn_deg = match action {
        Action::Forward => 0.0,
        Action::Left => -45.0,
        Action::Right => 45.0,
    };
    let yaw = wrap_pi(pose.yaw_rad + f64::to_radians(turn_deg));
    Candidate {
        action: action.into(),
        next: Pose {
            pos_ned_m: pose.pos_ned_m + Vec3::new(yaw.cos(), yaw.sin(), 0.0),
            yaw_rad: yaw,
        },
    }
}

/// A policy that proposes its actions in a fixed order, each a scripted [`step`], with a fixed
/// state id: forward, left, right by default; one action for "only ever forward".
#[derive(Debug, Clone, PartialEq)]
pub struct Scripted {
    pub order: Vec<Action>,
    pub state_id: u32,
}

impl Default for Scripted {
    fn default() -> Self {
        Self {
            order: vec![Action::Forward, Action::Left, Action::Right],
            state_id: 2233,
        }
    }
}

impl Policy for Scripted {
    fn propose(&mut self, _scan: &Scan, pose: &Pose) -> Proposal {
        Proposal {
            state_id: self.state_id,
            candidates: self.order.iter().map(|a| step(pose, *a)).collect(),
        }
    }
}

/// The decision a fresh [`Mission`] of `cfg` takes at `pose` on `scan` with `policy`: the
/// mission is driven as the link drives it (ArduPilot: GUIDED, armed, climbed from the ground
/// below `pose` to `pose`, fresh heartbeat, lidar and position) until it is in its avoidance
/// loop, then asked once. `pose` must be at `cfg.altitude_m` (north-east-down: z = -altitude).
/// `None` if the mission did not decide (a test of it fails then).
pub fn decide_once(
    cfg: &MissionConfig,
    policy: &mut dyn Policy,
    scan: &Scan,
    pose: &Pose,
) -> Option<DecisionRecord> {
    let cfg = MissionConfig {
        autopilot: Profile::ArduPilot,
        max_decisions: None,
        max_duration_s: None,
        ..cfg.clone()
    };
    let mut m = Mission::new(cfg);
    let ground = Pose {
        pos_ned_m: Vec3::new(pose.pos_ned_m.x, pose.pos_ned_m.y, 0.0),
        yaw_rad: pose.yaw_rad,
    };
    let on_ground = VehicleStatus {
        companion_mode: false,
        armed: false,
        mode_name: "STABILIZE".into(),
    };
    let guided = VehicleStatus {
        companion_mode: true,
        armed: true,
        mode_name: "GUIDED".into(),
    };
    let mut out = Vec::new();
    for (k, (vehicle, at)) in [(&on_ground, &ground), (&guided, pose), (&guided, pose)]
        .into_iter()
        .enumerate()
    {
        let inp = Inputs {
            now_s: 1.0 + 0.1 * k as f64,
            heartbeat_age_s: Some(0.1),
            vehicle,
            pose: Some((*at, 0.0)),
            vel_ned_mps: None,
            tilt: None,
            scan: Some((scan, 0.0)),
            interrupt: false,
        };
        m.step(&inp, policy, &mut out);
    }
    out.into_iter().find_map(|o| match o {
        Output::Event(Event::Decision(d)) => Some(*d),
        _ => None,
    })
}

/// An empty (all-zero) design table of `config`: seed 1, no episodes, no worlds.
pub fn design_table(config: LongFlightConfig) -> DesignTable {
    DesignTable::new(DesignMeta {
        design: config.design.clone(),
        config: crate::offline::provenance::record_training(&config),
        sim: serde_json::json!({}),
        seed: 1,
        episodes: 0,
        interrupted: false,
        worlds: vec![],
        world: None,
        ensemble: None,
    })
}

/// A world of bounds (and spawn) `north_m` x `east_m` (each `[min, max]`) at 2 m altitude with
/// one wall straight across it, the east-west line `north = wall_north_m` from east
/// `wall_east_m[0]` to `wall_east_m[1]`: the one scene the avoidance tests fly into.
pub fn wall_world(
    name: &str,
    north_m: [f64; 2],
    east_m: [f64; 2],
    wall_north_m: f64,
    wall_east_m: [f64; 2],
    thickness_m: f64,
    height_m: f64,
) -> World {
    let r = Rect {
        north_min_m: north_m[0],
        north_max_m: north_m[1],
        east_min_m: east_m[0],
        east_max_m: east_m[1],
    };
    World::new(
        name,
        2.0,
        r,
        r,
        vec![Obstacle::Wall {
            from: [wall_north_m, wall_east_m[0]],
            to: [wall_north_m, wall_east_m[1]],
            thickness_m,
            height_m,
        }],
    )
}
