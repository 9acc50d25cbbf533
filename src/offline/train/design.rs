//! The stop-and-go training episodes ([`DecisionEpisodes`], an [`Episodes`] source of the one
//! training loop, [`episode::run`]): the paper's protocol in one world (`crate::offline::train::paper`) and
//! long flights of a [`Design`](crate::flight::policy::spec::Design) with the training world drawn per
//! episode from the config's worlds (domain randomization), episodes of `training.max_steps`
//! decisions, goals when the design has them, and optionally the shield active (the agent then
//! learns from the moves the shield lets through). Randomness comes from the seed only.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;
use std::sync::Arc;
use std::time::Instant;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use qavoid_sitl::contract::config::ConfigError;
use qavoid_sitl::sim::SimConfig;

use crate::flight::goal::features::goal_distance_m;
use crate::flight::goal::geo::PointNe;
use crate::flight::policy::design_policy::DesignPolicy;
use crate::flight::policy::table::DesignMeta;
use crate::flight::policy::table::DesignTable;
use crate::flight::pose::Pose;
use crate::flight::safety::{choose, SafetyRules};
use crate::offline::env::{env_sim_config, mix_seed, Env, EnvError};
use crate::offline::eval::goals::draw_goal;
use crate::offline::fly::{agent_pose, fly};
use crate::offline::record::EpisodeLog;
use crate::offline::train::episode::{self, Episodes, Trained, Transition};
use crate::offline::train::goal_reward::goal_terms;
use crate::offline::train::long_flight::{GoalTraining, LongFlightConfig};
use crate::offline::train::qlearning::QLearner;
use crate::offline::view::SensorView;

/// Training could not start or go on.
#[derive(Debug, thiserror::Error)]
pub enum DesignTrainError {
    #[error(transparent)]
    Config(#[from] ConfigError),
    #[error(transparent)]
    Env(#[from] EnvError),
    #[error(transparent)]
    Table(#[from] crate::flight::policy::qtable::QTableError),
    #[error(
        "training world `{world}` has no goal {min_m}-{max_m} m from its starts and {clearance_m} m \
         clear of every obstacle (21 starts tried): give [goal] a shorter min_distance_m or \
         max_distance_m that fits the world, or a smaller clearance_m"
    )]
    NoGoal {
        world: String,
        min_m: f64,
        max_m: f64,
        clearance_m: f64,
    },
}

/// What to train.
#[derive(Debug, Clone)]
pub struct DesignTrainOptions {
    pub config: LongFlightConfig,
    /// The config file (relative world files are resolved against its directory).
    pub config_path: PathBuf,
    pub sim: SimConfig,
    pub seed: u64,
    /// Override the config's episode count.
    pub episodes: Option<u32>,
    /// Set to stop after the current episode (Ctrl-C); the table so far is kept.
    pub stop: Option<Arc<AtomicBool>>,
}

impl DesignTrainOptions {
    /// From a config file: the config and its vehicle file (or the simulator's defaults).
    pub fn from_file(config_path: &Path, seed: u64) -> Result<Self, ConfigError> {
        let config = LongFlightConfig::load(config_path)?;
        let sim = match config.vehicle_path(config_path) {
            Some(v) => SimConfig::load(&v)?,
            None => SimConfig::default(),
        };
        Ok(Self {
            config,
            config_path: config_path.to_path_buf(),
            sim,
            seed,
            episodes: None,
            stop: None,
        })
    }
}

/// The result of [`train`].
#[derive(Debug, Clone)]
pub struct DesignTrainReport {
    pub table: DesignTable,
    pub log: Vec<EpisodeLog>,
    pub agent_steps: u64,
    /// Wall-clock time of the episode loop, seconds (measured, for reports only).
    pub wall_s: f64,
}

/// The training worlds of a long-flight config, built (with their environments) the first time
/// they are drawn.
pub struct WorldPool<'a> {
    opts: &'a DesignTrainOptions,
    /// (entry, k) for every world.
    index: Vec<(usize, usize)>,
    envs: HashMap<usize, Env>,
    names: Vec<String>,
}

impl<'a> WorldPool<'a> {
    pub fn new(opts: &'a DesignTrainOptions) -> Self {
        let index = opts
            .config
            .worlds
            .iter()
            .enumerate()
            .flat_map(|(e, w)| (0..w.len()).map(move |k| (e, k)))
            .collect();
        Self {
            opts,
            index,
            envs: HashMap::new(),
            names: Vec::new(),
        }
    }

