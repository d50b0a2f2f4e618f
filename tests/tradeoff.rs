//! `wattcast tradeoff` end to end: a tiny run writes a CSV with one sane row per
//! configuration (the float64 reference with zero error, every configuration present,
//! positive times) and a plot per scene and size; bad options are one-line input errors.

mod common;

use common::{skip, wattcast, Need};
use std::collections::BTreeSet;
use std::path::Path;

type Record = std::collections::HashMap<String, String>;

fn read_csv(path: &Path) -> Vec<Record> {
    let mut r = csv::Reader::from_path(path).unwrap();
    r.deserialize().map(|x| x.unwrap()).collect()
}

fn num(r: &Record, k: &str) -> f64 {
    r[k].parse()
        .unwrap_or_else(|_| panic!("column {k}: {:?} is not a number", r[k]))
}

/// (structure, build, intersect) of every float32 configuration, per unit.
fn expected_configs() -> BTreeSet<(String, String, String)> {
    let mut s = BTreeSet::new();
    for (st, b) in [
        ("naive", "faithful"),
        ("grid", "faithful"),
        ("kd", "faithful"),
        ("kd", "sah"),
        ("bvh", "faithful"),
        ("bvh", "sah"),
    ] {
        for t in ["mt", "watertight"] {
            s.insert((st.to_string(), b.to_string(), t.to_string()));
        }
    }
    s
}

