//! The experiment: CSV round trip, Equation 6-1 and the structure choice on synthetic
//! results, the thesis' findings judged on synthetic results, bad input, a tiny end-to-end
//! bench (one scene, two sizes, two frames) that writes the figures and the report, and an
//! interrupted bench resumed to the same set of cells.

mod common;

use common::{no_gpu, skip, Need};
use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::Ordering;
use std::time::Duration;
use wattcast::accel::Kind;
use wattcast::energy::{Covers, Roots};
use wattcast::study::bench::{self, BenchArgs, ConfigPick, RunOptions};
use wattcast::study::report::{self, Verdict};
use wattcast::study::results::{self, Energy, Machine, Row, Run, RunDir, Settings, Status};
use wattcast::study::{table, Config, Size, Unit};

const BUNNY: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/scenes/bun_zipper_res4.ply");

fn row(scene: &str, tris: u64, config: &str, n: u32, jpf: Option<f64>, spf: f64) -> Row {
    let config: Config = config.parse().unwrap();
    Row {
        scene: scene.into(),
        triangles: tris,
        width: n,
        height: n,
        pixels: n as u64 * n as u64,
        status: Status::Ok,
        frames: 10,
        seconds: Some(spf * 10.0),
        s_per_frame: Some(spf),
        fps: Some(1.0 / spf),
        joules_per_frame: jpf,
        energy: if jpf.is_some() {
            Energy::Measured
        } else {
            Energy::Unavailable("no meter".into())
        },
        unfinished: Some(0),
        passes_max: Some(1),
        ..Row::new(config)
    }
}

fn settings() -> Settings {
    let a = BenchArgs {
        scenes: "triangle".into(),
        ..BenchArgs::default()
    };
    bench::settings_from(&a, "test").unwrap()
}

fn run_of(rows: Vec<Row>) -> Run {
    Run {
        dir: PathBuf::from("/nonexistent"),
        settings: settings(),
        machine: Machine::default(),
        idle: Vec::new(),
        rows,
    }
}

#[test]
fn csv_round_trip() {
    let mut a = row(
        "my, \"odd\" scene",
        948,
        "gpu-kd",
        16,
        Some(1.25e-3),
        0.0123456789012345,
    );
    a.reason = "line one, with a comma; and \"quotes\"".into();
    a.iterations_per_ray = Some(f64::MIN_POSITIVE);
    a.gpu_resume = Some(false);
    a.passes_mean = Some(1.0 / 3.0);
    a.renderer = "OpenGL 4.5 (Core Profile) Mesa 22.3.6, llvmpipe (LLVM 15.0.6, 256 bits)".into();
    let mut b = row("triangle", 1, "cpu-naive", 1024, None, 7.0);
    b.status = Status::Skipped;
    b.seconds = None;
    b.s_per_frame = None;
    b.fps = None;
    b.unfinished = None;
    let rows = vec![a, b];
    let bytes = results::to_csv(&rows).unwrap();
    let back: Vec<Row> = results::from_csv(&bytes, Path::new("results.csv")).unwrap();
    assert_eq!(back, rows, "every field, every float bit, every None");
    let text = String::from_utf8(bytes).unwrap();
    assert!(text.starts_with(
        "scene,triangles,config,unit,structure,width,height,pixels,status,reason,frames"
    ));

    // Through a run directory: cells written atomically, results.csv rebuilt from them.
    let t = tempfile::tempdir().unwrap();
    let d = RunDir::create(t.path()).unwrap();
    d.write_settings(&settings()).unwrap();
    for r in &rows {
        d.write_cell(r, &[], &[]).unwrap();
    }
    let order: Vec<String> = rows.iter().rev().map(|r| r.id()).collect();
    let written = d.write_results(&order).unwrap();
    assert_eq!(d.results().unwrap(), written);
    assert_eq!(written[0].scene, "triangle", "in the order asked for");
    let leftovers: Vec<_> = walk(t.path())
        .into_iter()
        .filter(|p| name(p).starts_with('.'))
        .collect();
    assert!(leftovers.is_empty(), "temporary files left: {leftovers:?}");

    // A damaged CSV is an input error naming the file and line.
    let e = results::from_csv::<Row>(b"scene,triangles\nx,notanumber\n", Path::new("r.csv"))
        .unwrap_err();
    assert_eq!(e.exit_code(), 2);
    assert!(e.to_string().contains("r.csv: line 2"), "{e}");
}

