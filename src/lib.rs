//! qavoid, the companion: perceives with a lidar, decides with the paper's Q-table, flies over
//! MAVLink; and trains that table offline in the built-in simulator (`qavoid-sitl`).
//!
//! # Layout
//! - [`cli`], [`commands`]: the command line, one module per subcommand.
//! - [`agent`]: actions, the Q-table and its file format, Q-learning.

pub mod agent;
pub mod cli;
pub mod commands;
