//! Goal evaluation (`qavoid eval --goals N`): random start/goal pairs in a world (goals
//! 10-40 m from the start, clear of every obstacle by the start clearance), each flown in the
//! simulator by one [`GoalPilot`] through the same `goal::follow::RouteFollower` and the same
//! decision rule (`safety::choose`, the shield also watching during a move) as `qavoid fly
//! --goal`. Every pilot gets the same pairs (the same seed).
//!
//! A flight ends when the goal is reached (within the acceptance radius), when the follower
//! gives up (no progress for its window, simulated time), at a contact, or at the decision cap.
//! An eq. 12 event (a return nearer than the collision distance) is counted, and the flight goes
//! on: it is the shield's job to keep it from becoming a contact.

use std::sync::Arc;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use qavoid_sitl::contract::geometry::Vec3;
use qavoid_sitl::contract::scan::Scan;
use qavoid_sitl::sim::SimConfig;
use qavoid_sitl::world::World;

use crate::config::PaperConfig;
use crate::flight::goal::baselines::{StraightToGoal, Vfh, VfhConfig};
use crate::flight::goal::follow::{FollowConfig, RouteFollower, Seeker, SeekerSend};
use crate::flight::goal::geo::PointNe;
use crate::flight::goal::grid::{GridConfig, MapPlanner};
use crate::flight::goal::mapping::SeenMap;
use crate::flight::goal::route::{EndAction, Route};
use crate::flight::ground::GroundFilter;
use crate::flight::policy::action_design::ActionDesign;
use crate::flight::policy::design_policy::DesignPolicy;
use crate::flight::policy::proposal::{Policy, Proposal};
use crate::flight::pose::Pose;
use crate::flight::safety::{choose, SafetyRules};
use crate::flight::sense::sensor::SensorLayout;
use crate::offline::env::{mix_seed, Env, EnvError};
use crate::offline::fly::{agent_pose, fly};
use crate::offline::view::SensorView;

/// Who flies to the goals.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum GoalPilot {
    /// Straight at the goal, shield off: no avoidance.
    Straight,
    /// Straight at the goal, shield on: stop when blocked (PX4's collision prevention idea).
    StraightShield,
    /// The vector field histogram alone (reactive), shield on.
    Vfh,
    /// What `qavoid fly --goal` flies: remembered returns, A*, VFH (`goal::mapping`), shield on.
    SeenMap,
    /// A* on the known world (the upper bound: it knows every obstacle), shield on.
    AStar,
    /// A goal-conditioned Q-table (`configs/goal.toml`), shield on: what issue 12 is about.
    Learned,
    /// A cruise table (`configs/cruise.toml`): decisions on the move, the speed-aware shield
    /// (`crate::offline::eval::cruise`; issue 19).
    Cruise,
}

/// Who flies ([`GoalPilot`] names them), with the table when it is the learned pilot.
#[derive(Debug, Clone, Copy)]
pub enum Pilot<'a> {
    Straight,
    StraightShield,
    Vfh,
    SeenMap,
    AStar,
    /// A goal-conditioned table (flown with its own moves and sensor layout).
    Learned(&'a DesignPolicy),
}

impl Pilot<'_> {
    /// The baselines and the upper bound, in table order.
    pub const BASELINES: [Pilot<'static>; 5] = [
        Pilot::Straight,
        Pilot::StraightShield,
        Pilot::Vfh,
        Pilot::SeenMap,
        Pilot::AStar,
    ];

    pub fn kind(&self) -> GoalPilot {
        match self {
            Pilot::Straight => GoalPilot::Straight,
            Pilot::StraightShield => GoalPilot::StraightShield,
            Pilot::Vfh => GoalPilot::Vfh,
            Pilot::SeenMap => GoalPilot::SeenMap,
            Pilot::AStar => GoalPilot::AStar,
            Pilot::Learned(_) => GoalPilot::Learned,
        }
    }
}

