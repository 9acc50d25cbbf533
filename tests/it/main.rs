//! The companion's integration tests: one binary, one module per area.
mod cli;
mod fly;
mod link;
mod proxy;
mod training;
