//! `wattcast bench` runs that never lose or freeze a cell, through the binary: failed and
//! skipped cells are written with their reason and run again by `--resume` (`--no-retry`
//! keeps them); a damaged cell file is set aside and its cell run again, and does not block
//! the figures; a second writer of a run directory is told who holds it (exit status 2) and
//! a dead holder's lock is taken over; SIGTERM stops a real child process like Ctrl-C,
//! keeping every written cell; `--resume` with options that contradict settings.json is an
//! input error naming them; each session's machine is appended to machine.json.
//!
//! Every bench here is the CPU only, 16x16 and a frame or a fraction of a second per cell.

mod common;

use common::wattcast;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};
use wattcast::study::lock::{self, Holder};
use wattcast::study::results::{Row, RunDir, Status};

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

/// Run `wattcast bench ARGS`, which must succeed.
fn bench_ok(args: &[&str]) -> Output {
    let mut all = vec!["bench"];
    all.extend_from_slice(args);
    let o = wattcast(&all);
    assert!(
        o.status.success(),
        "{all:?}: {:?}\nstdout: {}\nstderr: {}",
        o.status,
        text(&o.stdout),
        text(&o.stderr)
    );
    o
}

/// A new tiny bench of `scenes` x `configs` into `out`, with `extra` options.
fn tiny(out: &Path, scenes: &str, configs: &str, extra: &[&str]) -> Output {
    let mut args = vec!["--scenes", scenes, "--configs", configs];
    args.extend_from_slice(&common::TINY_BENCH);
    args.extend_from_slice(extra);
    args.extend_from_slice(&["--out", out.to_str().unwrap()]);
    bench_ok(&args)
}

fn resume(out: &Path, extra: &[&str]) -> Output {
    let mut all = vec!["bench", "--resume", out.to_str().unwrap()];
    all.extend_from_slice(extra);
    wattcast(&all)
}

/// Every cell file of the run by id, as text.
fn cell_files(out: &Path) -> BTreeMap<String, String> {
    RunDir::open(out)
        .unwrap()
        .done()
        .unwrap()
        .into_iter()
        .map(|id| {
            let t = std::fs::read_to_string(out.join("cells").join(format!("{id}.json")));
            (id, t.unwrap())
        })
        .collect()
}

fn rows(out: &Path) -> BTreeMap<String, Row> {
    let rows = RunDir::open(out).unwrap().results().unwrap();
    rows.into_iter().map(|r| (r.id(), r)).collect()
}

/// No temporary file and no lock is left in the run directory.
fn assert_clean(out: &Path) {
    assert!(!out.join(lock::FILE).exists(), "the lock was released");
    for sub in ["", "cells", "frames", "samples"] {
        for e in std::fs::read_dir(out.join(sub)).unwrap() {
            let n = e.unwrap().file_name().to_string_lossy().into_owned();
            assert!(!n.starts_with('.'), "{sub}/{n} left behind");
        }
    }
}