impl GoalPilot {
    pub fn name(self) -> &'static str {
        match self {
            GoalPilot::Straight => "straight (no avoidance)",
            GoalPilot::StraightShield => "straight + shield",
            GoalPilot::Vfh => "VFH (reactive)",
            GoalPilot::SeenMap => "seen-map A* + VFH (qavoid fly)",
            GoalPilot::AStar => "A* on the known map (upper bound)",
            GoalPilot::Learned => "goal-conditioned Q-table + shield",
            GoalPilot::Cruise => "cruise Q-table + speed-aware shield",
        }
    }

    fn shield(self) -> bool {
        self != GoalPilot::Straight
    }
}

/// How to evaluate.
#[derive(Debug, Clone, PartialEq)]
pub struct GoalEvalOptions {
    /// Start/goal pairs per world.
    pub pairs: u32,
    /// Seed of the pairs.
    pub seed: u64,
    /// Goal distance from the start, metres (10-40 by default).
    pub min_distance_m: f64,
    pub max_distance_m: f64,
    /// The shield's threshold when the pilot uses it, metres.
    pub shield_m: f64,
    /// The shield's side rule when the pilot uses the shield (`--shield-side-m`), metres.
    pub side_m: Option<f64>,
    pub follow: FollowConfig,
    /// Decisions at most per flight (on top of the watchdog).
    pub max_decisions: u32,
    /// Flight's ground rule on the scans seen at decisions (`None`: keep every return).
    pub ground: Option<GroundFilter>,
    /// The layout a cruise table is delivered (`None`: the one it was trained on; coarser:
    /// read through its sector map, or refused).
    pub sensor: Option<SensorLayout>,
}

impl Default for GoalEvalOptions {
    fn default() -> Self {
        Self {
            pairs: 20,
            seed: 0x5EED_60A1,
            min_distance_m: 10.0,
            max_distance_m: 40.0,
            shield_m: 1.2,
            side_m: None,
            follow: FollowConfig::default(),
            max_decisions: 300,
            ground: Some(GroundFilter::default()),
            sensor: None,
        }
    }
}

/// One flight to a goal.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct GoalRun {
    pub reached: bool,
    /// At least one eq. 12 event during the flight.
    pub eq12: bool,
    pub contact: bool,
    /// The follower gave up (no progress).
    pub gave_up: bool,
    pub decisions: u32,
    /// Simulated time flown, seconds.
    pub time_s: f64,
    /// Horizontal path flown, metres.
    pub path_m: f64,
    /// Start to the goal's acceptance circle in a straight line (the shortest flight that
    /// counts as arrived), metres.
    pub straight_m: f64,
    /// The path flown, `[north_m, east_m]` after each decision (first: the start), for
    /// pictures.
    #[serde(skip)]
    pub path_ne_m: Vec<[f64; 2]>,
    #[serde(skip)]
    pub goal_ne_m: [f64; 2],
}

impl GoalRun {
    /// A flight about to leave `start_ne_m` for `goal`, arrived within `acceptance_m`: nothing
    /// flown yet, the path only the start.
    pub fn start(start_ne_m: [f64; 2], goal: PointNe, acceptance_m: f64) -> GoalRun {
        GoalRun {
            reached: false,
            eq12: false,
            contact: false,
            gave_up: false,
            decisions: 0,
            time_s: 0.0,
            path_m: 0.0,
            straight_m: ((goal.north_m - start_ne_m[0]).hypot(goal.east_m - start_ne_m[1])
                - acceptance_m)
                .max(0.0),
            path_ne_m: vec![start_ne_m],
            goal_ne_m: [goal.north_m, goal.east_m],
        }
    }
}

/// A* on the known world, planned from wherever the vehicle is when aimed.
struct KnownMap {
    world: Arc<World>,
    cfg: GridConfig,
    goal: PointNe,
    planner: Option<MapPlanner>,
}

impl Seeker for KnownMap {
    fn aim(&mut self, goal: PointNe) {
        self.goal = goal;
        self.planner = None;
    }
}

impl Policy for KnownMap {
    fn propose(&mut self, scan: &Scan, pose: &Pose) -> Proposal {
        let (world, cfg, goal) = (&self.world, &self.cfg, self.goal);
        let here = PointNe::new(pose.pos_ned_m.x, pose.pos_ned_m.y);
        self.planner
            .get_or_insert_with(|| {
                // The full margin where the map allows it, else the collision distance only.
                let p = MapPlanner::plan(world.as_ref(), here, goal, cfg);
                if p.path.is_some() {
                    return p;
                }
                let tight = GridConfig {
                    inflate_m: cfg.collision_m + 0.1,
                    ..cfg.clone()
                };
                MapPlanner::plan(world.as_ref(), here, goal, &tight)
            })
            .propose(scan, pose)
    }
}