#[test]
fn tiny_run_writes_a_sane_csv_and_the_plots() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("t");
    let out_s = out.to_str().unwrap();
    let run = wattcast(&[
        "tradeoff",
        "--scene",
        "triangle,toys",
        "--size",
        "24x16",
        "--quick",
        "--iters-per-pass",
        "64,2560",
        "--out",
        out_s,
    ]);
    let stdout = String::from_utf8_lossy(&run.stdout);
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(run.status.success(), "status {:?}: {stderr}", run.status);
    let gpu_skipped = stderr.contains("GPU ROWS SKIPPED");
    if gpu_skipped {
        skip(
            Need::Gpu,
            "tiny_run_writes_a_sane_csv_and_the_plots",
            &format!("GPU rows: {stderr}"),
        );
    }
    let rows = read_csv(&out.join("tradeoff.csv"));
    for scene in ["triangle", "toys"] {
        let mine: Vec<&Record> = rows.iter().filter(|r| r["scene"] == scene).collect();
        assert!(!mine.is_empty(), "no rows for {scene}");
        for r in &mine {
            assert_eq!(r["size"], "24x16");
            assert_eq!(num(r, "rays"), 24.0 * 16.0, "{r:?}");
            let s = num(r, "seconds_per_frame");
            assert!(s.is_finite() && s > 0.0, "time {s}: {r:?}");
            assert_eq!(num(r, "frames"), 1.0);
            for k in [
                "error_share",
                "wrong_hit_miss_share",
                "wrong_prim_share",
                "max_rel_dist_err",
                "mean_rel_dist_err",
            ] {
                let v = num(r, k);
                assert!((0.0..=1.0).contains(&v) || k.contains("rel"), "{k} {v}");
                assert!(v >= 0.0 && v.is_finite(), "{k} {v}: {r:?}");
            }
            let e = num(r, "error_share");
            let parts = num(r, "wrong_hit_miss_share")
                + num(r, "wrong_prim_share")
                + num(r, "wrong_unfinished_share");
            assert!((e - parts).abs() < 1e-12, "{r:?}");
        }
        // The float64 reference against itself: no error at all.
        let refs: Vec<&&Record> = mine.iter().filter(|r| r["precision"] == "f64").collect();
        assert_eq!(refs.len(), 1, "{scene}: one reference row");
        let r = refs[0];
        assert_eq!(
            (r["unit"].as_str(), r["structure"].as_str()),
            ("cpu", "reference")
        );
        for k in [
            "error_share",
            "max_rel_dist_err",
            "mean_rel_dist_err",
            "unfinished",
        ] {
            assert_eq!(num(r, k), 0.0, "{scene} reference {k}");
        }
        assert_eq!(num(r, "psnr_db"), f64::INFINITY, "{scene} reference");
        assert_eq!(num(r, "ssim"), 1.0, "{scene} reference");
        for r in &mine {
            let (db, ssim) = (num(r, "psnr_db"), num(r, "ssim"));
            assert!(db > 0.0 && (-1.0..=1.0).contains(&ssim), "{r:?}");
        }
        // Every configuration, once per unit (and per iterations-per-pass on the GPU).
        let cpu: Vec<(String, String, String)> = mine
            .iter()
            .filter(|r| {
                r["unit"] == "cpu"
                    && r["precision"] == "f32"
                    && r["upscale"] == "1"
                    && r["termination"] == "closest"
                    && r["adaptive"].is_empty()
                    && r["vertices"] == "f32"
            })
            .map(|r| {
                (
                    r["structure"].clone(),
                    r["build"].clone(),
                    r["intersect"].clone(),
                )
            })
            .collect();
        assert_eq!(cpu.len(), 12, "{scene}: {cpu:?}");
        assert_eq!(cpu.into_iter().collect::<BTreeSet<_>>(), expected_configs());
        for r in mine.iter().filter(|r| r["unit"] == "cpu") {
            assert!(num(r, "threads") >= 1.0);
            assert_eq!(num(r, "unfinished"), 0.0);
        }
        // One triangle facing the camera: every exact float32 CPU configuration finds it
        // (blocks of 8 whose corners all miss lose its tip at 24x16).
        if scene == "triangle" {
            for r in mine
                .iter()
                .filter(|r| r["unit"] == "cpu" && r["upscale"] == "1" && r["adaptive"].is_empty())
            {
                assert!(num(r, "error_share") < 0.05, "{r:?}");
            }
        }
        // The default --upscale 2,4: the CPU BVH (SAH, mt) cast at 1/2 and 1/4 per axis,
        // each with both filters.
        // `unit`'s rows that `pick` keeps, each as "structure build intersect" and `fields`.
        let described = |unit: &str, pick: &dyn Fn(&Record) -> bool, fields: &[&str]| {
            let mut v: Vec<String> = mine
                .iter()
                .filter(|r| r["unit"] == unit && pick(r))
                .map(|r| {
                    let keys = ["structure", "build", "intersect"].iter().chain(fields);
                    keys.map(|k| r[*k].as_str()).collect::<Vec<_>>().join(" ")
                })
                .collect();
            v.sort();
            v
        };
        let want = [
            "bvh sah mt 2 bilinear",
            "bvh sah mt 2 nearest",
            "bvh sah mt 4 bilinear",
            "bvh sah mt 4 nearest",
        ];
        let upscaled = |r: &Record| r["upscale"] != "1";
        let ups = described("cpu", &upscaled, &["upscale", "upscale_filter"]);
        assert_eq!(ups, want, "{scene}");
        // The default --vertices unorm16,f16: the BVH (SAH, mt) over each, on each unit.
        for unit in ["cpu", "gpu"] {
            let stored = |r: &Record| r["vertices"] != "f32";
            let want = match (unit, gpu_skipped) {
                ("gpu", true) => vec![],
                _ => vec!["bvh sah mt f16", "bvh sah mt unorm16"],
            };
            assert_eq!(
                described(unit, &stored, &["vertices"]),
                want,
                "{scene} {unit}"
            );
        }
        let gpu: Vec<&&Record> = mine
            .iter()
            .filter(|r| {
                r["unit"] == "gpu"
                    && r["upscale"] == "1"
                    && r["resume"] == "yes"
                    && r["vertices"] == "f32"
            })
            .collect();
        // One pass at the caps below the largest (64 of 64, 2560): six, with mt.
        let one_pass = mine.iter().filter(|r| r["resume"] == "no").count();
        assert_eq!(one_pass, if gpu_skipped { 0 } else { 6 }, "{scene}");
        if gpu_skipped {
            assert!(gpu.is_empty());
        } else {
            assert_eq!(
                gpu.len(),
                24,
                "{scene}: 12 configurations x 2 iteration counts"
            );
            for it in ["64", "2560"] {
                let set: BTreeSet<_> = gpu
                    .iter()
                    .filter(|r| r["iters"] == it)
                    .map(|r| {
                        (
                            r["structure"].clone(),
                            r["build"].clone(),
                            r["intersect"].clone(),
                        )
                    })
                    .collect();
                assert_eq!(set, expected_configs(), "iters {it}");
            }
            for r in &gpu {
                assert!(!r["renderer"].is_empty(), "{r:?}");
            }
            assert_eq!(
                described("gpu", &upscaled, &["upscale", "upscale_filter"]),
                want,
                "{scene}"
            );
        }
        // The plot: a PNG of the stated size.
        let png = out.join(format!("tradeoff-{scene}-24x16.png"));
        let img = image::open(&png).unwrap_or_else(|e| panic!("{}: {e}", png.display()));
        assert!(img.width() >= 800 && img.height() >= 500);
        // Something other than white was drawn.
        let rgb = img.to_rgb8();
        let ink = rgb.pixels().filter(|p| p.0 != [255, 255, 255]).count();
        assert!(
            ink > 10_000,
            "{}: only {ink} non-white pixels",
            png.display()
        );
        // The read-off lines.
        for e in [
            "error 0 (no wrong pixel)",
            "error 0.01%",
            "error 1%",
            "PSNR >= 40 dB",
            "PSNR >= 30 dB",
        ] {
            let line = format!("{scene} 24x16: fastest configuration within {e}: ");
            assert!(stdout.contains(&line), "missing {line:?} in\n{stdout}");
        }
    }
    assert!(stdout.contains("tradeoff.csv"));
}