#[test]
fn equation_6_1_and_the_worst_case_choice() {
    // Section 6.2.1's numbers.
    assert!((table::equation_6_1(2.76, 16384, 20480) - 3.45).abs() < 0.005);
    assert!((table::equation_6_1_rate(15.56, 16384, 20480) - 12.45).abs() < 0.005);
    assert!((table::equation_6_1(8.09, 65536, 76800) - 9.48).abs() < 0.005);

    // Three scenes at 128x128. cpu-kd has the best mean but one bad scene; cpu-bvh's worst is
    // the best, so section 6.2 picks cpu-bvh. gpu-bvh is cheaper still on two scenes but
    // left rays unfinished on the third, and so is no candidate.
    let mut rows = Vec::new();
    for (scene, tris, kd, bvh, grid, gbvh) in [
        ("triangle", 1, 1.0, 1.2, 1.5, 0.5),
        ("toys", 11141, 2.0, 3.0, 4.0, 0.5),
        ("bunny", 69451, 5.0, 3.5, 6.0, 0.5),
    ] {
        rows.push(row(scene, tris, "cpu-kd", 128, Some(kd), kd / 10.0));
        rows.push(row(scene, tris, "cpu-bvh", 128, Some(bvh), bvh / 10.0));
        rows.push(row(scene, tris, "cpu-grid", 128, Some(grid), grid / 10.0));
        let mut g = row(scene, tris, "gpu-bvh", 128, Some(gbvh), gbvh / 10.0);
        if scene == "bunny" {
            g.unfinished = Some(42);
        }
        rows.push(g);
        rows.push(row(scene, tris, "opengl", 128, Some(0.01), 0.001));
    }
    let ch = table::choose(&rows, (128, 128), &|_| true, false);
    assert!(ch.energy);
    let order: Vec<String> = ch.ranking.iter().map(|r| r.config.name()).collect();
    assert_eq!(
        order,
        ["cpu-bvh", "cpu-kd", "cpu-grid"],
        "OpenGL is no candidate"
    );
    let best = ch.best().unwrap();
    assert_eq!((best.worst, best.worst_scene.as_str()), (3.5, "bunny"));
    assert!(
        (best.mean - 3.25).abs() < 1e-12,
        "the mean leaves the Single Triangle out"
    );
    assert!(ch
        .excluded
        .iter()
        .any(|(c, why)| *c == Config::Gpu(Kind::Bvh) && why.contains("unfinished")));

    // Table 7-1 from these rows: the 128x160 phone picks cpu-bvh and scales its mean.
    let run = run_of(rows.clone());
    let t = table::table_7_1(&run);
    assert_eq!(t.len(), 8);
    let phone = &t[0];
    assert_eq!(
        (phone.test_size.as_str(), phone.structure.as_str()),
        ("128x128", "CPU BVH")
    );
    assert!((phone.joules_per_frame.unwrap() - 3.25 * 20480.0 / 16384.0).abs() < 1e-9);
    assert!((phone.fps.unwrap() - (1.0 / 0.3 + 1.0 / 0.35) / 2.0 * 16384.0 / 20480.0).abs() < 1e-9);
    assert_eq!(phone.thesis_joules_per_frame, Some(3.45));
    assert!(phone.note.contains("CPU configurations only"));

    // Without energy, the same choice on time, and said so.
    let timed: Vec<Row> = rows
        .into_iter()
        .map(|mut r| {
            r.joules_per_frame = None;
            r
        })
        .collect();
    let ch = table::choose(&timed, (128, 128), &|_| true, false);
    assert!(!ch.energy);
    assert_eq!(ch.measure, "s/frame");
    assert_eq!(ch.best().unwrap().config, Config::Cpu(Kind::Bvh));
    let t = table::table_7_1(&run_of(timed));
    assert!(t[0].joules_per_frame.is_none() && t[0].note.contains("on time"));
}

