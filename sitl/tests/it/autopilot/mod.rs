//! The MAVLink autopilot over loopback UDP / TCP with free ports, tests in parallel.
//!
//! Most tests fly a kinematic stand-in vehicle ([`Point`]: tracks its setpoint at a bounded
//! speed, falls when the motors stop, one cylinder obstacle seen by an analytic lidar) so the
//! protocol is tested apart from the dynamics; `sim_*` tests fly the real simulator.
//!
//! By area: [`point`] (the stand-in vehicle and the helpers), [`px4`] (the PX4 profile's
//! protocol: heartbeat, streams, commands, arming, take-off, offboard, intervals, lidar,
//! collisions, speedup, tlog), [`ardupilot`] (the ArduPilot profile over TCP, bind errors) and
//! [`sim`] (the real simulator behind the server).

mod ardupilot;
mod point;
mod px4;
mod sim;
