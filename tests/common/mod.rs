//! What the integration tests share: running the binary, and the rule for tests that need
//! a GL context. Each test file that uses it says `mod common;`; not every file uses every
//! helper.
#![allow(dead_code)]

use std::process::{Command, Output};
use std::sync::Mutex;
use wattcast::gpu::GpuSession;

/// Run the `wattcast` binary with `args` (log output off), to the end.
pub fn wattcast(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_wattcast"))
        .args(args)
        .env("RUST_LOG", "error")
        .output()
        .expect("the binary runs")
}

/// Run the binary with `args`, which must succeed, and parse what it prints as one JSON
/// object (`render --json`).
pub fn wattcast_json(args: &[&str]) -> serde_json::Value {
    let out = wattcast(args);
    assert!(
        out.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("one JSON object")
}

/// Whether a missing GL context must fail the test (`WATTCAST_REQUIRE_GPU=1`, as CI sets)
/// instead of skipping it.
pub fn gpu_required() -> bool {
    std::env::var("WATTCAST_REQUIRE_GPU").is_ok_and(|v| v == "1")
}

/// Skip a GPU test for `why` loudly (a `SKIPPED` line on stderr), or fail it under
/// `WATTCAST_REQUIRE_GPU=1`.
pub fn skip_gpu(test: &str, why: &str) {
    if gpu_required() {
        panic!("WATTCAST_REQUIRE_GPU=1 but {test} has no GPU: {why}");
    }
    eprintln!(
        "SKIPPED: {test}: no EGL device: install libegl1 libegl-mesa0 libgl1-mesa-dri ({why})"
    );
}

/// One GL context at a time in a test binary.
static LOCK: Mutex<()> = Mutex::new(());

/// Run `f` with a GPU session, or skip (see [`skip_gpu`]) when none can be opened.
pub fn with_gpu(f: impl FnOnce(&mut GpuSession)) {
    let _g = LOCK.lock().unwrap_or_else(|e| e.into_inner());
    match GpuSession::open() {
        Ok(mut s) => f(&mut s),
        // The test harness names each test's thread after the test.
        Err(e) => skip_gpu(
            std::thread::current().name().unwrap_or("a GPU test"),
            &e.to_string(),
        ),
    }
}