/// A synthetic run shaped like the thesis' own results for the Complex Scene.
fn thesis_like() -> Vec<Row> {
    let mut rows = Vec::new();
    let sizes = [128u32, 256, 512, 768, 1024];
    for (k, &n) in sizes.iter().enumerate() {
        let px = (n as f64 / 128.0).powi(2);
        let grid = 7.6 * px;
        let rel = |c: &str| match c {
            "cpu-grid" => 1.0,
            "cpu-kd" => {
                if k == 0 {
                    0.42
                } else {
                    0.45
                }
            }
            "cpu-bvh" => {
                if k == 0 {
                    0.5
                } else {
                    0.48
                }
            }
            "gpu-grid" => {
                if k == 0 {
                    1.6
                } else {
                    0.4
                }
            }
            "gpu-bvh" => {
                if k == 0 {
                    1.5
                } else {
                    [0.2, 0.12, 0.09, 0.06][k - 1]
                }
            }
            _ => 1.0,
        };
        for c in [
            "cpu-grid", "cpu-kd", "cpu-bvh", "gpu-grid", "gpu-kd", "gpu-bvh",
        ] {
            let j = grid * rel(c);
            let mut r = row("complex", 98867, c, n, Some(j), j / 40.0);
            if c == "gpu-kd" {
                r.passes_max = Some(3);
            }
            rows.push(r);
        }
    }
    rows
}

#[test]
fn findings_are_judged_from_the_numbers() {
    let get = |f: &[report::Finding], needle: &str| {
        f.iter()
            .find(|x| x.thesis.contains(needle))
            .unwrap_or_else(|| panic!("no finding '{needle}'"))
            .clone()
    };
    let verdicts = |f: &[report::Finding], needles: &[&str], want: Verdict| {
        for needle in needles {
            assert_eq!(get(f, needle).verdict, want, "{needle}");
        }
    };
    let f = report::findings(&run_of(thesis_like()));
    verdicts(
        &f,
        &[
            "CPU Kd-tree is the most efficient at 128x128",
            "could not fully traverse",
            "20% of the CPU grid's energy at 256x256",
            "GPU BVH is the most efficient at 256x256",
        ],
        Verdict::Agrees,
    );
    // No Single Triangle in this run: those findings are not measured, never guessed.
    assert!(matches!(
        get(&f, "Single Triangle: at 128x128").verdict,
        Verdict::NotMeasured(_)
    ));

    // The opposite numbers: the CPU grid wins everywhere and the GPU Kd-tree needs one pass.
    let flipped: Vec<Row> = thesis_like()
        .into_iter()
        .map(|mut r| {
            if r.config == Config::Cpu(Kind::Grid) {
                r.joules_per_frame = Some(1e-3);
            }
            r.passes_max = Some(1);
            r
        })
        .collect();
    let f = report::findings(&run_of(flipped));
    verdicts(
        &f,
        &[
            "CPU Kd-tree is the most efficient at 128x128",
            "could not fully traverse",
            "GPU BVH is the most efficient at 256x256",
        ],
        Verdict::Differs,
    );

    // Without energy the same findings are judged on time, and say so.
    let timed: Vec<Row> = thesis_like()
        .into_iter()
        .map(|mut r| {
            r.joules_per_frame = None;
            r
        })
        .collect();
    let f = report::findings(&run_of(timed));
    let x = get(&f, "CPU Kd-tree is the most efficient at 128x128");
    assert_eq!(x.verdict, Verdict::Agrees);
    assert!(x.measured.ends_with("(time)"), "{}", x.measured);
}