    fn env(&mut self, i: usize) -> Result<&mut Env, DesignTrainError> {
        if !self.envs.contains_key(&i) {
            let (e, k) = self.index[i];
            let world = self.opts.config.worlds[e].build(k, &self.opts.config_path)?;
            self.names.push(world.name.clone());
            let cfg = self.opts.config.paper_config();
            let sim = env_sim_config(&cfg, self.opts.sim.clone());
            let mut env = Env::new(
                &cfg,
                sim,
                Arc::new(world),
                mix_seed(self.opts.seed, i as u64),
            )?;
            env.set_max_steps(cfg.training.max_steps);
            self.envs.insert(i, env);
        }
        Ok(self.envs.get_mut(&i).expect("inserted above"))
    }
}

/// Where the episodes of [`DecisionEpisodes`] fly.
pub enum Worlds<'a> {
    /// One world and its environment (the paper's protocol: nothing is drawn).
    One(Box<Env>),
    /// The config's worlds, one drawn per episode from the training stream.
    Pool(WorldPool<'a>),
}

impl Worlds<'_> {
    /// The environment of world `current` (the pool's index; the one world's whatever it is).
    fn env(&mut self, current: usize) -> Result<&mut Env, DesignTrainError> {
        match self {
            Worlds::One(env) => Ok(&mut **env),
            Worlds::Pool(p) => p.env(current),
        }
    }
}

/// Training episodes of decisions taken when the last move's pose is reached (the paper's
/// event-based protocol, Section IV), in one world or over drawn worlds, with goals when the
/// design has them; each decision goes through the one decision rule ([`choose`]: with the
/// training shield, or with no rules, the explorer's pick itself) and is flown by
/// [`fly`], as evaluation flies it.
pub struct DecisionEpisodes<'a> {
    worlds: Worlds<'a>,
    /// The world of the current episode (its index in the pool).
    current: usize,
    policy: DesignPolicy,
    view: SensorView,
    rules: SafetyRules,
    fidelity: crate::config::Fidelity,
    goal: Option<GoalTraining>,
    seed: u64,
    /// The pose the agent plans from: where the last move ended.
    pose: Pose,
    /// The distance to the goal at `pose`.
    goal_m: Option<f64>,
}

impl<'a> DecisionEpisodes<'a> {
    /// Episodes of `table` (its design) in `worlds`, trained by `config` (its shield, fidelity
    /// and goals); episode `k` starts from the start drawn by `mix_seed(seed, k)`.
    pub fn new(
        worlds: Worlds<'a>,
        table: DesignTable,
        config: &LongFlightConfig,
        seed: u64,
    ) -> Self {
        Self {
            worlds,
            current: 0,
            view: SensorView::new(table.design().sensor),
            policy: DesignPolicy::new(table),
            rules: SafetyRules {
                shield_distance_m: config.training_shield_m,
                ..SafetyRules::NONE
            },
            fidelity: config.sim.fidelity,
            goal: config.goal.clone(),
            seed,
            pose: Pose {
                pos_ned_m: qavoid_sitl::contract::geometry::Vec3::zeros(),
                yaw_rad: 0.0,
            },
            goal_m: None,
        }
    }

    /// The names of the worlds flown so far, in the order first flown.
    pub fn world_names(&self) -> Vec<String> {
        match &self.worlds {
            Worlds::One(env) => vec![env.world().name.clone()],
            Worlds::Pool(p) => p.names.clone(),
        }
    }

    /// Simulated time flown, seconds (every environment starts at 0).
    pub fn sim_time_s(&self) -> f64 {
        match &self.worlds {
            Worlds::One(env) => env.time_s(),
            Worlds::Pool(p) => p.envs.values().map(|e| e.time_s()).sum(),
        }
    }

    pub fn into_table(self) -> DesignTable {
        self.policy.table
    }

    /// A goal for the episode from the start (a start with none around it, a small world or
    /// a crowded corner, is drawn again, 20 times).
    fn draw_first_goal(&mut self, ep: u32, rng: &mut ChaCha8Rng) -> Result<(), DesignTrainError> {
        let Some(g) = self.goal.clone() else {
            return Ok(());
        };
        let seed = self.seed;
        let env = self.worlds.env(self.current)?;
        let goal = first_goal(
            env,
            &g,
            rng,
            |env, rng| goal_from(&g, env, &agent_pose(env), rng),
            |env, k| {
                env.reset(mix_seed(mix_seed(seed, ep as u64), k))?;
                Ok(())
            },
            |env| env.world().name.clone(),
        )?;
        self.policy.set_goal(Some(goal));
        Ok(())
    }
}

