//! `qavoid eval`: the greedy policy of a trained table from many random starts; success rate,
//! collisions, contacts, by region; writes the Fig. 10 picture.

use std::path::PathBuf;
use std::sync::Arc;

use qavoid_sitl::world::World;

use rand::SeedableRng;

mod goals;
mod suite;
mod sweep;

use super::common::{classify_env_error, FidelityArg, InputError};
use qavoid::config::PaperConfig;
use qavoid::flight::policy::table::DesignTable;
use qavoid::offline::eval::paper::{
    evaluate, evaluate_policy, evaluate_shielded, world_of, EvalOptions, EVAL_SEED,
};
use qavoid::offline::faults::SensorFaults;
use qavoid::offline::figures;
use qavoid::offline::suite::eval::Pilot;

/// Arguments of `qavoid eval`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// The table (qtable.json).
    #[arg(long, value_name = "FILE")]
    pub qtable: PathBuf,
    /// Evaluate in another world (default: the world recorded in the table).
    #[arg(long, value_name = "FILE")]
    pub world: Option<PathBuf>,
    /// Random valid starts.
    #[arg(long, default_value_t = 1000, value_name = "N")]
    pub starts: u32,
    /// Decisions per start (default 10, the paper's episode; 100 for long flights). With
    /// --goals, the decisions at most per start/goal pair of the stop-and-go pilots (default
    /// 300; a cruise table's flights end after 120 s instead).
    #[arg(long, value_name = "N")]
    pub steps: Option<u32>,
    /// Seed of the starts.
    #[arg(long, default_value_t = EVAL_SEED)]
    pub seed: u64,
    /// Override the fidelity the table was trained in.
    #[arg(long, value_enum)]
    pub fidelity: Option<FidelityArg>,
    /// The policy to fly: the table's greedy one, or a baseline in the table's environment
    /// (`random`: uniform over the three actions, seeded; `forward`: always forward;
    /// `lookahead`: an upper bound that sees the true map and searches 5 decisions ahead).
    #[arg(long, value_enum, default_value = "greedy")]
    pub policy: PolicyArg,
    /// Print one JSON object on stdout instead of text.
    #[arg(long)]
    pub json: bool,
    /// Where to write the Fig. 10 picture (default: beside the table, eval-<steps>.png; with
    /// --json, only when this is given: --json writes nothing but its JSON).
    #[arg(long, value_name = "FILE")]
    pub figure: Option<PathBuf>,
    /// Sensor fault: Gaussian noise on every lidar return, standard deviation in metres
    /// (0..=10), the simulator's own noise model.
    #[arg(long = "lidar-noise-m", default_value_t = 0.0, value_name = "SIGMA_M")]
    pub lidar_noise_m: f64,
    /// Sensor fault: probability (0..=1) that a beam is unknown (left out of the scan, as a
    /// UINT16_MAX sector on the MAVLink path).
    #[arg(long = "lidar-dropout", default_value_t = 0.0, value_name = "P")]
    pub lidar_dropout: f64,
    /// Sensor fault: the scan used at each decision is N decisions old (0..=1000).
    #[arg(long, default_value_t = 0, value_name = "N")]
    pub stale_decisions: u32,
    /// Sensor fault: the scan in use is the newest one at least S seconds of simulated time
    /// old (0..=60; physics fidelity; the lidar runs at 10 Hz during moves).
    #[arg(long = "stale-s", default_value_t = 0.0, value_name = "S")]
    pub stale_s: f64,
    /// Sensor fault: from decision N on (0 = the start), the scan stops updating.
    #[arg(long, value_name = "N")]
    pub frozen_after: Option<u32>,
    /// Sensor fault: the position estimate the agent and the controller use walks away from
    /// the truth at D m/s (0..=10), in a randomly wandering direction (physics fidelity).
    #[arg(long = "drift-mps", default_value_t = 0.0, value_name = "D")]
    pub drift_mps: f64,
    /// The companion's safety shield (the flight's own rule): off (the paper), or on.
    #[arg(long, value_enum, default_value = "off")]
    pub shield: OnOff,
    /// The shield's threshold (with --shield on): a return nearer than this within 30° of the
    /// way ahead blocks the move, metres (default: the table's collision distance, 1.2; must
    /// be below the lidar's range). Eq. 12 still judges at the collision distance.
    #[arg(long, value_name = "M")]
    pub shield_distance_m: Option<f64>,
    /// The shield's side rule, metres: no move may pass a return nearer than this in any
    /// direction, unless it is that near already (the threshold's cone sees only ahead). With
    /// --suite (and --shield on) or --goals; off by default.
    #[arg(long, value_name = "M")]
    pub shield_side_m: Option<f64>,
    /// Fly a generalization suite instead (configs/suites/*.toml): every world and budget,
    /// the table(s) from the same starts; one row per world x budget x policy.
    #[arg(long, value_name = "FILE")]
    pub suite: Option<PathBuf>,
    /// With --suite: more tables flown on the same starts (e.g. the other training seeds);
    /// their mean ± std and min are reported.
    #[arg(long, num_args = 1.., value_name = "QTABLES")]
    pub more_qtables: Vec<PathBuf>,
    /// With --suite: also fly the baselines (random, forward, lookahead) on the first table's
    /// moves and environment.
    #[arg(long)]
    pub baselines: bool,
    /// With --baselines: how many decisions ahead the map lookahead searches (default 5 for
    /// three moves, 3 for more). A deeper search is a tighter upper bound, and slower: it
    /// grows as moves^depth where every branch stays clear.
    #[arg(long, value_name = "N", requires = "baselines", value_parser = clap::value_parser!(u32).range(1..=8))]
    pub lookahead_depth: Option<u32>,
    /// With --suite: starts per world (default: the suite's).
    #[arg(long, value_name = "N")]
    pub suite_starts: Option<u32>,
    /// With --suite: draw the first table's first flights over this suite world
    /// (flights-<NAME>.png beside the survival picture).
    #[arg(long, value_name = "NAME")]
    pub map_world: Option<String>,
    /// With --suite: fly only the worlds of this `family` (each from its own starts, or with
    /// --goals its own pairs, as in the whole suite: a table left out of a family flown as the
    /// leave-one-family-out sweep flies it, e.g. an ensemble of its seeds).
    #[arg(long, value_name = "FAMILY", requires = "suite")]
    pub family: Option<String>,
    /// Fly N random start/goal pairs per suite world (with --suite) or in --world (goals
    /// 10-40 m away) with every goal pilot instead (straight, straight + shield, VFH, the
    /// flight's seen-map planner, A* on the known map), in the table's environment. A
    /// goal-conditioned or cruise table given --world alone flies 20 pairs.
    #[arg(long, value_name = "N")]
    pub goals: Option<u32>,
    /// With --goals: fly only the tables given, not the baseline pilots (quicker, for
    /// development runs of a table).
    #[arg(long, requires = "goals")]
    pub no_baselines: bool,
    /// With --goals: draw the first flights of each world into DIR/goals-<WORLD>.png (the
    /// goal-conditioned table's when the table is one, else the seen-map planner's).
    #[arg(long, value_name = "DIR", requires = "goals")]
    pub goal_pictures: Option<PathBuf>,
    /// With --goals: `qavoid fly`'s ground rule on what every pilot sees, metres (a return of
    /// the tilted lidar within this of the ground is left out); 0 keeps every return.
    #[arg(long, value_name = "M", requires = "goals", default_value_t = qavoid::flight::ground::GroundFilter::DEFAULT_CLEARANCE_M)]
    pub ground_clearance_m: f64,
    /// With --goals: deliver a cruise table the scans of this layout (`distance_sensor8`:
    /// ArduPilot's 8 proximity sectors) instead of the one it was trained on; coarser scans
    /// are read through the table's sector map, as `qavoid fly` reads them, or refused.
    #[arg(long, value_name = "LAYOUT", requires = "goals")]
    pub sensor: Option<String>,
    /// Run the sensor-fault sweep instead (each fault at a few levels, shield off and on) over
    /// --qtable and any more tables given here; prints a Markdown table (or JSON with --json).
    #[arg(long, num_args = 0.., value_name = "MORE_QTABLES")]
    pub fault_sweep: Option<Vec<PathBuf>>,
}

