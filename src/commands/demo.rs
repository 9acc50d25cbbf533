//! `qavoid demo`: the whole product in one command, with no set-up. Trains on the paper world
//! if `runs/demo/` has no table (seconds), starts the built-in SITL in-process (PX4 profile,
//! free loopback UDP port, sped up), flies the companion against it over real UDP MAVLink for
//! a few dozen decisions, and writes the figures and logs to `runs/demo/`.

use std::path::{Path, PathBuf};

use anyhow::Context;

use super::common::{load_signing_key, require_repo_file, stop_signal};
use super::flight::{draw_flight_to_goals, fly_plan, print_summary, FlyPlan, MonitorPlan};
use super::goal_flight::{fly_to_goals, GoalArgs};
use qavoid::flight::link::address::Address;
use qavoid::flight::link::pilot::FlightReport;
use qavoid::flight::mission::settings::FlightSettings;
use qavoid::flight::mission::Outcome;
use qavoid::flight::policy::design_policy::DesignPolicy;
use qavoid::flight::policy::table::DesignTable;
use qavoid::offline::train::design::DesignTrainOptions;
use qavoid::offline::train::design_seeds::train_seeds;
use qavoid::offline::train::paper::{train, TrainOptions};
use qavoid_sitl::autopilot::{Profile, RunStats, Server, ServerConfig, UdpLinkConfig};

/// Arguments of `qavoid demo` (all optional: `qavoid demo` alone does everything).
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Where the table, figures and logs go.
    #[arg(long, default_value = "runs/demo")]
    pub out: PathBuf,
    /// The paper config to train with (its world is the demo's world).
    #[arg(long, default_value = "configs/paper.toml")]
    pub config: PathBuf,
    /// Decisions to fly (`fly --steps`; `--decisions` is the old name, still taken).
    #[arg(
        long = "steps",
        visible_alias = "decisions",
        value_name = "N",
        default_value_t = 40
    )]
    pub decisions: u32,
    /// Autopilot profile of the built-in SITL: px4 or ardupilot.
    #[arg(long, default_value = "px4")]
    pub profile: Profile,
    /// Simulated seconds per wall second.
    #[arg(long, default_value_t = 4.0)]
    pub speedup: f64,
    /// Train again even if a table is present.
    #[arg(long)]
    pub retrain: bool,
    /// Training seed.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Sign the demo's MAVLink link both ways with this key file (32 raw bytes, 64 hex
    /// characters, or a passphrase): the SITL and the companion each ignore unsigned frames.
    #[arg(long, value_name = "FILE")]
    pub signing_key: Option<PathBuf>,
    /// Fly to a goal or through waypoints instead of a number of decisions (e.g.
    /// `--waypoints configs/waypoints/paper-cross.toml`) with the goal-conditioned table of
    /// --goal-config (trained into OUT/goal/ the first time); the picture shows them.
    #[command(flatten)]
    pub goal: GoalArgs,
    /// The goal-conditioned design trained for a goal flight.
    #[arg(long, value_name = "FILE", default_value = "configs/goal.toml")]
    pub goal_config: PathBuf,
    /// Steer a goal flight with the seen-map planner instead of the goal-conditioned table.
    #[arg(long)]
    pub planner: bool,
    /// Serve the live monitor page here (default 127.0.0.1:8080 when given alone; read-only).
    #[arg(long, value_name = "ADDR", num_args = 0..=1, default_missing_value = qavoid::monitor::DEFAULT_ADDR)]
    pub monitor: Option<String>,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let t0 = std::time::Instant::now();
    qavoid_sitl::contract::config::check_output_dir(&args.out)?;
    let monitor_addr = match &args.monitor {
        Some(a) => Some(
            qavoid::monitor::parse_addr(a)
                .map_err(|e| crate::commands::common::InputError(e.to_string()))?,
        ),
        None => None,
    };
    let signing_key = match &args.signing_key {
        Some(p) => Some(load_signing_key(p)?),
        None => None,
    };
    // Every input is read before anything is created: a bad one leaves no empty OUT behind.
    let (opts, goal_config) = read_configs(&args)?;
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("cannot create {}", args.out.display()))?;
    let table = demo_table(&args, &opts)?;
    let world = opts.world.clone();
    let settings = FlightSettings::of(&opts.config);
    let monitor = monitor_addr.map(|addr| MonitorPlan {
        addr,
        table: table.clone(),
    });
    // A goal flight's table is trained before the SITL starts, so the SITL never waits on it.
    let mut step_m = table.design().actions.step_m;
    let mut policy = DesignPolicy::new(table);
    let goal_table = if let Some(goal_config) = &goal_config {
        let t = goal_table(&args, goal_config)?;
        step_m = t.design().actions.step_m;
        Some(t)
    } else {
        None
    };
    // The SITL on a thread of its own and the companion on this one, each on a current-thread
    // runtime: the companion runs as `qavoid fly` does (receive, decide and send on one
    // thread), and its sense-to-act figure is not the SITL's scheduling.
    let (port, sitl, stop_tx) =
        start_sitl(&args, world.clone(), opts.sim.clone(), signing_key.clone())?;
    println!(
        "built-in SITL ({} profile, x{} speed) on udp 127.0.0.1:{port}; flying {} over MAVLink",
        args.profile,
        args.speedup,
        if args.goal.any() {
            "to the goals".to_string()
        } else {
            format!("{} decisions", args.decisions)
        }
    );
    let mut plan = FlyPlan {
        address: format!("udpout:127.0.0.1:{port}")
            .parse::<Address>()
            .expect("a well-formed loopback address"),
        target_system: None,
        tlog: Some(args.out.join("flight.tlog")),
        log: Some(args.out.join("decisions.jsonl")),
        picture: Some(args.out.join("flight.png")),
        world: Some((*world).clone()),
        signing_key,
        monitor,
        // `qavoid fly`'s default.
        ground: qavoid::flight::ground::GroundFilter::default_at(world.altitude_m),
        lidar_from: Default::default(),
        mission: qavoid::offline::env::mission_in(&settings, &world, Some(args.decisions)),
    };
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .context("cannot start the async runtime")?;
    let report = rt.block_on(async {
        if args.goal.any() {
            // The route ends the flight, not the decision count.
            plan.mission.max_decisions = None;
            let f = fly_to_goals(&mut plan, &args.goal, step_m, goal_table, stop_signal()).await?;
            Ok((f.marks(), Some(f.summary), f.report))
        } else {
            let r = fly_plan(&plan, &mut policy, stop_signal()).await?;
            anyhow::Ok((Vec::new(), None, r))
        }
    });
    let _ = stop_tx.send(());
    let stats = match sitl.join() {
        Ok(r) => r.context("the built-in SITL failed")?,
        Err(_) => anyhow::bail!("the SITL thread panicked"),
    };
    let (marks, goal_summary, report) = report?;
    print_results(&args, &plan, &report, goal_summary, &stats, &marks, t0)?;
    match &report.outcome {
        Outcome::Failed { reason } => anyhow::bail!("demo flight failed: {reason}"),
        _ => Ok(()),
    }
}

