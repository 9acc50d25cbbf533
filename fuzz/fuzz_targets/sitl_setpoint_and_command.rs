#![no_main]
//! cargo-fuzz target: see `qavoid_fuzz::sitl_setpoint_and_command` for what it feeds and what it checks.
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| qavoid_fuzz::sitl_setpoint_and_command(data));
