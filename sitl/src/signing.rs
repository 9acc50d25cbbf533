//! MAVLink 2 signing: it lives in the contract, [`crate::contract::signing`].

// Old path, kept until the companion imports the contract.
pub use crate::contract::signing::*;
