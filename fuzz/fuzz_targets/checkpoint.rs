//! cargo-fuzz target: see `krigopt_fuzz::checkpoint` for what is fed where and what is checked.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| krigopt_fuzz::checkpoint(data));
