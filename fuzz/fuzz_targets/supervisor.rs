//! libFuzzer target: see `grasp_fuzz::supervisor`.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| grasp_fuzz::supervisor(data));
