//! The agent: actions (next poses), the Q-table and its file format, Q-learning, and the
//! policy flight and evaluation decide through (`policy`: `Policy`, `QPolicy`, `Proposal`).
//!
//! Pure code (no I/O but the table file, no time; randomness comes in as a seed).
pub mod actions;
pub mod policy;
pub mod qlearning;
pub mod qtable;

pub use actions::{Action, ActionConfig};
pub use policy::{ActionId, Candidate, Policy, Proposal, QPolicy};
pub use qlearning::QLearner;
pub use qtable::{QTable, QTableError};
