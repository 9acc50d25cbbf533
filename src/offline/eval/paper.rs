//! Evaluation of a trained table: its greedy policy (ties forward first, as in flight) from many
//! random valid starts, for a number of decisions (10, the paper's episode; 100+ for long
//! flights). Success = no paper collision and no physical contact over all decisions.
//!
//! The environment is the one the table was trained in: its recorded config, simulator config
//! and (unless another is given) world. Every table evaluates here (the paper's, a design's);
//! a goal-conditioned table flies goals instead (`crate::offline::eval::goals`).

use std::sync::Arc;

use qavoid_sitl::world::World;

use qavoid_sitl::sim::SimConfig;

use qavoid_sitl::contract::geometry::Vec3;

use qavoid_sitl::contract::scan::Scan;

use crate::config::{Fidelity, PaperConfig};
use crate::flight::policy::action_design::ActionDesign;
use crate::flight::policy::design_policy::{action_names, DesignPolicy};
use crate::flight::policy::proposal::Policy;
use crate::flight::policy::table::DesignTable;
use crate::flight::pose::Pose;
use crate::flight::safety::{choose, Decision, SafetyRules};
use crate::flight::sense::sensor::SensorLayout;
use crate::offline::env::{mix_seed, Env, EnvError, Step};
use crate::offline::faults::{LidarFaults, SensorFaults};
use crate::offline::fly::{agent_pose, fly, Faulted};
use crate::offline::record::Trajectory;
use crate::offline::suite::eval::Pilot;
use crate::offline::view::SensorView;

/// How to evaluate.
#[derive(Debug, Clone, PartialEq)]
pub struct EvalOptions {
    /// Random starts (default 1000).
    pub starts: u32,
    /// Decisions per start (default 10).
    pub steps: u32,
    /// Seed of the starts (the same seed gives every table the same starts).
    pub seed: u64,
    /// How many trajectories to keep for the Fig. 10 picture (the first ones).
    pub keep_trajectories: usize,
    /// Override the table's fidelity.
    pub fidelity: Option<Fidelity>,
}

/// The default seed of evaluation starts, apart from training seeds.
pub const EVAL_SEED: u64 = 0x5EED_E7A1;

impl Default for EvalOptions {
    fn default() -> Self {
        Self {
            starts: 1000,
            steps: 10,
            seed: EVAL_SEED,
            keep_trajectories: 8,
            fidelity: None,
        }
    }
}

/// Success by part of the spawn region (a 3 x 3 grid, row 0 = south, col 0 = west).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct RegionReport {
    pub row: usize,
    pub col: usize,
    pub north_m: [f64; 2],
    pub east_m: [f64; 2],
    pub starts: u32,
    pub successes: u32,
    pub success_rate: f64,
}

/// What an evaluation found.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct EvalReport {
    pub world: String,
    pub fidelity: Fidelity,
    pub seed: u64,
    pub starts: u32,
    pub steps: u32,
    /// Starts that flew all `steps` decisions without collision or contact.
    pub successes: u32,
    pub success_rate: f64,
    /// Episodes ended by the paper's collision rule (eq. 12).
    pub collisions: u32,
    /// Episodes with physical contact (ground truth).
    pub contacts: u32,
    /// Mean decisions completed before a collision (or all of them).
    pub mean_steps: f64,
    /// Mean horizontal path length flown, metres.
    pub mean_path_m: f64,
    /// Moves that ended by timeout rather than reaching the pose (physics fidelity).
    pub move_timeouts: u64,
    /// The companion's safety shield was on ([`crate::flight::safety::shield_blocked`]).
    pub shield: bool,
    /// The shield's threshold when it was on, metres (the collision distance unless asked).
    pub shield_distance_m: Option<f64>,
    /// Decisions where the shield skipped the policy's move, plus moves it stopped.
    pub shield_interventions: u64,
    /// The sensor faults flown with.
    pub faults: SensorFaults,
    pub regions: Vec<RegionReport>,
    /// The first trajectories, for the picture.
    #[serde(skip)]
    pub trajectories: Vec<Trajectory>,
    /// The decisions of the same first starts as flown by [`evaluate_shielded`] (empty for
    /// the other evaluations): what the policy saw and what the decision rule chose, so that
    /// flight's rule can be checked against them decision by decision.
    #[serde(skip)]
    pub decisions: Vec<EvalDecision>,
}

/// One decision of an evaluation as the companion would take it.
#[derive(Debug, Clone, PartialEq)]
pub struct EvalDecision {
    /// Which start (0, 1, ...).
    pub start: u32,
    /// The scan the policy and the shield saw (with the sensor faults).
    pub scan: Scan,
    /// The estimated pose the decision was taken from.
    pub pose: Pose,
    /// eq. 6 state_id of the proposal.
    pub state_id: u32,
    pub decision: Decision,
}

