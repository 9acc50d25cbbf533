//! From a state to a move: what every policy proposes ([`proposal`]: `Policy`, `Proposal`),
//! the paper's moves ([`actions`]) and the action designs ([`action_design`]), a table's design
//! ([`spec`]), THE table ([`table::DesignTable`], `qtable.json` version 2, which also reads the
//! paper's version 1 through [`qtable`]), the policy that flies it through `safety::choose`
//! ([`design_policy`]), and the cruise-flight policy ([`cruise`], its brake [`cruise_brake`] and the corridor
//! geometry [`cruise_corridor`], [`cruise_policy`], [`cruise_flight`]).
//!
//! Every default is the paper's: the default design is the paper's 144 states x 3 moves.
//! Pure code apart from reading the table file; time and randomness are arguments.

pub mod action_design;
pub mod actions;
pub mod cruise;
pub mod cruise_brake;
pub mod cruise_corridor;
pub mod cruise_flight;
pub mod cruise_policy;
pub mod design_policy;
pub mod ensemble;
pub mod proposal;
pub mod qtable;
pub mod spec;
pub mod table;