/// Assert exit status 2 with a single stderr line containing `needle`.
fn bad(args: &[&str], needle: &str) {
    let out = wattcast(args);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
    let lines: Vec<&str> = err.lines().filter(|l| !l.trim().is_empty()).collect();
    assert_eq!(lines.len(), 1, "{args:?}: {err}");
    assert!(lines[0].contains(needle), "{args:?}: {err}");
}

#[test]
fn bad_options_are_one_line_errors() {
    let dir = tempfile::tempdir().unwrap();
    let o = dir.path().to_str().unwrap();
    bad(&["tradeoff", "--unit", "tpu", "--out", o], "--unit");
    bad(&["tradeoff", "--frames", "0", "--out", o], "--frames");
    bad(&["tradeoff", "--size", "0x5", "--out", o], "--size");
    bad(
        &["tradeoff", "--iters-per-pass", "0", "--out", o],
        "--iters-per-pass",
    );
    bad(&["tradeoff", "--upscale", "0", "--out", o], "--upscale");
    bad(&["tradeoff", "--error", "psnr", "--out", o], "--error");
    bad(&["render", "--upscale", "17"], "--upscale");
    bad(&["render", "--adaptive", "1"], "--adaptive");
    bad(
        &["render", "--adaptive", "4", "--unit", "gpu"],
        "--adaptive",
    );
    bad(
        &["render", "--adaptive", "4", "--upscale", "2"],
        "--adaptive",
    );
    bad(
        &["tradeoff", "--adaptive-agree", "edges", "--out", o],
        "--adaptive-agree",
    );
    bad(
        &["tradeoff", "--scene", "no-such-scene", "--out", o],
        "no-such-scene",
    );
}

