//! libFuzzer target: see `grasp_fuzz::scenario_parse`.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| grasp_fuzz::scenario_parse(data));
