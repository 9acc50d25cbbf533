//! One module per subcommand.
pub mod demo;
pub mod eval;
pub mod fly;
pub mod inspect;
pub mod proxy;
pub mod replay;
pub mod sitl;
pub mod train;
