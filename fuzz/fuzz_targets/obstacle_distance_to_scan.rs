#![no_main]
//! cargo-fuzz target: see `qavoid_fuzz::obstacle_distance_to_scan` for what it feeds and what it checks.
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| qavoid_fuzz::obstacle_distance_to_scan(data));