/// Every finding that differs gives the reasons this run departs from the thesis' set-up,
/// from the run's own record: a software GPU (named, with the CPU's threads) for the
/// findings about the GPU, no meter where time stood in for energy, the CPU's threads, and
/// for the GPU Kd-tree's failures the loop iterations its rays needed; none that does not
/// apply.
#[test]
fn differing_findings_say_why_from_the_run() {
    let flip = |mut r: Row, energy: bool| {
        if r.config == Config::Cpu(Kind::Grid) {
            r.joules_per_frame = Some(1e-3);
            r.s_per_frame = Some(1e-5);
        }
        if !energy {
            r.joules_per_frame = None;
            r.energy = Energy::Unavailable("no meter".into());
        }
        r.passes_max = Some(1);
        r.iterations_per_ray = (r.config == Config::Gpu(Kind::Kd)).then_some(912.0);
        r
    };
    let on_llvmpipe = |rows: Vec<Row>| {
        let mut run = run_of(rows);
        run.machine.logical_cpus = 2;
        run.machine.gl = Some(results::GlSummary {
            vendor: "Mesa".into(),
            renderer: "llvmpipe (LLVM 15.0.6, 256 bits)".into(),
            version: "4.5 (Core Profile) Mesa 22.3.6".into(),
            glsl: "4.50".into(),
            egl_device: "#0".into(),
        });
        run
    };
    let get = |f: &[report::Finding], needle: &str| {
        let x = f
            .iter()
            .find(|x| x.thesis.contains(needle))
            .unwrap()
            .clone();
        assert_eq!(x.verdict, Verdict::Differs, "{needle}: {x:?}");
        x.why.join("; ")
    };
    let rows = |energy: bool| thesis_like().into_iter().map(|r| flip(r, energy)).collect();
    let f = report::findings(&on_llvmpipe(rows(true)));
    for x in &f {
        assert!(x.verdict == Verdict::Differs || x.why.is_empty(), "{x:?}");
    }
    let gpu = get(&f, "GPU BVH is the most efficient at 256x256");
    assert!(
        gpu.contains(
            "llvmpipe (LLVM 15.0.6, 256 bits), a software renderer on the CPU's own 2 threads"
        ),
        "{gpu}"
    );
    assert!(gpu.contains("the CPU cells used 2 threads"), "{gpu}");
    assert!(!gpu.contains("meter"), "energy was measured: {gpu}");
    let kd = get(&f, "could not fully traverse");
    assert!(kd.contains("912 per ray on average, 1 pass(es)"), "{kd}");
    let cpu = get(
        &f,
        "the Kd-tree and BVH are both more efficient than the uniform grid",
    );
    assert!(cpu.is_empty(), "a CPU finding, energy measured: {cpu}");
    // Without a meter every finding judged on time says so.
    let f = report::findings(&on_llvmpipe(rows(false)));
    let cpu = get(
        &f,
        "the Kd-tree and BVH are both more efficient than the uniform grid",
    );
    assert!(cpu.starts_with("no energy meter could be read"), "{cpu}");
    let kd = get(&f, "could not fully traverse");
    assert!(!kd.contains("meter"), "judged on passes: {kd}");
}

#[test]
fn bad_input_is_one_line_and_exit_status_2() {
    let bad = |f: &dyn Fn(&mut BenchArgs), needle: &str| {
        let mut a = BenchArgs::default();
        f(&mut a);
        let e = bench::settings_from(&a, "test").unwrap_err();
        assert_eq!(e.exit_code(), 2, "{e}");
        let s = e.to_string();
        assert!(s.contains(needle) && !s.contains('\n'), "{s}");
    };
    // Sizes, configurations, --frames and --threads are parsed by clap: tests/cli.rs runs
    // those through the binary.
    bad(&|a| a.scenes = "teapot".into(), "'teapot' is neither");
    bad(&|a| a.duration = Some(-1.0), "--duration");
    bad(&|a| a.meter = "wattmeter".into(), "--meter");
    bad(&|a| a.sample_hz = 0.0, "--sample-hz");

    let t = tempfile::tempdir().unwrap();
    let a = BenchArgs {
        resume: Some(t.path().to_path_buf()),
        ..BenchArgs::default()
    };
    let e = bench::run(&a, &quiet("test")).unwrap_err();
    assert_eq!(e.exit_code(), 2);
    assert!(
        e.to_string().contains("not a wattcast run directory"),
        "{e}"
    );
}

fn quiet(label: &str) -> RunOptions {
    let mut o = RunOptions::new(label);
    o.progress = false;
    o.probe = Duration::from_millis(20);
    o
}

fn walk(dir: &Path) -> Vec<PathBuf> {
    let mut v = Vec::new();
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            v.extend(walk(&p));
        } else {
            v.push(p);
        }
    }
    v
}

fn name(p: &Path) -> String {
    p.file_name().unwrap().to_string_lossy().into_owned()
}

/// The configurations this machine can run: the GPU ones only where a GL context opens;
/// without one the GPU half of `test` is skipped by the rule of `common::skip` (a failure
/// under CI or `WATTCAST_REQUIRE_GPU=1`).
fn configs_here(test: &str) -> String {
    match wattcast::gpu::GpuSession::open() {
        Ok(g) => {
            let _ = writeln!(std::io::stderr(), "GPU cells on {}", g.renderer());
            "all".into()
        }
        Err(e) => {
            let why = format!("the GPU half of the bench: {}", no_gpu(&e));
            skip(Need::Gpu, test, &why);
            "cpu-grid,cpu-kd,cpu-bvh,cpu-naive".into()
        }
    }
}

