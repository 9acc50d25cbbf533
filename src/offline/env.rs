//! The RL environment over the in-process simulator, Gymnasium style: [`Env::reset`]`(seed)` and
//! [`Env::step`]`(action) -> (state, reward, terminated, truncated, info)`.
//!
//! The simulator knows nothing of RL; this layer adds the observation (perception), the reward
//! and termination on top. Two fidelities (`[sim] fidelity`):
//! - `physics`: the 6-DOF vehicle and its cascade fly each next pose, event-based (Section IV):
//!   the agent decides again when the pose is reached within the tolerances, or after the
//!   timeout, or when the vehicle touches an obstacle;
//! - `kinematic`: the vehicle is placed at the next pose (an ideal low-level controller); the
//!   straight path there is swept for physical contact.
//!
//! The paper's collision (eq. 12, from the lidar at the decision point) and physical contact (the
//! body sphere touching an obstacle: ground truth) are reported apart in [`StepInfo`]. Either
//! ends the episode with the collision reward: a vehicle that touched something is lost even if
//! the lidar rule did not fire (thin obstacles between beams, a tilted scan plane).

use std::sync::Arc;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use qavoid_sitl::contract::config::ConfigError;
use qavoid_sitl::contract::geometry::{yaw_of, Vec3};
use qavoid_sitl::contract::scan::Scan;
use qavoid_sitl::sim::{MoveResult, Sim, SimConfig, Tolerance};
use qavoid_sitl::world::World;

use crate::config::RewardConfig;
use crate::config::{Fidelity, PaperConfig};
use crate::flight::policy::actions::Action;
use crate::flight::sense::perception::{BeamLayout, Observation, State};
use crate::offline::reward::{RewardTerms, RewardTracker};

/// Eq. 12 from the nearest return: `w_t * d < d_collision` (the same rule as
/// [`crate::offline::reward::is_collision`], on the value [`BeamLayout::observe`] already found).
fn collides(min_range_m: Option<f64>, cfg: &RewardConfig) -> bool {
    min_range_m.is_some_and(|d| cfg.w_t * d < cfg.d_collision_m)
}

/// The environment could not be built or reset.
#[derive(Debug, thiserror::Error)]
pub enum EnvError {
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// No valid start pose could be found in the spawn region.
    #[error(
        "world `{world}`: no collision-free start with clearance > {clearance_m} m found in \
         the spawn region after up to {attempts} random draws (is the spawn region covered by \
         obstacles? lower training.start_clearance_m or move `spawn`)"
    )]
    NoStart {
        world: String,
        clearance_m: f64,
        attempts: u32,
    },
    /// A table trained over generated worlds records no world to evaluate in.
    #[error(
        "the table was trained over {worlds} generated world(s) and records no single world to \
         fly in: give one (`--world FILE`), or fly a suite of worlds (`--suite FILE`)"
    )]
    NoWorld { worlds: usize },
    /// The table's training record (its world or simulator) cannot be read back.
    #[error(transparent)]
    Provenance(#[from] crate::offline::provenance::ProvenanceError),
}

/// What happened in one step, beyond the reward.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct StepInfo {
    /// Eq. 12 fired at the new pose (the paper's collision).
    pub collision: bool,
    /// The body sphere touched an obstacle during the move (ground truth).
    pub contact: bool,
    /// How the move ended (`None` in kinematic fidelity: always reached).
    #[serde(skip)]
    pub move_result: Option<MoveResult>,
    /// Simulated time the move took, seconds (0 in kinematic fidelity).
    pub move_time_s: f64,
    /// The reward's terms.
    pub terms: RewardTerms,
    /// The pose after the move (NED; yaw NED, radians).
    #[serde(skip)]
    pub pos_ned_m: Vec3,
    pub yaw_rad: f64,
    /// The nearest return of the new scan, metres.
    pub min_range_m: Option<f64>,
}

/// The result of [`Env::step`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Step {
    pub state: State,
    pub reward: f64,
    /// The episode ended in a collision or contact (no bootstrap).
    pub terminated: bool,
    /// The episode hit the step limit (bootstrap from `state`).
    pub truncated: bool,
    pub info: StepInfo,
}

