//! The simulator's integration tests: one binary, one module per area.
mod autopilot;
mod clients;
mod flight;
mod generators;
mod lidar;
mod mission;
mod netem;
mod robustness;
mod signing;
mod support;
mod world;
