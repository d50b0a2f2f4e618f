//! The GPU pipeline and tile options through the binary (issue 24): `--gpu-pipeline` and
//! `--gpu-tiles` on every command that runs the GPU, their refusals (one line, exit 2,
//! naming the options), bench's side-by-side pipelines recorded in settings.json, in every
//! row of results.csv and in the cell ids, `frames.csv`'s pass-kind columns, `render
//! --json`'s `pass_times`, and the report's settings row.
//!
//! The GPU tests need an EGL device (Mesa's llvmpipe will do); without one they skip by the
//! rule of `common::skip` (they fail under CI or `WATTCAST_REQUIRE_GPU=1`). The tests whose
//! names end in `_compute_and_tiles` run the compute pipeline and the tiled quad: they fail
//! until those are built (the branches hw-compute and hw-split of issue 24), with the
//! placeholder's "not built yet".

mod common;

use common::{no_gpu, skip, wattcast, wattcast_json, Need, TINY_BENCH};
use std::path::Path;
use std::process::Output;
use wattcast::accel::Kind;
use wattcast::gpu::GpuPipeline;
use wattcast::study::bench;
use wattcast::study::config::Config;
use wattcast::study::results::{Row, RunDir, Status};

/// Exit status 2 and one stderr line containing every `needle`.
fn refused(args: &[&str], needles: &[&str]) {
    let o = wattcast(args);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{args:?}: {:?}, {err}", o.status);
    assert!(!err.contains("panicked"), "{args:?} panicked: {err}");
    let lines: Vec<&str> = err.lines().filter(|l| !l.trim().is_empty()).collect();
    assert_eq!(lines.len(), 1, "{args:?}: expected one line, got {err}");
    for n in needles {
        assert!(lines[0].contains(n), "{args:?}: '{}' lacks '{n}'", lines[0]);
    }
}

#[test]
fn contradicting_pipeline_options_are_one_line_errors_on_every_command() {
    let render = [
        "render", "--scene", "triangle", "--size", "8", "--unit", "gpu",
    ];
    fn with<'a>(base: &[&'a str], more: &[&'a str]) -> Vec<&'a str> {
        base.iter().chain(more).copied().collect()
    }
    refused(
        &with(&render, &["--faithful", "--gpu-pipeline", "compute"]),
        &["--faithful", "--gpu-pipeline compute"],
    );
    refused(
        &with(&render, &["--faithful", "--gpu-tiles", "2"]),
        &["--faithful", "--gpu-tiles 2"],
    );
    refused(
        &with(&render, &["--gpu-pipeline", "fragment,compute"]),
        &["--gpu-pipeline fragment,compute", "one pipeline"],
    );
    for tiles in ["0", "65"] {
        refused(
            &with(&render, &["--gpu-tiles", tiles]),
            &["--gpu-tiles", &format!("'{tiles}'")],
        );
    }
    refused(
        &with(&render, &["--gpu-pipeline", "vertex"]),
        &["--gpu-pipeline", "'vertex'"],
    );
    // The tiles split the fragment pipeline's quad: with compute alone, on every command.
    let tiled_compute = ["--gpu-pipeline", "compute", "--gpu-tiles", "3"];
    let commands: [&[&str]; 7] = [
        &render,
        &["bench", "--scenes", "triangle", "--meter", "none"],
        &["view", "--scene", "triangle", "--frames", "1"],
        &["tradeoff", "--quick", "--scene", "triangle"],
        &["accuracy", "--scene", "triangle", "--size", "8"],
        &["stress", "--unit", "gpu"],
        &["coverage", "--scenes", "triangle", "--units", "gpu"],
    ];
    let t = tempfile::tempdir().unwrap();
    for base in commands {
        let out = t.path().join(format!("out-{}", base[0]));
        let out = out.to_str().unwrap();
        let mut args = with(base, &tiled_compute);
        match base[0] {
            "bench" | "tradeoff" => args.extend(["--out", out]),
            "coverage" => args.extend(["--csv", out]),
            _ => {}
        }
        refused(&args, &["--gpu-tiles 3", "--gpu-pipeline compute"]);
        assert!(!Path::new(out).join("settings.json").exists(), "{args:?}");
        assert!(!Path::new(out).is_file(), "{args:?} wrote its CSV");
    }
}

