//! The agent: actions (next poses), the Q-table and its file format, Q-learning.
pub mod qtable;
