//! The tlog format: it lives in the contract, [`crate::contract::tlog`].

// Old path, kept until the companion imports the contract.
pub use crate::contract::tlog::*;