/// Grid size of the per-region breakdown.
const GRID: usize = 3;

/// Evaluates `table`'s greedy policy in `world` (default: the world recorded in the table):
/// [`evaluate_shielded`] without faults and without the shield.
pub fn evaluate(
    table: &DesignTable,
    world: Option<Arc<World>>,
    opts: &EvalOptions,
) -> Result<EvalReport, EnvError> {
    evaluate_shielded(table, world, opts, &SensorFaults::default(), None)
}

/// Evaluates a baseline ([`Pilot`]: random, forward, the map lookahead: the one registry of
/// baselines from random starts, the suites' too) over the columns of `actions` in the
/// environment of `cfg` and `sim`; each pick goes through the decision rule with no rules and
/// is flown from the pose the agent knows, as a table's is.
pub fn evaluate_policy(
    cfg: &PaperConfig,
    sim: SimConfig,
    world: Arc<World>,
    opts: &EvalOptions,
    actions: &ActionDesign,
    pilot: &mut Pilot,
) -> Result<EvalReport, EnvError> {
    let mut cfg = cfg.clone();
    if let Some(f) = opts.fidelity {
        cfg.sim.fidelity = f;
    }
    let mut env = Env::new(&cfg, sim, world.clone(), opts.seed)?;
    env.set_max_steps(opts.steps);
    let names = action_names(actions);
    let mut view = SensorView::new(SensorLayout::Beams360);
    let mut tally = Tally::new(&world, opts);
    for i in 0..opts.starts {
        env.reset(mix_seed(opts.seed, i as u64))?;
        let mut run = tally.begin(&env);
        loop {
            let pose = agent_pose(&env);
            let proposal = pilot.propose(env.scan(), &pose, actions, &names, &world);
            let d = choose(&proposal, env.scan(), &pose, &SafetyRules::NONE);
            let rules = SafetyRules::NONE;
            let st = fly(&mut env, actions, &d, cfg.sim.fidelity, &rules, &mut view).step;
            tracing::debug!(start = i, action = d.action_name(), "decision");
            if run.record(&st) {
                break;
            }
        }
        tally.end(run, i);
    }
    Ok(tally.report(&world, cfg.sim.fidelity, opts))
}

/// The world a table evaluates in: `world` if given, else the one it recorded (a table
/// trained over generated worlds records none: the error says to give one).
pub fn world_of(table: &DesignTable, world: Option<Arc<World>>) -> Result<Arc<World>, EnvError> {
    match world {
        Some(w) => Ok(w),
        None => match crate::offline::provenance::world(&table.meta)? {
            Some(w) => Ok(Arc::new(w)),
            None => Err(EnvError::NoWorld {
                worlds: table.meta.worlds.len(),
            }),
        },
    }
}

/// Salt of the per-start seeds of the lidar faults (apart from the starts' own seeds).
const FAULT_SEED_SALT: u64 = 0xFA17_5EED_0000_0001;

/// Evaluates `table`'s greedy policy as the companion flies it, under sensor `faults`, with
/// the safety shield on or off. The agent decides on the faulty scan (as the vehicle delivers
/// it, the table's sensor layout; perception as in flight, through [`DesignPolicy`]) from its
/// estimated pose; the
/// move is the flight's own decision rule ([`choose`]: moves the shield blocks are skipped,
/// best first; all blocked: [`crate::flight::safety::turn_in_place`]; in physics fidelity also a stop
/// during a move, looked at every [`LIDAR_PERIOD_S`]) on the same faulty scan. The world judges on the truth: eq. 12 on the
/// true scan at each decision, contact on the true body.
///
/// With no faults and the shield off this is exactly [`evaluate`] (same starts, same moves).
/// The shield's threshold is the table's collision distance ([`evaluate_shielded`] takes
/// another).
pub fn evaluate_faulted(
    table: &DesignTable,
    world: Option<Arc<World>>,
    opts: &EvalOptions,
    faults: &SensorFaults,
    shield: bool,
) -> Result<EvalReport, EnvError> {
    let d_col = crate::offline::provenance::paper_config(&table.meta)?
        .reward
        .d_collision_m;
    evaluate_shielded(table, world, opts, faults, shield.then_some(d_col))
}

