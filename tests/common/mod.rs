//! What the integration tests share: running the binary, and the one rule for tests that
//! cannot run here ([`skip`]). Each test file that uses it says `mod common;`; not every file
//! uses every helper.
#![allow(dead_code)]

use std::io::Write;
use std::path::PathBuf;
use std::process::{Command, Output};
use std::sync::Mutex;
use wattcast::gpu::context::{GlApi, Selection};
use wattcast::gpu::GpuSession;

/// The `wattcast` binary the tests run: `WATTCAST_BIN` where set (a GPU bundle's tests run
/// on a machine without the build tree: `tools/gpu-bundle`), else the one cargo built.
pub fn bin() -> PathBuf {
    std::env::var_os("WATTCAST_BIN")
        .filter(|p| !p.is_empty())
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_BIN_EXE_wattcast")))
}

/// The checkout's root, where `scenes/` and `tests/golden/` are read from:
/// `WATTCAST_TEST_ROOT` where set (a GPU bundle's folder), else the crate's own.
pub fn root() -> PathBuf {
    std::env::var_os("WATTCAST_TEST_ROOT")
        .filter(|p| !p.is_empty())
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")))
}

/// The options of a tiny bench: one measured frame per cell, no warm-up, idle or meter.
pub const TINY_BENCH: [&str; 11] = [
    "--sizes",
    "16",
    "--frames",
    "1",
    "--warmup",
    "0",
    "--idle",
    "0",
    "--meter",
    "none",
    "--no-figures",
];

/// Run the `wattcast` binary with `args` (log output off), to the end.
pub fn wattcast(args: &[&str]) -> Output {
    Command::new(bin())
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

/// What a test needs that a machine may lack.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Need {
    /// A GL context (an EGL device; Mesa's llvmpipe will do). `WATTCAST_REQUIRE_GPU=1`
    /// makes its absence a failure.
    Gpu,
    /// python3 with numpy and embreex, for the Embree cross-check.
    /// `WATTCAST_REQUIRE_EMBREE=1` makes their absence a failure.
    Embree,
    /// A program the test drives (Xvfb, xdotool); only `CI` makes its absence a failure.
    Tool,
}

impl Need {
    /// What makes this need a requirement here, if anything does: its `WATTCAST_REQUIRE_*`
    /// variable set to 1, or CI.
    fn required_by(self) -> Option<String> {
        let var = match self {
            Need::Gpu => Some("WATTCAST_REQUIRE_GPU"),
            Need::Embree => Some("WATTCAST_REQUIRE_EMBREE"),
            Need::Tool => None,
        };
        if let Some(v) = var.filter(|v| std::env::var(v).is_ok_and(|x| x == "1")) {
            return Some(format!("{v}=1"));
        }
        ci().then(|| "CI is set".to_string())
    }
}

/// Whether this is a CI run: `CI` set to anything but empty, `false` or `0` (CI services
/// set `CI=true`). There nothing may be skipped.
pub fn ci() -> bool {
    std::env::var("CI").is_ok_and(|v| !v.is_empty() && v != "false" && v != "0")
}

/// Whether a missing GL context must fail the test instead of skipping it (CI, or
/// `WATTCAST_REQUIRE_GPU=1`).
pub fn gpu_required() -> bool {
    Need::Gpu.required_by().is_some()
}

/// The one rule for a test (or a part of one) that cannot run here for `why`, lacking
/// `need`. It appends `binary::test: why` to the file `WATTCAST_SKIP_LOG` names, where it is
/// set, for `tools/test` to count and list; then, under CI (see [`ci`]) or the need's
/// `WATTCAST_REQUIRE_*` variable, it fails the test, and otherwise prints a loud `SKIPPED`
/// line on stderr (past the harness' capture) and returns, the caller returning (or going
/// on without the part) after it.
pub fn skip(need: Need, test: &str, why: &str) {
    let name = format!("{}::{test}", env!("CARGO_CRATE_NAME"));
    let line = format!("{name}: {}", why.replace('\n', " "));
    if let Some(log) = std::env::var_os("WATTCAST_SKIP_LOG").filter(|p| !p.is_empty()) {
        // One write of one line, appended: whole lines even from parallel tests.
        std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(&log)
            .and_then(|mut f| f.write_all(format!("{line}\n").as_bytes()))
            .unwrap_or_else(|e| {
                panic!("{name} skips but WATTCAST_SKIP_LOG {log:?} cannot be written: {e}")
            });
    }
    if let Some(rule) = need.required_by() {
        panic!("{name} cannot run and {rule}, so it fails instead of skipping: {why}");
    }
    let _ = writeln!(std::io::stderr(), "\n*** SKIPPED {line}\n");
}

/// The name of the running test: the harness names each test's thread after it.
pub fn this_test() -> String {
    std::thread::current()
        .name()
        .unwrap_or("a test")
        .to_string()
}

