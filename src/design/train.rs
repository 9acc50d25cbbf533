//! Training a [`Design`](crate::design::Design) for long flights: Q-learning (eqs. 1-3, the
//! paper's [`updated_q`] and [`next_epsilon`]) over the design's rows and columns, with the
//! training world drawn per episode from the config's worlds (domain randomization), episodes
//! of `training.max_steps` decisions, and optionally the shield active (the agent then learns
//! from the moves the shield lets through). Randomness comes from the seed only.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Instant;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use qavoid_sitl::contract::config::ConfigError;
use qavoid_sitl::sim::SimConfig;

use crate::agent::qlearning::{next_epsilon, updated_q};
use crate::design::config::{GoalTraining, LongFlightConfig};
use crate::design::fly::{agent_pose, fly};
use crate::design::policy::DesignPolicy;
use crate::design::table::DesignMeta;
use crate::design::table::DesignTable;
use crate::design::view::SensorView;
use crate::env::{env_sim_config, mix_seed, Env, EnvError};
use crate::goal::eval::draw_goal;
use crate::goal::features::{goal_distance_m, goal_terms};
use crate::goal::geo::PointNe;
use crate::pose::Pose;
use crate::record::EpisodeLog;
use crate::safety::{choose, SafetyRules};

/// Training could not start or go on.
#[derive(Debug, thiserror::Error)]
pub enum DesignTrainError {
    #[error(transparent)]
    Config(#[from] ConfigError),
    #[error(transparent)]
    Env(#[from] EnvError),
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

impl From<DesignTrainError> for crate::train::RunError {
    fn from(e: DesignTrainError) -> Self {
        match e {
            DesignTrainError::Config(c) => crate::train::RunError::Write(c),
            DesignTrainError::Env(e) => crate::train::RunError::Env(e),
            other @ DesignTrainError::NoGoal { .. } => {
                crate::train::RunError::Input(other.to_string())
            }
        }
    }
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

/// The training worlds, built (with their environments) the first time they are drawn.
struct WorldPool<'a> {
    opts: &'a DesignTrainOptions,
    /// (entry, k) for every world.
    index: Vec<(usize, usize)>,
    envs: HashMap<usize, Env>,
    names: Vec<String>,
}

impl<'a> WorldPool<'a> {
    fn new(opts: &'a DesignTrainOptions) -> Self {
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

/// ε-greedy over the columns (eq. 2): uniform with probability ε, else the best value with
/// ties broken at random (seeded), as the paper's learner.
pub(crate) fn select(row: &[f64], epsilon: f64, rng: &mut ChaCha8Rng) -> usize {
    if rng.random::<f64>() < epsilon {
        return rng.random_range(0..row.len());
    }
    let best = row.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let ties = row.iter().filter(|&&v| v == best).count();
    let mut k = rng.random_range(0..ties);
    for (i, &v) in row.iter().enumerate() {
        if v == best {
            if k == 0 {
                return i;
            }
            k -= 1;
        }
    }
    0
}

/// A training goal for a vehicle at `pose` in `env`'s world, by the one rule goals are drawn
/// by ([`draw_goal`]) with `[goal]`'s distances and clearance.
fn goal_from(g: &GoalTraining, env: &Env, pose: &Pose, rng: &mut ChaCha8Rng) -> Option<PointNe> {
    let from = PointNe::new(pose.pos_ned_m.x, pose.pos_ned_m.y);
    let range = (g.min_distance_m, g.max_distance_m);
    draw_goal(env.world(), from, range, g.clearance_m, rng)
}

/// Trains one seed. `on_episode` sees every finished episode.
pub fn train(
    opts: &DesignTrainOptions,
    on_episode: &mut dyn FnMut(&EpisodeLog),
) -> Result<DesignTrainReport, DesignTrainError> {
    let cfg = &opts.config;
    let t = &cfg.training;
    let episodes = opts.episodes.unwrap_or(t.episodes);
    let design = cfg.design.clone();
    let fidelity = cfg.sim.fidelity;
    let mut pool = WorldPool::new(opts);
    let mut policy = DesignPolicy::new(DesignTable::new(DesignMeta {
        design: design.clone(),
        config: crate::provenance::record_training(cfg),
        sim: crate::provenance::record(&env_sim_config(&cfg.paper_config(), opts.sim.clone())),
        seed: opts.seed,
        episodes: 0,
        interrupted: false,
        worlds: Vec::new(),
    }));
    let mut view = SensorView::new(design.sensor);
    let mut rng = ChaCha8Rng::seed_from_u64(mix_seed(opts.seed, u64::MAX - 1));
    let mut epsilon = t.epsilon0;
    let mut log = Vec::with_capacity((episodes as usize).min(1 << 16));
    let mut agent_steps = 0u64;
    let mut interrupted = false;
    let rules = SafetyRules {
        shield_distance_m: cfg.training_shield_m,
        fence: None,
    };
    let t0 = Instant::now();
    for ep in 0..episodes {
        if opts
            .stop
            .as_ref()
            .is_some_and(|s| s.load(Ordering::Relaxed))
        {
            interrupted = true;
            break;
        }
        let w = rng.random_range(0..pool.index.len());
        let env = pool.env(w)?;
        env.reset(mix_seed(opts.seed, ep as u64))?;
        if let Some(g) = &cfg.goal {
            // A goal 10-40 m from the start (the pairs); a start with none around it
            // (a small world, a crowded corner) is drawn again.
            let mut k = 0u64;
            let goal = loop {
                if let Some(at) = goal_from(g, env, &agent_pose(env), &mut rng) {
                    break at;
                }
                k += 1;
                if k > 20 {
                    return Err(DesignTrainError::NoGoal {
                        world: env.world().name.clone(),
                        min_m: g.min_distance_m,
                        max_m: g.max_distance_m,
                        clearance_m: g.clearance_m,
                    });
                }
                env.reset(mix_seed(mix_seed(opts.seed, ep as u64), k))?;
            };
            policy.set_goal(Some(goal));
        }
        // The pose the agent plans from; after each move, the pose the move ended at.
        let mut pose = agent_pose(env);
        let row0 = policy.row(view.deliver(env.scan()));
        let mut s = policy.row_at(row0, &pose);
        let mut goal_m = policy.goal().map(|g| goal_distance_m(&pose, &g));
        let mut e = EpisodeLog {
            episode: ep,
            reward: 0.0,
            steps: 0,
            epsilon,
            collided: false,
            contact: false,
        };
        loop {
            let a = select(policy.table.row(s), epsilon, &mut rng);
            // The explorer's pick first, then the rest best first; the one decision rule
            // (with the shield, or with no rules: the pick itself) decides what is flown.
            let proposal = policy.proposal(s, &pose, Some(a));
            let d = choose(&proposal, view.deliver(env.scan()), &pose, &rules);
            let flown = fly(env, &design.actions, &d, fidelity, &rules, &mut view);
            let st = flown.step;
            let pose2 = agent_pose(env);
            let obstacle_row = policy.row(view.deliver(env.scan()));
            let s2 = policy.row_at(obstacle_row, &pose2);
            // The goal's terms are added to the paper's (a collision keeps its -100 alone);
            // arriving ends the step's value like a terminal state.
            let (reward, arrived) = match (&cfg.goal, policy.goal(), goal_m) {
                (Some(g), Some(at), Some(before_m)) => {
                    let after_m = goal_distance_m(&pose2, &at);
                    goal_m = Some(after_m);
                    let t = goal_terms(&st.info.terms, before_m, after_m, &g.reward);
                    (t.total, t.arrived)
                }
                _ => (st.reward, false),
            };
            if let Some(a) = flown.col {
                let tab = &mut policy.table;
                let q = updated_q(
                    tab.q(s, a),
                    reward,
                    tab.max_q(s2),
                    st.terminated || arrived,
                    t.alpha,
                    t.gamma,
                );
                tab.set(s, a, q);
                tab.visit(s, a);
            }
            e.reward += reward;
            e.steps += 1;
            if st.terminated {
                e.collided = st.info.collision;
                e.contact = st.info.contact;
                break;
            }
            if st.truncated {
                break;
            }
            s = s2;
            pose = pose2;
            if arrived {
                // The next goal from here: one episode flies several legs, as a mission does.
                let g = cfg.goal.as_ref().expect("arrival needs goals");
                let Some(next) = goal_from(g, env, &pose, &mut rng) else {
                    break;
                };
                policy.set_goal(Some(next));
                goal_m = Some(goal_distance_m(&pose, &next));
                s = policy.row_at(obstacle_row, &pose);
            }
        }
        agent_steps += e.steps as u64;
        epsilon = next_epsilon(epsilon, t);
        on_episode(&e);
        log.push(e);
    }
    let wall_s = t0.elapsed().as_secs_f64();
    let mut table = policy.table;
    table.meta.episodes = log.len() as u32;
    table.meta.interrupted = interrupted;
    table.meta.worlds = pool.names;
    Ok(DesignTrainReport {
        table,
        log,
        agent_steps,
        wall_s,
    })
}

/// What one seed of [`train_seeds`] did.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct SeedRun {
    pub seed: u64,
    pub episodes: u32,
    pub agent_steps: u64,
    pub wall_s: f64,
    pub visited_states: usize,
    pub interrupted: bool,
}

/// One seed's trainer: [`train`], or another environment's on the same options and report
/// (the cruise trainer, `crate::design::cruise_train::train`).
pub type Trainer = fn(
    &DesignTrainOptions,
    &mut dyn FnMut(&EpisodeLog),
) -> Result<DesignTrainReport, DesignTrainError>;

/// Trains `seeds` on `threads` threads, each into `dir/seed-N/` (`qtable.json`,
/// `training.csv`); `on_episode(seed, log)` sees every episode of every seed.
pub fn train_seeds(
    opts: &DesignTrainOptions,
    seeds: &[u64],
    dir: &Path,
    threads: usize,
    on_episode: &(dyn Fn(u64, &EpisodeLog) + Sync),
) -> Result<Vec<SeedRun>, crate::train::RunError> {
    train_seeds_with(train, opts, seeds, dir, threads, on_episode)
}

/// [`train_seeds`] with another seed trainer.
pub fn train_seeds_with(
    trainer: Trainer,
    opts: &DesignTrainOptions,
    seeds: &[u64],
    dir: &Path,
    threads: usize,
    on_episode: &(dyn Fn(u64, &EpisodeLog) + Sync),
) -> Result<Vec<SeedRun>, crate::train::RunError> {
    let next = std::sync::atomic::AtomicUsize::new(0);
    let results = std::sync::Mutex::new(Vec::new());
    std::thread::scope(|sc| {
        for _ in 0..threads.clamp(1, seeds.len().max(1)) {
            sc.spawn(|| loop {
                let i = next.fetch_add(1, Ordering::Relaxed);
                let Some(&seed) = seeds.get(i) else { break };
                let r = train_one(trainer, opts, seed, dir, on_episode);
                let failed = r.is_err();
                results.lock().unwrap_or_else(|p| p.into_inner()).push(r);
                if failed {
                    next.store(seeds.len(), Ordering::Relaxed);
                }
            });
        }
    });
    let mut runs = Vec::new();
    for r in results.into_inner().unwrap_or_else(|p| p.into_inner()) {
        runs.push(r?);
    }
    runs.sort_by_key(|r| r.seed);
    Ok(runs)
}

fn train_one(
    trainer: Trainer,
    opts: &DesignTrainOptions,
    seed: u64,
    dir: &Path,
    on_episode: &(dyn Fn(u64, &EpisodeLog) + Sync),
) -> Result<SeedRun, crate::train::RunError> {
    let mut o = opts.clone();
    o.seed = seed;
    let r = trainer(&o, &mut |e| on_episode(seed, e))?;
    let d = crate::train::seed_dir(dir, seed);
    r.table.save(&d.join("qtable.json"))?;
    qavoid_sitl::contract::config::write_atomic(
        &d.join("training.csv"),
        crate::train::training_csv(&r.log).as_bytes(),
    )?;
    Ok(SeedRun {
        seed,
        episodes: r.log.len() as u32,
        agent_steps: r.agent_steps,
        wall_s: r.wall_s,
        visited_states: r.table.visited_states(),
        interrupted: r.table.meta.interrupted,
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
    fn goal_training_learns_to_reach_goals_it_never_trained_on() {
        // GIVEN the shipped goal design (configs/goal.toml) trained over its worlds, seed 1
        let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/goal.toml");
        let mut o = DesignTrainOptions::from_file(&p, 1).unwrap();
        o.episodes = Some(2000);
        let rep = train(&o, &mut |_| {}).unwrap();
        let design = rep.table.design().clone();
        let g = design.goal.clone().expect("a goal design");
        assert_eq!(rep.table.states(), design.state.count() * g.count());
        assert!(rep.agent_steps > 20_000, "{}", rep.agent_steps);
        // WHEN it flies 6 goals in a development world of the training generators at a seed
        // training never draws, in physics with the shield, through the evaluation's follower
        let suite = crate::suite::Suite::load(
            &Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/suites/goal-dev.toml"),
        )
        .unwrap();
        let world = Arc::new(suite.suite.worlds[0].build(&suite.path).unwrap());
        let mut cfg = o.config.paper_config();
        cfg.sim.fidelity = crate::config::Fidelity::Physics;
        let sim = env_sim_config(&cfg, o.sim.clone());
        let opts = crate::goal::eval::GoalEvalOptions {
            pairs: 6,
            ..Default::default()
        };
        let mut env = Env::new(&cfg, sim.clone(), world.clone(), opts.seed).unwrap();
        let pairs = crate::goal::eval::goal_pairs(&mut env, &world, 2.0, &opts).unwrap();
        let policy = DesignPolicy::new(rep.table);
        let runs = crate::goal::eval::fly_goals(
            &cfg,
            sim,
            world,
            crate::goal::eval::Pilot::Learned(&policy),
            &pairs,
            &opts,
        )
        .unwrap();
        // THEN most are reached, none touches anything, and the reached ones went somewhere
        // near the straight line (not round and round)
        let reached: Vec<_> = runs.iter().filter(|r| r.reached).collect();
        assert!(reached.len() >= 5, "{runs:?}");
        assert!(runs.iter().all(|r| !r.contact), "{runs:?}");
        for r in &reached {
            assert!(r.path_m < 2.0 * r.straight_m + 3.0, "{r:?}");
        }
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
