//! The agent: actions (next poses), the Q-table and its file format, Q-learning.
//!
//! Pure code (no I/O but the table file, no time; randomness comes in as a seed).
pub mod actions;
pub mod qlearning;
pub mod qtable;

pub use actions::{Action, ActionConfig};
pub use qlearning::QLearner;
pub use qtable::{QTable, QTableError};