/// What a [`MoveWatch`] calls: `(time_s, true scan, estimated pose) -> stop and hold here?`
pub type MoveLook<'a> = dyn FnMut(f64, &Scan, (Vec3, f64)) -> bool + 'a;

/// A look at the vehicle during a physics move (see [`Env::step_to`]): what a companion does
/// at its lidar rate while a setpoint is being flown.
pub struct MoveWatch<'a> {
    /// How often, seconds of simulated time (rounded to whole physics steps, at least one).
    pub period_s: f64,
    /// `(time_s, true scan, estimated pose (NED, NED yaw)) -> stop and hold here?`
    pub on_sample: &'a mut MoveLook<'a>,
}

/// Draws of a start whose first scan must not already trigger eq. 12, before giving up.
const START_ATTEMPTS: u32 = 1_000;
/// Times `World::sample_start` (itself many tries) may find nothing clear before giving up.
const START_MISSES: u32 = 3;

/// The environment.
pub struct Env {
    cfg: PaperConfig,
    sim: Sim,
    world: Arc<World>,
    body_radius_m: f64,
    tolerance: Tolerance,
    scan: Scan,
    layout: BeamLayout,
    tracker: RewardTracker,
    rng: ChaCha8Rng,
    max_steps: u32,
    steps: u32,
    pos_ned_m: Vec3,
    yaw_rad: f64,
    state: State,
}

impl Env {
    /// An environment flying `world` with `sim` (its physics step and lidar noise are replaced by
    /// the config's `[sim]` values), seeded for the simulator's own noise.
    pub fn new(
        cfg: &PaperConfig,
        sim: SimConfig,
        world: Arc<World>,
        seed: u64,
    ) -> Result<Env, EnvError> {
        let sim_cfg = env_sim_config(cfg, sim);
        let body_radius_m = sim_cfg.body_radius_m;
        let sim = Sim::new(sim_cfg, world.clone(), seed)?;
        Ok(Env {
            tolerance: Tolerance {
                pos_m: cfg.sim.tolerance_pos_m,
                yaw_deg: cfg.sim.tolerance_yaw_deg,
            },
            cfg: cfg.clone(),
            sim,
            world,
            body_radius_m,
            scan: Scan::default(),
            layout: BeamLayout::default(),
            tracker: RewardTracker::default(),
            rng: ChaCha8Rng::seed_from_u64(seed),
            max_steps: cfg.training.max_steps,
            steps: 0,
            pos_ned_m: Vec3::zeros(),
            yaw_rad: 0.0,
            state: State::from_index(0).expect("0 < State::COUNT"),
        })
    }

    /// Decisions per episode before truncation (default: the config's `max_steps`).
    pub fn set_max_steps(&mut self, n: u32) {
        self.max_steps = n.max(1);
    }

    /// The current state.
    pub fn state(&self) -> State {
        self.state
    }
    /// The current pose (NED, NED yaw).
    pub fn pose(&self) -> (Vec3, f64) {
        (self.pos_ned_m, self.yaw_rad)
    }
    /// The last scan.
    pub fn scan(&self) -> &Scan {
        &self.scan
    }
    pub fn world(&self) -> &Arc<World> {
        &self.world
    }
    /// Simulated time, seconds.
    pub fn time_s(&self) -> f64 {
        self.sim.time_s()
    }

    /// A new episode from a random collision-free start in the spawn region (random heading),
    /// drawn from `seed`. A start whose first scan already triggers eq. 12 is redrawn.
    pub fn reset(&mut self, seed: u64) -> Result<State, EnvError> {
        self.rng = ChaCha8Rng::seed_from_u64(seed);
        let clearance = self.cfg.training.start_clearance_m;
        let mut misses = 0;
        let mut draws = 0;
        for _ in 0..START_ATTEMPTS {
            draws += 1;
            let Some((pos, yaw)) = self.world.sample_start(&mut self.rng, clearance) else {
                misses += 1;
                if misses >= START_MISSES {
                    break;
                }
                continue;
            };
            self.sim.reset_hover(pos, yaw);
            self.pos_ned_m = pos;
            self.yaw_rad = yaw;
            let o = self.observe();
            if collides(o.min_range_m, &self.cfg.reward) {
                continue;
            }
            self.steps = 0;
            self.tracker.reset(o.view_sum);
            self.state = o.state;
            return Ok(self.state);
        }
        Err(EnvError::NoStart {
            world: self.world.name.clone(),
            clearance_m: clearance,
            attempts: draws * qavoid_sitl::world::SAMPLE_START_MAX_TRIES as u32,
        })
    }

