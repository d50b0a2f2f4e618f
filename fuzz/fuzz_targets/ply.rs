//! Any bytes through the PLY loader ([`check::load`]).
#![no_main]

mod check;

libfuzzer_sys::fuzz_target!(|data: &[u8]| check::load("fuzz.ply", data));