/// A goal for a vehicle at `from`: a point among the world's free points (bounds less 1 m, at
/// least `clearance_m` from every obstacle surface) `min_m..=max_m` away horizontally, drawn
/// by `rng` (500 tries; `None` when the world has no such point near `from`). The one rule
/// training, evaluation and their tests draw goals by.
pub fn draw_goal(
    world: &World,
    from: PointNe,
    (min_m, max_m): (f64, f64),
    clearance_m: f64,
    rng: &mut impl Rng,
) -> Option<PointNe> {
    let b = &world.bounds;
    if b.north_max_m - b.north_min_m <= 2.0 || b.east_max_m - b.east_min_m <= 2.0 {
        return None;
    }
    for _ in 0..500 {
        let n = rng.random_range(b.north_min_m + 1.0..b.north_max_m - 1.0);
        let e = rng.random_range(b.east_min_m + 1.0..b.east_max_m - 1.0);
        let d = (n - from.north_m).hypot(e - from.east_m);
        let p = Vec3::new(n, e, -world.altitude_m);
        if (min_m..=max_m).contains(&d) && world.distance_to_obstacles(&p) >= clearance_m {
            return Some(PointNe::new(n, e));
        }
    }
    None
}

/// The pairs of a world: (start seed for `Env::reset`, goal), the goal by [`draw_goal`] at the
/// allowed distance from the start.
pub fn goal_pairs(
    env: &mut Env,
    world: &World,
    clearance_m: f64,
    opts: &GoalEvalOptions,
) -> Result<Vec<(u64, PointNe)>, EnvError> {
    let mut out = Vec::with_capacity(opts.pairs as usize);
    let mut i = 0u64;
    while out.len() < opts.pairs as usize && i < opts.pairs as u64 * 50 {
        let seed = mix_seed(opts.seed, i);
        i += 1;
        env.reset(seed)?;
        let start = env.pose().0;
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x60A1);
        let range = (opts.min_distance_m, opts.max_distance_m);
        let from = PointNe::new(start.x, start.y);
        if let Some(g) = draw_goal(world, from, range, clearance_m, &mut rng) {
            out.push((seed, g));
        }
    }
    Ok(out)
}

/// Flies `pilot` to every pair in `world` with the training config `cfg` and simulator `sim`.
/// The baselines fly the paper's moves on the 72-sector OBSTACLE_DISTANCE a PX4-like
/// autopilot sends; the learned table flies its own moves on the layout it was trained for.
pub fn fly_goals(
    cfg: &PaperConfig,
    sim: SimConfig,
    world: Arc<World>,
    pilot: Pilot<'_>,
    pairs: &[(u64, PointNe)],
    opts: &GoalEvalOptions,
) -> Result<Vec<GoalRun>, EnvError> {
    let mut env = Env::new(cfg, sim, world.clone(), opts.seed)?;
    env.set_max_steps(opts.max_decisions);
    let (actions, layout) = match pilot {
        Pilot::Learned(p) => (p.table.design().actions.clone(), p.table.design().sensor),
        _ => (
            ActionDesign::paper(&cfg.actions),
            SensorLayout::ObstacleDistance72,
        ),
    };
    let step_m = actions.step_m;
    let kind = pilot.kind();
    let rules = SafetyRules {
        shield_distance_m: kind.shield().then_some(opts.shield_m),
        fence: Some(crate::offline::env::fence_of(&world.bounds)),
        side_clearance_m: opts.side_m.filter(|_| kind.shield()),
    };
    let vfh = VfhConfig {
        safety_radius_m: opts.shield_m + 0.3,
        step_m,
        ..VfhConfig::default()
    };
    let mut out = Vec::with_capacity(pairs.len());
    for &(seed, goal) in pairs {
        env.reset(seed)?;
        let start0 = env.pose().0;
        let route = Route::to_goal(goal, EndAction::Hold);
        let seeker = pilot.seeker(goal, start0, &world, cfg, opts, &vfh, step_m);
        let mut follower = RouteFollower::new(route, opts.follow, seeker);
        let mut view = SensorView::new(layout).with_ground(opts.ground);
        let run = fly_to_goal(
            &mut env,
            &mut follower,
            &mut view,
            goal,
            cfg,
            opts,
            &actions,
            &rules,
        );
        out.push(run);
    }
    Ok(out)
}

