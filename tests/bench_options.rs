//! `wattcast bench` with the faster options beside the thesis' casters: `--build`,
//! `--cpu-traversal`, `--gpu-traversal` and `--skip`, run through the binary on a tiny
//! matrix. The options must be saved in settings.json (and kept by `--resume`), written in
//! every row of results.csv and shown in the per-cell progress line; bad values are one line
//! and exit status 2; runs written before the options existed still load, as the thesis'.
//!
//! The GPU test needs an EGL device (Mesa's llvmpipe will do). Without one it skips by the
//! rule of `common::skip`: it fails under CI or `WATTCAST_REQUIRE_GPU=1`.

mod common;

use common::{no_gpu, skip, wattcast, Need};
use std::path::Path;
use std::process::Output;
use wattcast::accel::{Kind, Method};
use wattcast::base::intersect::Intersect;
use wattcast::cpu::Traversal;
use wattcast::study::config::Config;
use wattcast::study::results::{self, Row, RunDir, Settings, Status};

/// A tiny bench of the Single Triangle at 16x16, one frame per cell, into `out`.
fn tiny_bench(out: &Path, configs: &str, extra: &[&str]) -> Output {
    let mut args = vec![
        "bench",
        "--scenes",
        "triangle",
        "--configs",
        configs,
        "--sizes",
        "16",
        "--frames",
        "1",
        "--idle",
        "0",
        "--meter",
        "none",
        "--no-figures",
    ];
    args.extend_from_slice(extra);
    args.extend_from_slice(&["--out", out.to_str().unwrap()]);
    let o = wattcast(&args);
    assert!(
        o.status.success(),
        "{args:?}: status {:?}\nstdout: {}\nstderr: {}",
        o.status,
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    o
}

const FAST: [&str; 5] = ["--build", "sah", "--cpu-traversal", "packet", "--skip"];

fn rows(dir: &Path) -> Vec<Row> {
    RunDir::open(dir).unwrap().results().unwrap()
}

fn settings(dir: &Path) -> Settings {
    RunDir::open(dir).unwrap().settings().unwrap()
}

/// A measured cell with a Mrays/s figure that is positive and agrees with its pixels and
/// frame time, the frames' times within the cell's wall time (less the GPU timer's
/// tolerance against the wall clock: 5 % and 0.5 ms a frame).
fn assert_sensible_mrays(r: &Row) {
    assert_eq!(r.status, Status::Ok, "{}: {}", r.id(), r.reason);
    let m = r
        .mrays_per_s
        .unwrap_or_else(|| panic!("{}: no mrays_per_s", r.id()));
    assert!(m.is_finite() && m > 0.0, "{}: {m} Mrays/s", r.id());
    let (s, spf) = (r.seconds.unwrap(), r.s_per_frame.unwrap());
    let want = r.pixels as f64 / spf / 1e6;
    assert!(
        (m - want).abs() <= 1e-9 * want,
        "{}: {m} Mrays/s, but {} pixels in {spf} s a frame is {want}",
        r.id(),
        r.pixels
    );
    let frames_s = spf * r.frames as f64;
    assert!(
        frames_s <= s * 1.05 + 0.5e-3 * r.frames as f64,
        "{}: {} frames of {spf} s in a cell of {s} s",
        r.id(),
        r.frames
    );
}

/// The CPU traversal a packet cell records: `packet`, or the scalar fallback with its
/// reason on a CPU without AVX2.
fn is_packet(t: &str) -> bool {
    t == "packet" || t.starts_with("scalar (packets need")
}

#[test]
fn cpu_bench_records_sah_packet_and_skip() {
    let t = tempfile::tempdir().unwrap();
    let out = t.path().join("run");
    let o = tiny_bench(&out, "cpu-bvh,cpu-kd", &FAST);

    let s = settings(&out);
    assert_eq!(s.build, Method::Sah);
    assert_eq!(s.cpu_traversal, Traversal::Packet);
    assert_eq!(s.gpu_traversal, "thesis");
    assert!(s.skip);

    let rows = rows(&out);
    assert_eq!(rows.len(), 2);
    for r in &rows {
        assert_eq!(r.build, "sah", "{}", r.id());
        assert!(
            is_packet(&r.cpu_traversal),
            "{}: {}",
            r.id(),
            r.cpu_traversal
        );
        assert_eq!(r.gpu_traversal, "", "{}", r.id());
        assert_eq!(r.skip, Some(true), "{}", r.id());
        assert!(r.build_ms.is_some_and(|b| b >= 0.0), "{}", r.id());
        assert!(r.threads.is_some_and(|n| n >= 1), "{}", r.id());
        assert_sensible_mrays(r);
    }

    // The columns of results.csv, beside the other per-cell settings.
    let text = std::fs::read_to_string(out.join("results.csv")).unwrap();
    let header: Vec<&str> = text.lines().next().unwrap().split(',').collect();
    for c in [
        "build",
        "cpu_traversal",
        "gpu_traversal",
        "skip",
        "mrays_per_s",
    ] {
        assert!(header.contains(&c), "results.csv lacks '{c}': {header:?}");
    }

    // The per-cell progress line names the options.
    let err = String::from_utf8_lossy(&o.stderr);
    for c in ["cpu-bvh", "cpu-kd"] {
        let line = err
            .lines()
            .find(|l| l.contains(&format!("triangle {c} 16x16")))
            .unwrap_or_else(|| panic!("no progress line for {c}: {err}"));
        assert!(line.contains("sah") && line.contains("skip"), "{line}");
        assert!(line.contains("packet"), "{line}");
        assert!(line.contains("Mrays/s"), "{line}");
    }

    // The report says the run was not the thesis' casters.
    let f = wattcast(&["figures", out.to_str().unwrap()]);
    assert!(f.status.success(), "{}", String::from_utf8_lossy(&f.stderr));
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    let line = report
        .lines()
        .find(|l| l.starts_with("| builds and traversals |"))
        .unwrap_or_else(|| panic!("report.md lacks the builds and traversals row"));
    assert!(line.contains("NOT the thesis'"), "{line}");
    assert!(
        line.contains("--build sah") && line.contains("--skip"),
        "{line}"
    );
}

#[test]
fn default_bench_records_the_thesis_options() {
    let t = tempfile::tempdir().unwrap();
    let out = t.path().join("run");
    tiny_bench(&out, "cpu-bvh,cpu-kd,cpu-grid", &[]);
    let f = wattcast(&["figures", out.to_str().unwrap()]);
    assert!(f.status.success(), "{}", String::from_utf8_lossy(&f.stderr));
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(
        report.contains("| builds and traversals | the thesis': --build faithful, --cpu-traversal scalar, --gpu-traversal thesis, every pixel cast |"),
        "{report}"
    );
    let s = settings(&out);
    assert_eq!(
        (s.build.name(), s.cpu_traversal.name()),
        ("faithful", "scalar")
    );
    assert_eq!((s.gpu_traversal.as_str(), s.skip), ("thesis", false));
    for r in rows(&out) {
        assert_eq!(r.build, "faithful", "{}", r.id());
        assert_eq!(r.cpu_traversal, "scalar", "{}", r.id());
        assert_eq!(r.skip, Some(false), "{}", r.id());
        assert_sensible_mrays(&r);
    }
}

/// The build options bench shares with render reach the structures and are recorded: a
/// watertight run is in settings.json and named in report.md as not the thesis'.
#[test]
fn bench_takes_the_build_options_render_takes() {
    let d = tempfile::tempdir().unwrap();
    let out = d.path().join("run");
    tiny_bench(
        &out,
        "cpu-bvh",
        &[
            "--intersect",
            "watertight",
            "--sah-leaf-size",
            "2",
            "--build",
            "sah",
        ],
    );
    let s = settings(&out);
    assert_eq!((s.intersect, s.sah_leaf_size), (Intersect::Watertight, 2));
    let rows = rows(&out);
    assert_eq!(rows.len(), 1);
    assert_sensible_mrays(&rows[0]);
    let o = wattcast(&["figures", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(report.contains("--intersect watertight"), "{report}");
    assert!(report.contains("NOT the thesis'"), "{report}");
}

#[test]
fn gpu_bench_records_the_ordered_traversal() {
    // Whether this machine has a GL context, as tests/gpu.rs asks (closed again before the
    // binary opens its own).
    match wattcast::gpu::GpuSession::open() {
        Ok(g) => eprintln!("GPU cells on {}", g.renderer()),
        Err(e) => {
            return skip(
                Need::Gpu,
                "gpu_bench_records_the_ordered_traversal",
                &no_gpu(&e),
            );
        }
    }
    let t = tempfile::tempdir().unwrap();
    let out = t.path().join("run");
    let mut extra = FAST.to_vec();
    extra.extend_from_slice(&["--gpu-traversal", "ordered"]);
    let o = tiny_bench(&out, "gpu-bvh", &extra);
    assert_eq!(settings(&out).gpu_traversal, "ordered");
    let rows = rows(&out);
    assert_eq!(rows.len(), 1);
    let r = &rows[0];
    assert_eq!(r.config, Config::Gpu(Kind::Bvh));
    assert_eq!(r.gpu_traversal, "ordered");
    assert_eq!(r.build, "sah");
    assert_eq!(r.cpu_traversal, "", "no CPU traversal on the GPU");
    assert_eq!(r.skip, Some(true), "scissored");
    assert_eq!(r.unfinished, Some(0), "every ray finished");
    assert_sensible_mrays(r);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.lines()
            .any(|l| l.contains("gpu-bvh 16x16") && l.contains("ordered")),
        "{err}"
    );
}

/// Exit status 2 with a single stderr line containing every `needle`, and no run written.
fn bad(extra: &[&str], needles: &[&str]) {
    let t = tempfile::tempdir().unwrap();
    let out = t.path().join("run");
    let mut args = vec!["bench", "--scenes", "triangle", "--meter", "none"];
    args.extend_from_slice(extra);
    args.extend_from_slice(&["--out", out.to_str().unwrap()]);
    let o = wattcast(&args);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{args:?}: {:?}, {err}", o.status);
    assert!(!err.contains("panicked"), "{args:?} panicked: {err}");
    let lines: Vec<&str> = err.lines().filter(|l| !l.trim().is_empty()).collect();
    assert_eq!(lines.len(), 1, "{args:?}: expected one line, got {err}");
    for n in needles {
        assert!(lines[0].contains(n), "{args:?}: '{}' lacks '{n}'", lines[0]);
    }
    assert!(!out.join("settings.json").exists(), "{args:?} wrote a run");
}

#[test]
fn bad_option_values_exit_2_with_one_line() {
    bad(&["--cpu-traversal", "simd"], &["--cpu-traversal", "'simd'"]);
    bad(&["--build", "lbvh"], &["--build", "'lbvh'"]);
    bad(
        &["--gpu-traversal", "stackful"],
        &["--gpu-traversal", "'stackful'"],
    );
    bad(&["--gpu-traversal", "ordered,"], &["--gpu-traversal"]);
}

/// Forget the cell `id` of the run in `dir`, as an interruption before it finished would.
fn unfinish(dir: &Path, id: &str) {
    std::fs::remove_file(dir.join("cells").join(format!("{id}.json"))).unwrap();
}

#[test]
fn resume_keeps_the_saved_options() {
    let t = tempfile::tempdir().unwrap();
    let out = t.path().join("run");
    tiny_bench(&out, "cpu-bvh,cpu-kd", &FAST);
    let before = rows(&out);
    assert_eq!(before.len(), 2);
    let gone = results::cell_id("triangle", "cpu-kd", 16, 16);
    unfinish(&out, &gone);

    // No option given: the saved ones, not bench's defaults, run the missing cell.
    let o = wattcast(&["bench", "--resume", out.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{:?}: {err}", o.status);
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(stdout.contains("1 run now"), "{stdout}");
    let s = settings(&out);
    assert_eq!((s.build.name(), s.skip), ("sah", true));
    assert_eq!(s.cpu_traversal, Traversal::Packet);
    let after = rows(&out);
    assert_eq!(after.len(), 2);
    let again = after.iter().find(|r| r.id() == gone).unwrap();
    assert_eq!(again.build, "sah");
    assert!(is_packet(&again.cpu_traversal), "{}", again.cpu_traversal);
    assert_eq!(again.skip, Some(true));
    assert_sensible_mrays(again);
    let kept = before.iter().find(|r| r.id() != gone).unwrap();
    let now = after.iter().find(|r| r.id() == kept.id()).unwrap();
    assert_eq!(
        now.started, kept.started,
        "the finished cell was not run again"
    );
}

#[test]
fn runs_from_before_the_options_resume_as_the_thesis() {
    let t = tempfile::tempdir().unwrap();
    let out = t.path().join("run");
    tiny_bench(&out, "cpu-bvh,cpu-kd", &[]);
    // settings.json and cells/*.json as an older wattcast wrote them: no option fields.
    let strip = |p: &Path| {
        let mut v: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap();
        let o = v.as_object_mut().unwrap();
        for k in ["build", "cpu_traversal", "gpu_traversal", "skip"] {
            assert!(o.remove(k).is_some(), "{}: no '{k}'", p.display());
        }
        std::fs::write(p, serde_json::to_string_pretty(&v).unwrap()).unwrap();
    };
    strip(&out.join("settings.json"));
    let kept = results::cell_id("triangle", "cpu-bvh", 16, 16);
    strip(&out.join("cells").join(format!("{kept}.json")));
    let gone = results::cell_id("triangle", "cpu-kd", 16, 16);
    unfinish(&out, &gone);
    let s = settings(&out);
    assert_eq!(
        (s.build.name(), s.cpu_traversal.name()),
        ("faithful", "scalar")
    );
    assert_eq!((s.gpu_traversal.as_str(), s.skip), ("thesis", false));

    let o = wattcast(&["bench", "--resume", out.to_str().unwrap()]);
    assert!(
        o.status.success(),
        "{:?}: {}",
        o.status,
        String::from_utf8_lossy(&o.stderr)
    );
    let after = rows(&out);
    assert_eq!(after.len(), 2);
    let old = after.iter().find(|r| r.id() == kept).unwrap();
    assert_eq!(
        (old.build.as_str(), old.skip),
        ("", None),
        "an old row reads empty"
    );
    let new = after.iter().find(|r| r.id() == gone).unwrap();
    assert_eq!(new.build, "faithful");
    assert_eq!(new.cpu_traversal, "scalar");
    assert_eq!(new.skip, Some(false));

    // A results.csv from before the columns existed reads too.
    let csv = "scene,triangles,config,unit,structure,width,height,pixels,status,reason,frames,warmup,meter,energy,renderer,started\n\
               triangle,1,cpu-bvh,cpu,bvh,8,8,64,ok,,1,0,none,unavailable: no meter,cpu,t\n";
    let rows: Vec<Row> = results::from_csv(csv.as_bytes(), Path::new("results.csv")).unwrap();
    assert_eq!(rows[0].build, "");
    assert_eq!(rows[0].skip, None);
}
