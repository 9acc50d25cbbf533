//! What trains and evaluates, over the in-process simulator (`qavoid-sitl`). It may import
//! `crate::flight` (evaluation flies exactly the decision rule flight flies); nothing in
//! `crate::flight` imports it.
//!
//! - [`env`], [`cruise_env`]: reset/step over the simulator; [`reward`], [`cruise_reward`]:
//!   the paper's r1..r4 and collision rule (eqs. 7-12) and the cruise reward, pure.
//! - [`view`]: the scan as a sensor layout would deliver it (the simulator's lidar through the
//!   vehicle's MAVLink encoding).
//! - [`goal_check`]: a goal inside an obstacle of a world file or outside the geofence is
//!   refused before take-off.
//! - [`fly`]: one decision of a design's policy in the environment, for training and evaluation.
//! - [`train`]: the learner (Q-learning, the one training loop over episodes), the paper's
//!   training, a design's long-flight training and its config, cruise training.
//! - [`eval`]: the paper's evaluation, goal evaluation, cruise evaluation.
//! - [`suite`], [`sweep`]: generalization suites (held-out worlds, budgets), grids of designs x
//!   seeds trained and evaluated on a suite, sharded, merged.
//! - [`record`], [`seeds`], [`provenance`]: the plain records a run leaves, seeds in parallel,
//!   a table's training record read back typed and checked.
//! - [`faults`]: sensor faults (lidar noise, dropout, stale, frozen; drift) for `qavoid eval`.
//! - [`figures`], [`cruise_plot`]: the paper's figures and the cruise plots.
//! - `fixtures` (hidden): what the tests and benches build.

pub mod cruise_env;
pub mod cruise_plot;
pub mod cruise_reward;
pub mod ensemble;
pub mod env;
pub mod eval;
pub mod faults;
pub mod figures;
#[doc(hidden)]
pub mod fixtures;
pub mod fly;
pub mod goal_check;
pub mod provenance;
pub mod record;
pub mod reward;
pub mod seeds;
pub mod suite;
pub mod sweep;
pub mod train;
pub mod view;
