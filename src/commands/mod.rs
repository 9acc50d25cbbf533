//! One module per subcommand.
pub mod demo;
pub mod eval;
pub mod fly;
pub mod inspect;
pub mod proxy;
pub mod sitl;
pub mod sweep;
pub mod train;
pub mod train_design;
