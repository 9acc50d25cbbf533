//! Training a cruise table (issue 19): Q-learning (eqs. 1-3, the paper's [`updated_q`] and
//! [`next_epsilon`], the one ε-greedy [`epsilon_greedy`]) over decisions on the move in
//! the physics [`CruiseEnv`], one training world and one vehicle response drawn per episode,
//! random goals as in goal training, every command flown through the one cruise decision rule
//! ([`choose_cruise`], the speed-aware shield on). A pick the rules override is also learned
//! from, with the override's cost (the table learns not to ask for what the brake refuses).
//! Randomness comes from the seed only.

use std::collections::HashMap;
use std::sync::atomic::Ordering;
use std::sync::Arc;
use std::time::Instant;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use qavoid_sitl::contract::scan::Scan;
use qavoid_sitl::sim::SimConfig;

use crate::flight::goal::features::goal_distance_m;
use crate::flight::goal::geo::PointNe;
use crate::flight::ground::GroundFilter;
use crate::flight::policy::cruise::Motion;
use crate::flight::policy::cruise_policy::CruisePolicy;
use crate::flight::policy::table::{DesignMeta, DesignTable};
use crate::flight::safety::{choose_cruise, CruiseRules};
use crate::offline::cruise_env::CruiseEnv;
use crate::offline::cruise_reward::{CruiseTraining, PeriodOutcome};
use crate::offline::env::{env_sim_config, mix_seed};
use crate::offline::eval::goals::draw_goal;
use crate::offline::record::EpisodeLog;
use crate::offline::train::design::{
    first_goal, DesignTrainError, DesignTrainOptions, DesignTrainReport,
};
use crate::offline::train::qlearning::Mirror;
use crate::offline::train::qlearning::{epsilon_greedy, next_epsilon, updated_q};
use crate::offline::view::SensorView;

/// A decision point: the scan as delivered, the motion, the obstacle row and the table row.
#[derive(Debug, Clone)]
pub struct Observed {
    pub scan: Scan,
    pub motion: Motion,
    pub obstacle_row: usize,
    pub row: usize,
}

/// Looks at the vehicle as flight does: the scan delivered in the table's layout with flight's
/// ground rule for the lidar's tilt, the motion, the rows.
pub fn observe(env: &mut CruiseEnv, policy: &mut CruisePolicy, view: &mut SensorView) -> Observed {
    // the brake counts on the vehicle flown, as flight fits it to the autopilot's limit
    policy.fit_vehicle(Some(env.response().max_horizontal_accel_mps2));
    let mut motion = env.motion();
    let tilt = env.tilt();
    let delivered = view.deliver_tilted(env.scan(), &tilt).clone();
    // A coarser layout than trained is read through the sector map, the yaw swept, as
    // `CruiseFlyer` flies it (`CruisePolicy::perceive`).
    env.sweep(policy.sweep_for(&delivered));
    let now_s = env.time_s();
    let scan = match policy.perceive(&delivered, &mut motion, now_s) {
        Some(s) => s.clone(),
        None => delivered,
    };
    let obstacle_row = policy.obstacle_row(&scan, motion.ground_speed_mps());
    let row = policy.row_at(obstacle_row, &motion.pose);
    Observed {
        scan,
        motion,
        obstacle_row,
        row,
    }
}

/// The rules a cruise table flies by: its brake, no fence (flight adds the vehicle's).
pub fn cruise_rules(policy: &CruisePolicy) -> CruiseRules {
    CruiseRules {
        brake: Some(policy.cruise().brake),
        fence: None,
    }
}

/// The flight's ground rule, as goal evaluation uses it.
fn ground_view(policy: &CruisePolicy) -> SensorView {
    SensorView::new(policy.table.design().sensor).with_ground(Some(GroundFilter::default()))
}