/// `--configs` as clap parses it.
fn picks(s: &str) -> Vec<ConfigPick> {
    s.split(',').map(|c| c.parse().unwrap()).collect()
}

/// `--sizes` as clap parses it.
fn sizes(s: &str) -> Vec<Size> {
    s.split(',').map(|c| c.parse().unwrap()).collect()
}

fn tiny(out: &Path, configs: &str) -> BenchArgs {
    BenchArgs {
        scenes: BUNNY.into(),
        configs: picks(configs),
        sizes: sizes("16,32"),
        frames: Some(2),
        warmup: 1,
        idle: 0.0,
        out: Some(out.to_path_buf()),
        ..BenchArgs::default()
    }
}

#[test]
fn tiny_bench_end_to_end_writes_figures_table_and_report() {
    let t = tempfile::tempdir().unwrap();
    let out = t.path().join("run");
    let configs = configs_here("tiny_bench_end_to_end_writes_figures_table_and_report");
    // The meters of a fake machine on battery at a steady 20 W: the energy path end to end.
    let ps = t.path().join("power_supply");
    std::fs::create_dir_all(ps.join("BAT0")).unwrap();
    for (f, v) in [
        ("type", "Battery"),
        ("status", "Discharging"),
        ("power_now", "20000000"),
    ] {
        std::fs::write(ps.join("BAT0").join(f), v).unwrap();
    }
    let mut opts = quiet("test");
    opts.roots = Roots {
        powercap: t.path().join("none"),
        perf_pmu: t.path().join("none"),
        power_supply: ps,
        nvml_lib: "libnvidia-ml-absent.so.1".into(),
        nvml_gpu: None,
    };
    let mut a = tiny(&out, &configs);
    a.idle = 0.2;
    let o = bench::run(&a, &opts).unwrap();
    assert!(!o.interrupted);
    let planned = if configs == "all" { 9 * 2 } else { 4 * 2 };
    assert_eq!((o.planned, o.written), (planned, planned));

    let run = Run::load(&out).unwrap();
    assert_eq!(run.rows.len(), planned);
    for r in &run.rows {
        assert_eq!(r.status, Status::Ok, "{}: {}", r.id(), r.reason);
        assert_eq!(r.frames, 2);
        assert_eq!(r.meter, "battery");
        let w = r
            .watts
            .unwrap_or_else(|| panic!("{}: {}", r.id(), r.energy));
        assert!((w - 20.0).abs() < 1e-6, "{w} W");
        let (j, s) = (r.joules.unwrap(), r.seconds.unwrap());
        // The sampled interval holds the cell's frames, plus the sampler's start and stop.
        assert!(
            j >= 20.0 * s * 0.999 && j <= 20.0 * (s + 0.05),
            "energy spans the cell: {j} J over {s} s"
        );
        // The battery covers the whole machine; joules per frame are its mean power over
        // each frame's time.
        assert_eq!(r.energy_domain, Some(Covers::Machine));
        assert_eq!(r.joules_machine, Some(j));
        let jpf = r.joules_per_frame.unwrap();
        assert!((jpf - w * r.s_per_frame.unwrap()).abs() <= 1e-12 * jpf);
        assert!(
            r.net_joules_per_frame.is_some(),
            "idle baseline subtracted beside"
        );
        if r.unit == Unit::Cpu {
            assert!(r.tri_tests_per_ray.unwrap() > 0.0);
            assert!(r.model_joules_per_frame.unwrap() > 0.0);
            assert!(r.renderer.starts_with("CPU: "));
        } else {
            assert!(r.passes_max.unwrap() >= 1);
            assert_eq!(r.unfinished, Some(0), "resume finishes every ray");
            if r.unit == Unit::Gpu {
                // The distribution of loop iterations per ray: ordered, and around the mean.
                let q = [r.iterations_p50, r.iterations_p99, r.iterations_max].map(Option::unwrap);
                assert!(q[0] <= q[1] && q[1] <= q[2] && q[2] > 0, "{q:?}");
                assert!(r.iterations_per_ray.unwrap() <= q[2] as f64, "{}", r.id());
            }
            assert!(r.renderer.starts_with("OpenGL "), "{}", r.renderer);
            assert!(
                r.model_joules_per_frame.is_none(),
                "the model is for CPU counters only"
            );
        }
        let frames = RunDir::open(&out).unwrap().frames(&r.id()).unwrap();
        assert_eq!(frames.len(), 2);
        assert_eq!(
            (frames[0].degrees, frames[1].degrees),
            (0.0, 1.0),
            "1 degree per frame"
        );
    }
    assert_eq!(run.idle.len(), 2, "idle before and after");
    assert!(run
        .idle
        .iter()
        .all(|i| (i.watts.unwrap() - 20.0).abs() < 1e-6));
    let m = &run.machine;
    assert!(!m.cpu_model.is_empty() && m.logical_cpus >= 1 && m.kernel.starts_with("Linux"));
    if configs == "all" {
        assert!(!m.gl.as_ref().unwrap().renderer.is_empty());
    }

    let figs = out.join("figures");
    for stem in [
        "fig5-7_total",
        "fig5-8_frames",
        "bun_zipper_res4_watts",
        "bun_zipper_res4_energy",
        "bun_zipper_res4_time",
        "bun_zipper_res4_relative",
        "size_16x16",
        "size_32x32",
    ] {
        for ext in ["png", "svg"] {
            let p = figs.join(format!("{stem}.{ext}"));
            let n = std::fs::metadata(&p).map(|m| m.len()).unwrap_or(0);
            assert!(n > 2000, "{} is missing or empty", p.display());
        }
    }
    let png = image::open(figs.join("fig5-7_total.png")).unwrap();
    assert_eq!((png.width(), png.height()), (1100, 680));
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    if configs == "all" {
        let fig = figs.join("bun_zipper_res4_iterations.png");
        assert!(fig.exists(), "{}", fig.display());
        assert!(report.contains("## Loop iterations per ray against the thesis' limit"));
    }
    for needle in [
        "## Machine",
        "## Energy meters",
        "Table 7-1",
        "side by side",
        "figures/fig5-7_total.png",
        "battery",
    ] {
        assert!(report.contains(needle), "report.md lacks '{needle}'");
    }
    assert!(
        !report.contains("Energy was not measured"),
        "energy was measured here"
    );
    let table = std::fs::read_to_string(out.join("table7-1.csv")).unwrap();
    assert_eq!(table.lines().count(), 9, "a header and eight devices");

    // `wattcast figures DIR` again: the same files, from the run directory alone.
    let w = wattcast::study::figures::write_all(&out).unwrap();
    // The study's eight, plus the GPU's loop iterations where it ran, plus one figure of a
    // GPU frame's time by pass kind per scene where the context timed its passes.
    let bytes = std::fs::read(out.join("results.csv")).unwrap();
    let rows: Vec<Row> = results::from_csv(&bytes, Path::new("results.csv")).unwrap();
    let timed: std::collections::BTreeSet<&str> = rows
        .iter()
        .filter(|r| r.pass_times().is_some())
        .map(|r| r.scene.as_str())
        .collect();
    let gpu_figures = if configs == "all" { 1 } else { 0 };
    assert_eq!(w.figures.len(), 8 + gpu_figures + timed.len());
    for scene in &timed {
        let f = format!("figures/{scene}_passes");
        assert!(w.figures.iter().any(|x| x.file == f), "no {f}");
    }
}

