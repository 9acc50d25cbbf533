//! qavoid, the companion: perceives with a lidar, decides with the paper's Q-table, flies over
//! MAVLink; and trains that table offline in the built-in simulator (`qavoid-sitl`).
//!
//! # Layout
//! In the order the data flows in flight (scan -> state -> policy -> safety -> setpoint ->
//! autopilot; the simulator's side, autopilot -> cascade -> dynamics -> world -> scan, is
//! `qavoid-sitl`'s):
//! - [`link`]: MAVLink in and out. Address strings, the connection (tokio's clock), the
//!   codec, OBSTACLE_DISTANCE / DISTANCE_SENSOR -> the merged scan, the telemetry, and the
//!   pilot loop that feeds the mission what the link saw and sends what it answers.
//! - [`perception`]: the scan -> the paper's state (x1..x4, state_id).
//! - [`agent`]: the policy ([`agent::policy`]: `Policy`, `Proposal`), the actions (next
//!   poses), Q-learning and the one training loop ([`agent::episode`]), the version-1 table
//!   file's reader; THE table and its policy are [`design::DesignTable`] and
//!   [`design::DesignPolicy`] (the paper's 144 x 3 is the default design).
//! - [`safety`]: the shield, the geofence, and the ONE decision rule ([`safety::choose`]) that
//!   picks the move to fly from the policy's proposal, in flight and in evaluation alike.
//! - [`mission`]: the setpoints and commands of a flight: take-off -> avoid -> hold/land,
//!   failsafes as named timeouts; pure (it takes `now`), driven by `link::pilot`.
//! - [`pose`]: the pose type all of the above share.
//! - [`goal`]: getting somewhere (issue 12): goals, waypoints and missions as data, pre-flight
//!   goal checks, the progress watchdog, the goal-aware policy, goal state/reward pieces, the
//!   goal baselines (straight, VFH, A*).
//! - [`monitor`]: the live flight monitor in the browser (fed by `link::pilot` or by
//!   `qavoid replay`): frames, a bounded drop-oldest hub, the read-only axum server.
//! - [`summary`]: running summaries that stay bounded however long a flight is (thinned
//!   series, latency histogram), so the flight report does not grow with the flight.
//!
//! Offline, over the in-process simulator:
//! - [`config`]: the paper's settings (`configs/paper.toml`), validated once.
//! - [`reward`]: r1..r4 and the collision rule (eqs. 7-12), pure.
//! - [`env`]: reset/step over the simulator, for training and evaluation.
//! - [`train`] -> [`eval`] -> [`record`] <- [`figures`]: episode loops and seeds, evaluation
//!   (flying `safety::choose`), the plain records they leave, the paper's figures.
//! - [`provenance`]: a table's training record (world, simulator, training config) read back
//!   typed and checked; the agent keeps it as recorded and flies without it.
//! - [`faults`]: sensor faults (lidar noise, dropout, stale, frozen; drift) for `qavoid eval`.
//! - [`design`]: the state / action / sensor design study (issue 11): designs, their tables,
//!   the decision rule that flies them, long-flight training.
//! - [`sweep`]: grids of designs x seeds, trained and evaluated on a suite, sharded, merged.
//! - [`seeds`]: seeds in parallel and what each seed of a training run writes.
//! - [`suite`]: generalization suites (worlds never trained on, budgets) and their evaluation.
//!
//! The command line (`cli`, one module per subcommand in `commands`) is the binary's, not the
//! library's. `fixtures` (hidden) holds what the tests and benches build.

pub mod agent;
pub mod config;
pub mod design;
pub mod env;
pub mod eval;
pub mod faults;
pub mod figures;
#[doc(hidden)]
pub mod fixtures;
pub mod goal;
pub mod ground;
pub mod link;
pub mod mission;
pub mod monitor;
pub mod perception;
pub mod pose;
pub mod provenance;
pub mod record;
pub mod reward;
pub mod safety;
pub mod seeds;
pub mod suite;
pub mod summary;
pub mod sweep;
pub mod train;
