//! The GPU unit's compute pipeline (`GpuPipeline::Compute`, issue 24) on a real OpenGL
//! context: it agrees with the CPU by the agreement rule for every GPU traversal and both
//! ray–triangle tests in every profile (desktop core and ES, exact and perturbed), and gives
//! the fragment pipeline's ids, depths and grey image bit for bit where the session is
//! exact; the same frame twice is the same; given rays (`trace_rays`) agree with the
//! fragment pipeline's; a context without compute shaders (softpipe, OpenGL 3.3) refuses it
//! in one line. `measure` (ignored) prints its speed beside the fragment pipeline's.
//!
//! With no EGL device every test skips by the rule of `common::skip`.

mod common;

use common::{with_gpu, with_gpu_as};
use wattcast::accel::bvh::Bvh;
use wattcast::accel::grid::Grid;
use wattcast::accel::kdtree::KdTree;
use wattcast::accel::{self, BuildParams, Kind};
use wattcast::base::camera::{Camera, RayGen};
use wattcast::base::error::Error;
use wattcast::base::intersect::Intersect;
use wattcast::base::output::Frame;
use wattcast::gpu::compute::{CastFetch, CastShape};
use wattcast::gpu::context::GlInfo;
use wattcast::gpu::{
    BvhTraversal, GpuFrame, GpuOptions, GpuPipeline, GpuSession, GpuTarget, KdTraversal,
};
use wattcast::scene::Mesh;
use wattcast::study::accuracy::agreement;

fn cam(mesh: &Mesh, w: u32, h: u32, deg: f64) -> RayGen {
    Camera::default_for(&mesh.bounds)
        .rotated(deg)
        .raygen(w, h)
        .unwrap()
}

/// `SURVEY_SIZE`, or `default`.
fn survey_size(default: u32) -> u32 {
    std::env::var("SURVEY_SIZE")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

/// The three structures of one mesh for one ray–triangle test, built once.
struct Built {
    grid: Grid,
    kd: KdTree,
    bvh: Bvh,
}

impl Built {
    fn new(mesh: &Mesh, p: &BuildParams) -> Built {
        Built {
            grid: Grid::build(mesh, p),
            kd: KdTree::build_with(mesh, p),
            bvh: Bvh::build_with(mesh, p),
        }
    }

    fn target(&self, kind: Kind) -> GpuTarget<'_> {
        match kind {
            Kind::Naive => GpuTarget::Naive,
            Kind::Grid => GpuTarget::Grid(&self.grid),
            Kind::Kd => GpuTarget::Kd(&self.kd),
            Kind::Bvh => GpuTarget::Bvh(&self.bvh),
        }
    }
}

/// Every GPU traversal: (structure, Kd traversal, BVH traversal, name). The short stack and
/// the ordered BVH run with Möller–Trumbore only (the watertight rules are the thesis
/// traversals').
const TRAVERSALS: [(Kind, KdTraversal, BvhTraversal, &str); 6] = [
    (
        Kind::Naive,
        KdTraversal::Restart,
        BvhTraversal::Escape,
        "naive",
    ),
    (
        Kind::Grid,
        KdTraversal::Restart,
        BvhTraversal::Escape,
        "grid",
    ),
    (
        Kind::Kd,
        KdTraversal::Restart,
        BvhTraversal::Escape,
        "kd-restart",
    ),
    (
        Kind::Kd,
        KdTraversal::ShortStack,
        BvhTraversal::Escape,
        "kd-short-stack",
    ),
    (
        Kind::Bvh,
        KdTraversal::Restart,
        BvhTraversal::Escape,
        "bvh-escape",
    ),
    (
        Kind::Bvh,
        KdTraversal::Restart,
        BvhTraversal::Ordered,
        "bvh-ordered",
    ),
];

fn thesis_traversal(kd: KdTraversal, bvh: BvhTraversal) -> bool {
    kd == KdTraversal::Restart && bvh == BvhTraversal::Escape
}

fn options(
    pipeline: GpuPipeline,
    intersect: Intersect,
    kd: KdTraversal,
    bvh: BvhTraversal,
) -> GpuOptions {
    GpuOptions {
        pipeline,
        intersect,
        kd_traversal: kd,
        bvh_traversal: bvh,
        ..GpuOptions::default()
    }
}

