#![no_main]
//! cargo-fuzz target: see `qavoid_fuzz::file_parse` for what it feeds and what it checks.
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| qavoid_fuzz::file_parse(data));
