//! `qavoid eval`: the greedy policy of a trained table from many random starts; success rate,
//! collisions, contacts, by region; writes the Fig. 10 picture.

use std::path::PathBuf;
use std::sync::Arc;

use qavoid_sitl::world::World;

use rand::{Rng, SeedableRng};

use crate::agent::{Action, QTable};
use crate::commands::train::{classify_env_error, FidelityArg};
use crate::eval::{evaluate, evaluate_policy, lookahead_action, EvalOptions, EVAL_SEED};
use crate::figures;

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
    /// Decisions per start (10 = the paper's episode; 100 for long flights).
    #[arg(long, default_value_t = 10, value_name = "N")]
    pub steps: u32,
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
    /// Where to write the Fig. 10 picture (default: beside the table, eval-<steps>.png).
    #[arg(long, value_name = "FILE")]
    pub figure: Option<PathBuf>,
}

/// `--policy` values.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum PolicyArg {
    Greedy,
    Random,
    Forward,
    Lookahead,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    if args.starts == 0 || args.steps == 0 {
        return Err(
            crate::cli::InputError("--starts and --steps must be at least 1".into()).into(),
        );
    }
    let table = QTable::load(&args.qtable)?;
    let world = match &args.world {
        Some(w) => Some(Arc::new(World::load(w)?)),
        None => None,
    };
    let fig = args.figure.clone().unwrap_or_else(|| {
        args.qtable
            .with_file_name(format!("eval-{}.png", args.steps))
    });
    // Before the evaluation: a figure path that cannot be written is bad input.
    qavoid_sitl::config::check_output_file(&fig)?;
    qavoid_sitl::config::check_output_file(&fig.with_extension("svg"))?;
    let opts = EvalOptions {
        starts: args.starts,
        steps: args.steps,
        seed: args.seed,
        keep_trajectories: 8,
        fidelity: args.fidelity.map(Into::into),
    };
    let report = match args.policy {
        PolicyArg::Greedy => evaluate(&table, world.clone(), &opts).map_err(classify_env_error)?,
        PolicyArg::Random | PolicyArg::Forward | PolicyArg::Lookahead => {
            let w = world
                .clone()
                .unwrap_or_else(|| Arc::new(table.meta.world.clone()));
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(args.seed);
            let policy = args.policy;
            let actions = table.meta.config.actions.clone();
            // a small margin over d_collision: the map distance is to the surface at flight
            // height, the lidar's nearest return can be a little shorter when the body tilts
            let clearance = table.meta.config.reward.d_collision_m + 0.05;
            evaluate_policy(
                &table.meta.config,
                table.meta.sim.clone(),
                w,
                &opts,
                &mut |_, env| match policy {
                    PolicyArg::Random => Action::ALL[rng.random_range(0..3)],
                    PolicyArg::Lookahead => {
                        let (p, yaw) = env.pose();
                        lookahead_action(env.world(), &actions, p, yaw, 5, clearance)
                    }
                    _ => Action::Forward,
                },
            )
            .map_err(classify_env_error)?
        }
    };
    let w = world.unwrap_or_else(|| Arc::new(table.meta.world.clone()));
    figures::world_map(
        &fig,
        &w,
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
    if args.json {
        println!("{}", serde_json::to_string(&report)?);
    } else {
        print!("{}", report.text());
        println!("wrote {}", fig.display());
    }
    Ok(())
}