/// A tiny bench of the Single Triangle (`common::TINY_BENCH`) into `out`, which must
/// succeed.
fn tiny_bench(out: &Path, configs: &str, extra: &[&str]) -> Output {
    let mut args = vec!["bench", "--scenes", "triangle", "--configs", configs];
    args.extend_from_slice(&TINY_BENCH);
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

fn rows(dir: &Path) -> Vec<Row> {
    RunDir::open(dir).unwrap().results().unwrap()
}

fn header(path: &Path) -> Vec<String> {
    let text = std::fs::read_to_string(path).unwrap();
    let first = text.lines().next().unwrap_or_default();
    first.split(',').map(str::to_string).collect()
}

#[test]
fn bench_saves_the_pipelines_and_a_resume_must_agree_with_them() {
    let t = tempfile::tempdir().unwrap();
    let out = t.path().join("run");
    tiny_bench(
        &out,
        "cpu-bvh",
        &["--gpu-pipeline", "fragment,compute", "--gpu-tiles", "2"],
    );
    let s = RunDir::open(&out).unwrap().settings().unwrap();
    assert_eq!(
        (s.gpu_pipeline.as_slice(), s.gpu_tiles),
        (&[GpuPipeline::Fragment, GpuPipeline::Compute][..], 2)
    );
    let json = std::fs::read_to_string(out.join("settings.json")).unwrap();
    let json: serde_json::Value = serde_json::from_str(&json).unwrap();
    assert_eq!(
        json["gpu_pipeline"],
        serde_json::json!(["fragment", "compute"])
    );
    assert_eq!(json["gpu_tiles"], 2);
    // A CPU cell has no pipeline and no tiles; the columns are there all the same.
    let rows = rows(&out);
    assert_eq!(rows.len(), 1);
    assert_eq!((rows[0].gpu_pipeline, rows[0].gpu_tiles), (None, None));
    let h = header(&out.join("results.csv"));
    for c in ["gpu_pipeline", "gpu_tiles", "pass_trace_ms"] {
        assert!(h.iter().any(|x| x == c), "results.csv lacks {c}: {h:?}");
    }
    let h = header(&out.join("frames").join(format!("{}.csv", rows[0].id())));
    for c in [
        "pass_raygen_ms",
        "pass_trace_ms",
        "pass_mark_ms",
        "pass_shade_ms",
    ] {
        assert!(h.iter().any(|x| x == c), "frames.csv lacks {c}: {h:?}");
    }
    // The planned GPU cells of such a run: one per pipeline, told apart by their ids.
    let gpu = wattcast::study::results::Settings {
        configs: vec![Config::Gpu(Kind::Bvh)],
        ..s.clone()
    };
    assert_eq!(
        bench::planned_ids(&gpu).unwrap(),
        ["triangle_gpu-bvh_16x16", "triangle_gpu-bvh-compute_16x16"]
    );
    // A resume that asks for other pipelines or tiles is refused, naming both.
    let dir = out.to_str().unwrap();
    refused(
        &["bench", "--resume", dir, "--gpu-pipeline", "compute"],
        &["--gpu-pipeline compute (saved: fragment,compute)"],
    );
    refused(
        &["bench", "--resume", dir, "--gpu-tiles", "4"],
        &["--gpu-tiles 4 (saved: 2)"],
    );
    // Asking for what was saved goes on.
    let o = wattcast(&[
        "bench",
        "--resume",
        dir,
        "--gpu-pipeline",
        "fragment,compute",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

#[test]
fn a_run_from_before_the_pipelines_resumes_as_the_thesis_fragment_pipeline() {
    let t = tempfile::tempdir().unwrap();
    let out = t.path().join("run");
    tiny_bench(&out, "cpu-bvh", &[]);
    let p = out.join("settings.json");
    let mut json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&p).unwrap()).unwrap();
    let o = json.as_object_mut().unwrap();
    assert!(o.remove("gpu_pipeline").is_some() && o.remove("gpu_tiles").is_some());
    std::fs::write(&p, json.to_string()).unwrap();
    let s = RunDir::open(&out).unwrap().settings().unwrap();
    assert_eq!(
        (s.gpu_pipeline, s.gpu_tiles),
        (vec![GpuPipeline::Fragment], 1)
    );
    let dir = out.to_str().unwrap();
    let o = wattcast(&["bench", "--resume", dir, "--gpu-pipeline", "fragment"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    refused(
        &["bench", "--resume", dir, "--gpu-pipeline", "compute"],
        &["--gpu-pipeline compute (saved: fragment)"],
    );
}

/// Whether this machine has a GL context (closed again before the binary opens its own);
/// `false` after the skip rule where it has none.
fn have_gpu(test: &str) -> bool {
    match wattcast::gpu::GpuSession::open() {
        Ok(g) => {
            eprintln!("GPU cells on {}", g.renderer());
            true
        }
        Err(e) => {
            skip(Need::Gpu, test, &no_gpu(&e));
            false
        }
    }
}

#[test]
fn fragment_gpu_cells_record_their_pipeline_and_the_report_names_it() {
    if !have_gpu("fragment_gpu_cells_record_their_pipeline_and_the_report_names_it") {
        return;
    }
    let t = tempfile::tempdir().unwrap();
    let out = t.path().join("run");
    tiny_bench(&out, "gpu-bvh,cpu-bvh", &[]);
    let rows = rows(&out);
    let gpu = rows
        .iter()
        .find(|r| r.config == Config::Gpu(Kind::Bvh))
        .unwrap();
    assert_eq!(gpu.status, Status::Ok, "{}", gpu.reason);
    assert_eq!(
        (gpu.gpu_pipeline, gpu.gpu_tiles),
        (Some(GpuPipeline::Fragment), Some(1))
    );
    assert_eq!(gpu.id(), "triangle_gpu-bvh_16x16", "the id it always had");
    // The column as written: `fragment` for the GPU row, empty for the CPU's.
    let mut csv = csv::Reader::from_path(out.join("results.csv")).unwrap();
    let col = csv
        .headers()
        .unwrap()
        .iter()
        .position(|c| c == "gpu_pipeline")
        .unwrap();
    let cells: Vec<String> = csv
        .records()
        .map(|r| r.unwrap().get(col).unwrap().to_string())
        .collect();
    assert!(cells.contains(&"fragment".to_string()), "{cells:?}");
    assert!(
        cells.contains(&String::new()),
        "the CPU row's is empty: {cells:?}"
    );
    // A frame's pass times: all four kinds or none.
    let frames = RunDir::open(&out).unwrap().frames(&gpu.id()).unwrap();
    for f in &frames {
        let kinds = [
            f.pass_raygen_ms,
            f.pass_trace_ms,
            f.pass_mark_ms,
            f.pass_shade_ms,
        ];
        assert!(
            kinds.iter().all(Option::is_some) || kinds.iter().all(Option::is_none),
            "{kinds:?}"
        );
    }
    let f = wattcast(&["figures", out.to_str().unwrap()]);
    assert!(f.status.success(), "{}", String::from_utf8_lossy(&f.stderr));
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(
        report.contains("| GPU pipeline | fragment (one quad per pass (the thesis')) |"),
        "{report}"
    );
    assert!(
        !report.contains("(fragment)"),
        "one pipeline: labels as before"
    );
    let passes = out.join("figures").join("triangle_passes.png");
    assert_eq!(passes.exists(), gpu.pass_times().is_some(), "{passes:?}");
}

#[test]
fn render_json_names_the_pipeline_and_the_pass_times() {
    if !have_gpu("render_json_names_the_pipeline_and_the_pass_times") {
        return;
    }
    let v = wattcast_json(&[
        "render", "--scene", "toys", "--size", "32", "--unit", "gpu", "--json",
    ]);
    assert_eq!(v["gpu_pipeline"], "fragment");
    assert_eq!(v["gpu_tiles"], 1);
    let p = v
        .as_object()
        .unwrap()
        .get("pass_times")
        .expect("render --json has pass_times (null without a GPU timer)");
    if let Some(o) = p.as_object() {
        let mut sum = 0.0;
        for k in ["raygen_ms", "trace_ms", "mark_ms", "shade_ms"] {
            let ms = o[k].as_f64().unwrap_or_else(|| panic!("{k}: {p}"));
            assert!(ms >= 0.0 && ms.is_finite(), "{k}: {ms}");
            sum += ms;
        }
        assert!(sum > 0.0, "{p}");
    } else {
        assert!(p.is_null(), "{p}");
    }
}

/// Fails until the compute pipeline and the tiles are built (hw-compute, hw-split).
#[test]
fn bench_runs_both_pipelines_side_by_side_compute_and_tiles() {
    if !have_gpu("bench_runs_both_pipelines_side_by_side_compute_and_tiles") {
        return;
    }
    let t = tempfile::tempdir().unwrap();
    let out = t.path().join("run");
    let o = tiny_bench(
        &out,
        "gpu-bvh,gpu-grid",
        &["--gpu-pipeline", "fragment,compute", "--gpu-tiles", "2"],
    );
    let rows = rows(&out);
    assert_eq!(rows.len(), 4, "{rows:?}");
    for r in &rows {
        assert_eq!(r.status, Status::Ok, "{}: {}", r.id(), r.reason);
        assert_eq!(r.unfinished, Some(0), "{}", r.id());
    }
    let of = |p| rows.iter().filter(move |r| r.gpu_pipeline == Some(p));
    assert_eq!(of(GpuPipeline::Fragment).count(), 2);
    assert_eq!(of(GpuPipeline::Compute).count(), 2);
    assert!(of(GpuPipeline::Fragment).all(|r| r.gpu_tiles == Some(2)));
    assert!(of(GpuPipeline::Compute).all(|r| r.gpu_tiles.is_none()));
    let ids: Vec<String> = rows.iter().map(Row::id).collect();
    for id in [
        "triangle_gpu-bvh_16x16",
        "triangle_gpu-bvh-compute_16x16",
        "triangle_gpu-grid_16x16",
        "triangle_gpu-grid-compute_16x16",
    ] {
        assert!(ids.contains(&id.to_string()), "{id}: {ids:?}");
    }
    // The same hits by either pipeline.
    let hits = |c, p| {
        rows.iter()
            .find(|r| r.config == c && r.gpu_pipeline == Some(p))
            .and_then(|r| r.hits_per_frame)
    };
    for k in [Kind::Bvh, Kind::Grid] {
        let c = Config::Gpu(k);
        assert_eq!(
            hits(c, GpuPipeline::Fragment),
            hits(c, GpuPipeline::Compute),
            "{c}"
        );
    }
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("GPU pipelines: fragment,compute"), "{err}");
    let f = wattcast(&["figures", out.to_str().unwrap()]);
    assert!(f.status.success(), "{}", String::from_utf8_lossy(&f.stderr));
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    for s in [
        "gpu-bvh (fragment)",
        "gpu-bvh (compute)",
        "fragment (the quad split into 2x2 tiles (--gpu-tiles)) and compute",
    ] {
        assert!(report.contains(s), "report.md lacks '{s}'");
    }
    if rows.iter().any(|r| r.pass_times().is_some()) {
        assert!(out.join("figures").join("triangle_passes.svg").is_file());
        assert!(report.contains("figures/triangle_passes.png"));
    }
}

/// Fails until the compute pipeline and the tiles are built (hw-compute, hw-split): `render
/// --json` names them, and each casts the frame one quad casts.
#[test]
fn render_names_the_pipeline_and_casts_the_same_frame_compute_and_tiles() {
    if !have_gpu("render_names_the_pipeline_and_casts_the_same_frame_compute_and_tiles") {
        return;
    }
    let t = tempfile::tempdir().unwrap();
    let frame = |extra: &[&str], name: &str| {
        let prim = t.path().join(format!("{name}.npy"));
        let mut args = vec![
            "render",
            "--scene",
            "toys",
            "--size",
            "48",
            "--unit",
            "gpu",
            "--json",
            "--prim-out",
        ];
        args.push(prim.to_str().unwrap());
        args.extend_from_slice(extra);
        let v = wattcast_json(&args);
        (v, std::fs::read(&prim).unwrap())
    };
    let (one, one_ids) = frame(&[], "one");
    let (compute, compute_ids) = frame(&["--gpu-pipeline", "compute"], "compute");
    let (tiled, tiled_ids) = frame(&["--gpu-tiles", "3"], "tiled");
    assert_eq!(
        (
            compute["gpu_pipeline"].as_str(),
            compute["gpu_tiles"].as_u64()
        ),
        (Some("compute"), Some(1))
    );
    assert_eq!(
        (tiled["gpu_pipeline"].as_str(), tiled["gpu_tiles"].as_u64()),
        (Some("fragment"), Some(3))
    );
    // Hits by the agreement rule: its 1-in-10,000 allowance, rounded up to a whole pixel.
    let hits = |v: &serde_json::Value| v["hits"].as_i64().unwrap();
    assert!((hits(&one) - hits(&compute)).abs() <= 1, "{one} {compute}");
    assert_eq!(one_ids, tiled_ids, "3x3 tiles: the ids of one quad");
    assert_eq!(one_ids.len(), compute_ids.len());
}
