//! Evaluation, flying `safety::choose` as flight does: the paper's ([`paper`]), goal
//! evaluation ([`goals`]: random start/goal pairs flown by each pilot through the follower) and
//! cruise evaluation ([`cruise`], what limits it counted in [`cruise_stats`]).

pub mod cruise;
pub mod cruise_stats;
pub mod goals;
pub mod paper;