#[test]
fn without_a_meter_the_figures_come_from_time_and_say_so() {
    let t = tempfile::tempdir().unwrap();
    let out = t.path().join("run");
    let mut opts = quiet("test");
    opts.roots = Roots {
        powercap: t.path().join("none"),
        perf_pmu: t.path().join("none"),
        power_supply: t.path().join("none"),
        nvml_lib: "libnvidia-ml-absent.so.1".into(),
        nvml_gpu: None,
    };
    let mut a = tiny(&out, "cpu-grid,cpu-bvh,cpu-naive");
    a.naive_budget = 1000;
    a.sizes = sizes("16");
    bench::run(&a, &opts).unwrap();
    let run = Run::load(&out).unwrap();
    for r in &run.rows {
        assert!(
            r.joules.is_none() && r.joules_per_frame.is_none(),
            "never zero joules"
        );
        if r.config == Config::Cpu(Kind::Naive) {
            assert_eq!(r.status, Status::Skipped);
            assert!(r.reason.contains("--naive-budget"), "{}", r.reason);
        } else {
            assert!(
                matches!(&r.energy, Energy::Unavailable(why) if why.contains("rapl")),
                "{}",
                r.energy
            );
        }
    }
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(report.contains("Energy was not measured on this run"));
    assert!(
        report.contains("naive: 948 triangles"),
        "skipped cells listed with the reason"
    );
    let w = wattcast::study::figures::write_all(&out).unwrap();
    let total = w
        .figures
        .iter()
        .find(|f| f.png().ends_with("fig5-7_total.png"))
        .unwrap();
    assert!(
        total.from_time && total.title.contains("energy unavailable"),
        "{}",
        total.title
    );
    assert!(
        !w.figures.iter().any(|f| f.png().ends_with("_energy.png")),
        "no energy figure without energy"
    );
}

