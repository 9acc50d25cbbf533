//! What flies: everything between the lidar and the autopilot, in the order the data flows
//! (scan -> state -> policy -> safety -> setpoint -> autopilot).
//!
//! - [`link`]: MAVLink in and out. Address strings, the connection (tokio's clock), the
//!   codec, OBSTACLE_DISTANCE / DISTANCE_SENSOR -> the merged scan, the telemetry, and the
//!   pilot loop that feeds the mission what the link saw and sends what it answers.
//! - [`sense`]: the scan -> a state: the paper's perception (x1..x4, state_id), the state
//!   designs, the sensor layouts.
//! - [`policy`]: the proposal every policy makes (`Policy`, `Proposal`), the moves, the
//!   designs and THE table ([`policy::table::DesignTable`], which also reads the paper's
//!   version-1 file), the policies that fly it, the cruise policy.
//! - [`safety`]: the shield, the geofence, and the ONE decision rule ([`safety::choose`]) that
//!   picks the move to fly from the policy's proposal, in flight and in evaluation alike.
//! - [`mission`]: the setpoints and commands of a flight: take-off -> avoid -> hold/land,
//!   failsafes as named timeouts; pure (it takes `now`), driven by `link::pilot`.
//! - [`goal`]: getting somewhere: goals, waypoints and missions as data, the progress watchdog, the goal-aware follower, the goal state pieces, the
//!   baseline pilots (straight, VFH, A*).
//! - [`feed`]: what the loop publishes for the live monitor (`crate::monitor`), pure and
//!   bounded, non-blocking.
//! - [`pose`], [`ground`]: the pose all of the above share; the ground under the vehicle.
//! - [`summary`]: running summaries that stay bounded however long a flight is.
//!
//! Nothing here imports `crate::offline`; of the simulator crate it names the contract only
//! (`scripts/check-imports` holds both).

pub mod feed;
pub mod goal;
pub mod ground;
pub mod link;
pub mod mission;
pub mod policy;
pub mod pose;
pub mod safety;
pub mod sense;
pub mod summary;