/// Two meshes no other test renders: a rippled height field (long, thin, nearly coplanar
/// triangles; 9,800 of them) written to an OBJ file in a temporary directory and loaded
/// back, and a random soup of 3,000 triangles (seed 2424).
fn unseen_meshes() -> Vec<Mesh> {
    let dir = std::env::temp_dir().join(format!("wattcast-ripples-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("ripples.obj");
    let n = 71usize;
    let mut obj = String::new();
    for i in 0..n {
        for j in 0..n {
            let (x, z) = (
                i as f64 / (n - 1) as f64 * 2.0 - 1.0,
                j as f64 / (n - 1) as f64 - 0.5,
            );
            let y = 0.08 * (9.0 * x).sin() * (5.0 * z).cos() + 0.3 * z * z;
            obj += &format!("v {x} {y} {z}\n");
        }
    }
    let at = |i: usize, j: usize| i * n + j + 1;
    for i in 0..n - 1 {
        for j in 0..n - 1 {
            let (a, b, c, d) = (at(i, j), at(i + 1, j), at(i + 1, j + 1), at(i, j + 1));
            obj += &format!("f {a} {b} {c}\nf {a} {c} {d}\n");
        }
    }
    std::fs::write(&path, obj).unwrap();
    let ripples = wattcast::scene::load::load_file(&path).unwrap();
    let _ = std::fs::remove_dir_all(&dir);
    vec![ripples, wattcast::scene::soup::soup(2424, 3000, 0.3)]
}

/// The CPU's frame of `kind` over `mesh` built with `params` (its ray–triangle test).
fn cpu_frame(mesh: &Mesh, kind: Kind, params: &BuildParams, c: &RayGen) -> Frame {
    let pool = wattcast::cpu::pool(None).unwrap();
    let a = accel::build(kind, mesh, params);
    wattcast::cpu::render(a.as_ref(), &mesh.tris, c, &pool).frame
}

/// "core" or "es", and "perturbed".
fn profile(info: &GlInfo) -> String {
    let api = if info.es { "es" } else { "core" };
    match info.perturbed {
        true => format!("{api} perturbed"),
        false => api.to_string(),
    }
}

/// The compute frame `f` against the CPU's `cpu` by the agreement rule (at most one pixel
/// in 10,000, rounded up, not the same or the same surface, and those ties; none differing
/// with float64 rays), every ray finished in one pass.
fn check_against_cpu(
    info: &GlInfo,
    mesh: &Mesh,
    c: &RayGen,
    cpu: &Frame,
    f: &GpuFrame,
    what: &str,
) {
    let a = agreement(mesh, c, cpu, &f.frame).unwrap();
    eprintln!("{what}: {a}; {:.1} ms", f.wall_ms);
    assert_eq!((f.unfinished, f.passes), (0, 1), "{what}");
    let rate = a.pixels.div_ceil(10_000);
    assert!(a.pixels - a.same - a.same_surface <= rate, "{what}: {a}");
    let allowed = match info.fp64_rays() {
        true => 0,
        false => rate,
    };
    assert!(a.differs <= allowed, "{what}: {a}");
}

/// The compute frame against the fragment pipeline's: ids and depths bit for bit where the
/// session is exact (and the grey image, which both pipelines compute from the same rays
/// with the same code); otherwise only counted.
fn check_against_fragment(info: &GlInfo, frag: &Frame, comp: &Frame, what: &str) {
    let n = frag.prim.len();
    let ids = (0..n).filter(|&k| frag.prim[k] != comp.prim[k]).count();
    let depths = (0..n)
        .filter(|&k| frag.depth[k].to_bits() != comp.depth[k].to_bits())
        .count();
    let grey = frag
        .rgba
        .chunks(4)
        .zip(comp.rgba.chunks(4))
        .filter(|(a, b)| a != b)
        .count();
    eprintln!("{what}: against the fragment pipeline {ids} ids, {depths} depths, {grey} grey levels differ");
    if info.bit_exact() {
        assert_eq!(
            (ids, depths, grey),
            (0, 0, 0),
            "{what}: not the fragment pipeline's frame"
        );
    }
}

/// One scene in one profile: every traversal, both tests, against the CPU and the fragment
/// pipeline. `naive` is the naive caster's image side (0: not run; it tests every triangle).
fn check_scene(s: &mut GpuSession, mesh: &Mesh, size: u32, naive: u32) {
    let info = s.info().clone();
    for mode in Intersect::ALL {
        let params = BuildParams {
            intersect: mode,
            ..Default::default()
        };
        let built = Built::new(mesh, &params);
        for (kind, kd, bvh, name) in TRAVERSALS {
            if mode != Intersect::Mt && !thesis_traversal(kd, bvh) {
                continue;
            }
            let side = if kind == Kind::Naive { naive } else { size };
            if side == 0 {
                continue;
            }
            let c = cam(mesh, side, side, 30.0);
            let want = cpu_frame(mesh, kind, &params, &c);
            let what = format!(
                "{} {side}x{side} {name} {mode:?} ({})",
                mesh.name,
                profile(&info)
            );
            let comp = s.render(
                mesh,
                built.target(kind),
                &c,
                &options(GpuPipeline::Compute, mode, kd, bvh),
            );
            let comp = comp.unwrap_or_else(|e| panic!("{what}: {e}"));
            let frag = s.render(
                mesh,
                built.target(kind),
                &c,
                &options(GpuPipeline::Fragment, mode, kd, bvh),
            );
            check_against_fragment(&info, &frag.unwrap().frame, &comp.frame, &what);
            check_against_cpu(&info, mesh, &c, &want, &comp, &what);
        }
    }
}

/// The must-show: in every profile (`WATTCAST_TEST_PROFILES` keeps some), the compute
/// pipeline agrees with the CPU on every built-in scene and two unseen meshes at 256x256
/// (`SURVEY_SIZE`), the naive caster at the small sizes tests/gpu.rs uses (it tests every
/// triangle for every ray), for every traversal and both ray–triangle tests.
#[test]
fn every_traversal_agrees_with_the_cpu_in_every_profile() {
    let size = survey_size(256);
    let mut scenes: Vec<(Mesh, u32)> = [("triangle", 96), ("toys", 32), ("dragon", 0)]
        .into_iter()
        .chain([("bunny", 16), ("complex", 0)])
        .map(|(name, naive)| (wattcast::scene::resolve(name).unwrap(), naive))
        .collect();
    scenes.extend(unseen_meshes().into_iter().map(|m| (m, 24)));
    for (name, sel) in common::profiles() {
        with_gpu_as(&sel, |s| {
            if let Err(e) = wattcast::gpu::program::compute_available(s.info()) {
                common::skip(
                    common::Need::Gpu,
                    &common::this_test(),
                    &format!("{name}: {e}"),
                );
                return;
            }
            eprintln!("profile {name}: {}", s.renderer());
            for (mesh, naive) in &scenes {
                check_scene(s, mesh, size, *naive);
            }
        });
    }
}

/// The same frame twice (the programs and images reused) is the same, bit for bit, and the
/// scissored frame is the unscissored one.
#[test]
fn the_same_frame_twice_is_the_same() {
    with_gpu(|s| {
        if wattcast::gpu::program::compute_available(s.info()).is_err() {
            return common::skip(
                common::Need::Gpu,
                &common::this_test(),
                "no compute shaders",
            );
        }
        let mesh = wattcast::scene::resolve("toys").unwrap();
        let bvh = Bvh::build_with(&mesh, &BuildParams::default());
        let c = cam(&mesh, 96, 80, 20.0);
        let opts = options(
            GpuPipeline::Compute,
            Intersect::Mt,
            KdTraversal::Restart,
            BvhTraversal::Ordered,
        );
        let a = s.render(&mesh, GpuTarget::Bvh(&bvh), &c, &opts).unwrap();
        let b = s.render(&mesh, GpuTarget::Bvh(&bvh), &c, &opts).unwrap();
        let scissored = GpuOptions {
            scissor: true,
            ..opts.clone()
        };
        let d = s
            .render(&mesh, GpuTarget::Bvh(&bvh), &c, &scissored)
            .unwrap();
        for (f, what) in [
            (&b.frame, "the second frame"),
            (&d.frame, "the scissored frame"),
        ] {
            assert_eq!(a.frame.prim, f.prim, "{what}");
            assert!(
                a.frame
                    .depth
                    .iter()
                    .zip(&f.depth)
                    .all(|(x, y)| x.to_bits() == y.to_bits()),
                "{what}"
            );
            assert_eq!(a.frame.rgba, f.rgba, "{what}");
        }
        assert_eq!(a.frame.cost, b.frame.cost);
        assert!(
            a.frame.prim.iter().any(|&p| p != u32::MAX),
            "the toys are in view"
        );
        if let Some(t) = &a.pass_times {
            eprintln!("pass times: {t:?}, frame {:?} ms", a.gpu_ms);
            assert!(t.trace_ms > 0.0 && t.raygen_ms == 0.0 && t.mark_ms == 0.0);
        }
    });
}

/// Every work-group shape of the compute cast (`CastShape`), and the ordered BVH cast from
/// shader storage buffers (`CastFetch::Buffers`), give the default cast's frame bit for bit
/// (ids, depths, costs, grey), at a size no group divides (the last groups overhang the
/// image), with and without scissoring, for the ordered BVH and short-stack Kd casts.
#[test]
fn every_cast_shape_gives_the_same_frame() {
    with_gpu(|s| {
        if wattcast::gpu::program::compute_available(s.info()).is_err() {
            return common::skip(
                common::Need::Gpu,
                &common::this_test(),
                "no compute shaders",
            );
        }
        let mesh = wattcast::scene::resolve("toys").unwrap();
        let built = Built::new(&mesh, &BuildParams::default());
        let c = cam(&mesh, 101, 75, 20.0);
        for (kind, kd, bvh) in [
            (Kind::Bvh, KdTraversal::Restart, BvhTraversal::Ordered),
            (Kind::Kd, KdTraversal::ShortStack, BvhTraversal::Escape),
        ] {
            for scissor in [false, true] {
                let opts = GpuOptions {
                    scissor,
                    ..options(GpuPipeline::Compute, Intersect::Mt, kd, bvh)
                };
                s.set_cast_shape(CastShape::default());
                s.set_cast_fetch(CastFetch::default());
                let a = s.render(&mesh, built.target(kind), &c, &opts).unwrap();
                assert!(a.frame.prim.iter().any(|&p| p != u32::MAX));
                let mut variants: Vec<_> = CastShape::ALL.map(|s| (s, CastFetch::Textures)).into();
                if kind == Kind::Bvh {
                    variants.push((CastShape::Rows8x8, CastFetch::Buffers));
                    variants.push((CastShape::Blocks8x8, CastFetch::Buffers));
                }
                for (shape, fetch) in variants {
                    s.set_cast_shape(shape);
                    s.set_cast_fetch(fetch);
                    let f = s.render(&mesh, built.target(kind), &c, &opts).unwrap();
                    let what = format!("{kind:?} scissor {scissor} {shape:?} {fetch:?}");
                    assert_eq!(a.frame.prim, f.frame.prim, "{what}");
                    assert!(
                        a.frame
                            .depth
                            .iter()
                            .zip(&f.frame.depth)
                            .all(|(x, y)| x.to_bits() == y.to_bits()),
                        "{what}"
                    );
                    assert_eq!(a.frame.cost, f.frame.cost, "{what}");
                    assert_eq!(a.frame.rgba, f.frame.rgba, "{what}");
                }
            }
        }
        s.set_cast_shape(CastShape::default());
        s.set_cast_fetch(CastFetch::default());
    });
}

/// Given rays (`trace_rays`, the stress and differential tests' path) through the compute
/// pipeline: the fragment pipeline's answers, bit for bit where the session is exact.
#[test]
fn given_rays_are_the_fragment_pipeline_s() {
    with_gpu(|s| {
        if wattcast::gpu::program::compute_available(s.info()).is_err() {
            return common::skip(
                common::Need::Gpu,
                &common::this_test(),
                "no compute shaders",
            );
        }
        let mesh = wattcast::scene::soup::soup(2425, 800, 0.4);
        let rays = wattcast::scene::soup::rays(2426, 3000);
        let built = Built::new(&mesh, &BuildParams::default());
        for (kind, kd, bvh, name) in TRAVERSALS {
            let frag = options(GpuPipeline::Fragment, Intersect::Mt, kd, bvh);
            let comp = options(GpuPipeline::Compute, Intersect::Mt, kd, bvh);
            let want = s
                .trace_rays(&mesh, built.target(kind), &rays, &frag)
                .unwrap();
            let got = s
                .trace_rays(&mesh, built.target(kind), &rays, &comp)
                .unwrap();
            assert_eq!((got.unfinished, got.passes), (0, 1), "{name}");
            let hits = want.hits.iter().filter(|h| h.is_some()).count();
            let same = want
                .hits
                .iter()
                .zip(&got.hits)
                .filter(|(a, b)| a == b)
                .count();
            eprintln!(
                "{name}: {same} of {} answers the fragment pipeline's ({hits} hits)",
                rays.len()
            );
            assert!(hits > 100, "{name}: the soup is hit");
            if s.info().bit_exact() {
                assert_eq!(same, rays.len(), "{name}");
            }
        }
    });
}

/// The refusal on a context without compute shaders: this test binary run again on
/// softpipe (`GALLIUM_DRIVER=softpipe`, OpenGL 3.3), where the ignored test
/// `refused_on_this_context` must see every frame refused in one line.
#[test]
fn a_context_without_compute_shaders_refuses_it() {
    let out = std::process::Command::new(std::env::current_exe().unwrap())
        .args([
            "--exact",
            "refused_on_this_context",
            "--ignored",
            "--nocapture",
        ])
        .env("GALLIUM_DRIVER", "softpipe")
        .env("WATTCAST_GL", "core")
        .output()
        .unwrap();
    let text =
        String::from_utf8_lossy(&out.stdout).to_string() + &String::from_utf8_lossy(&out.stderr);
    if text.contains("SKIPPED") {
        return common::skip(
            common::Need::Gpu,
            &common::this_test(),
            "no softpipe context",
        );
    }
    assert!(out.status.success(), "{text}");
    assert!(text.contains("refused: --gpu-pipeline compute: needs OpenGL 4.3 or OpenGL ES 3.1 compute shaders; this context is OpenGL 3.3"), "{text}");
}

/// Run by [`a_context_without_compute_shaders_refuses_it`] on softpipe: every way into the
/// compute pipeline is refused as unavailable, naming what is missing.
#[test]
#[ignore]
fn refused_on_this_context() {
    with_gpu(|s| {
        let info = s.info().clone();
        assert!(
            !info.es && info.gl < (4, 3),
            "run on a GL 3.3 context: {}",
            s.renderer()
        );
        let mesh = wattcast::scene::resolve("triangle").unwrap();
        let c = cam(&mesh, 8, 8, 0.0);
        let opts = GpuOptions {
            pipeline: GpuPipeline::Compute,
            ..GpuOptions::default()
        };
        let e = s
            .render(&mesh, GpuTarget::Naive, &c, &opts)
            .err()
            .expect("refused");
        assert!(matches!(e, Error::Unavailable(_)), "{e}");
        let rays = wattcast::scene::soup::rays(1, 4);
        let e2 = s
            .trace_rays(&mesh, GpuTarget::Naive, &rays, &opts)
            .expect_err("refused");
        assert_eq!(e.to_string(), e2.to_string());
        println!("refused: {e}");
    });
}

/// Mrays/s of one configuration: the median of the rounds' frame times.
fn mrays(pixels: u32, ms: &mut [f64]) -> (f64, f64) {
    ms.sort_by(f64::total_cmp);
    let med = ms[ms.len() / 2];
    (med, pixels as f64 / med / 1e3)
}

/// The speed of the compute pipeline beside the fragment pipeline's (ignored; run in a
/// release build: `cargo test --release --test gpu_compute -- --ignored measure
/// --nocapture`). Bunny and dragon at `MEASURE_SIZE` (1024) squared, default camera, every
/// pixel cast (no scissor), no shading, frames timed by the GPU timer (else the wall clock
/// after glFinish), `MEASURE_ROUNDS` (5) interleaved rounds, medians. The fragment pipeline
/// runs its escape and ordered BVH with scissoring and the improved iterations per pass;
/// every traversal then runs in both pipelines unscissored (naive at `MEASURE_NAIVE`, 128;
/// 0 leaves it out); the compute ordered BVH in every `CastShape`, from storage buffers
/// (`CastFetch::Buffers`) and scissored; and the fixed costs (`FIXED_*`: a frame with one
/// loop iteration a ray), with the share of the fastest fragment frame they are.
///
/// Measured (`MEASURE_NAIVE=0 MEASURE_ROUNDS=3`, release, llvmpipe of Mesa 22.3.6 with
/// LLVM 15, 256-bit vectors, on 2 cores shared with other agents, load average 3.3-3.8;
/// median GPU-timer ms, Mrays/s in brackets):
///
/// | 1024x1024                              | bunny         | dragon        |
/// |----------------------------------------|--------------:|--------------:|
/// | fragment bvh-ordered scissor (fastest) | 261.0 (4.02)  | 276.9 (3.79)  |
/// | compute bvh-ordered, 8x8 rows (before) | 262.3 (4.00)  | 282.4 (3.71)  |
/// | compute bvh-ordered, 8x8 in 4x2 blocks (default) | 241.2 (4.35) | 258.1 (4.06) |
/// | compute bvh-ordered 16x16 blocks / rows | 246.4 / 259.0 | 246.6 / 265.5 |
/// | compute bvh-ordered 32x1 / 4x4 blocks  | 264.2 / 270.1 | 280.9 / 270.9 |
/// | compute bvh-ordered storage buffers    | 1082.9 (0.97) | 1096.6 (0.96) |
/// | compute bvh-ordered scissor            | 234.3 (4.48)  | 229.4 (4.57)  |
/// | fixed: fragment, 1 iteration, no resume, scissor | 44.8 | 45.8   |
/// | fixed: fragment, camera turned away    | 85.2          | 120.4         |
/// | fixed: compute, camera turned away     | 44.2          | 69.3          |
///
/// Compute ordered BVH (every pixel) / fastest fragment configuration: 1.08x (bunny), 1.07x
/// (dragon), short of the 1.5x (8x8 rows: 1.00x, 0.98x). The fixed cost: over the
/// whole image with one loop iteration a ray (camera turned away) the fragment pipeline
/// takes 85-120 ms and the compute one 44-69 ms, so replacing the one by the other in the
/// fastest fragment frame gains at most 1.19x (bunny) / 1.23x (dragon); the issue's
/// scissored one-iteration frame (the scene's rectangle only) takes 45 ms, as long as the
/// compute pipeline's whole-image one, 17% of the fastest fragment frame. The rest of the
/// frame is the traversal loop, the same SIMD code in both pipelines: removing the passes
/// cannot reach 1.5x here.
#[test]
#[ignore]
fn measure() {
    let size = survey_size_var("MEASURE_SIZE", 1024);
    let naive = survey_size_var("MEASURE_NAIVE", 128);
    let rounds = survey_size_var("MEASURE_ROUNDS", 5) as usize;
    with_gpu(|s| {
        eprintln!("{}", s.renderer());
        for name in ["bunny", "dragon"] {
            let mesh = wattcast::scene::resolve(name).unwrap();
            let built = Built::new(&mesh, &BuildParams::default());
            let configs = measure_configs(naive > 0);
            let mut ms = vec![Vec::new(); configs.len()];
            for _ in 0..=rounds {
                for (k, m) in configs.iter().enumerate() {
                    let side = if m.kind == Kind::Naive { naive } else { size };
                    let c = measure_camera(&mesh, m.away).raygen(side, side).unwrap();
                    s.set_cast_shape(m.shape);
                    s.set_cast_fetch(m.fetch);
                    let f = s.render(&mesh, built.target(m.kind), &c, &m.opts).unwrap();
                    ms[k].push(f.frame_ms().0);
                }
            }
            s.set_cast_shape(CastShape::default());
            s.set_cast_fetch(CastFetch::default());
            // The first round warms up (uploads, compiles): dropped.
            let mut rows = Vec::new();
            for (k, m) in configs.iter().enumerate() {
                let side = if m.kind == Kind::Naive { naive } else { size };
                let (med, mr) = mrays(side * side, &mut ms[k][1..]);
                rows.push((m.label.clone(), side, med, mr));
            }
            print_table(name, &rows);
        }
    });
}

/// The default camera, or (`away`) the same eye looking the other way: every ray misses the
/// scene's box, so a frame is the pipeline's fixed cost with one loop iteration a ray.
fn measure_camera(mesh: &Mesh, away: bool) -> Camera {
    let c = Camera::default_for(&mesh.bounds);
    match away {
        false => c,
        true => Camera {
            target: c.eye * 2.0 - c.target,
            ..c
        },
    }
}

fn survey_size_var(var: &str, default: u32) -> u32 {
    std::env::var(var)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

/// One measured configuration.
struct Measured {
    kind: Kind,
    opts: GpuOptions,
    label: String,
    /// The compute cast's work group.
    shape: CastShape,
    /// How the compute cast reads the structure.
    fetch: CastFetch,
    /// The camera turned away from the scene ([`measure_camera`]).
    away: bool,
}

impl Measured {
    fn new(kind: Kind, opts: GpuOptions, label: &str) -> Measured {
        Measured {
            kind,
            opts,
            label: label.to_string(),
            shape: CastShape::default(),
            fetch: CastFetch::default(),
            away: false,
        }
    }
}

/// The measured configurations: the fragment pipeline's scissored BVH walks, the fixed
/// costs, every traversal in both pipelines (the naive one only with `naive`), and the
/// compute ordered BVH in every [`CastShape`] and scissored.
fn measure_configs(naive: bool) -> Vec<Measured> {
    let mut out = Vec::new();
    let ordered = |pipeline| GpuOptions {
        shade: false,
        iters_per_pass: wattcast::gpu::IMPROVED_ITERS_PER_PASS,
        ..options(
            pipeline,
            Intersect::Mt,
            KdTraversal::Restart,
            BvhTraversal::Ordered,
        )
    };
    for bvh in [BvhTraversal::Escape, BvhTraversal::Ordered] {
        let opts = GpuOptions {
            bvh_traversal: bvh,
            shade: false,
            ..GpuOptions::improved()
        };
        let label = format!("fragment bvh-{bvh:?} scissor").to_lowercase();
        out.push(Measured::new(Kind::Bvh, opts, &label));
    }
    let one_iteration = GpuOptions {
        iters_per_pass: 1,
        resume: false,
        scissor: true,
        ..ordered(GpuPipeline::Fragment)
    };
    out.push(Measured::new(Kind::Bvh, one_iteration, FIXED_FRAG_1));
    for (pipeline, label) in [
        (GpuPipeline::Fragment, FIXED_FRAG_AWAY),
        (GpuPipeline::Compute, FIXED_COMP_AWAY),
    ] {
        out.push(Measured {
            away: true,
            ..Measured::new(Kind::Bvh, ordered(pipeline), label)
        });
    }
    for shape in [CastShape::Rows8x8, CastShape::Blocks16x16] {
        out.push(Measured {
            away: true,
            shape,
            ..Measured::new(
                Kind::Bvh,
                ordered(GpuPipeline::Compute),
                &format!("{FIXED_COMP_AWAY} {shape:?}"),
            )
        });
    }
    for (kind, kd, bvh, name) in TRAVERSALS {
        if kind == Kind::Naive && !naive {
            continue;
        }
        for pipeline in GpuPipeline::ALL {
            let opts = GpuOptions {
                shade: false,
                iters_per_pass: wattcast::gpu::IMPROVED_ITERS_PER_PASS,
                ..options(pipeline, Intersect::Mt, kd, bvh)
            };
            out.push(Measured::new(
                kind,
                opts,
                &format!("{} {name}", pipeline.name()),
            ));
        }
    }
    for shape in CastShape::ALL.into_iter().skip(1) {
        out.push(Measured {
            shape,
            ..Measured::new(
                Kind::Bvh,
                ordered(GpuPipeline::Compute),
                &format!("compute bvh-ordered {shape:?}"),
            )
        });
    }
    for shape in [CastShape::Rows8x8, CastShape::Blocks8x8] {
        out.push(Measured {
            shape,
            fetch: CastFetch::Buffers,
            ..Measured::new(
                Kind::Bvh,
                ordered(GpuPipeline::Compute),
                &format!("compute bvh-ordered buffers {shape:?}"),
            )
        });
    }
    let scissored = GpuOptions {
        scissor: true,
        ..ordered(GpuPipeline::Compute)
    };
    out.push(Measured::new(
        Kind::Bvh,
        scissored,
        "compute bvh-ordered scissor",
    ));
    out
}

/// The fixed-cost rows: the fragment ordered BVH with one iteration and no resume,
/// scissored, default camera (ray generation, one pass of one iteration, the mark pass);
/// both pipelines' ordered BVH with the camera turned away, unscissored (every ray one loop
/// iteration: its miss of the root box).
const FIXED_FRAG_1: &str = "fixed: fragment 1 iteration scissor";
const FIXED_FRAG_AWAY: &str = "fixed: fragment turned away";
const FIXED_COMP_AWAY: &str = "fixed: compute turned away";

fn print_table(scene: &str, rows: &[(String, u32, f64, f64)]) {
    println!("\n{scene}: median frame ms and Mrays/s");
    println!(
        "{:<34} {:>6} {:>10} {:>8}",
        "configuration", "size", "ms", "Mrays/s"
    );
    for (label, side, med, mr) in rows {
        println!("{label:<34} {side:>6} {med:>10.1} {mr:>8.2}");
    }
    let get = |l: &str| {
        rows.iter()
            .find(|r| r.0 == l)
            .map(|r| r.3)
            .unwrap_or(f64::NAN)
    };
    let best_frag = rows
        .iter()
        .filter(|r| r.0.starts_with("fragment"))
        .map(|r| r.3)
        .fold(0.0, f64::max);
    println!(
        "{scene}: compute bvh-ordered / fastest fragment configuration = {:.2}x",
        get("compute bvh-ordered") / best_frag
    );
    println!(
        "{scene}: compute bvh-ordered Rows8x8 (the first cast's groups) / fastest fragment configuration = {:.2}x",
        get("compute bvh-ordered Rows8x8") / best_frag
    );
    print_fixed(scene, rows);
    for (_, _, _, name) in TRAVERSALS {
        let (c, f) = (
            get(&format!("compute {name}")),
            get(&format!("fragment {name}")),
        );
        println!(
            "{scene}: {name}: compute / fragment (both unscissored) = {:.2}x",
            c / f
        );
    }
}

/// The fixed costs against the fastest fragment frame (ordered BVH, scissored): the share of
/// that frame they are, and the most a pipeline with the compute cast's fixed cost could
/// gain by removing the rest, the traversal unchanged.
fn print_fixed(scene: &str, rows: &[(String, u32, f64, f64)]) {
    let ms = |l: &str| {
        rows.iter()
            .find(|r| r.0 == l)
            .map(|r| r.2)
            .unwrap_or(f64::NAN)
    };
    let frag = ms("fragment bvh-ordered scissor");
    let comp = ms(FIXED_COMP_AWAY);
    for l in [FIXED_FRAG_1, FIXED_FRAG_AWAY, FIXED_COMP_AWAY] {
        println!(
            "{scene}: {l}: {:.1} ms = {:.1}% of the fastest fragment frame ({frag:.1} ms)",
            ms(l),
            100.0 * ms(l) / frag
        );
    }
    for l in [FIXED_FRAG_1, FIXED_FRAG_AWAY] {
        println!(
            "{scene}: the fastest fragment frame with its fixed cost ({l}) replaced by the compute one's: at most {:.2}x",
            frag / (frag - ms(l) + comp)
        );
    }
}