/// [`evaluate_faulted`] with the shield's threshold a choice: `shield_distance_m` is `None`
/// for the shield off, else the distance below which a return ahead blocks a move (flight's
/// [`crate::flight::mission::MissionConfig::shield_distance_m`]). Eq. 12 keeps the table's collision
/// distance whatever the shield uses. Starts and fault draws do not depend on it, so two
/// thresholds are compared on the same starts.
pub fn evaluate_shielded(
    table: &DesignTable,
    world: Option<Arc<World>>,
    opts: &EvalOptions,
    faults: &SensorFaults,
    shield_distance_m: Option<f64>,
) -> Result<EvalReport, EnvError> {
    let shield = shield_distance_m.is_some();
    // No fence: the world's bounds are left to eq. 12 and contact, as in training.
    let rules = SafetyRules {
        shield_distance_m,
        ..SafetyRules::NONE
    };
    let world = world_of(table, world)?;
    let mut cfg = crate::offline::provenance::paper_config(&table.meta)?;
    if let Some(f) = opts.fidelity {
        cfg.sim.fidelity = f;
    }
    let mut sim = crate::offline::provenance::sim(&table.meta)?;
    sim.estimator.pos_drift_speed_mps = faults.drift_mps;
    let mut env = Env::new(&cfg, sim, world.clone(), opts.seed)?;
    env.set_max_steps(opts.steps);
    let mut policy = DesignPolicy::new(table.clone());
    let actions = table.design().actions.clone();
    let mut sensor = SensorView::new(table.design().sensor);
    let mut lidar = LidarFaults::new(faults, opts.seed);
    let mut tally = Tally::new(&world, opts);
    let mut interventions = 0u64;
    let mut decisions = Vec::new();
    for i in 0..opts.starts {
        env.reset(mix_seed(opts.seed, i as u64))?;
        lidar.reset(mix_seed(opts.seed ^ FAULT_SEED_SALT, i as u64));
        let t_s = env.time_s();
        let mut view = lidar.at_decision(sensor.deliver(env.scan()), t_s).clone();
        let mut run = tally.begin(&env);
        loop {
            let pose = agent_pose(&env);
            let proposal = policy.propose(&view, &pose);
            // The flight's own decision rule, on the faulty scan.
            let d = choose(&proposal, &view, &pose, &rules);
            if (i as usize) < opts.keep_trajectories {
                decisions.push(EvalDecision {
                    start: i,
                    scan: view.clone(),
                    pose,
                    state_id: proposal.state_id,
                    decision: d,
                });
            }
            let mut seen = Faulted {
                view: &mut sensor,
                lidar: &mut lidar,
            };
            let flown = fly(&mut env, &actions, &d, cfg.sim.fidelity, &rules, &mut seen);
            interventions += flown.interventions as u64;
            let st = flown.step;
            tracing::debug!(
                start = i,
                state = proposal.state_id,
                action = d.action_name(),
                "decision"
            );
            if run.record(&st) {
                break;
            }
            let t_s = env.time_s();
            view.clone_from(lidar.at_decision(sensor.deliver(env.scan()), t_s));
        }
        tally.end(run, i);
    }
    let mut report = tally.report(&world, cfg.sim.fidelity, opts);
    report.shield = shield;
    report.shield_distance_m = shield_distance_m;
    report.shield_interventions = interventions;
    report.faults = faults.clone();
    report.decisions = decisions;
    Ok(report)
}

/// One start in progress.
struct Run {
    start: Vec3,
    pts: Vec<[f64; 2]>,
    survived: u32,
    path_m: f64,
    collided: bool,
    touched: bool,
    timeouts: u64,
    last: Vec3,
}

impl Run {
    /// Records a step; `true` when the start is over.
    fn record(&mut self, st: &Step) -> bool {
        let p = st.info.pos_ned_m;
        self.path_m += ((p.x - self.last.x).powi(2) + (p.y - self.last.y).powi(2)).sqrt();
        self.last = p;
        self.pts.push([p.x, p.y]);
        if st.info.move_result == Some(qavoid_sitl::sim::MoveResult::TimedOut) {
            self.timeouts += 1;
        }
        if st.terminated {
            self.collided = st.info.collision;
            self.touched = st.info.contact;
            return true;
        }
        self.survived += 1;
        st.truncated
    }
}

/// Counts over all starts, then the report.
struct Tally {
    spawn: qavoid_sitl::world::Rect,
    keep: usize,
    region_counts: [[(u32, u32); GRID]; GRID],
    successes: u32,
    collisions: u32,
    contacts: u32,
    timeouts: u64,
    sum_steps: u64,
    sum_path: f64,
    trajectories: Vec<Trajectory>,
}

impl Tally {
    fn new(world: &World, opts: &EvalOptions) -> Self {
        Self {
            spawn: world.spawn,
            keep: opts.keep_trajectories,
            region_counts: [[(0, 0); GRID]; GRID],
            successes: 0,
            collisions: 0,
            contacts: 0,
            timeouts: 0,
            sum_steps: 0,
            sum_path: 0.0,
            trajectories: Vec::new(),
        }
    }

