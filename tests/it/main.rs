//! The companion's integration tests: one binary, one module per area.
mod cli;
mod cruise_flight;
mod faults;
mod files;
mod fly;
mod fly_design;
mod fly_sitl;
mod goal_table;
mod goals;
mod link;
mod monitor;
mod proxy;
mod robustness;
mod security;
mod support;
mod timeouts;
mod training;