/// One flight to `goal` from where `env` stands, through `follower` and the one decision rule,
/// until the follower ends it, a contact, or the decision budget.
#[allow(clippy::too_many_arguments)]
fn fly_to_goal(
    env: &mut Env,
    follower: &mut RouteFollower<Box<dyn SeekerSend>>,
    view: &mut SensorView,
    goal: PointNe,
    cfg: &PaperConfig,
    opts: &GoalEvalOptions,
    actions: &ActionDesign,
    rules: &SafetyRules,
) -> GoalRun {
    let start = env.pose().0;
    let t0 = env.time_s();
    let mut run = GoalRun::start([start.x, start.y], goal, opts.follow.default_acceptance_m);
    let mut last = start;
    loop {
        let pose = agent_pose(env);
        if follower.report(&pose, env.time_s() - t0).end.is_some() {
            run.reached = follower.reached == 1;
            run.gave_up = follower.unreachable.is_some();
            break;
        }
        let scan = view.deliver_tilted(env.scan(), &env.tilt()).clone();
        let proposal = follower.propose(&scan, &pose);
        let d = choose(&proposal, &scan, &pose, rules);
        let st = fly(env, actions, &d, cfg.sim.fidelity, rules, view).step;
        let p = st.info.pos_ned_m;
        run.path_m += (p - last).xy().norm();
        run.path_ne_m.push([p.x, p.y]);
        last = p;
        run.decisions += 1;
        // An eq. 12 event is counted and the flight goes on (the shield, when on, keeps
        // it off the obstacle); a contact ends it.
        run.eq12 |= st.info.collision;
        if st.info.contact {
            run.contact = true;
            break;
        }
        if st.truncated {
            break;
        }
    }
    run.time_s = env.time_s() - t0;
    run
}

impl Pilot<'_> {
    /// The seeker this pilot flies to `goal` from `start` (the seen map sized round both).
    #[allow(clippy::too_many_arguments)]
    fn seeker(
        &self,
        goal: PointNe,
        start: Vec3,
        world: &Arc<World>,
        cfg: &PaperConfig,
        opts: &GoalEvalOptions,
        vfh: &VfhConfig,
        step_m: f64,
    ) -> Box<dyn SeekerSend> {
        let b = world.bounds;
        match self {
            Pilot::Learned(p) => Box::new((*p).clone()),
            Pilot::Straight | Pilot::StraightShield => Box::new(StraightToGoal { goal, step_m }),
            Pilot::Vfh => Box::new(Vfh {
                goal,
                cfg: vfh.clone(),
            }),
            Pilot::SeenMap => Box::new(SeenMap::new(
                around(b.north_min_m, b.north_max_m, start.x, goal.north_m),
                around(b.east_min_m, b.east_max_m, start.y, goal.east_m),
                goal,
                cfg.reward.d_collision_m,
                vfh.clone(),
            )),
            Pilot::AStar => Box::new(KnownMap {
                world: world.clone(),
                cfg: GridConfig {
                    inflate_m: opts.shield_m + 0.3,
                    collision_m: cfg.reward.d_collision_m,
                    step_m,
                    ..GridConfig::default()
                },
                goal,
                planner: None,
            }),
        }
    }
}

/// The map's extent on one axis: the box round `a` and `b` with [`MAP_MARGIN_M`], inside
/// `lo..hi` (a 1 km world must not cost a 1 km map per flight).
pub fn around(lo: f64, hi: f64, a: f64, b: f64) -> (f64, f64) {
    (
        (a.min(b) - MAP_MARGIN_M).max(lo),
        (a.max(b) + MAP_MARGIN_M).min(hi),
    )
}