/// `--shield` values.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum OnOff {
    On,
    Off,
}

impl Args {
    /// The sensor faults asked for on the command line.
    pub fn faults(&self) -> SensorFaults {
        SensorFaults {
            lidar_noise_std_m: self.lidar_noise_m,
            lidar_dropout_prob: self.lidar_dropout,
            stale_decisions: self.stale_decisions,
            stale_s: self.stale_s,
            frozen_after: self.frozen_after,
            drift_mps: self.drift_mps,
        }
    }
}

/// `--policy` values.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum PolicyArg {
    Greedy,
    Random,
    Forward,
    Lookahead,
}

/// The baseline pilot of `--policy` (the suites' registry, [`Pilot`]), seeded by `seed`.
fn baseline(policy: PolicyArg, seed: u64, cfg: &qavoid::config::PaperConfig) -> Pilot {
    match policy {
        PolicyArg::Random => Pilot::Random(Box::new(rand_chacha::ChaCha8Rng::seed_from_u64(seed))),
        // a small margin over d_collision: the map distance is to the surface at flight
        // height, the lidar's nearest return can be a little shorter when the body tilts
        PolicyArg::Lookahead => Pilot::Lookahead {
            depth: 5,
            clearance_m: cfg.reward.d_collision_m + 0.05,
        },
        PolicyArg::Forward | PolicyArg::Greedy => Pilot::Forward,
    }
}