/// OUT/qtable.json when it is there (and `--retrain` is not given), else a table trained now.
fn demo_table(args: &Args, opts: &TrainOptions) -> anyhow::Result<DesignTable> {
    let table_path = args.out.join("qtable.json");
    Ok(if table_path.exists() && !args.retrain {
        println!("using the trained table {}", table_path.display());
        DesignTable::load(&table_path).context(
            "the demo's table cannot be used: run `qavoid demo --retrain` to train a new one",
        )?
    } else {
        train_table(opts, &table_path, &args.out)?
    })
}

/// The flight's summary, the SITL's, the picture (with the goals' marks) and the total time.
fn print_results(
    args: &Args,
    plan: &FlyPlan,
    report: &FlightReport,
    goal_summary: Option<String>,
    stats: &RunStats,
    marks: &[(f64, f64)],
    t0: std::time::Instant,
) -> anyhow::Result<()> {
    print_summary(report, plan);
    if let Some(g) = goal_summary {
        println!("  goal: {g}");
    }
    println!(
        "  SITL: {:.1} s simulated in {:.1} s, physical contacts {}",
        stats.sim_time_s, stats.wall_time_s, stats.collisions
    );
    let png = args.out.join("flight.png");
    draw_flight_to_goals(&png, report, plan.world.as_ref(), marks)?;
    println!("  picture: {}", png.display());
    println!(
        "demo done in {:.1} s; everything is in {}",
        t0.elapsed().as_secs_f64(),
        args.out.display()
    );
    Ok(())
}

/// The built-in SITL's thread: it returns the run's statistics.
type SitlThread = std::thread::JoinHandle<anyhow::Result<RunStats>>;

