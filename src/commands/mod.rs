//! One module per subcommand, plus what they share (`common`; `flight` and `goal_flight`, the
//! flight sessions `fly` and `demo` both run): no command module imports another command's.
pub mod common;
pub mod demo;
pub mod ensemble;
pub mod eval;
pub mod flight;
pub mod fly;
pub mod goal_flight;
pub mod inspect;
pub mod lidar_sim;
pub mod proxy;
pub mod replay;
pub mod sitl;
pub mod sweep;
pub mod train;
pub mod values;