/// `qavoid eval --suite FILE`: the suite's worlds (or, with --goals, its start/goal pairs)
/// with the table(s) and the baselines.
fn run_suite(args: &Args, suite_path: &std::path::Path) -> anyhow::Result<()> {
    if args.goals.is_none() && args.steps.is_some() {
        return Err(crate::commands::common::InputError(
            "--suite flies each suite world's own decision budgets: drop --steps".into(),
        )
        .into());
    }
    if args.faults().any() || args.policy != PolicyArg::Greedy || args.world.is_some() {
        return Err(crate::commands::common::InputError(
            "--suite flies the suite's worlds with the table's greedy policy (and \
             --baselines): drop --world, --policy and the fault flags"
                .into(),
        )
        .into());
    }
    if let Some(n) = args.goals {
        let family = args.family.as_deref();
        return goals::run(goals_args(
            args,
            goals::Worlds::Suite(suite_path, family),
            n,
        ));
    }
    let shield_m = match (args.shield == OnOff::On, args.shield_distance_m) {
        (true, Some(m)) => Some(m),
        (true, None) => Some(
            qavoid::offline::provenance::paper_config(
                &qavoid::offline::provenance::load_table(&args.qtable)?.meta,
            )?
            .reward
            .d_collision_m,
        ),
        (false, Some(m)) => {
            return Err(crate::commands::common::InputError(format!(
                "--shield-distance-m {m}: the shield is off; add --shield on"
            ))
            .into())
        }
        (false, None) => None,
    };
    let mut tables = vec![args.qtable.clone()];
    tables.extend(args.more_qtables.iter().cloned());
    suite::run(suite::SuiteArgs {
        suite: suite_path,
        tables: &tables,
        baselines: args.baselines,
        lookahead_depth: args.lookahead_depth,
        starts: args.suite_starts,
        shield_m,
        side_m: args.shield_side_m,
        fidelity: args.fidelity.map(Into::into),
        json: args.json,
        figure: args.figure.clone(),
        map_world: args.map_world.clone(),
        family: args.family.clone(),
    })
}

/// The goal evaluation's arguments from `eval`'s: `n` pairs per world of `worlds`.
fn goals_args<'a>(args: &'a Args, worlds: goals::Worlds<'a>, n: u32) -> goals::GoalsArgs<'a> {
    goals::GoalsArgs {
        worlds,
        table: &args.qtable,
        more_tables: &args.more_qtables,
        pairs: n,
        seed: args.seed,
        max_decisions: args.steps,
        json: args.json,
        pictures: args.goal_pictures.as_deref(),
        ground_clearance_m: args.ground_clearance_m,
        baselines: !args.no_baselines,
        sensor: args.sensor.as_deref(),
        side_m: args.shield_side_m,
    }
}