/// A tessellated quad over [-1, 1]^2 in z = 0 (n x n cells, each cut along its diagonal
/// x = y), as OBJ. The default camera looks at its centre down -z, so at an odd image size
/// the middle column, the middle row and the anti-diagonal of pixels cast rays lying exactly
/// in the planes of shared edges (x = 0, y = 0, x = y) and through shared vertices.
fn quad_obj(n: usize) -> String {
    let mut s = String::new();
    for j in 0..=n {
        for i in 0..=n {
            let c = |k: usize| -1.0 + 2.0 * k as f64 / n as f64;
            s.push_str(&format!("v {} {} 0\n", c(i) as f32, c(j) as f32));
        }
    }
    let id = |i: usize, j: usize| j * (n + 1) + i + 1;
    for j in 0..n {
        for i in 0..n {
            let (a, b, c, d) = (id(i, j), id(i + 1, j), id(i + 1, j + 1), id(i, j + 1));
            s.push_str(&format!("f {a} {b} {c}\nf {a} {c} {d}\n"));
        }
    }
    s
}

/// The watertight knob is honoured by every structure on both units (the GPU where a GL
/// context opens): on the tessellated quad its rows
/// have no wrong hit/miss decision (the "must" for a shared-edge stress scene), and
/// they differ from the Möller–Trumbore rows (another `t` formula: other distance errors).
#[test]
fn watertight_rows_have_no_cracks_on_a_tessellated_quad() {
    let dir = tempfile::tempdir().unwrap();
    let obj = dir.path().join("quad64.obj");
    std::fs::write(&obj, quad_obj(64)).unwrap();
    let out = dir.path().join("t");
    let run = wattcast(&[
        "tradeoff",
        "--scene",
        obj.to_str().unwrap(),
        "--size",
        "65x65",
        "--iters-per-pass",
        "64",
        "--upscale",
        "1",
        "--no-first-hit",
        "--no-adaptive",
        "--no-vertices",
        "--frames",
        "1",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let stderr = String::from_utf8_lossy(&run.stderr);
    let gpu = !stderr.contains("GPU ROWS SKIPPED");
    if !gpu {
        let test = "watertight_rows_have_no_cracks_on_a_tessellated_quad";
        skip(Need::Gpu, test, &format!("GPU rows: {stderr}"));
    }
    let rows = read_csv(&out.join("tradeoff.csv"));
    assert_eq!(rows.len(), if gpu { 13 + 12 } else { 13 });
    let key = |r: &Record| {
        (
            r["unit"].clone(),
            r["structure"].clone(),
            r["build"].clone(),
        )
    };
    for wt in rows.iter().filter(|r| r["intersect"] == "watertight") {
        assert_eq!(num(wt, "wrong_hit_miss_share"), 0.0, "{wt:?}");
        let mt = rows
            .iter()
            .find(|r| r["intersect"] == "mt" && r["precision"] == "f32" && key(r) == key(wt))
            .expect("the mt row");
        let fields = ["max_rel_dist_err", "mean_rel_dist_err", "error_share"];
        assert!(
            fields.iter().any(|f| mt[*f] != wt[*f]),
            "{:?}: watertight and mt rows are identical: {wt:?}",
            key(wt)
        );
    }
}

/// Each approximate row's errors are what comparing `render`'s `--prim-out`,
/// `--depth-out` and PNG, with the same approximation, with the float64 reference gives
/// (wrong pixels, distance error, PSNR and SSIM): `--upscale N` on both units, and
/// `--cpu-traversal first-hit` on the BVH and the Kd-tree; the exact rows of the same run
/// still report no wrong pixel on a scene where none is wrong, and the exact CPU row the
/// reference's image.
#[test]
fn approximate_rows_equal_a_direct_comparison_of_render_outputs() {
    use wattcast::base::camera::Camera;
    let (scene, w, h) = ("toys", 48u32, 32u32);
    let (dir, rows, gpu) = toys_run(&[
        "--iters-per-pass",
        "2560",
        "--upscale",
        "2,3",
        "--error",
        "image",
    ]);
    let out = dir.path().join("t");
    let mut units = vec!["cpu"];
    if gpu {
        units.push("gpu");
    }
    // The plot of 1 - SSIM was drawn.
    let plot = image::open(out.join("tradeoff-toys-48x32.png"))
        .unwrap()
        .to_rgb8();
    assert!(plot.pixels().filter(|p| p.0 != [255, 255, 255]).count() > 10_000);
    let mesh = wattcast::scene::resolve(scene).unwrap();
    let cam = Camera::default_for(&mesh.bounds).raygen(w, h).unwrap();
    let direct = Direct {
        mesh: &mesh,
        cam,
        want: wattcast::base::reference::render(mesh.tris.clone(), &mesh.active, &cam),
        dir: dir.path(),
    };
    for unit in &units {
        for (f, filter) in [("2", "nearest"), ("3", "nearest"), ("2", "bilinear")] {
            let row = rows
                .iter()
                .find(|r| r["unit"] == *unit && r["upscale"] == f && r["upscale_filter"] == filter)
                .unwrap_or_else(|| panic!("no {unit} upscale {f} {filter} row"));
            let key = (row["structure"].as_str(), row["build"].as_str());
            assert_eq!(key, ("bvh", "sah"));
            let args = ["--unit", unit, "--structure", "bvh", "--build", "sah"];
            let up = ["--upscale", f, "--upscale-filter", filter];
            let m = direct.check(row, &[&args[..], &up].concat());
            // Half the pixels or fewer per axis is not exact on the toys' edges.
            assert!(m > 0, "{unit} upscale {f}: {row:?}");
        }
        // The filters differ in the image only.
        let pick = |filter: &str| {
            rows.iter()
                .find(|r| {
                    r["unit"] == *unit && r["upscale"] == "2" && r["upscale_filter"] == filter
                })
                .unwrap()
        };
        let (n, b) = (pick("nearest"), pick("bilinear"));
        assert_eq!(n["error_share"], b["error_share"]);
        assert_ne!(n["psnr_db"], b["psnr_db"]);
    }
    let mut early_wrong = 0;
    for (st, b) in [
        ("bvh", "sah"),
        ("bvh", "faithful"),
        ("kd", "sah"),
        ("kd", "faithful"),
    ] {
        let row = rows
            .iter()
            .find(|r| r["termination"] == "first-hit" && r["structure"] == st && r["build"] == b)
            .unwrap_or_else(|| panic!("no first-hit {st} {b} row"));
        assert_eq!(
            (row["unit"].as_str(), row["intersect"].as_str()),
            ("cpu", "mt")
        );
        let args = [
            "--structure",
            st,
            "--build",
            b,
            "--cpu-traversal",
            "first-hit",
        ];
        early_wrong += direct.check(row, &args);
    }
    // The floor slab's leaves are met first for rays that then hit a toy.
    assert!(early_wrong > 0);
    // Adaptive sampling, the default blocks of 4 and 8 under both rules, on the CPU BVH.
    let mut adaptive = 0;
    for block in ["4", "8"] {
        for agree in ["corners", "centre"] {
            let row = rows
                .iter()
                .find(|r| r["adaptive"] == format!("{block} {agree}"))
                .unwrap_or_else(|| panic!("no adaptive {block} {agree} row"));
            let key = (
                row["unit"].as_str(),
                row["structure"].as_str(),
                row["build"].as_str(),
            );
            assert_eq!(key, ("cpu", "bvh", "sah"));
            let args = ["--structure", "bvh", "--build", "sah", "--adaptive", block];
            adaptive += direct.check(row, &[&args[..], &["--adaptive-agree", agree]].concat());
        }
    }
    assert_eq!(rows.iter().filter(|r| !r["adaptive"].is_empty()).count(), 4);
    eprintln!("adaptive rows: {adaptive} wrong pixels in all");
    // Vertices stored in 16 bits, on each unit: the BVH (SAH, mt) built over them.
    for unit in &units {
        for format in ["unorm16", "f16"] {
            let row = rows
                .iter()
                .find(|r| r["unit"] == *unit && r["vertices"] == format)
                .unwrap_or_else(|| panic!("no {unit} {format} row"));
            let key = (row["structure"].as_str(), row["build"].as_str());
            assert_eq!(key, ("bvh", "sah"));
            let args = ["--unit", unit, "--structure", "bvh", "--build", "sah"];
            direct.check(row, &[&args[..], &["--vertices", format]].concat());
        }
    }
    assert_eq!(
        rows.iter()
            .filter(|r| r["termination"] == "first-hit")
            .count(),
        4,
        "first-hit rows: the CPU BVH and Kd-tree, each build, mt"
    );
    for unit in units {
        let exact = rows
            .iter()
            .find(|r| {
                r["unit"] == unit
                    && r["upscale"] == "1"
                    && r["termination"] == "closest"
                    && r["structure"] == "bvh"
                    && r["build"] == "sah"
                    && r["intersect"] == "mt"
            })
            .unwrap();
        assert_eq!(num(exact, "error_share"), 0.0, "{exact:?}");
        if unit == "cpu" {
            // The CPU shades as the reference is shaded: the same image.
            assert_eq!(num(exact, "psnr_db"), f64::INFINITY, "{exact:?}");
            assert_eq!(num(exact, "ssim"), 1.0, "{exact:?}");
        }
    }
}

/// The GPU's mediump rows (OpenGL ES): where the renderer's mediump keeps fewer bits than
/// float32 (a probe measures it), the row equals a direct comparison of `render --gl es
/// --gpu-precision mediump`'s outputs; where it does not, there is no row and the run says
/// why. Desktop GL never has one (precision qualifiers do nothing there).
#[test]
fn mediump_rows_equal_a_direct_comparison_or_say_why_there_are_none() {
    use wattcast::base::camera::Camera;
    let only = ["--unit", "gpu", "--iters-per-pass", "2560", "--no-capped"];
    let few = ["--upscale", "1", "--no-vertices"];
    let (dir, rows, _) = toys_run(&[&only[..], &few, &["--gl", "es"]].concat());
    let log = std::fs::read_to_string(dir.path().join("stderr.txt")).unwrap();
    let mediump: Vec<&Record> = rows
        .iter()
        .filter(|r| r["gpu_precision"] == "mediump")
        .collect();
    if log.contains("no mediump rows") {
        assert!(mediump.is_empty(), "{log}");
        assert!(
            log.contains("mantissa bits") || log.contains("probe"),
            "{log}"
        );
    } else {
        assert!(log.contains("tradeoff: mediump rows: "), "{log}");
        assert_eq!(mediump.len(), 1, "{mediump:?}");
        let row = mediump[0];
        assert!(row["renderer"].contains("OpenGL ES"), "{row:?}");
        let key = (
            row["structure"].as_str(),
            row["build"].as_str(),
            row["intersect"].as_str(),
        );
        assert_eq!(key, ("bvh", "sah", "mt"));
        let mesh = wattcast::scene::resolve("toys").unwrap();
        let cam = Camera::default_for(&mesh.bounds).raygen(48, 32).unwrap();
        let direct = Direct {
            mesh: &mesh,
            cam,
            want: wattcast::base::reference::render(mesh.tris.clone(), &mesh.active, &cam),
            dir: dir.path(),
        };
        let args = "--gl es --unit gpu --structure bvh --build sah --gpu-precision mediump";
        let wrong = direct.check(row, &args.split(' ').collect::<Vec<_>>());
        eprintln!("mediump row: {wrong} wrong pixels");
    }
    // In desktop GL the run says there are none, and why.
    let (dir, rows, _) = toys_run(&[&only[..], &few, &["--gl", "core"]].concat());
    let log = std::fs::read_to_string(dir.path().join("stderr.txt")).unwrap();
    assert!(
        log.contains("no mediump rows: desktop GLSL ignores precision qualifiers"),
        "{log}"
    );
    assert!(rows.iter().all(|r| r["gpu_precision"] != "mediump"));
}

/// `tradeoff --scene toys --size 48x32 --quick` with `extra` into a new directory: the
/// directory (the output in `t`), the CSV's rows, and whether GPU rows were measured (the
/// run skips them without a GL context: `skip`, which fails under CI).
fn toys_run(extra: &[&str]) -> (tempfile::TempDir, Vec<Record>, bool) {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("t");
    let head = ["tradeoff", "--scene", "toys", "--size", "48x32", "--quick"];
    let run = wattcast(&[&head[..], extra, &["--out", out.to_str().unwrap()]].concat());
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(run.status.success(), "status {:?}: {stderr}", run.status);
    std::fs::write(dir.path().join("stderr.txt"), stderr.as_bytes()).unwrap();
    let gpu = !stderr.contains("GPU ROWS SKIPPED");
    if !gpu {
        skip(Need::Gpu, &common::this_test(), &stderr);
    }
    (dir, read_csv(&out.join("tradeoff.csv")), gpu)
}

/// The float64 reference of one scene and camera, and where `render`'s outputs go.
struct Direct<'a> {
    mesh: &'a wattcast::scene::Mesh,
    cam: wattcast::base::camera::RayGen,
    want: wattcast::base::reference::Reference,
    dir: &'a Path,
}

impl Direct<'_> {
    /// `render` with `args` at the camera's size, its outputs compared with the reference
    /// as `tradeoff` compares; asserts that `row` says the same. Returns the wrong pixels.
    fn check(&self, row: &Record, args: &[&str]) -> usize {
        use wattcast::base::output::{read_npy, Frame};
        use wattcast::study::accuracy;
        let (w, h) = (self.cam.width, self.cam.height);
        let (prim, depth) = (self.dir.join("p.npy"), self.dir.join("d.npy"));
        let png = self.dir.join("i.png");
        let size = format!("{w}x{h}");
        let outs = [
            "--prim-out",
            prim.to_str().unwrap(),
            "--depth-out",
            depth.to_str().unwrap(),
            "-o",
            png.to_str().unwrap(),
            "--json",
        ];
        let head = ["render", "--scene", &self.mesh.name, "--size", &size];
        common::wattcast_json(&[&head[..], args, &outs].concat());
        let frame = Frame {
            width: w,
            height: h,
            prim: read_npy::<u32>(&prim).unwrap().0,
            depth: read_npy::<f32>(&depth).unwrap().0,
            cost: vec![0; (w * h) as usize],
            rgba: image::open(&png).unwrap().to_rgba8().into_raw(),
        };
        let m = accuracy::compare(self.mesh, &self.cam, &self.want, &frame).unwrap();
        let grey = accuracy::reference_grey(self.mesh, &self.cam, &self.want);
        let img = accuracy::image_error(&grey, &frame).unwrap();
        let share = |n: usize| n as f64 / m.rays as f64;
        let what = format!("{args:?}: {row:?} against {m:?}, {img:?}");
        assert_eq!(num(row, "rays"), m.rays as f64, "{what}");
        assert_eq!(
            num(row, "wrong_hit_miss_share"),
            share(m.wrong_hit_miss),
            "{what}"
        );
        assert_eq!(num(row, "wrong_prim_share"), share(m.wrong_prim), "{what}");
        assert_eq!(num(row, "ties"), m.ties as f64, "{what}");
        assert!(
            (num(row, "max_rel_dist_err") - m.max_rel).abs() <= 1e-12,
            "{what}"
        );
        assert_eq!(num(row, "psnr_db"), img.psnr_db, "{what}");
        assert!((num(row, "ssim") - img.ssim).abs() <= 1e-12, "{what}");
        m.wrong()
    }
}