impl Episodes for DecisionEpisodes<'_> {
    type Error = DesignTrainError;

    fn table(&self) -> &DesignTable {
        &self.policy.table
    }
    fn table_mut(&mut self) -> &mut DesignTable {
        &mut self.policy.table
    }

    fn reset(&mut self, ep: u32, rng: &mut ChaCha8Rng) -> Result<usize, DesignTrainError> {
        if let Worlds::Pool(p) = &self.worlds {
            self.current = rng.random_range(0..p.index.len());
        }
        let seed = self.seed;
        self.worlds
            .env(self.current)?
            .reset(mix_seed(seed, ep as u64))?;
        self.draw_first_goal(ep, rng)?;
        let Self {
            worlds,
            current,
            policy,
            view,
            pose,
            goal_m,
            ..
        } = self;
        let env = worlds.env(*current)?;
        *pose = agent_pose(env);
        policy.forget();
        let row0 = policy.row(view.deliver(env.scan()), pose);
        *goal_m = policy.goal().map(|g| goal_distance_m(pose, &g));
        Ok(policy.row_at(row0, pose))
    }

    fn step(
        &mut self,
        s: usize,
        a: usize,
        rng: &mut ChaCha8Rng,
    ) -> Result<Transition, DesignTrainError> {
        let Self {
            worlds,
            current,
            policy,
            view,
            rules,
            fidelity,
            goal,
            pose,
            goal_m,
            ..
        } = self;
        let env = worlds.env(*current)?;
        // The explorer's pick first, then the rest best first; the one decision rule
        // (with the shield, or with no rules: the pick itself) decides what is flown.
        let proposal = policy.proposal(s, pose, Some(a));
        let d = choose(&proposal, view.deliver(env.scan()), pose, rules);
        let actions = &policy.table.design().actions;
        let flown = fly(env, actions, &d, *fidelity, rules, view);
        let st = flown.step;
        let pose2 = agent_pose(env);
        let obstacle_row = policy.row(view.deliver(env.scan()), &pose2);
        let s2 = policy.row_at(obstacle_row, &pose2);
        // The goal's terms are added to the paper's (a collision keeps its -100 alone);
        // arriving ends the step's value like a terminal state.
        let (reward, arrived) = match (&*goal, policy.goal(), *goal_m) {
            (Some(g), Some(at), Some(before_m)) => {
                let after_m = goal_distance_m(&pose2, &at);
                *goal_m = Some(after_m);
                let t = goal_terms(&st.info.terms, before_m, after_m, &g.reward);
                (t.total, t.arrived)
            }
            _ => (st.reward, false),
        };
        *pose = pose2;
        let mut over = st.terminated || st.truncated;
        let mut continue_row = s2;
        if arrived && !over {
            // The next goal from here: one episode flies several legs, as a mission does.
            let g = goal.as_ref().expect("arrival needs goals");
            match goal_from(g, env, pose, rng) {
                Some(next) => {
                    policy.set_goal(Some(next));
                    *goal_m = Some(goal_distance_m(pose, &next));
                    continue_row = policy.row_at(obstacle_row, pose);
                }
                None => over = true,
            }
        }
        Ok(Transition {
            flown: flown.col,
            reward,
            next_row: s2,
            terminal: st.terminated || arrived,
            collision: st.terminated && st.info.collision,
            contact: st.terminated && st.info.contact,
            over,
            continue_row,
        })
    }
}

/// The episode's first goal: `draw` from the start, and where the start has none around it (a
/// small world, a crowded corner) `redraw` the start (attempt `k`, 1..=20) and try again; after
/// 20 a [`DesignTrainError::NoGoal`] naming the world `name` gives. `at` is whatever `draw`
/// reads and `redraw` resets (the environment, and what observes it).
pub(crate) fn first_goal<S>(
    at: &mut S,
    g: &GoalTraining,
    rng: &mut ChaCha8Rng,
    draw: impl Fn(&S, &mut ChaCha8Rng) -> Option<PointNe>,
    mut redraw: impl FnMut(&mut S, u64) -> Result<(), DesignTrainError>,
    name: impl Fn(&S) -> String,
) -> Result<PointNe, DesignTrainError> {
    for k in 1..=21u64 {
        if let Some(goal) = draw(at, rng) {
            return Ok(goal);
        }
        if k <= 20 {
            redraw(at, k)?;
        }
    }
    Err(DesignTrainError::NoGoal {
        world: name(at),
        min_m: g.min_distance_m,
        max_m: g.max_distance_m,
        clearance_m: g.clearance_m,
    })
}

