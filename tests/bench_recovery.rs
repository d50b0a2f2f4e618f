//! A lost GL context in `wattcast bench` fails the cell that saw it, with the reason, and the
//! run goes on with a new context: the test-only `WATTCAST_TEST_LOSE_CONTEXT_AT=N` makes the
//! N-th GPU frame of the process report `GUILTY_CONTEXT_RESET` (as
//! `glGetGraphicsResetStatus` would after a GPU reset), through the binary.

mod common;

use common::with_gpu;
use std::process::Command;
use wattcast::study::results::{RunDir, Status};

#[test]
fn a_lost_context_fails_its_cell_and_later_cells_run_on_a_new_one() {
    with_gpu(|_| {
        let t = tempfile::tempdir().unwrap();
        let out = t.path().join("run");
        // One frame per cell, no warm-up: the second GPU cell's frame is GPU frame 2.
        let o = Command::new(common::bin())
            .args(["bench", "--scenes", "triangle"])
            .args(["--configs", "gpu-grid,gpu-kd,gpu-bvh,opengl"])
            .args(common::TINY_BENCH)
            .args(["--out", out.to_str().unwrap()])
            .env("WATTCAST_TEST_LOSE_CONTEXT_AT", "2")
            .env("RUST_LOG", "error")
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert!(o.status.success(), "{stderr}");
        let rows = RunDir::open(&out).unwrap().results().unwrap();
        assert_eq!(rows.len(), 4, "{rows:?}");
        let failed: Vec<usize> = (0..rows.len())
            .filter(|&k| rows[k].status == Status::Failed)
            .collect();
        assert_eq!(failed.len(), 1, "one cell fails: {rows:?}");
        let lost = &rows[failed[0]];
        assert!(
            lost.reason
                .starts_with("GPU context lost (GUILTY_CONTEXT_RESET"),
            "{}: {}",
            lost.id(),
            lost.reason
        );
        assert_eq!(lost.reason.lines().count(), 1, "{}", lost.reason);
        // The cells before and after it ran (the later ones on a new context).
        for r in rows.iter().filter(|r| r.id() != lost.id()) {
            assert_eq!(r.status, Status::Ok, "{}: {}", r.id(), r.reason);
        }
        assert!(failed[0] + 1 < rows.len(), "a cell ran after the lost one");
    });
}