    /// The pose the agent knows: the simulator's estimate in physics fidelity (truth plus the
    /// estimator's noise and drift; exactly the truth with the default exact estimator), the
    /// truth in kinematic fidelity (a teleport has no estimator). NED, NED yaw.
    pub fn estimate_pose(&self) -> (Vec3, f64) {
        match self.cfg.sim.fidelity {
            Fidelity::Physics => {
                let e = self.sim.estimate();
                (e.pos_ned_m, yaw_of(&e.att))
            }
            Fidelity::Kinematic => (self.pos_ned_m, self.yaw_rad),
        }
    }

    /// The lidar's tilt as flight knows it (ATTITUDE's roll and pitch, the height from the
    /// local position): the estimate's in physics fidelity; level at the world's altitude in
    /// kinematic fidelity (a teleported vehicle does not tilt, nor does its scan).
    pub fn tilt(&self) -> crate::flight::ground::Tilt {
        match self.cfg.sim.fidelity {
            Fidelity::Physics => estimate_tilt(&self.sim),
            Fidelity::Kinematic => crate::flight::ground::Tilt {
                roll_rad: 0.0,
                pitch_rad: 0.0,
                height_m: self.world.altitude_m,
            },
        }
    }

    /// Takes an action: flies (or places) the vehicle to its next pose, computed from the
    /// pose the agent knows ([`Env::estimate_pose`]), perceives, rewards.
    pub fn step(&mut self, a: Action) -> Step {
        let (p, yaw) = self.estimate_pose();
        let from = Vec3::new(p.x, p.y, -self.world.altitude_m);
        let (target, yaw_t) = a.next_pose(from, yaw, &self.cfg.actions);
        self.step_to(target, yaw_t, a, None)
    }

    /// Flies (or places) the vehicle to `target` / `yaw_t` (NED; in the estimate's frame: the
    /// controller tracks its estimate, so with a drifting estimate the truth ends elsewhere),
    /// then perceives and rewards as [`Env::step`]; `a` is the action the reward sees.
    ///
    /// `watch` (physics fidelity only; ignored in kinematic, where a move takes no time) is
    /// called every `period_s` of simulated time during the move with the time, the true scan
    /// and the estimated pose; when it returns `true` the vehicle stops and holds where its
    /// estimate is then (with the target's yaw) until that is reached or the move timeout
    /// passes, as the flight shield's stop does.
    pub fn step_to(
        &mut self,
        target: Vec3,
        yaw_t: f64,
        a: Action,
        watch: Option<MoveWatch>,
    ) -> Step {
        let from = Vec3::new(self.pos_ned_m.x, self.pos_ned_m.y, -self.world.altitude_m);
        let (contact, move_result, move_time_s) = match self.cfg.sim.fidelity {
            Fidelity::Physics => {
                let (result, time_s) = match watch {
                    None => {
                        let o = self.sim.fly_to(
                            target,
                            yaw_t,
                            &self.tolerance,
                            self.cfg.sim.move_timeout_s,
                        );
                        (o.result, o.time_s)
                    }
                    Some(w) => self.fly_watched(target, yaw_t, w),
                };
                let t = self.sim.truth();
                self.pos_ned_m = t.pos_ned_m;
                self.yaw_rad = yaw_of(&t.att);
                (
                    result == MoveResult::Contact || self.sim.in_contact(),
                    Some(result),
                    time_s,
                )
            }
            Fidelity::Kinematic => {
                let contact = swept_contact(&self.world, &from, &target, self.body_radius_m);
                self.sim.teleport(target, yaw_t);
                self.pos_ned_m = target;
                self.yaw_rad = yaw_t;
                (contact, None, 0.0)
            }
        };
        let o = self.observe();
        let collision = collides(o.min_range_m, &self.cfg.reward);
        let terminated = collision || contact;
        let terms = self
            .tracker
            .step(a, o.view_sum, terminated, &self.cfg.reward);
        self.steps += 1;
        self.state = o.state;
        Step {
            state: self.state,
            reward: terms.total,
            terminated,
            truncated: !terminated && self.steps >= self.max_steps,
            info: StepInfo {
                collision,
                contact,
                move_result,
                move_time_s,
                terms,
                pos_ned_m: self.pos_ned_m,
                yaw_rad: self.yaw_rad,
                min_range_m: o.min_range_m,
            },
        }
    }

