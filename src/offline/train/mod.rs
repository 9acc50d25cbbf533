//! Training: the one learner ([`qlearning`]), the one training loop over any source of
//! episodes ([`episode`]), the paper's training ([`paper`]: episode loops and seeds), a
//! design's long-flight training ([`design`], its config [`long_flight`],
//! `configs/long-flight.toml`; seeds in parallel [`design_seeds`]), the goal reward terms added
//! to the paper's ([`goal_reward`]) and cruise training ([`cruise`]).

pub mod cruise;
pub mod design;
pub mod design_seeds;
pub mod episode;
pub mod goal_reward;
pub mod long_flight;
pub mod paper;
pub mod qlearning;
