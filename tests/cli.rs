//! The command line end to end: every bad input gives exit status 2 and one clear line on
//! stderr (never a panic), and `render` writes what it is asked for.

mod common;

use common::{wattcast, wattcast_json};
use std::path::Path;

/// Assert exit status 2 with a single stderr line containing every `needle`.
fn bad(args: &[&str], needles: &[&str]) {
    let out = wattcast(args);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(
        out.status.code(),
        Some(2),
        "{args:?}: status {:?}, stderr {err}",
        out.status
    );
    assert!(!err.contains("panicked"), "{args:?} panicked: {err}");
    let lines: Vec<&str> = err.lines().filter(|l| !l.trim().is_empty()).collect();
    assert_eq!(lines.len(), 1, "{args:?}: expected one line, got {err}");
    for n in needles {
        assert!(lines[0].contains(n), "{args:?}: '{}' lacks '{n}'", lines[0]);
    }
}

fn write(dir: &Path, name: &str, text: &str) -> String {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p.to_str().unwrap().to_string()
}

const TRI: &str = "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n";

#[test]
fn bad_files_exit_2_with_one_line() {
    let d = tempfile::tempdir().unwrap();
    fn r(scene: &str) -> Vec<&str> {
        vec!["render", "--scene", scene, "--size", "8x8"]
    }
    let missing = d.path().join("missing.obj");
    bad(&r(missing.to_str().unwrap()), &["missing.obj"]);
    bad(&r(d.path().to_str().unwrap()), &[]);
    // A bad OBJ names its file and the line at fault.
    for (name, text, line) in [
        (
            "garbage.obj",
            "v 0 0 0\nv 1 zero 0\nv 0 1 0\nf 1 2 3\n",
            "2",
        ),
        ("range.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n", "4"),
        ("nan.obj", "v 0 0 0\nv nan 0 0\nv 0 1 0\nf 1 2 3\n", "2"),
        ("inf.obj", "v 0 0 0\nv 1 0 0\nv 0 inf 0\nf 1 2 3\n", "3"),
    ] {
        bad(&r(&write(d.path(), name, text)), &[name, line]);
    }
    let f = write(d.path(), "empty.obj", "v 0 0 0\nv 1 0 0\n");
    bad(&r(&f), &["empty.obj"]);
    let f = write(d.path(), "flat.obj", "v 0 0 0\nv 1 0 0\nv 2 0 0\nf 1 2 3\n");
    bad(&r(&f), &["flat.obj", "zero area"]);
    let f = write(
        d.path(),
        "bad.ply",
        "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nend_header\n",
    );
    bad(&r(&f), &["bad.ply"]);
    let f = write(
        d.path(),
        "range.ply",
        "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 7\n",
    );
    bad(&r(&f), &["range.ply", "face 0"]);
    let f = write(d.path(), "mesh.stl", "solid\n");
    bad(&r(&f), &["mesh.stl"]);
}

#[test]
fn bad_options_exit_2_with_one_line() {
    let d = tempfile::tempdir().unwrap();
    let tri = write(d.path(), "tri.obj", TRI);
    let r = |extra: &[&str]| {
        let mut v = vec!["render", "--scene", tri.as_str(), "--size", "8x8"];
        v.extend_from_slice(extra);
        v.iter().map(|s| s.to_string()).collect::<Vec<_>>()
    };
    let run = |args: Vec<String>, needles: &[&str]| {
        let a: Vec<&str> = args.iter().map(String::as_str).collect();
        bad(&a, needles)
    };
    bad(&["render", "--scene", "teapot"], &["teapot", "triangle"]);
    run(r(&["--structure", "octree"]), &["octree"]);
    run(r(&["--unit", "tpu"]), &["tpu"]);
    run(r(&["--repeat", "0"]), &["--repeat", "at least 1"]);
    run(r(&["--intersect", "exact"]), &["--intersect", "exact"]);
    run(
        r(&["--cpu-traversal", "simd"]),
        &["--cpu-traversal", "simd"],
    );
    for (size, why) in [
        ("0x8", "zero"),
        ("100000x100000", "too large"),
        ("big", "WxH"),
        ("8x-1", "WxH"),
    ] {
        bad(
            &["render", "--scene", tri.as_str(), "--size", size],
            &["--size", size, why],
        );
    }
    run(r(&["--up", "0,0,1"]), &["parallel"]);
    run(
        r(&[
            "--eye",
            "0.333333333333,0.333333333333,0",
            "--target",
            "0.333333333333,0.333333333333,0",
        ]),
        &["eye"],
    );
    run(r(&["--eye", "1,2"]), &["--eye"]);
    run(r(&["--eye", "1,nan,2"]), &["--eye"]);
    run(r(&["--fov", "0"]), &["--fov"]);
    run(r(&["--fov", "200"]), &["--fov"]);
    run(r(&["--threads", "0"]), &["--threads"]);
    run(r(&["--kd-leaf-size", "0"]), &["--kd-leaf-size"]);
    run(r(&["--grid-density", "-1"]), &["--grid-density"]);
    run(r(&["--frobnicate"]), &["--frobnicate"]);
    bad(
        &["stress", "--case", "no-such-case"],
        &["--case", "no-such-case"],
    );
    bad(&["stress", "--budget-s", "0"], &["--budget-s"]);
    bad(&["accuracy", "--scene", "teapot"], &["teapot"]);
    bad(&["bench", "--sizes", "0"], &["--sizes"]);
    bad(&["bench", "--sizes", "128,0"], &["--sizes", "'0'"]);
    bad(&["bench", "--sizes", "12x"], &["--sizes"]);
    bad(&["bench", "--sizes", "99999"], &["--sizes", "too large"]);
    bad(
        &["bench", "--configs", "cpu-octree"],
        &["--configs", "cpu-octree"],
    );
    bad(&["bench", "--frames", "0"], &["--frames"]);
    bad(&["bench", "--threads", "0"], &["--threads"]);
    bad(&["bench", "--kd-leaf-size", "0"], &["--kd-leaf-size"]);
    bad(&["view", "--size", "0x0"], &["--size"]);
}