    /// [`Sim::fly_to`] in slices of `w.period_s`, looking between slices (see [`Env::step_to`]).
    fn fly_watched(&mut self, target: Vec3, yaw_t: f64, w: MoveWatch) -> (MoveResult, f64) {
        let dt = self.sim.config().physics_dt_s;
        let timeout_s = self.cfg.sim.move_timeout_s;
        // Whole physics steps per slice; half a step less than the slice so that `fly_to`'s
        // `ceil` cannot round it up by one.
        let slice_steps = (w.period_s / dt).round().max(1.0);
        let slice_s = slice_steps * dt - 0.5 * dt;
        let mut elapsed_s = 0.0;
        loop {
            let left_s = timeout_s - elapsed_s;
            let o = self
                .sim
                .fly_to(target, yaw_t, &self.tolerance, slice_s.min(left_s));
            elapsed_s += o.time_s;
            if o.result != MoveResult::TimedOut || left_s <= slice_s || o.time_s <= 0.0 {
                return (o.result, elapsed_s);
            }
            let (p, yaw) = self.estimate_pose();
            let now_s = self.sim.time_s();
            let scan = self.sim.scan();
            if (w.on_sample)(now_s, scan, (p, yaw)) {
                let hold = Vec3::new(p.x, p.y, -self.world.altitude_m);
                let o = self.sim.fly_to(hold, yaw_t, &self.tolerance, timeout_s);
                return (o.result, elapsed_s + o.time_s);
            }
        }
    }

    /// Scans at the current pose and perceives (one pass; the layout is rebuilt only if the
    /// beam set changed).
    fn observe(&mut self) -> Observation {
        self.scan.clone_from(self.sim.scan());
        if !self.layout.matches(&self.scan) {
            self.layout = BeamLayout::new(&self.scan, &self.cfg.perception, self.cfg.reward.w2);
        }
        self.layout.observe(&self.scan, &self.cfg.perception)
    }
}

/// The simulator config the environment runs: `sim` with the training physics step and lidar
/// noise of `cfg`.
pub fn env_sim_config(cfg: &PaperConfig, mut sim: SimConfig) -> SimConfig {
    sim.physics_dt_s = cfg.sim.physics_dt_s;
    sim.lidar.noise_std_m = cfg.sim.lidar_noise_std_m;
    sim.lidar.dropout_prob = cfg.sim.lidar_dropout_prob;
    sim
}