/// The GPU's iteration-cap rows (one pass, `--no-resume`): every unfinished ray counts as
/// wrong, and the rest is judged as `render --no-resume`'s `--prim-out` of the same frame
/// is, against the float64 reference; a cap that every ray finishes under is exact.
#[test]
fn capped_rows_count_unfinished_rays_as_wrong() {
    use wattcast::accel::{BuildParams, Built, Kind, Method};
    use wattcast::base::camera::Camera;
    use wattcast::base::output::read_npy;
    use wattcast::gpu::{GpuOptions, GpuTarget};
    use wattcast::study::accuracy;
    let (scene, w, h) = ("toys", 48u32, 32u32);
    let args = [
        "--unit",
        "gpu",
        "--iters-per-pass",
        "64,2560",
        "--upscale",
        "1",
    ];
    let (dir, rows, gpu) = toys_run(&args);
    if !gpu {
        return;
    }
    let capped: Vec<&Record> = rows.iter().filter(|r| r["resume"] == "no").collect();
    // Every structure and build with Möller–Trumbore, below the largest cap only.
    assert_eq!(capped.len(), 6, "{capped:?}");
    assert!(capped
        .iter()
        .all(|r| r["iters"] == "64" && r["intersect"] == "mt"));
    let row = capped
        .iter()
        .find(|r| r["structure"] == "bvh" && r["build"] == "sah")
        .unwrap();
    let mesh = wattcast::scene::resolve(scene).unwrap();
    let cam = Camera::default_for(&mesh.bounds).raygen(w, h).unwrap();
    let want = wattcast::base::reference::render(mesh.tris.clone(), &mesh.active, &cam);
    let prim = dir.path().join("p.npy");
    common::wattcast_json(&[
        "render",
        "--scene",
        scene,
        "--size",
        "48x32",
        "--unit",
        "gpu",
        "--structure",
        "bvh",
        "--build",
        "sah",
        "--iters-per-pass",
        "64",
        "--no-resume",
        "--no-skip",
        "--prim-out",
        prim.to_str().unwrap(),
        "--json",
    ]);
    common::with_gpu(|sess| {
        let params = BuildParams {
            method: Method::Sah,
            ..Default::default()
        };
        let built = Built::new(Kind::Bvh, &mesh, &params);
        let opts = GpuOptions {
            iters_per_pass: 64,
            resume: false,
            ..Default::default()
        };
        let f = sess
            .render(&mesh, GpuTarget::from(&built), &cam, &opts)
            .unwrap();
        assert_eq!(f.unfinished_px.len() as u64, f.unfinished);
        assert!(
            f.unfinished > 0,
            "64 iterations finish every ray of the toys"
        );
        assert_eq!(
            f.frame.prim,
            read_npy::<u32>(&prim).unwrap().0,
            "render's frame"
        );
        let m = accuracy::compare_capped(&mesh, &cam, &want, &f.frame, &f.unfinished_px).unwrap();
        let share = |n: usize| n as f64 / m.rays as f64;
        let what = format!("{row:?} against {m:?}");
        assert_eq!(m.wrong_unfinished as u64, f.unfinished, "{what}");
        assert_eq!(num(row, "unfinished"), f.unfinished as f64, "{what}");
        assert_eq!(
            num(row, "wrong_unfinished_share"),
            share(m.wrong_unfinished),
            "{what}"
        );
        assert_eq!(num(row, "error_share"), share(m.wrong()), "{what}");
        assert_eq!(num(row, "wrong_prim_share"), share(m.wrong_prim), "{what}");
    });
    // With resume, the same cap finishes every ray: no wrong pixel.
    for r in rows.iter().filter(|r| r["resume"] == "yes") {
        assert_eq!(
            (num(r, "unfinished"), num(r, "wrong_unfinished_share")),
            (0.0, 0.0)
        );
    }
}
