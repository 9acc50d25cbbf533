//! The agent: actions (next poses), Q-learning (the one learner, `qlearning`), the one
//! training loop over any source of episodes (`episode`), the version-1 table file's reader
//! (`qtable`; THE table is [`crate::design::DesignTable`]) and the policy flight and evaluation
//! decide through (`policy`: `Policy`, `Proposal`; the table's is
//! [`crate::design::DesignPolicy`]).
//!
//! Pure code (no I/O but the table file, no time; randomness comes in as a seed or a stream).
pub mod actions;
pub mod episode;
pub mod policy;
pub mod qlearning;
pub mod qtable;

pub use actions::{Action, ActionConfig};
pub use episode::{Episodes, Transition};
pub use policy::{ActionId, Candidate, Policy, Proposal};
pub use qlearning::QLearner;
pub use qtable::QTableError;
