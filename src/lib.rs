//! qavoid, the companion: perceives with a lidar, decides with the paper's Q-table, flies over
//! MAVLink; and trains that table offline in the built-in simulator (`qavoid-sitl`).
//!
//! # Layout
//! - [`cli`], [`commands`]: the command line, one module per subcommand.
//! - [`config`]: the paper's settings (`configs/paper.toml`), validated once.
//! - [`perception`]: lidar scan -> the paper's state (x1..x4, state_id).
//! - [`reward`]: r1..r4 and the collision rule (eqs. 7-12), pure.
//! - [`agent`]: actions (next poses), the Q-table and its file format, Q-learning.
//! - [`env`]: reset/step over the in-process simulator, for training and evaluation.
//! - [`train`], [`eval`], [`figures`]: episode loops, seeds, metrics, the paper's figures.
//! - [`faults`]: sensor faults (lidar noise, dropout, stale, frozen; drift) for `qavoid eval`.
//! - [`link`]: MAVLink address strings, connection, codec (OBSTACLE_DISTANCE -> scan), heartbeat.
//! - [`goal`]: goals, waypoints and missions as data, pre-flight goal checks, the progress
//!   watchdog, goal state/reward pieces, the goal baselines (straight, VFH, A*).
//! - [`mission`]: take-off -> avoid -> hold/land, failsafes with named timeouts.

pub mod agent;
pub mod cli;
pub mod commands;
pub mod config;
pub mod env;
pub mod eval;
pub mod faults;
pub mod figures;
pub mod goal;
pub mod link;
pub mod mission;
pub mod perception;
pub mod reward;
pub mod train;