/// The built-in SITL, started on a thread of its own with its own current-thread runtime, on
/// a free loopback UDP port: that port, the thread (it returns the run's statistics) and the
/// sender that stops it.
fn start_sitl(
    args: &Args,
    world: std::sync::Arc<qavoid_sitl::world::World>,
    sim: qavoid_sitl::sim::SimConfig,
    signing_key: Option<qavoid_sitl::contract::signing::SigningKey>,
) -> anyhow::Result<(u16, SitlThread, tokio::sync::oneshot::Sender<()>)> {
    let mut cfg = ServerConfig::new(args.profile, 0);
    cfg.udp_links = vec![UdpLinkConfig {
        name: "offboard".into(),
        bind: "127.0.0.1:0".parse().expect("a literal socket address"),
        send_to: None,
    }];
    cfg.tcp_listen = None;
    cfg.speedup = args.speedup;
    cfg.seed = args.seed;
    cfg.signing_key = signing_key;
    let (port_tx, port_rx) = std::sync::mpsc::channel::<anyhow::Result<u16>>();
    let (stop_tx, stop_rx) = tokio::sync::oneshot::channel::<()>();
    let sitl = std::thread::Builder::new()
        .name("sitl".into())
        .spawn(move || -> anyhow::Result<RunStats> {
            let rt = tokio::runtime::Builder::new_current_thread()
                .enable_all()
                .build()
                .context("cannot start the SITL's async runtime")?;
            rt.block_on(async move {
                let server = match Server::bind(cfg, world, sim).await {
                    Ok(s) => s,
                    Err(e) => {
                        let _ = port_tx.send(Err(e.into()));
                        return Ok(RunStats::default());
                    }
                };
                let port = server.endpoints().local("offboard").map(|a| a.port());
                let _ = port_tx.send(Ok(port.unwrap_or(0)));
                Ok(server
                    .run(async {
                        let _ = stop_rx.await;
                    })
                    .await?)
            })
        })
        .context("cannot start the SITL thread")?;
    let port = match port_rx.recv() {
        Ok(Ok(p)) if p != 0 => p,
        Ok(Ok(_)) => anyhow::bail!("the SITL bound no UDP link"),
        Ok(Err(e)) => return Err(e.context("cannot start the built-in SITL")),
        Err(_) => match sitl.join() {
            Ok(Err(e)) => return Err(e.context("cannot start the built-in SITL")),
            _ => anyhow::bail!("the SITL thread ended before it was ready"),
        },
    };
    Ok((port, sitl, stop_tx))
}

/// The paper config's training options and, for a goal flight steered by a table, the goal
/// config's path: found from the working directory or beside the binary, or an error saying
/// what to do.
fn read_configs(args: &Args) -> anyhow::Result<(TrainOptions, Option<PathBuf>)> {
    let config = require_repo_file(&args.config, "--config")?;
    let goal_config = if args.goal.any() && !args.planner {
        Some(require_repo_file(&args.goal_config, "--goal-config")?)
    } else {
        None
    };
    Ok((
        TrainOptions::from_files(&config, None, args.seed)?,
        goal_config,
    ))
}

/// The goal-conditioned table of a goal flight: OUT/goal/seed-N/qtable.json when present (and
/// not --retrain), else trained from --goal-config (seconds).
fn goal_table(args: &Args, goal_config: &Path) -> anyhow::Result<DesignTable> {
    let dir = args.out.join("goal");
    let path = qavoid::offline::train::paper::seed_dir(&dir, args.seed).join("qtable.json");
    if path.exists() && !args.retrain {
        println!("using the trained goal table {}", path.display());
        return DesignTable::load(&path).context(
            "the demo's goal table cannot be used: run `qavoid demo --retrain` to train a new one",
        );
    }
    let opts = DesignTrainOptions::from_file(goal_config, args.seed)?;
    if opts.config.design.goal.is_none() {
        return Err(crate::commands::common::InputError(format!(
            "{}: not a goal-conditioned design (no [design.goal]); give --goal-config \
             configs/goal.toml, or --planner to fly the seen-map planner",
            goal_config.display()
        ))
        .into());
    }
    println!(
        "training the goal table ({}, {} episodes)...",
        goal_config.display(),
        opts.config.training.episodes
    );
    let runs = train_seeds(&opts, &[args.seed], &dir, 1, &|_, _| {})?;
    if let Some(r) = runs.first() {
        println!(
            "trained in {:.1} s: {} decisions, table {}",
            r.wall_s,
            r.agent_steps,
            path.display()
        );
    }
    Ok(DesignTable::load(&path)?)
}

fn train_table(opts: &TrainOptions, table_path: &Path, out: &Path) -> anyhow::Result<DesignTable> {
    println!(
        "training on {} ({} episodes of {} steps)...",
        opts.world_path, opts.config.training.episodes, opts.config.training.max_steps
    );
    let r = train(opts, &mut |_| {})?;
    r.table.save(table_path)?;
    let _ = qavoid::offline::figures::training_curves(
        &out.join("training.png"),
        &r.log,
        "demo training",
    );
    let _ =
        qavoid::offline::figures::qtable_heatmap(&out.join("qtable.png"), &r.table, "demo Q-table");
    println!(
        "trained in {:.1} s: {} decisions, table {}",
        r.wall_s,
        r.agent_steps,
        table_path.display()
    );
    Ok(r.table)
}