    fn begin(&self, env: &Env) -> Run {
        let (start, _) = env.pose();
        Run {
            start,
            pts: vec![[start.x, start.y]],
            survived: 0,
            path_m: 0.0,
            collided: false,
            touched: false,
            timeouts: 0,
            last: start,
        }
    }

    fn end(&mut self, run: Run, i: u32) {
        let sp = self.spawn;
        let cell = |n: f64, e: f64| {
            let r =
                ((n - sp.north_min_m) / (sp.north_max_m - sp.north_min_m) * GRID as f64) as usize;
            let c = ((e - sp.east_min_m) / (sp.east_max_m - sp.east_min_m) * GRID as f64) as usize;
            (r.min(GRID - 1), c.min(GRID - 1))
        };
        let ok = !run.collided && !run.touched;
        self.successes += ok as u32;
        self.collisions += run.collided as u32;
        self.contacts += run.touched as u32;
        self.timeouts += run.timeouts;
        self.sum_steps += run.survived as u64;
        self.sum_path += run.path_m;
        let (r, c) = cell(run.start.x, run.start.y);
        self.region_counts[r][c].0 += 1;
        self.region_counts[r][c].1 += ok as u32;
        if self.trajectories.len() < self.keep {
            self.trajectories.push(Trajectory {
                points_ne_m: run.pts,
                collision: run.collided,
                contact: run.touched,
                label: format!("start {i}"),
                goal_ne_m: None,
            });
        }
    }

    fn report(self, world: &World, fidelity: Fidelity, opts: &EvalOptions) -> EvalReport {
        let sp = self.spawn;
        let n = opts.starts.max(1) as f64;
        let mut regions = Vec::new();
        for (r, row) in self.region_counts.iter().enumerate() {
            for (c, &(k, ok)) in row.iter().enumerate() {
                let nr = (sp.north_max_m - sp.north_min_m) / GRID as f64;
                let ec = (sp.east_max_m - sp.east_min_m) / GRID as f64;
                regions.push(RegionReport {
                    row: r,
                    col: c,
                    north_m: [
                        sp.north_min_m + nr * r as f64,
                        sp.north_min_m + nr * (r + 1) as f64,
                    ],
                    east_m: [
                        sp.east_min_m + ec * c as f64,
                        sp.east_min_m + ec * (c + 1) as f64,
                    ],
                    starts: k,
                    successes: ok,
                    success_rate: if k > 0 { ok as f64 / k as f64 } else { 0.0 },
                });
            }
        }
        EvalReport {
            world: world.name.clone(),
            fidelity,
            seed: opts.seed,
            starts: opts.starts,
            steps: opts.steps,
            successes: self.successes,
            success_rate: self.successes as f64 / n,
            collisions: self.collisions,
            contacts: self.contacts,
            mean_steps: self.sum_steps as f64 / n,
            mean_path_m: self.sum_path / n,
            move_timeouts: self.timeouts,
            shield: false,
            shield_distance_m: None,
            shield_interventions: 0,
            faults: SensorFaults::default(),
            regions,
            trajectories: self.trajectories,
            decisions: Vec::new(),
        }
    }
}

impl EvalReport {
    /// A human-readable summary (several lines).
    pub fn text(&self) -> String {
        let mut s = format!(
            "world {} ({:?}), {} starts x {} decisions (seed {}):\n  success {:.1}% ({}/{}), \
             paper collisions {}, physical contacts {}, mean decisions survived {:.2}, mean \
             path {:.2} m, move timeouts {}\n  by spawn region (rows south -> north, columns \
             west -> east):\n",
            self.world,
            self.fidelity,
            self.starts,
            self.steps,
            self.seed,
            100.0 * self.success_rate,
            self.successes,
            self.starts,
            self.collisions,
            self.contacts,
            self.mean_steps,
            self.mean_path_m,
            self.move_timeouts
        );
        if self.shield || self.faults.any() {
            s.push_str(&format!(
                "  shield {} ({} interventions), sensor faults: {}\n",
                match self.shield_distance_m {
                    Some(m) if self.shield => format!("on at {m} m"),
                    _ if self.shield => "on".to_string(),
                    _ => "off".to_string(),
                },
                self.shield_interventions,
                self.faults.describe()
            ));
        }
        for r in (0..GRID).rev() {
            s.push_str("   ");
            for c in 0..GRID {
                let g = &self.regions[r * GRID + c];
                if g.starts == 0 {
                    s.push_str("      -     ");
                } else {
                    s.push_str(&format!(
                        " {:5.1}% ({:3})",
                        100.0 * g.success_rate,
                        g.starts
                    ));
                }
            }
            s.push('\n');
        }
        s
    }
}
