//! Any bytes through the OBJ loader ([`check::load`]).
#![no_main]

mod check;

libfuzzer_sys::fuzz_target!(|data: &[u8]| check::load("fuzz.obj", data));