/// A training goal for a vehicle at `pose` in `env`'s world, by the one rule goals are drawn
/// by ([`draw_goal`]) with `[goal]`'s distances and clearance.
fn goal_from(g: &GoalTraining, env: &Env, pose: &Pose, rng: &mut ChaCha8Rng) -> Option<PointNe> {
    let from = PointNe::new(pose.pos_ned_m.x, pose.pos_ned_m.y);
    let range = (g.min_distance_m, g.max_distance_m);
    draw_goal(env.world(), from, range, g.clearance_m, rng)
}

/// The record of a table about to be trained by `config` with `sim` (before its worlds are
/// known).
pub fn meta_of(config: &LongFlightConfig, sim: &SimConfig, seed: u64) -> DesignMeta {
    DesignMeta {
        design: config.design.clone(),
        config: crate::offline::provenance::record_training(config),
        sim: crate::offline::provenance::record(&env_sim_config(
            &config.paper_config(),
            sim.clone(),
        )),
        seed,
        episodes: 0,
        interrupted: false,
        worlds: Vec::new(),
        world: None,
        ensemble: None,
    }
}

/// Trains `source`'s table by the one loop ([`episode::run`]), seeded by `seed` (the
/// explorer's stream and the source's draws), and writes what was trained into its record.
pub fn train_source<E: Episodes>(
    mut source: E,
    training: &crate::config::TrainingConfig,
    seed: u64,
    episodes: u32,
    stop: Option<&AtomicBool>,
    on_episode: &mut dyn FnMut(&EpisodeLog),
) -> Result<(E, Trained, QLearner, f64), E::Error> {
    let mut learner = QLearner::for_table(training, source.table());
    let mut rng = ChaCha8Rng::seed_from_u64(mix_seed(seed, u64::MAX - 1));
    let t0 = Instant::now();
    let r = episode::run(
        &mut source,
        &mut learner,
        &mut rng,
        episodes,
        stop,
        on_episode,
    )?;
    let wall_s = t0.elapsed().as_secs_f64();
    let m = &mut source.table_mut().meta;
    m.episodes = r.log.len() as u32;
    m.interrupted = r.interrupted;
    Ok((source, r, learner, wall_s))
}

