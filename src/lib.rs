//! qavoid, the companion: perceives with a lidar, decides with the paper's Q-table, flies over
//! MAVLink; and trains that table offline in the built-in simulator (`qavoid-sitl`).
//!
//! # Layout
//! Two rooms, by role in the data flow:
//! - [`flight`]: what flies, in the order the data flows in flight (scan -> state -> policy ->
//!   safety -> setpoint -> autopilot; the simulator's side, autopilot -> cascade -> dynamics ->
//!   world -> scan, is `qavoid-sitl`'s): the link, perception, the policies and THE table,
//!   the shield and the one decision rule, the mission, goals, the live monitor.
//! - [`offline`]: what trains and evaluates over the in-process simulator: environments,
//!   rewards, the learner and the training loops, evaluation (flying the same decision rule),
//!   suites, sweeps, faults, records and figures.
//! - [`monitor`]: the live flight monitor in the browser (fed by the flight's `feed`, by a
//!   replayed tlog or by the simulator's stream): frames, a bounded drop-oldest hub, the
//!   read-only server. It shows a flight and may name the simulator's world; nothing in
//!   `flight` imports it.
//! - [`config`]: the paper's settings (`configs/paper.toml`), validated once, read by both.
//!
//! `offline` and `monitor` may import `flight`; nothing in `flight` imports either
//! (`scripts/check-imports` holds it). The command line (`cli`, one module per subcommand in
//! `commands`) is the binary's, not the library's.

pub mod config;
pub mod flight;
pub mod monitor;
pub mod offline;