/// A cruise table of zeros for the options' design, with its training record.
fn new_policy(
    opts: &DesignTrainOptions,
    sim_cfg: &SimConfig,
) -> Result<CruisePolicy, DesignTrainError> {
    let cfg = &opts.config;
    let table = DesignTable::new(DesignMeta {
        design: cfg.design.clone(),
        config: crate::offline::provenance::record_training(cfg),
        sim: crate::offline::provenance::record(sim_cfg),
        seed: opts.seed,
        episodes: 0,
        interrupted: false,
        worlds: Vec::new(),
        world: None,
        ensemble: None,
    });
    CruisePolicy::new(table).map_err(|allowed| {
        DesignTrainError::Config(qavoid_sitl::contract::config::ConfigError::Invalid {
            path: opts.config_path.clone(),
            field: "design.cruise".into(),
            value: "missing".into(),
            allowed,
        })
    })
}

/// Trains one seed of a cruise design. `on_episode` sees every finished episode.
pub fn train(
    opts: &DesignTrainOptions,
    on_episode: &mut dyn FnMut(&EpisodeLog),
) -> Result<DesignTrainReport, DesignTrainError> {
    let cfg = &opts.config;
    let t = &cfg.training;
    let episodes = opts.episodes.unwrap_or(t.episodes);
    let ct = cfg.cruise.clone().unwrap_or_default();
    let sim_cfg = env_sim_config(&cfg.paper_config(), opts.sim.clone());
    let mut policy = new_policy(opts, &sim_cfg)?;
    let cruise = policy.cruise().clone();
    let index: Vec<(usize, usize)> = cfg
        .worlds
        .iter()
        .enumerate()
        .flat_map(|(e, w)| (0..w.len()).map(move |k| (e, k)))
        .collect();
    let mut envs: HashMap<usize, CruiseEnv> = HashMap::new();
    let mut names = Vec::new();
    let mut view = ground_view(&policy);
    let rules = cruise_rules(&policy);
    let mirror = t
        .mirror
        .then(|| Mirror::of(policy.table.design()))
        .flatten();
    let mut rng = ChaCha8Rng::seed_from_u64(mix_seed(opts.seed, u64::MAX - 2));
    let mut epsilon = t.epsilon0;
    let mut log = Vec::with_capacity((episodes as usize).min(1 << 16));
    let mut agent_steps = 0u64;
    let t0 = Instant::now();
    let stopped = || {
        opts.stop
            .as_ref()
            .is_some_and(|s| s.load(Ordering::Relaxed))
    };
    let mut interrupted = false;
    for ep in 0..episodes {
        if stopped() {
            interrupted = true;
            break;
        }
        let w = rng.random_range(0..index.len());
        if let std::collections::hash_map::Entry::Vacant(v) = envs.entry(w) {
            let (e, k) = index[w];
            let world = cfg.worlds[e].build(k, &opts.config_path)?;
            names.push(world.name.clone());
            let response = Some(ct.response.clone());
            let seed = mix_seed(opts.seed, w as u64);
            v.insert(CruiseEnv::new(
                sim_cfg.clone(),
                Arc::new(world),
                &cruise,
                response,
                seed,
            )?);
        }
        let env = envs.get_mut(&w).expect("inserted above");
        let e = episode(
            env,
            &mut policy,
            &mut view,
            &rules,
            &ct,
            opts,
            EpisodeArgs {
                ep,
                epsilon,
                max_steps: t.max_steps,
                mirror: mirror.as_ref(),
            },
            &mut rng,
        )?;
        agent_steps += e.steps as u64;
        epsilon = next_epsilon(epsilon, t);
        on_episode(&e);
        log.push(e);
    }
    let wall_s = t0.elapsed().as_secs_f64();
    let mut table = policy.table;
    table.meta.episodes = log.len() as u32;
    table.meta.interrupted = interrupted;
    table.meta.worlds = names;
    Ok(DesignTrainReport {
        table,
        log,
        agent_steps,
        wall_s,
    })
}

/// Which episode, at which ε, for how many decisions.
/// A column learned from one period and its reward.
type Lesson = Option<(usize, f64)>;

struct EpisodeArgs<'a> {
    ep: u32,
    epsilon: f64,
    max_steps: u32,
    /// With `training.mirror`: each update is learned again as its mirror image.
    mirror: Option<&'a Mirror>,
}