/// A well-spread seed for item `i` (an episode, a start) of a run seeded `seed` (SplitMix64), so
/// that neighbouring items and neighbouring seeds share no structure.
pub fn mix_seed(seed: u64, i: u64) -> u64 {
    let mut z = seed
        .wrapping_mul(0x9E37_79B9_7F4A_7C15)
        .wrapping_add(i)
        .wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Does a sphere of `radius_m` touch an obstacle anywhere on the straight path `a -> b`? Exact
/// enough: samples every 5 cm, and skips the samples when the start is clear by more than the
/// path length (nothing can be reached).
pub fn swept_contact(world: &World, a: &Vec3, b: &Vec3, radius_m: f64) -> bool {
    let len = (b - a).norm();
    let d0 = world.distance_to_obstacles(a);
    if d0 <= radius_m {
        return true;
    }
    if d0 > len + radius_m {
        return false;
    }
    let n = (len / 0.05).ceil().max(1.0) as usize;
    (1..=n).any(|i| world.contact(&(a + (b - a) * (i as f64 / n as f64)), radius_m))
}

/// The fence of a world's bounds: what `qavoid fly --world` and the demo fly inside.
pub fn fence_of(bounds: &qavoid_sitl::world::Rect) -> crate::flight::safety::Fence {
    crate::flight::safety::Fence {
        north_min_m: bounds.north_min_m,
        north_max_m: bounds.north_max_m,
        east_min_m: bounds.east_min_m,
        east_max_m: bounds.east_max_m,
    }
}

/// The mission of flying `world` with `settings`, as the demo does: take off to the world's
/// altitude, `max_decisions` decisions with the shield on inside the world's bounds, land.
pub fn mission_in(
    settings: &crate::flight::mission::settings::FlightSettings,
    world: &World,
    max_decisions: Option<u32>,
) -> crate::flight::mission::config::MissionConfig {
    settings.mission_at(
        world.altitude_m,
        Some(fence_of(&world.bounds)),
        max_decisions,
    )
}

/// The lidar's tilt off the simulator's estimate (its roll, pitch and height), as flight reads
/// it off ATTITUDE and LOCAL_POSITION_NED: both environments' physics fidelity.
pub(crate) fn estimate_tilt(sim: &Sim) -> crate::flight::ground::Tilt {
    let e = sim.estimate();
    let (roll_rad, pitch_rad, _) = e.att.euler_angles();
    crate::flight::ground::Tilt {
        roll_rad,
        pitch_rad,
        height_m: -e.pos_ned_m.z,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use qavoid_sitl::world::Rect;

    fn world_with_wall() -> World {
        crate::offline::fixtures::wall_world(
            "wall",
            [-10.0, 10.0],
            [-10.0, 10.0],
            1.0,
            [-5.0, 5.0],
            0.1,
            5.0,
        )
    }

    #[test]
    fn swept_contact_sees_a_thin_wall_crossed_between_the_ends() {
        // GIVEN a 10 cm wall at north 1 m WHEN moving 2 m north from the origin through it
        let w = world_with_wall();
        let a = Vec3::new(0.0, 0.0, -2.0);
        // THEN the ends are both clear but the path touches
        assert!(!w.contact(&Vec3::new(2.0, 0.0, -2.0), 0.25));
        assert!(swept_contact(&w, &a, &Vec3::new(2.0, 0.0, -2.0), 0.25));
        // and a path alongside it does not
        assert!(!swept_contact(&w, &a, &Vec3::new(0.0, 2.0, -2.0), 0.25));
    }

    #[test]
    fn with_a_drifting_estimate_the_agent_plans_from_it_and_the_truth_walks_away() {
        // GIVEN physics fidelity, an open world and an estimate drifting at 0.15 m/s
        let r = Rect {
            north_min_m: -20.0,
            north_max_m: 20.0,
            east_min_m: -20.0,
            east_max_m: 20.0,
        };
        let world = Arc::new(World::new("open", 2.0, r, r, vec![]));
        let cfg = PaperConfig::with_world("open.toml");
        assert_eq!(cfg.sim.fidelity, Fidelity::Physics);
        let mut sim = SimConfig::default();
        sim.estimator.pos_drift_speed_mps = 0.15;
        let mut env = Env::new(&cfg, sim, world, 3).unwrap();
        env.reset(3).unwrap();
        let t0 = env.time_s();
        // WHEN three forward moves are flown
        for _ in 0..3 {
            let (p, yaw) = env.estimate_pose();
            let st = env.step(Action::Forward);
            // THEN each move was planned from the estimate: the estimate ends at its next
            // pose (within the reach tolerance), while the step reports the truth
            let (q, _) = Action::Forward.next_pose(p, yaw, &cfg.actions);
            let (e, _) = env.estimate_pose();
            assert!((e - q).xy().norm() < cfg.sim.tolerance_pos_m + 1e-9);
            assert_eq!(st.info.pos_ned_m, env.pose().0);
            assert!(!st.terminated);
        }
        // and the truth has walked away from the estimate, at most 0.15 m/s for the time flown
        let dt = env.time_s() - t0;
        let gap = (env.estimate_pose().0 - env.pose().0).xy().norm();
        assert!(dt > 1.0, "moves take time: {dt} s");
        assert!(
            gap > 0.1 * 0.15 * dt && gap <= 0.15 * dt + 1e-9,
            "gap {gap} m in {dt} s"
        );
    }
}