/// `--shield-side-m`: a distance the table's lidar can see, flown by a suite with the shield
/// on or by start/goal pairs (whose table pilots always fly the shield).
fn check_side_flag(args: &Args) -> anyhow::Result<()> {
    let Some(m) = args.shield_side_m else {
        return Ok(());
    };
    let table = qavoid::offline::provenance::load_table(&args.qtable)?;
    let pairs = args.goals.is_some() || table.design().goal.is_some();
    let why = if args.suite.is_some() && args.shield != OnOff::On && args.goals.is_none() {
        Some("the shield is off: add --shield on")
    } else if table.design().cruise.is_some() {
        Some("a cruise table's brake keeps its own corridor clear: drop the flag")
    } else if args.suite.is_none() && !pairs {
        Some("the side rule is flown by --suite or --goals evaluations only")
    } else {
        None
    };
    if let Some(why) = why {
        return Err(InputError(format!("--shield-side-m {m}: {why}")).into());
    }
    qavoid::flight::safety::check_shield_distance_m(
        "--shield-side-m",
        m,
        qavoid::offline::provenance::sim(&table.meta)?.lidar.range_m,
    )
    .map_err(InputError)?;
    Ok(())
}

/// Pairs per world when a goal table is given a world without --goals.
const DEFAULT_GOAL_PAIRS: u32 = 20;

pub fn run(args: Args) -> anyhow::Result<()> {
    if args.starts == 0 || args.steps == Some(0) {
        return Err(InputError("--starts and --steps must be at least 1".into()).into());
    }
    check_side_flag(&args)?;
    if let Some(suite_path) = &args.suite {
        return run_suite(&args, suite_path);
    }
    let table = qavoid::offline::provenance::load_table(&args.qtable)?;
    let goal_table = table.design().goal.is_some() || table.design().cruise.is_some();
    if goal_table || args.goals.is_some() {
        // A goal-conditioned (or cruise) table's state holds where the goal lies: it flies
        // start/goal pairs, not the paper's random starts without a goal.
        let Some(world) = &args.world else {
            let what = if goal_table {
                "is a goal-conditioned table, trained over many worlds"
            } else {
                "lends its environment to the goal baselines (--goals)"
            };
            return Err(InputError(format!(
                "{} {what}: give it a world to fly start/goal pairs in (--world FILE, e.g. \
                 configs/worlds/paper.toml) or a suite (--suite FILE --goals N, e.g. \
                 configs/suites/goal-dev.toml)",
                args.qtable.display()
            ))
            .into());
        };
        if args.faults().any() || args.policy != PolicyArg::Greedy || args.fault_sweep.is_some() {
            return Err(InputError(
                "start/goal pairs are flown by the table's greedy policy and the baselines: \
                 drop --policy and the fault flags"
                    .into(),
            )
            .into());
        }
        let n = args.goals.unwrap_or(DEFAULT_GOAL_PAIRS);
        return goals::run(goals_args(&args, goals::Worlds::One(world), n));
    }
    let steps = args.steps.unwrap_or(10);
    let cfg = qavoid::offline::provenance::paper_config(&table.meta)?;
    let world = match &args.world {
        Some(w) => Some(Arc::new(World::load(w)?)),
        None => None,
    };
    let fig = match (&args.figure, args.json) {
        (Some(f), _) => Some(f.clone()),
        (None, false) => Some(args.qtable.with_file_name(format!("eval-{steps}.png"))),
        (None, true) => None,
    };
    // Before the evaluation: a figure path that cannot be written is bad input.
    if let Some(fig) = &fig {
        qavoid_sitl::contract::config::check_output_file(fig)?;
        qavoid_sitl::contract::config::check_output_file(&fig.with_extension("svg"))?;
    }
    let opts = EvalOptions {
        starts: args.starts,
        steps,
        seed: args.seed,
        keep_trajectories: 8,
        fidelity: args.fidelity.map(Into::into),
    };
    let fidelity = opts.fidelity.unwrap_or(cfg.sim.fidelity);
    let faults = args.faults();
    faults
        .validate(fidelity)
        .map_err(|e| InputError(e.to_string()))?;
    let shield = args.shield == OnOff::On;
    check_shield_flags(&args, &table, shield)?;
    if let Some(more) = &args.fault_sweep {
        if faults.any() || shield || args.policy != PolicyArg::Greedy {
            return Err(InputError(
                "--fault-sweep sets the faults and the shield itself and flies the greedy \
                 policy: drop the fault flags, --shield and --policy"
                    .into(),
            )
            .into());
        }
        let mut tables = vec![(args.qtable.clone(), table)];
        for p in more {
            tables.push((p.clone(), qavoid::offline::provenance::load_table(p)?));
        }
        return sweep::run(&tables, world, &opts, args.json);
    }
    if args.policy != PolicyArg::Greedy && (faults.any() || shield) {
        return Err(InputError(format!(
            "--policy {}: sensor faults and --shield apply to the greedy policy only (the \
             baselines have no sensor to fault); drop them or use --policy greedy",
            format!("{:?}", args.policy).to_lowercase()
        ))
        .into());
    }
    let report = fly(&args, &table, world.clone(), &opts, &faults, shield, &cfg)?;
    let w = world_of(&table, world).map_err(classify_env_error)?;
    write_report(&args, fig.as_deref(), &w, &report)
}