/// A training goal from `at` in `env`'s world by the one rule goals are drawn by.
fn goal_from(
    cfg: &crate::offline::train::long_flight::GoalTraining,
    env: &CruiseEnv,
    at: &Motion,
    rng: &mut ChaCha8Rng,
) -> Option<PointNe> {
    let from = PointNe::new(at.pose.pos_ned_m.x, at.pose.pos_ned_m.y);
    let range = (cfg.min_distance_m, cfg.max_distance_m);
    draw_goal(env.world(), from, range, cfg.clearance_m, rng)
}

/// The episode's start (drawn from its seed, a response with it) and, for a goal design, its
/// first goal (a start with none around it is drawn again, 20 times); the first decision point.
fn start(
    env: &mut CruiseEnv,
    policy: &mut CruisePolicy,
    view: &mut SensorView,
    opts: &DesignTrainOptions,
    ep: u32,
    rng: &mut ChaCha8Rng,
) -> Result<Observed, DesignTrainError> {
    let cfg = &opts.config;
    let clearance_m = cfg.training.start_clearance_m;
    env.reset(mix_seed(opts.seed, ep as u64), clearance_m)?;
    // what the last episode saw was another place (or world)
    policy.forget_sight();
    let now = observe(env, policy, view);
    let Some(g) = &cfg.goal else {
        return Ok(now);
    };
    let mut at = (env, policy, view, now);
    let goal = first_goal(
        &mut at,
        g,
        rng,
        |(env, _, _, now), rng| goal_from(g, env, &now.motion, rng),
        |(env, policy, view, now), k| {
            env.reset(mix_seed(mix_seed(opts.seed, ep as u64), k), clearance_m)?;
            policy.forget_sight();
            *now = observe(env, policy, view);
            Ok(())
        },
        |(env, _, _, _)| env.world().name.clone(),
    )?;
    let (_, policy, _, mut now) = at;
    policy.set_goal(Some(goal));
    now.row = policy.row_at(now.obstacle_row, &now.motion.pose);
    Ok(now)
}