/// Build the stand-in for NVML (`tests/data/fake_nvml.c`) with the C `defines`
/// (`-DFAKE_NVML_MIG`) into `dir/name`, with the C compiler the Rust toolchain links with;
/// `None` (skipped, loudly) without one.
pub fn fake_nvml(
    dir: &std::path::Path,
    name: &str,
    defines: &[&str],
) -> Option<std::path::PathBuf> {
    let src = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data/fake_nvml.c");
    let lib = dir.join(name);
    let out = Command::new("cc")
        .args(["-shared", "-fPIC", "-O1"])
        .args(defines)
        .arg("-o")
        .arg(&lib)
        .arg(src)
        .output();
    match out {
        Ok(o) if o.status.success() => Some(lib),
        Ok(o) => panic!("cc failed: {}", String::from_utf8_lossy(&o.stderr)),
        Err(e) => {
            skip(
                Need::Tool,
                &this_test(),
                &format!("no C compiler (cc): {e}"),
            );
            None
        }
    }
}

/// One GL context at a time in a test binary.
static LOCK: Mutex<()> = Mutex::new(());

/// Run `f` with a GPU session, or [`skip`] the test when none can be opened.
pub fn with_gpu(f: impl FnOnce(&mut GpuSession)) {
    let _g = LOCK.lock().unwrap_or_else(|e| e.into_inner());
    match GpuSession::open() {
        Ok(mut s) => f(&mut s),
        Err(e) => skip(Need::Gpu, &this_test(), &no_gpu(&e)),
    }
}

/// The GPU profiles every agreement test runs in: desktop core and OpenGL ES, each exact
/// and with perturbed division (`WATTCAST_GPU_PERTURB`), named for the messages.
/// `WATTCAST_TEST_PROFILES=core,es perturbed` keeps those named (tools/test runs two on the
/// slow softpipe); a name that is not a profile fails the test.
pub fn profiles() -> Vec<(&'static str, Selection)> {
    let all = every_profile();
    let Some(want) = std::env::var("WATTCAST_TEST_PROFILES")
        .ok()
        .filter(|v| !v.is_empty())
    else {
        return all;
    };
    want.split(',')
        .map(|w| {
            all.iter()
                .find(|(n, _)| *n == w.trim())
                .cloned()
                .unwrap_or_else(|| panic!("WATTCAST_TEST_PROFILES: no profile '{w}'"))
        })
        .collect()
}

fn every_profile() -> Vec<(&'static str, Selection)> {
    let sel = |api, perturb| Selection {
        api: Some(api),
        perturb,
        ..Default::default()
    };
    vec![
        ("core", sel(GlApi::Core, false)),
        ("es", sel(GlApi::Es, false)),
        ("core perturbed", sel(GlApi::Core, true)),
        ("es perturbed", sel(GlApi::Es, true)),
    ]
}

/// [`with_gpu`] on the profile `sel` (see [`profiles`]) instead of the process's selection.
pub fn with_gpu_as(sel: &Selection, f: impl FnOnce(&mut GpuSession)) {
    let _g = LOCK.lock().unwrap_or_else(|e| e.into_inner());
    match GpuSession::open_with(sel) {
        Ok(mut s) => f(&mut s),
        Err(e) => skip(Need::Gpu, &this_test(), &no_gpu(&e)),
    }
}

/// Why a GPU test skips: the error, which says what to install.
pub fn no_gpu(e: &dyn std::fmt::Display) -> String {
    format!("no GL context: {e}")
}

/// `CpuCaster` with `traversal` on every structure built for every ray–triangle test (the
/// toy scene, 45 x 31): `says(kind, test, description)` checks what it says runs, and its
/// frame must be the structure's own scalar frame (ids and distances).
pub fn caster_frames_equal_scalar(
    traversal: wattcast::cpu::Traversal,
    says: impl Fn(wattcast::accel::Kind, wattcast::base::intersect::Intersect, &str),
) {
    use wattcast::accel::{BuildParams, Built, Kind};
    use wattcast::base::intersect::Intersect;
    use wattcast::cpu::{self, CpuCaster, CpuOptions};
    let mesh = wattcast::scene::resolve("toys").unwrap();
    let cam = wattcast::base::camera::Camera::default_for(&mesh.bounds)
        .raygen(45, 31)
        .unwrap();
    let pool = cpu::pool(Some(1)).unwrap();
    for kind in Kind::ALL {
        for intersect in Intersect::ALL {
            let p = BuildParams {
                intersect,
                ..BuildParams::default()
            };
            let built = Built::new(kind, &mesh, &p);
            let c = CpuCaster::new(&built, traversal);
            says(kind, intersect, c.describe());
            let opts = CpuOptions::faithful();
            let want = cpu::render_with(built.accel(), &mesh.tris, &cam, &pool, &opts);
            let got = cpu::render_frame(c.caster(), &mesh.tris, &cam, &pool, &opts);
            assert!(want.frame.prim == got.frame.prim, "{kind:?} {intersect:?}");
            assert!(
                want.frame.depth == got.frame.depth,
                "{kind:?} {intersect:?}"
            );
        }
    }
}
