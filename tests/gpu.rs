//! The GPU unit on a real OpenGL context (Mesa's llvmpipe in CI): the GPU ray caster against
//! the CPU structures, the raster baseline against the ray caster, resume and masking, the
//! cost map, texture limits, and golden renders.
//!
//! With no EGL device every test skips by the rule of `common::skip`: a loud SKIPPED line,
//! or a failure under CI or `WATTCAST_REQUIRE_GPU=1`. The tests take a global lock so that
//! only one context renders at a time (llvmpipe uses every core).
//!
//! Golden renders live in `tests/golden/`; `WATTCAST_BLESS=1` rewrites them. Tolerance: a
//! grey level within 1 on at least 99.9% of the pixels (the raster baseline: 99.5%, since
//! rasterisation rules at edges are the driver's).

mod common;

use common::{with_gpu, with_gpu_as};
use wattcast::accel::bvh::Bvh;
use wattcast::accel::grid::Grid;
use wattcast::accel::kdtree::KdTree;
use wattcast::accel::{self, BuildParams, Kind};
use wattcast::base::camera::{Camera, RayGen};
use wattcast::base::error::Error;
use wattcast::base::output::Frame;
use wattcast::base::reference::Ray64;
use wattcast::gpu::context::GlInfo;
use wattcast::gpu::layout::texels::TexLayout;
use wattcast::gpu::{GpuFrame, GpuOptions, GpuSession, GpuTarget};
use wattcast::scene::Mesh;
use wattcast::study::accuracy::{agreement, verdict, Verdict};

fn cam(mesh: &Mesh, w: u32, h: u32, deg: f64) -> RayGen {
    Camera::default_for(&mesh.bounds)
        .rotated(deg)
        .raygen(w, h)
        .unwrap()
}

fn bunny4() -> Mesh {
    let p = common::root().join("scenes/bun_zipper_res4.ply");
    wattcast::scene::load::load_file(&p).unwrap()
}

/// The coarse bunny and the random soups `(seed, triangles, size)`.
fn bunny_and_soups(soups: [(u64, usize, f32); 3]) -> Vec<Mesh> {
    let soups = soups.map(|(seed, n, size)| wattcast::scene::soup::soup(seed, n, size));
    std::iter::once(bunny4()).chain(soups).collect()
}

/// The default options but for the iterations per pass.
fn with_iters(iters_per_pass: u32) -> GpuOptions {
    GpuOptions {
        iters_per_pass,
        ..Default::default()
    }
}

/// The default build parameters and options, with the ray–triangle test `mode`.
fn with_test(mode: Intersect) -> (BuildParams, GpuOptions) {
    let params = BuildParams {
        intersect: mode,
        ..Default::default()
    };
    let opts = GpuOptions {
        intersect: mode,
        ..Default::default()
    };
    (params, opts)
}