#[test]
fn interrupted_bench_resumes_to_the_same_cells() {
    let t = tempfile::tempdir().unwrap();
    let mut a = BenchArgs {
        scenes: BUNNY.into(),
        configs: picks("cpu-grid,cpu-kd,cpu-bvh"),
        sizes: sizes("8,12"),
        duration: Some(0.15),
        warmup: 0,
        idle: 0.0,
        meter: "none".into(),
        no_figures: true,
        ..BenchArgs::default()
    };

    // The uninterrupted run: which cells a run has.
    let full = t.path().join("full");
    a.out = Some(full.clone());
    bench::run(&a, &quiet("test")).unwrap();
    let want = RunDir::open(&full).unwrap().done().unwrap();
    assert_eq!(want.len(), 6);

    // Interrupted once two cells are written (as Ctrl-C does: the flag it sets).
    let part = t.path().join("part");
    a.out = Some(part.clone());
    let opts = quiet("test");
    let stop = opts.stop.clone();
    let cells = part.join("cells");
    let watcher = std::thread::spawn(move || {
        for _ in 0..2000 {
            let n = std::fs::read_dir(&cells).map(|d| d.count()).unwrap_or(0);
            if n >= 2 {
                stop.store(true, Ordering::SeqCst);
                return;
            }
            std::thread::sleep(Duration::from_millis(2));
        }
    });
    let o = bench::run(&a, &opts).unwrap();
    watcher.join().unwrap();
    assert!(o.interrupted, "stopped before the end");
    let e = bench::finish_message(&o).unwrap_err();
    assert!(e.to_string().contains("--resume"), "{e}");
    let d = RunDir::open(&part).unwrap();
    let before: BTreeMap<String, String> = d
        .done()
        .unwrap()
        .into_iter()
        .map(|id| {
            let s = std::fs::read_to_string(part.join("cells").join(format!("{id}.json"))).unwrap();
            (id, s)
        })
        .collect();
    assert!(
        before.len() >= 2 && before.len() < 6,
        "{} cells",
        before.len()
    );
    // The cell being rendered at the stop was not written: no half cell, no temp file.
    assert!(walk(&part).iter().all(|p| !name(p).starts_with('.')));

    // Resume: the remaining cells run, the finished ones are neither lost nor run again.
    let r = BenchArgs {
        resume: Some(part.clone()),
        ..BenchArgs::default()
    };
    let o = bench::run(&r, &quiet("test")).unwrap();
    assert!(!o.interrupted);
    assert_eq!(o.already_done, before.len());
    assert_eq!(o.written, 6 - before.len());
    let got = d.done().unwrap();
    assert_eq!(got, want, "the same set of cells as the uninterrupted run");
    for (id, text) in &before {
        let now = std::fs::read_to_string(part.join("cells").join(format!("{id}.json"))).unwrap();
        assert_eq!(&now, text, "{id} was run again");
    }
    let rows = d.results().unwrap();
    assert_eq!(rows.len(), 6);
    let mut ids: Vec<String> = rows.iter().map(|r| r.id()).collect();
    ids.dedup();
    assert_eq!(ids.len(), 6, "each cell once in results.csv");

    // A run directory is not overwritten.
    a.out = Some(part.clone());
    let e = bench::run(&a, &quiet("test")).unwrap_err();
    assert_eq!(e.exit_code(), 2);
    assert!(e.to_string().contains("--resume"), "{e}");
}
