//! The Q-table file format (`qtable.json`).

/// A Q-table file could not be used.
#[derive(Debug, thiserror::Error)]
pub enum QTableError {
    #[error("{path}: {message}")]
    Invalid { path: String, message: String },
}
