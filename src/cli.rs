//! The command line: one subcommand per job. Each command lives in `commands/` with its own
//! `Args` (raw clap values) and `run` (validates once, then does the work).

use clap::{Parser, Subcommand};

use crate::commands;
use crate::commands::common::InputError;

#[derive(Parser, Debug)]
#[command(
    name = "qavoid",
    version,
    about = "Q-learning collision avoidance for a quadrotor: train in the built-in SITL, fly over MAVLink"
)]
pub struct Cli {
    /// More output: -v debug messages (for `fly` and `demo`, a line per decision), -vv trace.
    #[arg(short, long, action = clap::ArgAction::Count, global = true)]
    pub verbose: u8,
    /// Only warnings and errors.
    #[arg(short, long, global = true)]
    pub quiet: bool,
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Subcommand, Debug)]
pub enum Command {
    /// Train a Q-table offline in the built-in simulator: the paper's protocol
    /// (configs/paper.toml) or a design for long flights or goals over generated worlds
    /// (configs/long-flight.toml, configs/goal.toml). `train-design` is an old name of it.
    #[command(alias = "train-design")]
    Train(commands::train::Args),
    /// Train and evaluate every design x seed of a grid on a suite (resumable, shardable).
    Sweep(commands::sweep::Args),
    /// Evaluate a trained Q-table's greedy policy from many random starts.
    Eval(commands::eval::Args),
    /// Print a Q-table with each state decoded.
    Inspect(commands::inspect::Args),
    /// Combine tables of one design trained on different seeds into one (mean or vote).
    Ensemble(commands::ensemble::Args),
    /// Run the built-in simulator as a MAVLink autopilot (PX4 or ArduPilot profile).
    Sitl(Box<commands::sitl::Args>),
    /// Fly the Q-policy on a vehicle (or a SITL) over MAVLink.
    Fly(commands::fly::Args),
    /// A simulated lidar for a real autopilot (PX4 / ArduPilot SITL): a world file's obstacles
    /// seen from the pose it reports, sent into it as the vehicle's lidar.
    LidarSim(commands::lidar_sim::Args),
    /// Train if needed, start the built-in SITL, fly over MAVLink, write the pictures.
    Demo(commands::demo::Args),
    /// Relay UDP between two endpoints through a bad link (loss, delay, jitter, duplication,
    /// reordering), for testing a setup; prints the counters at Ctrl-C.
    Proxy(commands::proxy::Args),
    /// Play a tlog back (ours, PX4's or ArduPilot's) on the monitor page or the terminal.
    Replay(commands::replay::Args),
}

/// Runs the chosen command.
pub fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Train(a) => commands::train::run(a),
        Command::Sweep(a) => commands::sweep::run(a),
        Command::Eval(a) => commands::eval::run(a),
        Command::Inspect(a) => commands::inspect::run(a),
        Command::Ensemble(a) => commands::ensemble::run(a),
        Command::Sitl(a) => commands::sitl::run(*a),
        Command::Fly(a) => commands::fly::run(a),
        Command::LidarSim(a) => commands::lidar_sim::run(a),
        Command::Demo(a) => commands::demo::run(a),
        Command::Proxy(a) => commands::proxy::run(a),
        Command::Replay(a) => commands::replay::run(a),
    }
}

/// 2 for bad input (config, files, arguments), 1 for a failure while running.
pub fn exit_code(e: &anyhow::Error) -> i32 {
    for cause in e.chain() {
        if cause.is::<InputError>()
            || cause.is::<qavoid_sitl::contract::config::ConfigError>()
            || cause.is::<qavoid::flight::policy::qtable::QTableError>()
        {
            return 2;
        }
    }
    1
}

/// The error and its causes on one line, `: `-separated, leaving out a cause whose text the
/// message already contains (most of our errors quote their source: "cannot read FILE: No such
/// file" would otherwise end in the OS message twice).
pub fn error_text(e: &anyhow::Error) -> String {
    let mut text = String::new();
    for cause in e.chain() {
        let c = cause.to_string();
        if !text.contains(&c) {
            if !text.is_empty() {
                text.push_str(": ");
            }
            text.push_str(&c);
        }
    }
    text
}

/// Logging to stderr; `RUST_LOG` overrides the level chosen by -v/-q. Colour only on a
/// terminal (and not with `NO_COLOR` set): a log written to a file or a pipe holds no escape
/// codes.
pub fn init_tracing(verbose: u8, quiet: bool) {
    let level = if quiet {
        "warn"
    } else {
        match verbose {
            0 => "info",
            1 => "debug",
            _ => "trace",
        }
    };
    let filter = tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| {
        tracing_subscriber::EnvFilter::new(format!("qavoid={level},qavoid_sitl={level}"))
    });
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_ansi(colour_on_stderr())
        .with_target(false)
        .without_time()
        .try_init();
}

/// Whether stderr is a terminal that may take colour (<https://no-color.org>: a set,
/// non-empty `NO_COLOR` turns it off).
fn colour_on_stderr() -> bool {
    use std::io::IsTerminal;
    std::io::stderr().is_terminal() && std::env::var_os("NO_COLOR").is_none_or(|v| v.is_empty())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_error_chain_is_printed_once_without_repeating_its_causes() {
        // GIVEN an error whose message already quotes its source, under a context
        let io = std::io::Error::new(std::io::ErrorKind::NotFound, "No such file");
        let e = anyhow::Error::new(qavoid_sitl::contract::config::ConfigError::Read {
            path: "q.json".into(),
            source: io,
        })
        .context("loading the table");
        // THEN each piece appears once
        let t = error_text(&e);
        assert_eq!(t.matches("No such file").count(), 1, "{t}");
        assert!(
            t.starts_with("loading the table: cannot read q.json: No such file"),
            "{t}"
        );
    }
}
