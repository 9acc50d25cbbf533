//! One module per subcommand, plus what they share (`common`, `flight`, `goal_flight`): no command module
//! imports another.
pub mod common;
pub mod demo;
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
pub mod train_design;
