//! Limits checked before work starts, and files a user can name: every case ends with one
//! line naming the option or the file and exit status 2, in well under the time the work
//! itself would take (a 267 GB grid, thousands of threads, a FIFO that never ends).

mod common;

use common::wattcast;
use std::time::{Duration, Instant};

/// Run the binary with `args`; it must exit 2 within `secs`, printing one line on stderr
/// that contains every piece of `names`.
fn refused(args: &[&str], names: &[&str], secs: u64) {
    let t = Instant::now();
    let out = wattcast(args);
    let took = t.elapsed();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
    assert!(took < Duration::from_secs(secs), "{args:?} took {took:?}");
    let lines: Vec<&str> = err.lines().filter(|l| !l.trim().is_empty()).collect();
    assert!(!lines.is_empty(), "{args:?}: nothing on stderr");
    let first = lines[0];
    for n in names {
        assert!(first.contains(n), "{args:?}: '{n}' not in: {first}");
    }
    assert!(!err.contains("panicked"), "{args:?}: {err}");
}

#[test]
fn a_grid_too_large_for_memory_is_refused_before_it_is_built() {
    let base = [
        "render",
        "--scene",
        "toys",
        "--size",
        "16",
        "--structure",
        "grid",
    ];
    let huge = [&base[..], &["--grid-density", "1e6"]].concat();
    refused(&huge, &["--grid-density", "voxels", "GB", "memory"], 10);
    // Under a budget of one's own, the same scene's ordinary grid fits and a denser one not.
    let ok = wattcast(&[&base[..], &["--max-memory", "64M"]].concat());
    assert!(
        ok.status.success(),
        "{}",
        String::from_utf8_lossy(&ok.stderr)
    );
    let dense = [&base[..], &["--grid-density", "300", "--max-memory", "64M"]].concat();
    refused(&dense, &["--grid-density", "--max-memory"], 10);
    for gpu in [&["--unit", "gpu"][..], &[]] {
        let args = [&huge[..], gpu].concat();
        refused(&args, &["--grid-density"], 10);
    }
}

#[test]
fn a_kd_tree_that_outgrows_the_budget_stops_with_its_depth() {
    let args = [
        "render",
        "--scene",
        "bunny",
        "--size",
        "16",
        "--structure",
        "kd",
        "--kd-max-depth",
        "64",
        "--kd-leaf-size",
        "1",
        "--max-memory",
        "20M",
    ];
    refused(&args, &["kd", "--kd-max-depth 64", "--max-memory"], 60);
    refused(
        &["render", "--scene", "toys", "--kd-max-depth", "65"],
        &["--kd-max-depth", "65"],
        10,
    );
}

#[test]
fn threads_beyond_the_cap_are_bad_input() {
    let cap = 4 * std::thread::available_parallelism().map_or(1, |n| n.get());
    let over = (cap + 1).to_string();
    for cmd in [
        &["render", "--scene", "triangle", "--size", "8"][..],
        &["accuracy", "--scene", "triangle", "--size", "8"],
    ] {
        for n in [over.as_str(), "100000"] {
            refused(&[cmd, &["--threads", n]].concat(), &["--threads", n], 10);
        }
    }
    let ok = wattcast(&[
        "render",
        "--scene",
        "triangle",
        "--size",
        "8",
        "--threads",
        &cap.to_string(),
    ]);
    assert!(
        ok.status.success(),
        "{}",
        String::from_utf8_lossy(&ok.stderr)
    );
}

#[test]
fn only_regular_files_are_read() {
    let dir = tempfile::tempdir().unwrap();
    let fifo = dir.path().join("scene.obj");
    let c = std::ffi::CString::new(fifo.to_str().unwrap()).unwrap();
    // SAFETY: a valid NUL-terminated path.
    assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o600) }, 0);
    let f = fifo.to_str().unwrap();
    refused(&["render", "--scene", f, "--size", "8"], &[f, "FIFO"], 10);
    let d = dir.path().join("folder.ply");
    std::fs::create_dir(&d).unwrap();
    let d = d.to_str().unwrap();
    refused(
        &["render", "--scene", d, "--size", "8"],
        &[d, "directory"],
        10,
    );
    refused(
        &["render", "--scene", "/dev/zero.obj", "--size", "8"],
        &["/dev/zero.obj"],
        10,
    );
}

#[test]
fn unwritable_outputs_are_bad_input_named_with_their_path() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("plain.txt");
    std::fs::write(&file, "x").unwrap();
    let under_file = file.join("out.png");
    let under = under_file.to_str().unwrap();
    let missing = dir.path().join("no/such/p.npy");
    let missing = missing.to_str().unwrap();
    let folder = dir.path().to_str().unwrap();
    let base = ["render", "--scene", "triangle", "--size", "8"];
    for (opt, path) in [
        ("-o", under),
        ("--prim-out", missing),
        ("--depth-out", folder),
        ("--cost-out", under),
    ] {
        refused(&[&base[..], &[opt, path]].concat(), &[opt, path], 10);
    }
    refused(
        &[&base[..], &["--max-memory", "8X"]].concat(),
        &["--max-memory", "8X"],
        10,
    );
    let run = under_file.join("run");
    let run = run.to_str().unwrap();
    for cmd in [
        &[
            "bench",
            "--scenes",
            "triangle",
            "--sizes",
            "8",
            "--configs",
            "cpu-bvh",
        ][..],
        &["tradeoff", "--scene", "triangle", "--size", "8"],
    ] {
        refused(&[cmd, &["--out", run]].concat(), &[run], 10);
    }
}