/// `SURVEY_SIZE`, or `default`.
fn survey_size(default: u32) -> u32 {
    std::env::var("SURVEY_SIZE")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

/// The three structures of one mesh, built once.
struct Built {
    grid: Grid,
    kd: KdTree,
    bvh: Bvh,
}

impl Built {
    fn new(mesh: &Mesh) -> Built {
        Built::with(mesh, &BuildParams::default())
    }

    fn with(mesh: &Mesh, p: &BuildParams) -> Built {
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

/// Every structure's packed textures (4096 wide), decoded on the CPU as its shader runs
/// them, with the ray–triangle test of the shader variant.
struct Decoders {
    naive: gpu_naive::NaivePack,
    grid: wattcast::gpu::layout::grid::GridPack,
    kd: wattcast::gpu::layout::kd::KdPack,
    bvh: wattcast::gpu::layout::bvh::BvhPack,
    layout: TexLayout,
}

impl Decoders {
    fn new(mesh: &Mesh, built: &Built, mode: Intersect) -> Decoders {
        let tris = &mesh.tris;
        Decoders {
            naive: gpu_naive::pack(mesh).unwrap().with_intersect(mode),
            grid: wattcast::gpu::layout::grid::pack(&built.grid, tris)
                .unwrap()
                .with_intersect(mode),
            kd: wattcast::gpu::layout::kd::pack(&built.kd, tris)
                .unwrap()
                .with_intersect(mode),
            bvh: wattcast::gpu::layout::bvh::pack(&built.bvh, tris)
                .unwrap()
                .with_intersect(mode),
            layout: TexLayout::new(4096).unwrap(),
        }
    }

    /// The closest hit and the loop iterations of `ray` through `kind`'s texels.
    fn intersect(&self, kind: Kind, ray: &Ray) -> (Option<Hit>, u64) {
        let l = self.layout;
        match kind {
            Kind::Naive => self.naive.intersect(l, ray),
            Kind::Grid => self.grid.intersect(l, ray, u32::MAX),
            Kind::Kd => self.kd.intersect(l, ray, u32::MAX),
            Kind::Bvh => self.bvh.intersect(l, ray, u32::MAX),
        }
    }
}

fn cpu_frame(mesh: &Mesh, kind: Kind, c: &RayGen) -> Frame {
    let pool = wattcast::cpu::pool(None).unwrap();
    let a = accel::build(kind, mesh, &BuildParams::default());
    wattcast::cpu::render(a.as_ref(), &mesh.tris, c, &pool).frame
}

fn grey_agreement(a: &Frame, b: &Frame) -> f64 {
    let ok = a
        .rgba
        .chunks(4)
        .zip(b.rgba.chunks(4))
        .filter(|(x, y)| (0..3).all(|ch| (x[ch] as i32 - y[ch] as i32).abs() <= 1) && x[3] == y[3])
        .count();
    ok as f64 / (a.rgba.len() / 4) as f64
}

/// The GPU caster on `kind` against the CPU's by the agreement rule
/// (`wattcast::study::accuracy::agreement`): >= 99.99% of pixels the same, the rest ties,
/// none differing; bit for bit where the renderer is exact (`GlInfo::bit_exact`); grey
/// levels within 1; every ray finished.
fn check_against_cpu(
    s: &mut GpuSession,
    mesh: &Mesh,
    built: &Built,
    kind: Kind,
    c: &RayGen,
    opts: &GpuOptions,
) -> GpuFrame {
    let f = s.render(mesh, built.target(kind), c, opts).unwrap();
    let cpu = cpu_frame(mesh, kind, c);
    check_frame(s.info(), mesh, c, &cpu, &f, kind.name());
    f
}

/// [`check_against_cpu`]'s assertions on a GPU frame `f` against the CPU frame `cpu`.
fn check_frame(info: &GlInfo, mesh: &Mesh, c: &RayGen, cpu: &Frame, f: &GpuFrame, what: &str) {
    let a = agreement(mesh, c, cpu, &f.frame).unwrap();
    let g = grey_agreement(cpu, &f.frame);
    let what = format!(
        "{} {}x{} {what} ({})",
        mesh.name,
        c.width,
        c.height,
        profile(info)
    );
    eprintln!(
        "{what}: {a}; grey {g:.5}; {} passes, {:.1} ms",
        f.passes, f.wall_ms
    );
    assert_eq!(f.unfinished, 0, "{what}");
    // At most one pixel in 10,000 (rounded up to whole pixels: at 64x64, softpipe's size in
    // tools/test, one of 4096) may differ, in id or in grey level.
    let rate = a.pixels.div_ceil(10_000);
    assert!(a.pixels - a.same - a.same_surface <= rate, "{what}: {a}");
    // Float32 ray generation (no float64: ES; or perturbed) gives rays a last bit off the
    // CPU's: a ray that passes a triangle's edge within that may see another triangle, a
    // difference of rays, not of intersections (measured: 1 pixel of 65536 on the dragon at
    // 256x256 in ES perturbed on llvmpipe, 1 of 4096 on the toys' grid at 64x64 on
    // softpipe). With float64 rays, none.
    let allowed = match info.fp64_rays() {
        true => 0,
        false => rate,
    };
    assert!(a.differs <= allowed, "{what}: {a}");
    if info.bit_exact() {
        assert!(a.pixels - a.bit_equal <= rate, "{what}: {a}");
    }
    let grey_off = ((1.0 - g) * a.pixels as f64).round() as usize;
    assert!(
        grey_off <= rate,
        "{what}: grey levels agree on {g} ({grey_off} pixels off)"
    );
}

/// "core" or "es", and "perturbed": the profile a session runs in.
fn profile(info: &GlInfo) -> String {
    let api = if info.es { "es" } else { "core" };
    match info.perturbed {
        true => format!("{api} perturbed"),
        false => api.to_string(),
    }
}

#[test]
fn info_names_the_device_and_every_program_compiles() {
    with_gpu(|s| {
        let info = s.info().clone();
        eprintln!("{}\n{info}", s.renderer());
        assert!(info.gl >= if info.es { (3, 0) } else { (3, 3) });
        assert!(info.max_texture_size >= 4096);
        assert!(!info.renderer.is_empty() && !info.egl_device.is_empty());
        s.compile_all().unwrap();
        // A compile error names the file and the line, also inside an include.
        let bad = "#include \"common.glsl\"\n\nvoid main() {\n    o_result = vec4(undeclared_thing);\n}\n";
        let e = s.check_glsl("mark.frag", bad).unwrap_err().to_string();
        eprintln!("{e}");
        assert!(e.contains("glsl/mark.frag:4"), "{e}");
        let good = "#include \"common.glsl\"\n\nvoid main() {\n    o_result = vec4(1.0);\n}\n";
        s.check_glsl("mark.frag", good).unwrap();
    });
}

#[test]
fn gpu_matches_cpu_on_small_meshes() {
    with_gpu(|s| {
        let meshes = bunny_and_soups([(21, 1, 0.6), (22, 50, 0.3), (23, 1500, 0.1)]);
        for mesh in &meshes {
            let built = Built::new(mesh);
            for (deg, size) in [(0.0, 48), (123.0, 40)] {
                let c = cam(mesh, size, size + 8, deg);
                for kind in Kind::ALL {
                    check_against_cpu(s, mesh, &built, kind, &c, &GpuOptions::default());
                }
            }
        }
        // A narrow texture width exercises Equation 3-1's second dimension.
        let mesh = &meshes[0];
        let built = Built::new(mesh);
        let c = cam(mesh, 32, 32, 60.0);
        let narrow = GpuOptions {
            max_tex_width: 61,
            ..Default::default()
        };
        for kind in Kind::ALL {
            check_against_cpu(s, mesh, &built, kind, &c, &narrow);
        }
    });
}

#[test]
fn sah_builds_cast_the_same_on_the_gpu() {
    with_gpu(|s| {
        let sah = BuildParams {
            method: wattcast::accel::Method::Sah,
            ..Default::default()
        };
        let pool = wattcast::cpu::pool(None).unwrap();
        for mesh in [bunny4(), wattcast::scene::resolve("toys").unwrap()] {
            let c = cam(&mesh, 48, 48, 250.0);
            let kd = KdTree::build_with(&mesh, &sah);
            let bvh = Bvh::build_with(&mesh, &sah);
            for (name, target, cpu) in [
                ("kd", GpuTarget::Kd(&kd), &kd as &dyn wattcast::accel::Accel),
                (
                    "bvh",
                    GpuTarget::Bvh(&bvh),
                    &bvh as &dyn wattcast::accel::Accel,
                ),
            ] {
                let f = s.render(&mesh, target, &c, &GpuOptions::default()).unwrap();
                let want = wattcast::cpu::render(cpu, &mesh.tris, &c, &pool).frame;
                check_frame(s.info(), &mesh, &c, &want, &f, &format!("sah {name}"));
            }
        }
    });
}

/// Two meshes no other test renders: a random soup of a seed of its own, and a torus
/// written as an OBJ file and read back through the loader.
fn unseen_meshes() -> Vec<Mesh> {
    let dir = std::env::temp_dir().join(format!("wattcast-torus-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("torus.obj");
    let (n, m) = (48usize, 24usize);
    let mut obj = String::new();
    for i in 0..n {
        for j in 0..m {
            let (u, v) = (
                i as f64 / n as f64 * std::f64::consts::TAU,
                j as f64 / m as f64 * std::f64::consts::TAU,
            );
            let r = 1.0 + 0.35 * v.cos();
            obj += &format!("v {} {} {}\n", r * u.cos(), 0.35 * v.sin(), r * u.sin());
        }
    }
    let at = |i: usize, j: usize| (i % n) * m + (j % m) + 1;
    for i in 0..n {
        for j in 0..m {
            let (a, b, c, d) = (at(i, j), at(i + 1, j), at(i + 1, j + 1), at(i, j + 1));
            obj += &format!("f {a} {b} {c}\nf {a} {c} {d}\n");
        }
    }
    std::fs::write(&path, obj).unwrap();
    let torus = wattcast::scene::load::load_file(&path).unwrap();
    let _ = std::fs::remove_dir_all(&dir);
    vec![wattcast::scene::soup::soup(7373, 3000, 0.15), torus]
}

/// The must-show of OpenGL ES and perturbed rounding: in every profile (desktop core and
/// ES, exact and perturbed), GPU grid, Kd-tree and BVH agree with the CPU by the agreement
/// rule at 256x256 (`SURVEY_SIZE`) on every built-in scene and two unseen meshes, the naive
/// caster at small sizes, and the raster baseline on 99.9% of pixels.
#[test]
fn every_profile_agrees_with_the_cpu() {
    let size = survey_size(256);
    let mut scenes: Vec<(Mesh, u32)> = [("triangle", 96), ("toys", 32), ("dragon", 0)]
        .into_iter()
        .chain([("bunny", 16), ("complex", 0)])
        .map(|(name, naive)| (wattcast::scene::resolve(name).unwrap(), naive))
        .collect();
    scenes.extend(unseen_meshes().into_iter().map(|m| (m, 24)));
    // The CPU's frames, once for every profile.
    let cpu: Vec<_> = scenes
        .iter()
        .map(|(mesh, naive)| {
            let built = Built::new(mesh);
            let c = cam(mesh, size, size, 30.0);
            let frames: Vec<Frame> = [Kind::Grid, Kind::Kd, Kind::Bvh]
                .map(|k| cpu_frame(mesh, k, &c))
                .into();
            let small = (*naive > 0).then(|| {
                let c = cam(mesh, *naive, *naive, 30.0);
                (cpu_frame(mesh, Kind::Naive, &c), c)
            });
            (built, c, frames, small)
        })
        .collect();
    for (name, sel) in common::profiles() {
        with_gpu_as(&sel, |s| {
            eprintln!("profile {name}: {}", s.renderer());
            for ((mesh, _), (built, c, frames, small)) in scenes.iter().zip(&cpu) {
                for (kind, want) in [Kind::Grid, Kind::Kd, Kind::Bvh].into_iter().zip(frames) {
                    let f = s.render(mesh, built.target(kind), c, &GpuOptions::default());
                    check_frame(s.info(), mesh, c, want, &f.unwrap(), kind.name());
                }
                if let Some((want, c)) = small {
                    let f = s.render(mesh, GpuTarget::Naive, c, &GpuOptions::default());
                    check_frame(s.info(), mesh, c, want, &f.unwrap(), "naive");
                }
                let f = s.render(mesh, GpuTarget::Raster, c, &GpuOptions::default());
                let a = raster_agreement(mesh, &frames[2], &f.unwrap().frame);
                eprintln!("{} raster ({name}): prim {a:.5}", mesh.name);
                assert!(
                    a >= 0.999,
                    "{} raster ({name}): ids agree on {a}",
                    mesh.name
                );
            }
        });
    }
}

/// Raster agreement: a pixel agrees when the raster baseline gives the ray caster's
/// primitive or a triangle with the same three vertices (the scanned models hold duplicated
/// faces, between which the ray caster's choice is a rounding and the rasteriser's its own).
fn raster_agreement(mesh: &Mesh, ray: &Frame, raster: &Frame) -> f64 {
    let same_surface = |a: u32, b: u32| {
        let (ta, tb) = (&mesh.tris[a as usize], &mesh.tris[b as usize]);
        ta.v.iter().all(|v| tb.v.contains(v))
    };
    let ok = ray
        .prim
        .iter()
        .zip(&raster.prim)
        .filter(|(&a, &b)| a == b || (a != u32::MAX && b != u32::MAX && same_surface(a, b)))
        .count();
    ok as f64 / ray.prim.len() as f64
}

#[test]
fn raster_baseline_agrees_with_the_ray_caster() {
    with_gpu(|s| {
        for name in ["triangle", "toys", "dragon", "bunny", "complex"] {
            let mesh = wattcast::scene::resolve(name).unwrap();
            let c = cam(&mesh, 256, 256, 30.0);
            let ray = cpu_frame(&mesh, Kind::Bvh, &c);
            let f = s
                .render(&mesh, GpuTarget::Raster, &c, &GpuOptions::default())
                .unwrap();
            let a = raster_agreement(&mesh, &ray, &f.frame);
            let g = grey_agreement(&ray, &f.frame);
            eprintln!(
                "{name} 256x256 raster: prim {a:.5} grey {g:.5}, {:.1} ms",
                f.wall_ms
            );
            assert_eq!((f.passes, f.unfinished), (1, 0));
            assert!(a >= 0.999, "{name}: raster ids agree on {a}");
            // Depth: the distance to the interpolated point, close to the ray's t.
            for k in 0..ray.prim.len() {
                if ray.prim[k] == f.frame.prim[k] && ray.prim[k] != u32::MAX {
                    let (t0, t1) = (ray.depth[k], f.frame.depth[k]);
                    assert!(
                        (t0 - t1).abs() <= 1e-3 * t0,
                        "{name}: pixel {k}: depth {t1} vs {t0}"
                    );
                }
            }
        }
    });
}

#[test]
fn small_iteration_budgets_give_the_same_frame_in_more_passes() {
    with_gpu(|s| {
        for mesh in [bunny4(), wattcast::scene::resolve("toys").unwrap()] {
            let built = Built::new(&mesh);
            let c = cam(&mesh, 40, 40, 45.0);
            for kind in Kind::ALL {
                if kind == Kind::Naive && mesh.active.len() > 2000 {
                    continue;
                }
                let a = s
                    .render(&mesh, built.target(kind), &c, &GpuOptions::default())
                    .unwrap();
                let b = s
                    .render(&mesh, built.target(kind), &c, &with_iters(8))
                    .unwrap();
                let max_cost = *a.frame.cost.iter().max().unwrap() as u64;
                eprintln!(
                    "{} {}: {} passes at 2560 iterations, {} at 8 (max cost {max_cost})",
                    mesh.name,
                    kind.name(),
                    a.passes,
                    b.passes
                );
                assert_eq!((a.unfinished, b.unfinished), (0, 0));
                // The pass count: the costliest ray needs ceil(cost / 8) passes.
                assert_eq!(
                    b.passes as u64,
                    max_cost.div_ceil(8),
                    "{} {}",
                    mesh.name,
                    kind.name()
                );
                assert!(b.passes > a.passes);
                assert_eq!(a.frame.prim, b.frame.prim);
                assert_eq!(a.frame.depth, b.frame.depth);
                assert_eq!(a.frame.rgba, b.frame.rgba);
                assert_eq!(a.frame.cost, b.frame.cost);
            }
        }
    });
}

/// A pass time limit of 0 ms (every pass over it) halves the iterations after every pass
/// down to 1: the same frame, bit for bit, in more passes; with `--no-resume` nothing is
/// split. On a software renderer the default limit is none, so the default frames are the
/// thesis' passes.
#[test]
fn a_pass_time_limit_splits_passes_into_the_same_frame() {
    use wattcast::gpu::PassLimit;
    with_gpu(|s| {
        let mesh = bunny4();
        let built = Built::new(&mesh);
        let c = cam(&mesh, 40, 40, 45.0);
        for kind in [Kind::Grid, Kind::Kd, Kind::Bvh] {
            let a = s
                .render(&mesh, built.target(kind), &c, &with_iters(64))
                .unwrap();
            let limited = GpuOptions {
                pass_limit: PassLimit::Ms(0.0),
                ..with_iters(64)
            };
            let b = s.render(&mesh, built.target(kind), &c, &limited).unwrap();
            eprintln!(
                "{}: {} passes, {} with a 0 ms limit ({} splits)",
                kind.name(),
                a.passes,
                b.passes,
                b.pass_splits
            );
            if s.info().software {
                assert_eq!(a.pass_splits, 0, "{}: no limit on software", kind.name());
            }
            assert!(b.pass_splits > 0 && b.passes > a.passes, "{}", kind.name());
            assert_eq!((a.unfinished, b.unfinished), (0, 0));
            assert_eq!(a.frame.prim, b.frame.prim);
            assert_eq!(a.frame.depth, b.frame.depth);
            assert_eq!(a.frame.rgba, b.frame.rgba);
            assert_eq!(a.frame.cost, b.frame.cost);
            let one = GpuOptions {
                resume: false,
                ..limited
            };
            let f = s.render(&mesh, built.target(kind), &c, &one).unwrap();
            assert_eq!((f.passes, f.pass_splits), (1, 0), "{}", kind.name());
        }
    });
}

#[test]
fn hundreds_of_passes_renumber_the_stencil_correctly() {
    with_gpu(|s| {
        // 948 triangles at 3 tests a pass: 316 passes, past the 8-bit stencil's 255.
        let mesh = bunny4();
        let c = cam(&mesh, 24, 20, 10.0);
        let a = s
            .render(&mesh, GpuTarget::Naive, &c, &GpuOptions::default())
            .unwrap();
        let b = s
            .render(&mesh, GpuTarget::Naive, &c, &with_iters(3))
            .unwrap();
        assert_eq!(b.passes as usize, mesh.active.len().div_ceil(3));
        assert_eq!((a.unfinished, b.unfinished), (0, 0));
        assert_eq!(a.frame.prim, b.frame.prim);
        assert_eq!(a.frame.cost, b.frame.cost);
        assert!(a
            .frame
            .cost
            .iter()
            .all(|&k| k as usize == mesh.active.len()));
    });
}

/// `--query-lag`: reading each pass's count later gives the thesis loop's frame bit for bit
/// (ids, depths, costs, shade), its pass count and unfinished rays, on every structure, with
/// many passes (past the stencil's wrap on the naive caster), with a `--max-passes` cut
/// and with `--no-resume`; the idle passes are at most the lag.
#[test]
fn query_lag_gives_the_same_frames_and_pass_counts() {
    with_gpu(|s| {
        let mesh = bunny4();
        let built = Built::new(&mesh);
        let c = cam(&mesh, 24, 20, 10.0);
        for kind in Kind::ALL {
            for (iters, max_passes, resume) in [(3, 10_000, true), (24, 2, true), (24, 1, false)] {
                let base = GpuOptions {
                    iters_per_pass: iters,
                    max_passes,
                    resume,
                    ..Default::default()
                };
                let a = s.render(&mesh, built.target(kind), &c, &base).unwrap();
                assert_eq!(a.idle_passes, 0);
                for lag in [1, 3, 16] {
                    let o = GpuOptions {
                        query_lag: lag,
                        ..base
                    };
                    let b = s.render(&mesh, built.target(kind), &c, &o).unwrap();
                    let what = format!("{} iters {iters} max {max_passes} lag {lag}", kind.name());
                    assert_eq!((a.passes, a.unfinished), (b.passes, b.unfinished), "{what}");
                    assert!(b.idle_passes <= lag, "{what}: {} idle", b.idle_passes);
                    assert!(a.frame.prim == b.frame.prim, "{what}");
                    assert!(a.frame.cost == b.frame.cost, "{what}");
                    assert!(a.frame.rgba == b.frame.rgba, "{what}");
                    let bits = |f: &GpuFrame| {
                        f.frame
                            .depth
                            .iter()
                            .map(|d| d.to_bits())
                            .collect::<Vec<_>>()
                    };
                    assert!(bits(&a) == bits(&b), "{what}");
                }
            }
        }
    });
}

/// The session uploads a structure once and keys it by its identity: frames of one
/// structure reuse its textures, and another structure of the same size (built from another
/// soup, perhaps at the same address) is uploaded anew and casts its own frame.
#[test]
fn structures_upload_once_and_never_alias() {
    with_gpu(|s| {
        let opts = GpuOptions::default();
        for seed in [5u64, 6, 7] {
            let mesh = wattcast::scene::soup::soup(seed, 300, 0.2);
            let bvh = Bvh::build_with(&mesh, &BuildParams::default());
            let c = cam(&mesh, 16, 12, 0.0);
            let before = s.uploads();
            let a = s.render(&mesh, GpuTarget::Bvh(&bvh), &c, &opts).unwrap();
            let b = s.render(&mesh, GpuTarget::Bvh(&bvh), &c, &opts).unwrap();
            assert_eq!(s.uploads(), before + 1, "seed {seed}");
            assert!(a.frame.prim == b.frame.prim);
            let cpu = cpu_frame(&mesh, Kind::Bvh, &c);
            let p = agreement(&mesh, &c, &cpu, &a.frame).unwrap();
            assert_eq!(p.same, p.pixels, "seed {seed}: not this structure's frame");
        }
    });
}

/// Per pixel, the iterations the CPU decoder of the packed textures needs.
fn decoder_costs(mesh: &Mesh, built: &Built, kind: Kind, c: &RayGen) -> Vec<u64> {
    let d = Decoders::new(mesh, built, Intersect::Mt);
    let mut v = Vec::new();
    for j in 0..c.height {
        for i in 0..c.width {
            v.push(d.intersect(kind, &c.ray(i, j)).1);
        }
    }
    v
}

#[test]
fn cost_map_counts_loop_iterations() {
    with_gpu(|s| {
        let mesh = bunny4();
        let built = Built::new(&mesh);
        let c = cam(&mesh, 40, 32, 200.0);
        for kind in Kind::ALL {
            let f = s
                .render(&mesh, built.target(kind), &c, &GpuOptions::default())
                .unwrap();
            let want = decoder_costs(&mesh, &built, kind, &c);
            let got: Vec<u64> = f.frame.cost.iter().map(|&k| k as u64).collect();
            assert_eq!(got, want, "{}", kind.name());
        }
        // The grid's iterations are the CPU grid's work: voxels visited plus triangle tests.
        let f = s
            .render(&mesh, built.target(Kind::Grid), &c, &GpuOptions::default())
            .unwrap();
        assert_eq!(f.frame.cost, cpu_frame(&mesh, Kind::Grid, &c).cost);
    });
}

#[test]
fn no_resume_runs_one_pass_and_counts_the_unfinished_rays() {
    with_gpu(|s| {
        let mesh = bunny4();
        let built = Built::new(&mesh);
        let c = cam(&mesh, 48, 48, 75.0);
        for kind in [Kind::Kd, Kind::Bvh, Kind::Grid] {
            let costs = decoder_costs(&mesh, &built, kind, &c);
            let iters = 24u32;
            let want = costs.iter().filter(|&&k| k > iters as u64).count() as u64;
            assert!(
                want > 0,
                "{}: no ray needs more than {iters} iterations",
                kind.name()
            );
            let one = GpuOptions {
                iters_per_pass: iters,
                resume: false,
                ..Default::default()
            };
            let f = s.render(&mesh, built.target(kind), &c, &one).unwrap();
            eprintln!(
                "{} --no-resume --iters-per-pass {iters}: {} of {} rays unfinished",
                kind.name(),
                f.unfinished,
                costs.len()
            );
            assert_eq!(f.passes, 1);
            assert_eq!(f.unfinished, want, "{}", kind.name());
            // Each ray's cost is what it got to do: all of it, or the pass's budget.
            for (k, &cost) in costs.iter().enumerate() {
                assert_eq!(f.frame.cost[k] as u64, cost.min(iters as u64));
            }
            // Cut at two passes instead.
            let two = GpuOptions {
                iters_per_pass: iters,
                max_passes: 2,
                ..Default::default()
            };
            let f = s.render(&mesh, built.target(kind), &c, &two).unwrap();
            let want2 = costs.iter().filter(|&&k| k > 2 * iters as u64).count() as u64;
            assert_eq!(f.unfinished, want2);
            assert_eq!(f.passes, if want > 0 { 2 } else { 1 });
            // With resume, every ray finishes with the CPU's answer.
            let f = check_against_cpu(s, &mesh, &built, kind, &c, &with_iters(iters));
            assert_eq!(f.unfinished, 0);
        }
    });
}

#[test]
fn oversized_data_is_refused_with_the_limit() {
    with_gpu(|s| {
        let max = s.info().max_texture_size;
        let mesh = wattcast::scene::soup::soup(31, max as usize + 10, 0.05);
        let c = cam(&mesh, 8, 8, 0.0);
        // One texel per row: more rows than the texture size limit.
        let e = s
            .render(
                &mesh,
                GpuTarget::Naive,
                &c,
                &GpuOptions {
                    max_tex_width: 1,
                    ..Default::default()
                },
            )
            .err()
            .expect("too tall a texture must be refused");
        assert!(matches!(e, Error::Unavailable(_)), "{e}");
        assert!(e.to_string().contains(&max.to_string()), "{e}");
        let e = s
            .render(
                &mesh,
                GpuTarget::Naive,
                &c,
                &GpuOptions {
                    max_tex_width: max + 1,
                    ..Default::default()
                },
            )
            .err()
            .expect("too wide a texture must be refused");
        assert!(matches!(e, Error::Unavailable(_)), "{e}");
        let big = cam(&mesh, max + 1, 1, 0.0);
        let e = s
            .render(&mesh, GpuTarget::Naive, &big, &GpuOptions::default())
            .err()
            .expect("too wide an image");
        assert!(matches!(e, Error::Unavailable(_)), "{e}");
    });
}

#[test]
fn golden_renders() {
    with_gpu(|s| {
        let mesh = bunny4();
        let built = Built::new(&mesh);
        let c = cam(&mesh, 64, 64, 30.0);
        let dir = common::root().join("tests/golden");
        let bless = std::env::var("WATTCAST_BLESS").is_ok_and(|v| v == "1");
        let mut cases: Vec<(&str, GpuTarget<'_>, f64)> = Kind::ALL
            .iter()
            .map(|&k| (k.name(), built.target(k), 0.999))
            .collect();
        cases.push(("raster", GpuTarget::Raster, 0.995));
        for (name, target, tol) in cases {
            let f = s
                .render(&mesh, target, &c, &GpuOptions::default())
                .unwrap()
                .frame;
            let path = dir.join(format!("bunny4_{name}.png"));
            if bless {
                std::fs::create_dir_all(&dir).unwrap();
                wattcast::base::output::write_png(&path, &f).unwrap();
                eprintln!("blessed {}", path.display());
                continue;
            }
            let gold = image::open(&path)
                .unwrap_or_else(|e| {
                    panic!(
                        "{}: {e} (run with WATTCAST_BLESS=1 to create it)",
                        path.display()
                    )
                })
                .to_rgba8();
            assert_eq!((gold.width(), gold.height()), (f.width, f.height));
            let g = Frame {
                rgba: gold.into_raw(),
                ..f.clone()
            };
            let a = grey_agreement(&g, &f);
            eprintln!("golden {name}: {a:.5} of pixels within 1 grey level");
            assert!(
                a >= tol,
                "{}: only {a} of the pixels within 1 grey level (tolerance {tol})",
                path.display()
            );
        }
    });
}

/// Timings for the report (not a check): run with `--ignored --nocapture`.
#[test]
#[ignore]
fn timing_survey() {
    with_gpu(|s| {
        let size = survey_size(512);
        for name in ["bunny", "complex"] {
            let mesh = wattcast::scene::resolve(name).unwrap();
            let built = Built::new(&mesh);
            let c = cam(&mesh, size, size, 0.0);
            for kind in [Kind::Grid, Kind::Kd, Kind::Bvh] {
                for (label, o) in [
                    ("default", GpuOptions::default()),
                    (
                        "no-resume",
                        GpuOptions {
                            resume: false,
                            ..Default::default()
                        },
                    ),
                    ("iters 64", with_iters(64)),
                ] {
                    let _ = s.render(&mesh, built.target(kind), &c, &o).unwrap();
                    let f = s.render(&mesh, built.target(kind), &c, &o).unwrap();
                    eprintln!(
                        "{name} {size} {} {label}: {} passes, {} unfinished, wall {:.1} ms, gpu {:?}",
                        kind.name(),
                        f.passes,
                        f.unfinished,
                        f.wall_ms,
                        f.gpu_ms
                    );
                }
            }
            let _ = s
                .render(&mesh, GpuTarget::Raster, &c, &GpuOptions::default())
                .unwrap();
            let f = s
                .render(&mesh, GpuTarget::Raster, &c, &GpuOptions::default())
                .unwrap();
            eprintln!(
                "{name} {size} raster: wall {:.1} ms, gpu {:?}",
                f.wall_ms, f.gpu_ms
            );
        }
    });
}

/// Agreement figures at a chosen size (not a check): `SURVEY_SIZE=256`, and with
/// `WATTCAST_GPU_FP32_RAYS=1` to see what float32 ray generation costs.
#[test]
#[ignore]
fn agreement_survey() {
    with_gpu(|s| {
        let size = survey_size(256);
        for name in ["triangle", "toys", "dragon", "bunny", "complex"] {
            let mesh = wattcast::scene::resolve(name).unwrap();
            let built = Built::new(&mesh);
            let c = cam(&mesh, size, size, 30.0);
            for kind in [Kind::Grid, Kind::Kd, Kind::Bvh] {
                let f = s
                    .render(&mesh, built.target(kind), &c, &GpuOptions::default())
                    .unwrap();
                let cpu = cpu_frame(&mesh, kind, &c);
                eprintln!(
                    "{name} {size} {} ({}): {}; grey {:.5}",
                    kind.name(),
                    profile(s.info()),
                    agreement(&mesh, &c, &cpu, &f.frame).unwrap(),
                    grey_agreement(&cpu, &f.frame)
                );
            }
        }
    });
}

/// The thesis' GPU Kd-tree failures (sections 6.1.4, 6.1.5) under `--no-resume`, for the
/// report (not a check): rays left unfinished by one pass of 2560 and of 1024 iterations.
#[test]
#[ignore]
fn kd_no_resume_survey() {
    with_gpu(|s| {
        for name in ["dragon", "bunny", "complex"] {
            let mesh = wattcast::scene::resolve(name).unwrap();
            let kd = KdTree::build(&mesh, &BuildParams::default());
            for size in [128, 256, 512, 1024] {
                let c = cam(&mesh, size, size, 0.0);
                let mut line = format!("{name} {size}x{size} kd --no-resume:");
                for iters in [2560, 1024] {
                    let o = GpuOptions {
                        iters_per_pass: iters,
                        resume: false,
                        ..Default::default()
                    };
                    let f = s.render(&mesh, GpuTarget::Kd(&kd), &c, &o).unwrap();
                    let max = f.frame.cost.iter().max().copied().unwrap_or(0);
                    line.push_str(&format!(
                        " {} unfinished at {iters} (max {max} iterations);",
                        f.unfinished
                    ));
                }
                eprintln!("{line}");
            }
        }
    });
}

// ---------------------------------------------------------------------------------------
// Given rays (`GpuSession::trace_rays`), the watertight variant, and the limits.

use wattcast::base::geom::{Hit, Ray, Vec3};
use wattcast::base::intersect::Intersect;
use wattcast::gpu::layout::bvh::BvhWalk;
use wattcast::gpu::layout::naive as gpu_naive;

/// Axis-parallel rays (one and two zero direction components, `+0.0` and `-0.0`), from
/// random origins and from origins exactly on the planes `planes` (per axis: grid voxel
/// planes, kd split planes, box faces).
fn axis_rays(seed: u64, n: usize, planes: &[Vec<f32>; 3]) -> Vec<Ray> {
    let mut rng = wattcast::scene::soup::Pcg::new(seed);
    let z = [0.0f32, -0.0];
    let mut dirs = Vec::new();
    for a in 0..3 {
        for s in [1.0f32, -1.0] {
            for &z0 in &z {
                for &z1 in &z {
                    // Two zero components.
                    let mut d = [z0, z1, z1];
                    d[a] = s;
                    dirs.push(Vec3::from(d));
                }
                // One zero component.
                let mut d = [0.6 * s, 0.8, 0.8];
                d[a] = z0;
                dirs.push(Vec3::from(d).normalize());
            }
        }
    }
    let mut rays = Vec::new();
    for k in 0..n {
        let d = dirs[k % dirs.len()];
        let mut o = rng.vec_in(Vec3::splat(-0.2), Vec3::splat(1.2));
        // Start outside the unit cube along the moving axes, so most rays reach the scene.
        for a in 0..3 {
            if d[a] != 0.0 {
                o[a] = if d[a] > 0.0 { -0.5 } else { 1.5 };
            }
        }
        // Every other ray: the fixed coordinates exactly on a plane of that axis.
        if k % 2 == 1 {
            for a in 0..3 {
                if d[a] == 0.0 && !planes[a].is_empty() {
                    o[a] = planes[a][rng.next_u32() as usize % planes[a].len()];
                }
            }
        }
        rays.push(Ray::new(o, d));
    }
    rays
}

/// `want` and `got` agree: the same hit, or hits at exactly the same distance on two
/// primitives that both really are hit there with `mode`.
/// Where the session is not bit-exact (`GlInfo::bit_exact`: ES without float64, perturbed
/// division, a real GPU) the agreement rule instead (`study::accuracy::verdict`: within the
/// float error bound, or the same surface).
fn agree(
    info: &GlInfo,
    (mesh, ray, mode): (&Mesh, &Ray, Intersect),
    want: Option<Hit>,
    got: Option<Hit>,
) -> bool {
    if !info.bit_exact() {
        let h = |x: Option<Hit>| x.map(|h| (h.prim, h.t));
        let near_edge = |x: Option<Hit>| x.is_some_and(|h| edge_distance(mesh, ray, h.prim) < 1e-5);
        // Möller–Trumbore is not watertight: with division off by an ulp a ray within
        // rounding of an edge may hit or miss. The watertight test divides only for t, but
        // without float64 it cannot recompute an edge function that rounds to 0
        // (glsl/intersect.glsl), so a ray exactly along an edge may decide either way.
        let edge =
            (mode == Intersect::Mt || !info.fp64_rays()) && (near_edge(want) || near_edge(got));
        // The same primitive at another t: the bound is Möller–Trumbore's, and the
        // watertight test's shear divides, which perturbed division puts off by an ulp that
        // long thin triangles amplify (measured: 5e-5 of t on the catalogue's long-thin case).
        let same_prim = matches!((want, got), (Some(w), Some(g)) if w.prim == g.prim);
        return edge
            || same_prim
            || verdict(mesh, &Ray64::from_ray(ray), h(want), h(got)) != Verdict::Differs;
    }
    match (want, got) {
        (None, None) => true,
        (Some(w), Some(g)) if w == g => true,
        (Some(w), Some(g)) => w.t == g.t && mode.hit(ray, &mesh.tris[g.prim as usize]) == Some(g.t),
        _ => false,
    }
}

/// How near Möller–Trumbore's float32 barycentrics for `ray` and triangle `prim` (as the CPU
/// and the shader compute them) are to the bounds a hit needs: the least of `|u|`,
/// `|1 - u|`, `|v|` and `|1 - u - v|`. On a sliver the float32 values may be far from the
/// true ones, and an ulp of `1 / det` moves them across.
fn edge_distance(mesh: &Mesh, ray: &Ray, prim: u32) -> f32 {
    let t = &mesh.tris[prim as usize];
    let (e1, e2) = (t.v[1] - t.v[0], t.v[2] - t.v[0]);
    let p = ray.d.cross(e2);
    let inv_det = 1.0 / e1.dot(p);
    let s = ray.o - t.v[0];
    let u = s.dot(p) * inv_det;
    let v = ray.d.dot(s.cross(e1)) * inv_det;
    [u.abs(), (1.0 - u).abs(), v.abs(), (1.0 - u - v).abs()]
        .into_iter()
        .fold(f32::INFINITY, f32::min)
}

/// The closest hit of `ray` over every active triangle with `mode` (the naive caster).
fn naive_hit(mesh: &Mesh, ray: &Ray, mode: Intersect) -> Option<Hit> {
    let mut best = None;
    for &id in &mesh.active {
        if let Some(t) = mode.hit(ray, &mesh.tris[id as usize]) {
            wattcast::base::geom::keep_closer(&mut best, Hit { t, prim: id });
        }
    }
    best
}

/// Every plane a structure decides on, per axis: the grid's voxel planes, the kd-tree's
/// split planes and the BVH's box faces.
fn structure_planes(grid: &Grid, kd: &KdTree, bvh: &Bvh) -> [Vec<f32>; 3] {
    let mut p: [Vec<f32>; 3] = Default::default();
    for (a, pa) in p.iter_mut().enumerate() {
        for k in 0..=grid.res[a] {
            pa.push(grid.bounds.min[a] + grid.voxel[a] * k as f32);
        }
    }
    for n in kd.nodes.iter().filter(|n| !n.is_leaf()) {
        p[n.axis as usize].push(n.split);
    }
    for n in bvh.nodes.iter().step_by(3) {
        for (a, pa) in p.iter_mut().enumerate() {
            pa.push(n.bounds.min[a]);
            pa.push(n.bounds.max[a]);
        }
    }
    p
}

/// The GPU's answers `hits` for `rays` against the decoder's (`dec`, bit for bit where the
/// session is exact, else by [`agree`]), the naive answer with `mode` and the CPU structure
/// `cpu`'s (both up to a tie in t); the number of ties the CPU structure names differently.
fn check_hits(
    (info, what): (&GlInfo, &str),
    mesh: &Mesh,
    mode: Intersect,
    rays: &[Ray],
    hits: &[Option<Hit>],
    dec: impl Fn(&Ray) -> Option<Hit>,
    cpu: &dyn accel::Accel,
) -> usize {
    let mut cpu_ties = 0;
    for (k, (ray, &got)) in rays.iter().zip(hits).enumerate() {
        // The shader is the decoder, bit for bit (where the session is exact).
        let d = dec(ray);
        match info.bit_exact() {
            true => assert_eq!(got, d, "{what}: ray {k} {ray:?}: GPU vs decoder"),
            false => assert!(
                agree(info, (mesh, ray, mode), d, got),
                "{what}: ray {k} {ray:?}: decoder {d:?}, GPU {got:?}"
            ),
        }
        // The naive answer: the same closest hit (a tie in t may name either primitive).
        let want = naive_hit(mesh, ray, mode);
        assert!(
            agree(info, (mesh, ray, mode), want, got),
            "{what}: ray {k} {ray:?}: naive {want:?}, GPU {got:?}"
        );
        let c = cpu.intersect(ray, &mut accel::Counters::default());
        if c != got {
            assert!(
                agree(info, (mesh, ray, mode), c, got),
                "{what}: ray {k} {ray:?}: CPU structure {c:?}, GPU {got:?}"
            );
            cpu_ties += 1;
        }
    }
    cpu_ties
}

#[test]
fn trace_rays_equal_the_decoders_and_the_cpu_structures() {
    with_gpu(|s| {
        let meshes = bunny_and_soups([(41, 1, 0.6), (42, 300, 0.2), (43, 2000, 0.3)]);
        for mesh in &meshes {
            for mode in Intersect::ALL {
                let (params, opts) = with_test(mode);
                let built = Built::with(mesh, &params);
                let planes = structure_planes(&built.grid, &built.kd, &built.bvh);
                let mut rays = wattcast::scene::soup::rays(5, 1500);
                rays.extend(axis_rays(6, 1500, &planes));
                let dec = Decoders::new(mesh, &built, mode);
                let naive_cpu = accel::build(Kind::Naive, mesh, &params);
                for kind in Kind::ALL {
                    let got = s
                        .trace_rays(mesh, built.target(kind), &rays, &opts)
                        .unwrap();
                    assert_eq!(got.hits.len(), rays.len());
                    assert_eq!(got.unfinished, 0);
                    assert!(got.passes >= 1);
                    let cpu: &dyn accel::Accel = match kind {
                        Kind::Naive => naive_cpu.as_ref(),
                        Kind::Grid => &built.grid,
                        Kind::Kd => &built.kd,
                        Kind::Bvh => &built.bvh,
                    };
                    let what = format!("{} {} {}", mesh.name, kind.name(), mode.name());
                    let dec = |r: &Ray| dec.intersect(kind, r).0;
                    let cpu_ties =
                        check_hits((s.info(), &what), mesh, mode, &rays, &got.hits, dec, cpu);
                    eprintln!(
                        "{what}: {} rays, {} passes, {cpu_ties} ties named differently from the CPU structure",
                        rays.len(),
                        got.passes
                    );
                }
            }
        }
    });
}

#[test]
fn trace_rays_resume_batches_and_bad_rays() {
    with_gpu(|s| {
        let mesh = wattcast::scene::soup::soup(44, 500, 0.2);
        let kd = KdTree::build(&mesh, &BuildParams::default());
        let mut rays = wattcast::scene::soup::rays(9, 2999);
        // Rays with non-finite components are not cast: no hit.
        rays[17] = Ray::new(Vec3::new(f32::NAN, 0.5, 0.5), Vec3::X);
        rays[18] = Ray::new(Vec3::splat(0.5), Vec3::new(f32::INFINITY, 0.0, 0.0));
        let all = s
            .trace_rays(&mesh, GpuTarget::Kd(&kd), &rays, &GpuOptions::default())
            .unwrap();
        assert_eq!(all.hits[17], None);
        assert_eq!(all.hits[18], None);
        assert!(all.hits.iter().filter(|h| h.is_some()).count() > 100);
        // Eight iterations per pass: the same answers, in more passes.
        let small = with_iters(8);
        let few = s
            .trace_rays(&mesh, GpuTarget::Kd(&kd), &rays, &small)
            .unwrap();
        assert_eq!(few.hits, all.hits);
        assert_eq!(few.unfinished, 0);
        assert!(few.passes > all.passes, "{} vs {}", few.passes, all.passes);
        // One pass of eight: rays left unfinished, counted exactly.
        let one = GpuOptions {
            resume: false,
            ..small
        };
        let cut = s
            .trace_rays(&mesh, GpuTarget::Kd(&kd), &rays, &one)
            .unwrap();
        assert_eq!(cut.passes, 1);
        let p = wattcast::gpu::layout::kd::pack(&kd, &mesh.tris).unwrap();
        let l = TexLayout::new(4096).unwrap();
        let want = rays
            .iter()
            .filter(|r| r.o.is_finite() && r.d.is_finite())
            .filter(|r| {
                let mut st = wattcast::gpu::layout::kd::KdState::default();
                p.trace(l, r, &mut st, &mut None, 8);
                !st.finished()
            })
            .count() as u64;
        assert_eq!(cut.unfinished, want);
        assert!(want > 0);
        // An empty batch, and the raster baseline refused.
        let none = s
            .trace_rays(&mesh, GpuTarget::Naive, &[], &GpuOptions::default())
            .unwrap();
        assert!(none.hits.is_empty());
        let e = s
            .trace_rays(&mesh, GpuTarget::Raster, &rays, &GpuOptions::default())
            .unwrap_err();
        assert!(matches!(e, Error::Input(_)), "{e}");
    });
}

/// The watertight GPU frames against the CPU's watertight naive caster (the test over
/// every triangle), on the coarse bunny at 64 x 64: every structure, two views.
#[test]
fn watertight_renders_match_the_cpu_watertight_naive_caster() {
    for f in [
        "traverse_naive.glsl",
        "traverse_grid.glsl",
        "traverse_kd.glsl",
        "traverse_bvh.glsl",
    ] {
        wattcast::gpu::record::watertight_available(f).unwrap();
    }
    with_gpu(|s| {
        let mesh = bunny4();
        let params = BuildParams {
            intersect: Intersect::Watertight,
            ..Default::default()
        };
        let wt = Built::with(&mesh, &params);
        let thesis = Built::new(&mesh);
        let opts = GpuOptions {
            intersect: Intersect::Watertight,
            ..Default::default()
        };
        for deg in [0.0, 40.0] {
            let c = cam(&mesh, 64, 64, deg);
            let want: Vec<Option<Hit>> = (0..64 * 64)
                .map(|k| naive_hit(&mesh, &c.ray(k % 64, k / 64), Intersect::Watertight))
                .collect();
            let mut hits = 0;
            for kind in Kind::ALL {
                let name = kind.name();
                let f = s.render(&mesh, wt.target(kind), &c, &opts).unwrap();
                let mt = s
                    .render(&mesh, thesis.target(kind), &c, &GpuOptions::default())
                    .unwrap();
                let work = |f: &GpuFrame| f.frame.cost.iter().map(|&x| x as u64).sum::<u64>();
                eprintln!(
                    "{name} {deg}: loop iterations, watertight {} vs Möller–Trumbore {}",
                    work(&f),
                    work(&mt)
                );
                assert_eq!(f.unfinished, 0);
                hits = 0;
                for (k, w) in want.iter().enumerate() {
                    let got = (f.frame.prim[k] != u32::MAX).then(|| Hit {
                        t: f.frame.depth[k],
                        prim: f.frame.prim[k],
                    });
                    let ray = c.ray(k as u32 % 64, k as u32 / 64);
                    assert!(
                        agree(s.info(), (&mesh, &ray, Intersect::Watertight), *w, got),
                        "pixel {k}: CPU watertight naive {w:?}, GPU {got:?}"
                    );
                    hits += got.is_some() as usize;
                }
            }
            assert!(hits > 500, "{hits}");
        }
        // The Möller–Trumbore frame is the thesis' (unchanged by the variant's existence).
        let c = cam(&mesh, 64, 64, 0.0);
        let mt = s
            .render(&mesh, GpuTarget::Naive, &c, &GpuOptions::default())
            .unwrap();
        check_frame(
            s.info(),
            &mesh,
            &c,
            &cpu_frame(&mesh, Kind::Naive, &c),
            &mt,
            "naive",
        );
    });
}

#[test]
fn limits_are_checked_before_upload_with_the_size_needed() {
    with_gpu(|s| {
        let info = s.info().clone();
        let max = info.max_texture_size;
        let mesh = wattcast::scene::soup::soup(45, max as usize + 10, 0.05);
        let rays = wattcast::scene::soup::rays(3, 10);
        // Equation 3-1 at width 1: one row per triangle texel, more rows than allowed.
        let narrow = GpuOptions {
            max_tex_width: 1,
            ..Default::default()
        };
        let e = s
            .trace_rays(&mesh, GpuTarget::Naive, &rays, &narrow)
            .unwrap_err();
        let m = e.to_string();
        assert!(matches!(e, Error::Unavailable(_)), "{m}");
        assert!(m.contains("GL_MAX_TEXTURE_SIZE"), "{m}");
        assert!(m.contains(&format!("1 x {}", max + 10)), "{m}");
        assert!(!m.contains('\n'), "{m}");
        // After the refusal the session still works.
        let ok = s
            .trace_rays(&mesh, GpuTarget::Naive, &rays, &GpuOptions::default())
            .unwrap();
        assert_eq!(ok.unfinished, 0);
        // An image wider than every limit (`--size 100000x1`).
        let wide = cam(&mesh, 100_000, 1, 0.0);
        let e = s
            .render(&mesh, GpuTarget::Naive, &wide, &GpuOptions::default())
            .err()
            .expect("a 100000 x 1 image must be refused");
        let m = e.to_string();
        assert!(matches!(e, Error::Unavailable(_)), "{m}");
        assert!(m.contains("100000x1") && m.contains("GL_MAX_"), "{m}");
        let (lw, lh) = info.max_image();
        assert!(m.contains(&format!("{lw} x {lh}")), "{m}");
        // The largest image the limits allow in one direction is accepted by the check.
        info.check_image(lw, 1).unwrap();
        assert!(info.check_image(lw + 1, 1).is_err());
        assert!(info.check_image(1, lh + 1).is_err());
        assert!(matches!(info.check_image(0, 5), Err(Error::Input(_))));
    });
}

/// The stress catalogue's scenes and rays (quick sizes) on the GPU, every structure and
/// both tests: the decoder's answers ray for ray (the shaders round as the CPU does), and
/// for the naive caster the CPU's.
#[test]
fn stress_catalogue_rays_match_the_decoders() {
    with_gpu(|s| {
        for case in wattcast::study::stress::catalogue(false) {
            let mesh = &case.mesh;
            // The suite's time budget: the larger cases run in `wattcast stress`.
            if mesh.active.is_empty() || case.rays.len() > 5000 || mesh.active.len() > 5000 {
                continue;
            }
            let t0 = std::time::Instant::now();
            for mode in Intersect::ALL {
                let (params, opts) = with_test(mode);
                let built = Built::with(mesh, &params);
                let dec = Decoders::new(mesh, &built, mode);
                for kind in Kind::ALL {
                    let got = s
                        .trace_rays(mesh, built.target(kind), &case.rays, &opts)
                        .unwrap();
                    let want = |r: &Ray| match kind {
                        Kind::Naive => naive_hit(mesh, r, mode),
                        _ => dec.intersect(kind, r).0,
                    };
                    // Rays trace_rays does not cast (non-finite, or moving along no axis) have
                    // no hit; the decoders would wait for ever on the second kind.
                    let cast = |r: &Ray| {
                        r.o.is_finite() && r.d.is_finite() && !r.parallel.iter().all(|&p| p)
                    };
                    let bad: Vec<usize> = (0..case.rays.len())
                        .filter(|&k| {
                            let r = &case.rays[k];
                            if cast(r) {
                                !agree(s.info(), (mesh, r, mode), want(r), got.hits[k])
                            } else {
                                got.hits[k].is_some()
                            }
                        })
                        .collect();
                    let what = format!("{} {} {}", case.name, kind.name(), mode.name());
                    for &k in bad.iter().take(3) {
                        let w = want(&case.rays[k]);
                        let e = w.map(|h| edge_distance(mesh, &case.rays[k], h.prim));
                        eprintln!(
                            "{what}: ray {k} {:?}: want {w:?} (edge distance {e:?}), GPU {:?}",
                            case.rays[k], got.hits[k]
                        );
                    }
                    assert!(bad.is_empty(), "{what}: {} rays differ", bad.len());
                }
            }
            eprintln!(
                "{}: {} rays, {} triangles, {:.1} s",
                case.name,
                case.rays.len(),
                mesh.active.len(),
                t0.elapsed().as_secs_f64()
            );
        }
    });
}