/// One training episode: a start and a response, goals one after another, Q-learning on
/// every decision until a contact or the decision cap.
#[allow(clippy::too_many_arguments)]
fn episode(
    env: &mut CruiseEnv,
    policy: &mut CruisePolicy,
    view: &mut SensorView,
    rules: &CruiseRules,
    ct: &CruiseTraining,
    opts: &DesignTrainOptions,
    a: EpisodeArgs,
    rng: &mut ChaCha8Rng,
) -> Result<EpisodeLog, DesignTrainError> {
    let cfg = &opts.config;
    let (t, r) = (&cfg.training, &ct.reward);
    let mut now = start(env, policy, view, opts, a.ep, rng)?;
    let mut e = EpisodeLog {
        episode: a.ep,
        reward: 0.0,
        steps: 0,
        epsilon: a.epsilon,
        collided: false,
        contact: false,
    };
    let reward_cfg = &cfg.reward;
    while e.steps < a.max_steps {
        let s = now.row;
        let pick = epsilon_greedy(policy.table.row(s), a.epsilon, |_| true, rng);
        let proposal = policy.proposal(s, &now.motion, Some(pick));
        let rules = rules.braking_as(policy.cruise().brake);
        let d = choose_cruise(&proposal, policy.seen(&now.scan), &now.motion, &rules);
        let goal = policy.goal();
        let before_m = goal.map(|g| goal_distance_m(&now.motion.pose, &g));
        let st = env.step(
            &d.command,
            goal.map(|g| (g, r.arrival_radius_m)),
            &mut |_, _| {},
        );
        let next = observe(env, policy, view);
        let progress_m = match (goal, before_m) {
            (Some(g), Some(b)) => b - goal_distance_m(&next.motion.pose, &g),
            _ => st.path_m,
        };
        let eq12 = st
            .min_range_m
            .is_some_and(|m| reward_cfg.w_t * m < reward_cfg.d_collision_m);
        let outcome = PeriodOutcome {
            progress_m,
            path_m: st.path_m,
            time_s: st.time_s,
            arrived: st.arrived,
            overridden: false,
            eq12,
        };
        // What was flown earns the period's reward; a pick the rules refused, that less the
        // override's cost (it would have needed the brake).
        let reward = if st.contact {
            reward_cfg.collision
        } else {
            r.of(&outcome)
        };
        let terminal = st.contact || st.arrived;
        let tab = &mut policy.table;
        let flown = d.action.map(|c| c.index);
        // (column, reward) learned from this period: what was flown, and a refused pick less
        // the override's cost
        let lessons = [
            flown.map(|col| (col, reward)),
            (flown != Some(pick)).then_some((pick, reward - r.override_cost)),
        ];
        let learn = |tab: &mut DesignTable, s: usize, next_row: usize, lessons: [Lesson; 2]| {
            let target = tab.max_q(next_row);
            for (col, reward) in lessons.into_iter().flatten() {
                let q = updated_q(tab.q(s, col), reward, target, terminal, t.alpha, t.gamma);
                tab.set(s, col, q);
                tab.visit(s, col);
            }
        };
        learn(tab, s, next.row, lessons);
        if let Some(m) = a.mirror {
            // each lesson's mirror image, unless it is the lesson itself
            let mirrored = lessons.map(|l| {
                l.and_then(|(col, reward)| {
                    m.of_transition(s, col, next.row)
                        .map(|(_, mc, _)| (mc, reward))
                })
            });
            learn(tab, m.row(s), m.row(next.row), mirrored);
        }
        e.reward += reward;
        e.steps += 1;
        if st.contact {
            e.contact = true;
            e.collided = true;
            break;
        }
        now = next;
        if st.arrived {
            // The next goal from here: one episode flies several legs, as a mission does.
            let g = cfg.goal.as_ref().expect("arrival needs goals");
            let Some(goal) = goal_from(g, env, &now.motion, rng) else {
                break;
            };
            policy.set_goal(Some(goal));
            now.row = policy.row_at(now.obstacle_row, &now.motion.pose);
        }
    }
    Ok(e)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    #[test]
    fn cruise_training_is_seeded_learns_on_the_move_and_its_table_round_trips() {
        // GIVEN the shipped cruise config, a few short episodes in physics
        let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/cruise.toml");
        let mut o = DesignTrainOptions::from_file(&p, 3).unwrap();
        o.episodes = Some(12);
        o.config.training.max_steps = 60;
        // WHEN trained twice with the same seed
        let a = train(&o, &mut |_| {}).unwrap();
        let b = train(&o, &mut |_| {}).unwrap();
        // THEN the tables are the same, the columns are the cruise design's, rows were learned
        assert_eq!(a.table, b.table);
        assert_eq!(a.table.actions(), 7);
        assert!(a.agent_steps > 12 * 10, "{}", a.agent_steps);
        assert!(
            a.table.visited_states() > 20,
            "{}",
            a.table.visited_states()
        );
        assert!(!a.table.meta.worlds.is_empty());
        // and the file keeps the cruise design and the column names
        let dir = std::env::temp_dir().join(format!("qavoid-cruise-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let f = dir.join("qtable.json");
        a.table.save(&f).unwrap();
        let back = DesignTable::load(&f).unwrap();
        assert_eq!(back, a.table);
        assert!(std::fs::read_to_string(&f)
            .unwrap()
            .contains("\"g+15@fit\""));
        let policy = CruisePolicy::new(back).unwrap();
        assert_eq!(policy.cruise().top_speed_mps(), 4.0);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn mirror_training_learns_each_cruise_command_as_its_mirror_image_too() {
        // GIVEN the shipped cruise config with `training.mirror`, a few short episodes
        let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/cruise.toml");
        let mut o = DesignTrainOptions::from_file(&p, 3).unwrap();
        o.episodes = Some(12);
        o.config.training.max_steps = 60;
        let flown = train(&o, &mut |_| {}).unwrap().table;
        o.config.training.mirror = true;
        let t = train(&o, &mut |_| {}).unwrap().table;
        // THEN each (row, column) was learned as often as its mirror image, and more rows
        // hold values than flying alone filled
        let d = t.design().clone();
        for r in 0..t.states() {
            for a in 0..t.actions() {
                let m = d.mirror_column(a).unwrap();
                assert_eq!(t.visits(r)[a], t.visits(d.mirror_row(r))[m], "{r} {a}");
            }
        }
        assert!(t.visited_states() > flown.visited_states());
    }
}
