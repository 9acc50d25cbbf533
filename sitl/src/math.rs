//! Geometry aliases and angle wrapping: they live in the contract, [`crate::contract::geometry`].

// Old path, kept until the companion imports the contract.
pub use crate::contract::geometry::*;
