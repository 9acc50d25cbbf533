//! TOML and file-IO helpers: they live in the contract, [`crate::contract::config`].

// Old path, kept until the companion imports the contract.
pub use crate::contract::config::*;