#[test]
fn render_writes_every_output() {
    let d = tempfile::tempdir().unwrap();
    let p = |n: &str| d.path().join(n).to_str().unwrap().to_string();
    let json = wattcast_json(&[
        "render",
        "--scene",
        "triangle",
        "--structure",
        "grid",
        "--size",
        "32x24",
        "-o",
        &p("a.png"),
        "--prim-out",
        &p("p.npy"),
        "--depth-out",
        &p("d.npy"),
        "--cost-out",
        &p("c.png"),
        "--json",
    ]);
    assert_eq!(json["width"], 32);
    assert_eq!(json["height"], 24);
    assert_eq!(json["structure"], "grid");
    assert!(json["hits"].as_u64().unwrap() > 32 * 24 / 8);
    let (prim, shape) = wattcast::base::output::read_npy::<u32>(Path::new(&p("p.npy"))).unwrap();
    assert_eq!(shape, vec![24, 32]);
    assert_eq!(
        prim.iter().filter(|&&x| x == 0).count() as u64,
        json["hits"].as_u64().unwrap()
    );
    let (depth, _) = wattcast::base::output::read_npy::<f32>(Path::new(&p("d.npy"))).unwrap();
    assert!(prim
        .iter()
        .zip(&depth)
        .all(|(&pr, &t)| (pr == u32::MAX) == t.is_infinite()));
    let img = image::open(p("a.png")).unwrap();
    assert_eq!((img.width(), img.height()), (32, 24));
    let cost = image::open(p("c.png")).unwrap();
    assert_eq!(
        (cost.width(), cost.height()),
        (32, 24 + wattcast::base::output::COST_BAR)
    );
}

#[test]
fn scenes_lists_every_builtin() {
    let out = wattcast(&["scenes"]);
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    for (name, n) in [
        ("triangle", "1"),
        ("toys", "11141"),
        ("dragon", "47794"),
        ("bunny", "69451"),
        ("complex", "98867"),
    ] {
        let line = text
            .lines()
            .find(|l| l.starts_with(name))
            .unwrap_or_else(|| panic!("{name} missing"));
        assert!(line.split_whitespace().nth(1) == Some(n), "{line}");
    }
}

#[test]
fn render_json_times_the_build_and_the_packet_layout_apart() {
    for (traversal, layout) in [("packet", true), ("scalar", false)] {
        let r = wattcast_json(&[
            "render",
            "--scene",
            "toys",
            "--size",
            "32x32",
            "--build",
            "sah",
            "--threads",
            "1",
            "--cpu-traversal",
            traversal,
            "--json",
        ]);
        assert!(r["build_ms"].as_f64().is_some_and(|b| b > 0.0), "{r}");
        assert!(r["layout_ms"].as_f64().is_some_and(|l| l >= 0.0), "{r}");
        assert_eq!(r["threads"], 1, "{r}");
        // "packet", or the packet path's own fallback ("scalar (packets need AVX2)").
        let used = r["cpu_traversal"].as_str().unwrap();
        assert_eq!(used != "scalar", layout, "{used}");
    }
}

/// `render --cpu-traversal wide` says what cast the frame and gives the scalar frame's hits.
#[test]
fn render_casts_through_the_wide_bvh_and_says_so() {
    let run = |structure: &str, traversal: &str| {
        let args = format!(
            "render --scene bunny --size 48x40 --frame 70 --structure {structure} --build sah \
             --threads 1 --cpu-traversal {traversal} --json"
        );
        wattcast_json(&args.split_whitespace().collect::<Vec<_>>())
    };
    let (wide, scalar) = (run("bvh", "wide"), run("bvh", "scalar"));
    let used = wide["cpu_traversal"].as_str().unwrap();
    assert!(used.starts_with("wide (8-wide BVH, "), "{used}");
    assert_eq!(wide["hits"], scalar["hits"]);
    assert!(wide["hits"].as_u64().unwrap() > 0);
    let kd = run("kd", "wide");
    assert_eq!(
        kd["cpu_traversal"],
        "scalar (the wide layout is for the BVH)"
    );
}

/// A reader that closes the pipe before `wattcast` writes (`wattcast scenes | head -0`)
/// ends it quietly, as any Unix filter ends, not with a panic on the write's EPIPE.
#[cfg(unix)]
#[test]
fn a_closed_pipe_ends_the_output_quietly() {
    use std::os::fd::{FromRawFd, OwnedFd};
    let mut fds = [0; 2];
    // SAFETY: `fds` has room for the two descriptors pipe(2) writes.
    assert_eq!(unsafe { libc::pipe(fds.as_mut_ptr()) }, 0);
    // SAFETY: pipe(2) just returned these descriptors, each owned once here.
    let (read, write) = unsafe { (OwnedFd::from_raw_fd(fds[0]), OwnedFd::from_raw_fd(fds[1])) };
    drop(read);
    let out = std::process::Command::new(common::bin())
        .arg("scenes")
        .stdout(std::process::Stdio::from(write))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !err.contains("panicked"),
        "scenes into a closed pipe: {err}"
    );
    assert!(
        err.trim().is_empty(),
        "scenes into a closed pipe wrote: {err}"
    );
}
