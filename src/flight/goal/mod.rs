//! Getting somewhere: goals, waypoint lists and missions as data, the progress watchdog, the goal-conditioned state pieces, and the baseline
//! pilots goal evaluation compares the learned policy with.
//!
//! Everything here is pure: no tokio, no sockets, no clock; time (`now_s`) is an argument.
//!
//! # Layout
//! - [`geo`]: `--goal N,E` / `--goal-geo LAT,LON` parsing and PX4's map projection
//!   (geodetic -> local NED for short ranges).
//! - [`items`]: what each MAV_CMD mission item becomes (flown, skipped with a warning, refused)
//!   and the route built from a list of items, one rule for `.plan` files and downloaded missions.
//! - [`route`]: the route (waypoints, acceptance radii, holds, end action) and the small TOML
//!   waypoint format.
//! - [`plan`]: QGroundControl `.plan` files.
//! - [`progress`]: the progress watchdog ("unreachable for T s: hold and say so").
//! - [`follow`]: the policy a goal flight flies: the route's next waypoint, arrivals, holds, the
//!   end, the unreachable give-up; moves from a goal-aware [`follow::Seeker`].
//! - [`features`]: the goal's bearing sector and distance bin for the state.
//! - [`baselines`]: straight to the goal (with or without the shield), a vector field histogram.
//! - [`mapping`]: the seeker a flight flies: remembered lidar returns, A* over them, VFH towards
//!   the path's next vertex.
//! - [`grid`]: the map-aware upper bound: A* on an inflated occupancy grid, then followed.

pub mod baselines;
pub mod features;
pub mod follow;
pub mod geo;
pub mod grid;
pub mod items;
pub mod mapping;
pub mod plan;
pub mod progress;
pub mod route;