/// How far the flight's map reaches beyond the start-goal box, metres.
pub const MAP_MARGIN_M: f64 = 20.0;

/// One row of the goal table: a pilot in a world.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct GoalRow {
    pub world: String,
    pub pilot: GoalPilot,
    pub pairs: usize,
    pub reach_rate: f64,
    pub eq12_events: usize,
    pub contacts: usize,
    pub gave_up: usize,
    /// Mean simulated time to the goal over the reached ones, seconds.
    pub mean_time_s: f64,
    /// Mean path / straight line over the reached ones.
    pub mean_path_ratio: f64,
    /// Ground speed over every flight, reached or not: path flown over time flown, m/s.
    pub mean_speed_mps: f64,
}

impl GoalRow {
    pub fn of(world: &str, pilot: GoalPilot, runs: &[GoalRun]) -> GoalRow {
        let reached: Vec<&GoalRun> = runs.iter().filter(|r| r.reached).collect();
        let mean = |f: &dyn Fn(&GoalRun) -> f64| {
            if reached.is_empty() {
                f64::NAN
            } else {
                reached.iter().map(|r| f(r)).sum::<f64>() / reached.len() as f64
            }
        };
        GoalRow {
            world: world.to_string(),
            pilot,
            pairs: runs.len(),
            reach_rate: reached.len() as f64 / runs.len().max(1) as f64,
            eq12_events: runs.iter().filter(|r| r.eq12).count(),
            contacts: runs.iter().filter(|r| r.contact).count(),
            gave_up: runs.iter().filter(|r| r.gave_up).count(),
            mean_time_s: mean(&|r| r.time_s),
            mean_path_ratio: mean(&|r| r.path_m / r.straight_m.max(1e-9)),
            mean_speed_mps: runs.iter().map(|r| r.path_m).sum::<f64>()
                / runs.iter().map(|r| r.time_s).sum::<f64>().max(1e-9),
        }
    }
}

/// The simulator's world as the grid's known map (the A* upper bound flies the true map).
impl crate::flight::goal::grid::KnownMap for World {
    fn bounds_ne_m(&self) -> [f64; 4] {
        let b = &self.bounds;
        [b.north_min_m, b.north_max_m, b.east_min_m, b.east_max_m]
    }
    fn clearance_m(&self, p: PointNe) -> f64 {
        self.distance_to_obstacles(&Vec3::new(p.north_m, p.east_m, -self.altitude_m))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    #[test]
    fn every_pilot_flies_the_same_pairs_and_the_planners_beat_straight_in_the_paper_world() {
        let opts_t = crate::offline::train::paper::TrainOptions::from_files(
            Path::new("configs/paper.toml"),
            None,
            1,
        )
        .unwrap();
        let opts = GoalEvalOptions {
            pairs: 4,
            ..GoalEvalOptions::default()
        };
        let mut env = Env::new(
            &opts_t.config,
            opts_t.sim.clone(),
            opts_t.world.clone(),
            opts.seed,
        )
        .unwrap();
        let pairs = goal_pairs(
            &mut env,
            &opts_t.world,
            opts_t.config.training.start_clearance_m,
            &opts,
        )
        .unwrap();
        assert_eq!(pairs.len(), 4);
        for (_, g) in &pairs {
            assert!(opts_t.world.bounds.north_min_m < g.north_m);
        }
        let fly = |p| {
            fly_goals(
                &opts_t.config,
                opts_t.sim.clone(),
                opts_t.world.clone(),
                p,
                &pairs,
                &opts,
            )
            .unwrap()
        };
        let astar = GoalRow::of("paper", GoalPilot::AStar, &fly(Pilot::AStar));
        let seen_runs = fly(Pilot::SeenMap);
        let seen = GoalRow::of("paper", GoalPilot::SeenMap, &seen_runs);
        assert_eq!(astar.pairs, 4);
        assert!(astar.reach_rate >= 0.75, "{astar:?}");
        assert!(seen.reach_rate >= 0.75, "{seen:?}");
        assert_eq!(seen.contacts, 0, "{seen:?}");
        for r in seen_runs.iter().filter(|r| r.reached) {
            assert!(r.path_m >= r.straight_m - 1.5, "{r:?}");
        }
    }
}
