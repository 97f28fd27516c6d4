//! libFuzzer target: see `grasp_fuzz::pil_decode`.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| grasp_fuzz::pil_decode(data));