#[test]
fn failed_and_skipped_cells_are_written_and_run_again() {
    let t = tempfile::tempdir().unwrap();
    let out = t.path().join("run");
    // A scene file that exists but does not load: its cells fail, the run goes on.
    let scene = t.path().join("broken.obj");
    std::fs::write(&scene, "f 1 2 3\n").unwrap();
    let scenes = format!("{},triangle", scene.display());
    // The Single Triangle's naive cell is over a budget of 1 test per frame: skipped.
    let o = tiny(&out, &scenes, "cpu-bvh,cpu-naive", &["--naive-budget", "1"]);
    let stdout = text(&o.stdout);
    assert!(stdout.contains("2 failed, 1 skipped"), "{stdout}");
    assert!(stdout.contains("--resume"), "{stdout}");
    let first = rows(&out);
    assert_eq!(first.len(), 4);
    for c in ["cpu-bvh", "cpu-naive"] {
        let r = &first[&format!("broken_{c}_16x16")];
        assert_eq!(r.status, Status::Failed, "{}", r.id());
        assert!(r.reason.contains("broken.obj"), "{}: {}", r.id(), r.reason);
    }
    let skipped = &first["triangle_cpu-naive_16x16"];
    assert_eq!(skipped.status, Status::Skipped);
    assert!(
        skipped.reason.contains("--naive-budget"),
        "{}",
        skipped.reason
    );
    assert_eq!(first["triangle_cpu-bvh_16x16"].status, Status::Ok);
    let files = cell_files(&out);
    let machines = |out: &Path| RunDir::open(out).unwrap().machines().unwrap().len();
    assert_eq!(machines(&out), 1);

    // --no-retry keeps them as they are.
    let o = resume(&out, &["--no-retry"]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    assert!(text(&o.stdout).contains("0 run now"), "{}", text(&o.stdout));
    assert_eq!(cell_files(&out), files);

    // The scene mended, a resume runs the failed and skipped cells again, not the ok one.
    std::fs::write(&scene, "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n").unwrap();
    let o = resume(&out, &[]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    let stdout = text(&o.stdout);
    assert!(stdout.contains("3 run now"), "{stdout}");
    assert!(stdout.contains("0 failed, 2 skipped"), "{stdout}");
    assert!(text(&o.stderr).contains("3 failed or skipped run again"));
    let now = rows(&out);
    assert_eq!(now["broken_cpu-bvh_16x16"].status, Status::Ok);
    assert_eq!(now["broken_cpu-naive_16x16"].status, Status::Skipped);
    assert_eq!(now["triangle_cpu-naive_16x16"].status, Status::Skipped);
    let id = "triangle_cpu-bvh_16x16";
    assert_eq!(
        cell_files(&out)[id],
        files[id],
        "the ok cell was not run again"
    );
    assert_eq!(machines(&out), 2, "the resumed session is appended");
    assert_clean(&out);
}

#[test]
fn a_refused_build_fails_its_cell_not_the_run() {
    let t = tempfile::tempdir().unwrap();
    let out = t.path().join("run");
    // 10^4 segments per axis: 10^12 voxels, refused by the memory check before the build.
    let o = tiny(
        &out,
        "triangle",
        "cpu-grid,cpu-bvh",
        &["--grid-density", "1e12"],
    );
    assert!(
        text(&o.stdout).contains("1 failed, 0 skipped"),
        "{}",
        text(&o.stdout)
    );
    let first = rows(&out);
    let grid = &first["triangle_cpu-grid_16x16"];
    assert_eq!(grid.status, Status::Failed);
    assert!(grid.reason.contains("--grid-density"), "{}", grid.reason);
    assert_eq!(first["triangle_cpu-bvh_16x16"].status, Status::Ok);
    let files = cell_files(&out);

    // A resume tries the failed cell again (and it fails again), the ok one is kept.
    let o = resume(&out, &[]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    assert!(text(&o.stdout).contains("1 run now"), "{}", text(&o.stdout));
    let again = &rows(&out)["triangle_cpu-grid_16x16"];
    assert_eq!(
        (again.status, &again.reason),
        (Status::Failed, &grid.reason)
    );
    let id = "triangle_cpu-bvh_16x16";
    assert_eq!(cell_files(&out)[id], files[id]);
    assert_clean(&out);
}

#[test]
fn a_damaged_cell_file_is_set_aside_and_run_again() {
    let t = tempfile::tempdir().unwrap();
    let out = t.path().join("run");
    tiny(&out, "triangle", "cpu-bvh,cpu-kd", &[]);
    let id = "triangle_cpu-kd_16x16";
    let cell = out.join("cells").join(format!("{id}.json"));
    let whole = std::fs::read_to_string(&cell).unwrap();
    std::fs::write(&cell, &whole[..whole.len() / 2]).unwrap();

    // The figures skip it with a warning.
    let o = wattcast(&["figures", out.to_str().unwrap()]);
    let err = text(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert!(
        err.contains(&format!("{id}.json")) && err.contains("skipped"),
        "{err}"
    );
    assert!(cell.exists(), "a reader leaves it in place");

    // A resume sets it aside, says so on one line, and runs the cell again.
    let o = resume(&out, &[]);
    let err = text(&o.stderr);
    assert!(o.status.success(), "{err}");
    let warning: Vec<&str> = err.lines().filter(|l| l.contains("set aside")).collect();
    assert_eq!(warning.len(), 1, "{err}");
    assert!(warning[0].contains(&format!("{id}.json.damaged")), "{err}");
    assert!(text(&o.stdout).contains("1 run now"), "{}", text(&o.stdout));
    let aside = out.join("cells").join(format!("{id}.json.damaged"));
    assert_eq!(
        std::fs::read_to_string(aside).unwrap(),
        whole[..whole.len() / 2]
    );
    let r = &rows(&out)[id];
    assert_eq!(r.status, Status::Ok);
    assert_eq!(rows(&out).len(), 2);
    assert_clean(&out);
}

/// Start `wattcast bench` as a child (the Single Triangle's BVH at `sizes` sizes, a quarter
/// of a second per cell, into `out`) and wait until it has written a cell.
fn running_bench(out: &Path, sizes: u32) -> Child {
    let sizes: Vec<String> = (0..sizes).map(|k| (16 + k).to_string()).collect();
    let mut child = Command::new(env!("CARGO_BIN_EXE_wattcast"))
        .args(["bench", "--scenes", "triangle", "--configs", "cpu-bvh"])
        .args(["--sizes", &sizes.join(","), "--duration", "0.25"])
        .args(["--warmup", "0", "--idle", "0", "--meter", "none"])
        .args(["--no-figures", "--out", out.to_str().unwrap()])
        .env("RUST_LOG", "error")
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("the binary runs");
    let t0 = Instant::now();
    while std::fs::read_dir(out.join("cells")).map_or(0, |d| d.count()) == 0 {
        if let Some(s) = child.try_wait().unwrap() {
            panic!("the bench ended ({s}) before writing a cell");
        }
        assert!(t0.elapsed() < Duration::from_secs(60), "no cell in 60 s");
        std::thread::sleep(Duration::from_millis(5));
    }
    child
}

/// Send SIGTERM to the child and wait for it to end: it must stop as an interrupted run
/// does (exit status 1, with how to resume), not die of the signal.
fn sigterm(child: Child) -> Output {
    // SAFETY: signalling our own child, which has not been waited for yet.
    let r = unsafe { libc::kill(child.id() as libc::pid_t, libc::SIGTERM) };
    assert_eq!(r, 0, "kill: {}", std::io::Error::last_os_error());
    let o = child.wait_with_output().unwrap();
    let err = text(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "stopped, not killed: {err}");
    assert!(
        err.contains("interrupted") && err.contains("--resume"),
        "{err}"
    );
    o
}

#[test]
fn sigterm_stops_like_ctrl_c_and_keeps_the_written_cells() {
    let t = tempfile::tempdir().unwrap();
    let out = t.path().join("run");
    sigterm(running_bench(&out, 8));
    let kept = cell_files(&out);
    assert!(!kept.is_empty() && kept.len() < 8, "{} cells", kept.len());
    assert_eq!(
        rows(&out).len(),
        kept.len(),
        "results.csv has the written cells"
    );
    assert_clean(&out);

    let o = resume(&out, &[]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    let all = cell_files(&out);
    assert_eq!(all.len(), 8);
    for (id, t) in &kept {
        assert_eq!(&all[id], t, "{id} was run again");
    }
    assert!(rows(&out).values().all(|r| r.status == Status::Ok));
    assert_clean(&out);
}

#[test]
fn a_second_writer_is_told_who_holds_the_run() {
    let t = tempfile::tempdir().unwrap();
    let out = t.path().join("run");
    let child = running_bench(&out, 40);
    let o = resume(&out, &[]);
    let err = text(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(err.contains(&format!("pid {}", child.id())), "{err}");
    assert!(err.contains(&lock::host_name()), "{err}");
    sigterm(child);
    assert_clean(&out);
}

#[test]
fn a_dead_writers_lock_is_taken_over() {
    let t = tempfile::tempdir().unwrap();
    let out = t.path().join("run");
    tiny(&out, "triangle", "cpu-bvh,cpu-kd", &[]);
    std::fs::remove_file(out.join("cells/triangle_cpu-kd_16x16.json")).unwrap();
    // A lock left by a process that is gone (a pid above any pid_max).
    let dead = Holder {
        pid: 99_999_999,
        ..Holder::this_process()
    };
    std::fs::write(out.join(lock::FILE), serde_json::to_string(&dead).unwrap()).unwrap();
    let o = resume(&out, &[]);
    let err = text(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert!(
        err.contains("taking over the lock of wattcast pid 99999999"),
        "{err}"
    );
    assert!(text(&o.stdout).contains("1 run now"));
    assert_clean(&out);
}

#[test]
fn resume_options_that_contradict_the_settings_are_an_input_error() {
    let t = tempfile::tempdir().unwrap();
    let out: PathBuf = t.path().join("run");
    tiny(&out, "triangle", "cpu-bvh", &[]);
    let files = cell_files(&out);

    let o = resume(&out, &["--frames", "2", "--sizes", "32", "--skip"]);
    let err = text(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    for want in [
        "--frames 2 (saved: 1)",
        "--sizes 32x32 (saved: 16x16)",
        "--skip (saved: not given)",
    ] {
        assert!(err.contains(want), "{want}: {err}");
    }
    assert!(!err.contains("--warmup"), "{err}");
    assert_eq!(cell_files(&out), files, "nothing ran");
    assert_clean(&out);

    // The saved values given again are fine.
    let o = resume(
        &out,
        &["--frames", "1", "--sizes", "16", "--configs", "cpu-bvh"],
    );
    assert!(o.status.success(), "{}", text(&o.stderr));
    assert!(text(&o.stdout).contains("0 run now"));

    // --no-retry belongs to --resume.
    let o = wattcast(&["bench", "--no-retry", "--scenes", "triangle"]);
    let err = text(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("--no-retry") && err.contains("--resume"),
        "{err}"
    );
}