/// `--shield-distance-m` needs the shield on and a distance the table's lidar can see.
fn check_shield_flags(args: &Args, table: &DesignTable, shield: bool) -> anyhow::Result<()> {
    if let Some(m) = args.shield_distance_m {
        if !shield {
            return Err(InputError(format!(
                "--shield-distance-m {m}: the shield is off; add --shield on (or drop the flag)"
            ))
            .into());
        }
        qavoid::flight::safety::check_shield_distance_m(
            "--shield-distance-m",
            m,
            qavoid::offline::provenance::sim(&table.meta)?.lidar.range_m,
        )
        .map_err(InputError)?;
    }
    Ok(())
}

/// Flies the evaluation the flags ask for: the greedy table (shielded or faulted, or plain)
/// or a baseline pilot on the table's moves.
fn fly(
    args: &Args,
    table: &DesignTable,
    world: Option<Arc<World>>,
    opts: &EvalOptions,
    faults: &SensorFaults,
    shield: bool,
    cfg: &PaperConfig,
) -> anyhow::Result<qavoid::offline::eval::paper::EvalReport> {
    Ok(match args.policy {
        PolicyArg::Greedy if faults.any() || shield => {
            let d_shield = args.shield_distance_m.unwrap_or(cfg.reward.d_collision_m);
            evaluate_shielded(
                table,
                world.clone(),
                opts,
                faults,
                shield.then_some(d_shield),
            )
            .map_err(classify_env_error)?
        }
        PolicyArg::Greedy => evaluate(table, world.clone(), opts).map_err(classify_env_error)?,
        PolicyArg::Random | PolicyArg::Forward | PolicyArg::Lookahead => {
            let w = world_of(table, world.clone()).map_err(classify_env_error)?;
            let sim = qavoid::offline::provenance::sim(&table.meta)?;
            let mut pilot = baseline(args.policy, args.seed, cfg);
            evaluate_policy(cfg, sim, w, opts, &table.design().actions, &mut pilot)
                .map_err(classify_env_error)?
        }
    })
}

/// The Fig. 10 picture of an evaluation at `fig` (when one is asked for), and the report on
/// stdout (text or JSON).
fn write_report(
    args: &Args,
    fig: Option<&std::path::Path>,
    world: &World,
    report: &qavoid::offline::eval::paper::EvalReport,
) -> anyhow::Result<()> {
    if let Some(fig) = fig {
        figures::world_map(
            fig,
            world,
            &report.trajectories,
            &[],
            &format!(
                "{} policy: {:.1}% of {} starts survive {} decisions",
                format!("{:?}", args.policy).to_lowercase(),
                100.0 * report.success_rate,
                report.starts,
                report.steps
            ),
        )?;
    }
    if args.json {
        println!("{}", serde_json::to_string(report)?);
    } else {
        print!("{}", report.text());
        if let Some(fig) = fig {
            println!("wrote {}", fig.display());
        }
    }
    Ok(())
}
