//! libFuzzer target: see `grasp_fuzz::controller_step`.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| grasp_fuzz::controller_step(data));