/// Trains one seed. `on_episode` sees every finished episode.
pub fn train(
    opts: &DesignTrainOptions,
    on_episode: &mut dyn FnMut(&EpisodeLog),
) -> Result<DesignTrainReport, DesignTrainError> {
    let cfg = &opts.config;
    let table = DesignTable::new(meta_of(cfg, &opts.sim, opts.seed));
    let source = DecisionEpisodes::new(Worlds::Pool(WorldPool::new(opts)), table, cfg, opts.seed);
    let episodes = opts.episodes.unwrap_or(cfg.training.episodes);
    let stop = opts.stop.as_deref();
    let (source, r, _, wall_s) =
        train_source(source, &cfg.training, opts.seed, episodes, stop, on_episode)?;
    let worlds = source.world_names();
    let mut table = source.into_table();
    table.meta.worlds = worlds;
    Ok(DesignTrainReport {
        table,
        log: r.log,
        agent_steps: r.agent_steps,
        wall_s,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Fidelity;

    fn opts(text: &str) -> DesignTrainOptions {
        let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/x.toml");
        let config: LongFlightConfig = qavoid_sitl::contract::config::parse_toml(text, &p).unwrap();
        config.validate(&p).unwrap();
        DesignTrainOptions {
            config,
            config_path: p,
            sim: SimConfig::default(),
            seed: 5,
            episodes: None,
            stop: None,
        }
    }

    const FOREST: &str = "[[worlds]]\nseeds = [1, 20]\n[worlds.generator.forest]\n\
        bounds = { north_min_m = 0.0, north_max_m = 30.0, east_min_m = 0.0, east_max_m = 30.0 }\n\
        spawn = { north_min_m = 5.0, north_max_m = 25.0, east_min_m = 5.0, east_max_m = 25.0 }\n\
        altitude_m = 2.0\ndensity_per_100m2 = 2.0\nradius_min_m = 0.2\nradius_max_m = 0.4\n\
        min_gap_m = 4.0\nheight_m = 4.0\nwalls = true\n";

    #[test]
    fn long_flight_training_learns_draws_worlds_and_is_seeded() {
        // GIVEN a sector design over 20 generated forests, 200 episodes of 50 decisions
        let text = format!(
            "training_shield_m = 1.5\n[design]\nsensor = \"obstacle_distance72\"\n\
             [design.state]\nkind = \"sectors\"\nfov_deg = 180.0\nzones = 4\nbins_m = [2.0, 4.0]\n\
             [design.actions]\nheadings_deg = [0.0, 45.0, -45.0, 90.0, -90.0]\n\
             [training]\nepisodes = 200\nmax_steps = 50\nepsilon_decay = 0.03\n\
             [sim]\nfidelity = \"kinematic\"\n{FOREST}"
        );
        let o = opts(&text);
        assert_eq!(o.config.sim.fidelity, Fidelity::Kinematic);
        let a = train(&o, &mut |_| {}).unwrap();
        // THEN it is deterministic, visits many rows of the design, drew several worlds
        let b = train(&o, &mut |_| {}).unwrap();
        assert_eq!(a.table, b.table);
        assert_eq!(a.log.len(), 200);
        assert!(
            a.table.visited_states() > 20,
            "{}",
            a.table.visited_states()
        );
        assert!(a.table.meta.worlds.len() > 5, "{:?}", a.table.meta.worlds);
        assert!(a.agent_steps > 200 * 10, "{}", a.agent_steps);
        // and another seed trains another table
        let mut o2 = o.clone();
        o2.seed = 6;
        assert_ne!(train(&o2, &mut |_| {}).unwrap().table, a.table);
    }

    #[test]
    fn mirror_training_learns_each_move_as_its_mirror_image_too() {
        // GIVEN a goal design with every mirrored digit (zones, side, turn memory, goal)
        let text = format!(
            "[design.state]\nkind = \"sectors\"\nfov_deg = 180.0\nzones = 4\nbins_m = [2.0]\n\
             nearest_side = true\n[design.memory]\nprevious_turn = true\n\
             [design.actions]\nheadings_deg = [0.0, 45.0, -45.0]\n\
             [design.goal]\nsectors = 8\ndistance_bins_m = [3.0]\n[goal]\n\
             [training]\nepisodes = 40\nmax_steps = 40\nmirror = true\n\
             [sim]\nfidelity = \"kinematic\"\n{FOREST}"
        );
        let mirrored = train(&opts(&text), &mut |_| {}).unwrap().table;
        let flown = train(&opts(&text.replace("mirror = true", "")), &mut |_| {})
            .unwrap()
            .table;
        // THEN every (row, move) was learned as often as its mirror image, and more rows hold
        // values than flying alone filled
        let d = mirrored.design().clone();
        for r in 0..mirrored.states() {
            for a in 0..mirrored.actions() {
                let m = d.mirror_column(a).unwrap();
                assert_eq!(
                    mirrored.visits(r)[a],
                    mirrored.visits(d.mirror_row(r))[m],
                    "row {r} col {a}"
                );
            }
        }
        assert!(
            mirrored.visited_states() > flown.visited_states(),
            "{} vs {}",
            mirrored.visited_states(),
            flown.visited_states()
        );
        // and a design whose moves are not symmetric is refused by the field's name
        let p = Path::new("lopsided.toml");
        let text = text.replace("[0.0, 45.0, -45.0]", "[0.0, 45.0, -30.0]");
        let config: LongFlightConfig = qavoid_sitl::contract::config::parse_toml(&text, p).unwrap();
        let e = config.validate(p).unwrap_err().to_string();
        assert!(
            e.contains("training.mirror") && e.contains("h+45") && e.contains("lopsided.toml"),
            "{e}"
        );
    }

    #[test]
    fn goal_training_is_seeded_and_a_world_without_goals_says_so() {
        let goal = "[design.goal]\nsectors = 8\ndistance_bins_m = [3.0]\n[goal]\n";
        let text = format!(
            "[design.state]\nkind = \"sectors\"\nfov_deg = 180.0\nzones = 3\nbins_m = [2.0]\n\
             {goal}[training]\nepisodes = 30\nmax_steps = 40\n[sim]\nfidelity = \"kinematic\"\n{FOREST}"
        );
        let o = opts(&text);
        let a = train(&o, &mut |_| {}).unwrap();
        assert_eq!(a.table, train(&o, &mut |_| {}).unwrap().table);
        assert_eq!(a.table.states(), 8 * 8 * 2);
        // A 30 m world cannot hold a goal 40-50 m from its starts: refused by name.
        let far = opts(&text.replace(
            "[goal]\n",
            "[goal]\nmin_distance_m = 45.0\nmax_distance_m = 50.0\n",
        ));
        let e = train(&far, &mut |_| {}).unwrap_err().to_string();
        assert!(
            e.contains("no goal 45-50 m") && e.contains("min_distance_m"),
            "{e}"
        );
    }
}
