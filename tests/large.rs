//! Scenes of any size (issue 13, "any size"):
//!
//! - a 2M-triangle scene (the Stanford dragon instanced 42 times) built and rendered at
//!   64 x 64 on every CPU structure and build (scalar and packet traversals) and on every
//!   GPU structure and traversal and the raster baseline, each frame's primitive ids
//!   checked against the CPU BVH's. The naive casters (4096 rays through 2M triangles
//!   would take minutes) cast 16 of the frame's rays instead, 12 that hit and 4 that miss.
//!   The faithful Kd-tree stores more than 2^24 triangle texels, so the GPU Kd-tree and
//!   its CPU decoder run on the bit coding of indices with real indices beyond 2^24;
//! - every GPU configuration with every index stored as bits (`GpuOptions::index_bits`)
//!   gives the thesis' float coding's frame bit for bit on three built-in scenes, also in
//!   many short passes, so that the states' and hit records' coding round-trips too.
//!
//! With no EGL device the GPU parts skip by the rule of `common::with_gpu`.

mod common;

use common::with_gpu;
use std::time::Instant;
use wattcast::accel::{BuildParams, Built, Counters, Kind, Method};
use wattcast::base::camera::{Camera, RayGen};
use wattcast::base::geom::{Ray, Triangle, Vec3, MISS};
use wattcast::base::intersect::moller_trumbore;
use wattcast::base::output::Frame;
use wattcast::cpu::{CpuCaster, CpuOptions, Traversal};
use wattcast::gpu::layout::texels::{IndexCoding, TexLayout, INDEX_LIMIT};
use wattcast::gpu::{BvhTraversal, GpuFrame, GpuOptions, GpuTarget, KdTraversal};
use wattcast::scene::Mesh;

/// Copies of the dragon in the 2M-triangle scene: 42 x 47,794 = 2,007,348 triangles.
const COPIES: usize = 42;

/// The dragon `copies` times, in rows of 7 side by side in the x-y plane (facing the
/// default camera), each copy's primitive ids after the previous copy's.
fn dragons(copies: usize) -> Mesh {
    let dragon = wattcast::scene::resolve("dragon").expect("the dragon loads");
    let ext = dragon.bounds.max - dragon.bounds.min;
    let mut tris = Vec::with_capacity(copies * dragon.tris.len());
    for k in 0..copies {
        let at = Vec3::new((k % 7) as f32 * ext.x, (k / 7) as f32 * ext.y, 0.0);
        tris.extend(
            dragon
                .tris
                .iter()
                .map(|t| Triangle::new(t.v[0] + at, t.v[1] + at, t.v[2] + at)),
        );
    }
    Mesh::new("dragons", format!("the Stanford dragon x {copies}"), tris)
        .expect("the instanced mesh assembles")
}

/// Whether `got` is `want`'s primitive, or a tie: another primitive that `ray` really hits
/// at exactly `want`'s distance `t`.
fn same_or_tie(mesh: &Mesh, ray: &Ray, (want, t): (u32, f32), got: u32) -> bool {
    want == got
        || (want != MISS
            && got != MISS
            && moller_trumbore(ray, &mesh.tris[got as usize]) == Some(t))
}

/// Pixels of `got` whose primitive is not `want`'s and not a tie.
fn wrong_ids(mesh: &Mesh, c: &RayGen, want: &Frame, got: &Frame) -> usize {
    let w = want.width;
    (0..want.prim.len())
        .filter(|&k| {
            let ray = c.ray(k as u32 % w, k as u32 / w);
            !same_or_tie(mesh, &ray, (want.prim[k], want.depth[k]), got.prim[k])
        })
        .count()
}

/// Raster agreement: the pixels where the raster baseline's triangle is one that the
/// pixel's ray really meets within 0.1 % of the ray caster's distance (the caster's own
/// triangle, or one coincident with it), or where both miss.
fn raster_agreement(mesh: &Mesh, c: &RayGen, ray: &Frame, raster: &Frame) -> f64 {
    let w = ray.width;
    let ok = (0..ray.prim.len())
        .filter(|&k| match (ray.prim[k], raster.prim[k]) {
            (MISS, MISS) => true,
            (MISS, _) | (_, MISS) => false,
            (_, b) => {
                let r = c.ray(k as u32 % w, k as u32 / w);
                let t = ray.depth[k];
                moller_trumbore(&r, &mesh.tris[b as usize])
                    .is_some_and(|u| (u - t).abs() <= 1e-3 * t)
            }
        })
        .count();
    ok as f64 / ray.prim.len() as f64
}

fn params(method: Method) -> BuildParams {
    BuildParams {
        method,
        ..Default::default()
    }
}

/// `Built::new` of `kind` over `mesh`, timed on stderr.
fn build(kind: Kind, method: Method, mesh: &Mesh) -> Built {
    let t = Instant::now();
    let b = Built::new(kind, mesh, &params(method));
    eprintln!(
        "  build {} {}: {:.1} s",
        kind.name(),
        method.name(),
        t.elapsed().as_secs_f64()
    );
    b
}

/// The CPU frame of `built` through `traversal` (nothing skipped).
fn cpu_frame(built: &Built, traversal: Traversal, mesh: &Mesh, c: &RayGen) -> Frame {
    let pool = wattcast::cpu::pool(None).unwrap();
    let caster = CpuCaster::new(built, traversal);
    wattcast::cpu::render_frame(
        caster.caster(),
        &mesh.tris,
        c,
        &pool,
        &CpuOptions::faithful(),
    )
    .frame
}

/// The structures the GPU casts the 2M scene with (the thesis' builds).
struct GpuBuilt {
    grid: Built,
    kd: Built,
    bvh: Built,
}

/// The naive casters' rays (4096 rays through 2M triangles each would take minutes): the
/// first 12 pixels of `want` that hit and the first 4 that miss, with `want`'s answers.
fn naive_rays(c: &RayGen, want: &Frame) -> Vec<(Ray, (u32, f32))> {
    let pixel = |k: usize| {
        (
            c.ray(k as u32 % c.width, k as u32 / c.width),
            (want.prim[k], want.depth[k]),
        )
    };
    let hit: Vec<usize> = (0..want.prim.len())
        .filter(|&k| want.prim[k] != MISS)
        .take(12)
        .collect();
    let miss = (0..want.prim.len())
        .filter(|&k| want.prim[k] == MISS)
        .take(4);
    hit.into_iter().chain(miss).map(pixel).collect()
}

/// Every CPU structure and build on `mesh` at `c` against the faithful BVH's `want` (the
/// naive caster on [`naive_rays`]); the thesis' builds kept for the GPU.
fn check_cpu(mesh: &Mesh, c: &RayGen, want: &Frame) -> GpuBuilt {
    let naive = build(Kind::Naive, Method::Faithful, mesh);
    let t = Instant::now();
    for (ray, w) in naive_rays(c, want) {
        let hit = naive.accel().intersect(&ray, &mut Counters::default());
        let got = hit.map_or(MISS, |h| h.prim);
        assert!(same_or_tie(mesh, &ray, w, got), "cpu naive: {got} vs {w:?}");
    }
    eprintln!("  cpu naive, 16 rays: {:.1} s", t.elapsed().as_secs_f64());
    let mut kept = Vec::new();
    for (kind, method) in Kind::BUILDS {
        if kind == Kind::Naive {
            continue;
        }
        let built = build(kind, method, mesh);
        let t = Instant::now();
        for traversal in [Traversal::Scalar, Traversal::Packet] {
            let f = cpu_frame(&built, traversal, mesh, c);
            let what = format!("cpu {} {} {traversal:?}", kind.name(), method.name());
            assert_eq!(wrong_ids(mesh, c, want, &f), 0, "{what}");
        }
        eprintln!(
            "  cpu {} {} frames: {:.1} s",
            kind.name(),
            method.name(),
            t.elapsed().as_secs_f64()
        );
        if method == Method::Faithful {
            kept.push(built);
        }
    }
    let mut kept = kept.into_iter();
    let (grid, kd, bvh) = (kept.next(), kept.next(), kept.next());
    GpuBuilt {
        grid: grid.expect("grid"),
        kd: kd.expect("kd"),
        bvh: bvh.expect("bvh"),
    }
}

/// The faithful Kd-tree's packing has indices beyond 2^24 and so the bit coding; its CPU
/// decoder (the shaders' state machine) gives the BVH's ids on a sample of pixels.
fn check_kd_decoder(mesh: &Mesh, kd: &Built, c: &RayGen, want: &Frame) {
    let Built::Kd(tree) = kd else {
        panic!("a kd-tree")
    };
    let t = Instant::now();
    let p = wattcast::gpu::layout::kd::pack(tree, &mesh.tris).unwrap();
    eprintln!(
        "  kd-tree: {} nodes, {} triangle texels ({:.1} s to pack)",
        p.nodes.len(),
        p.tris.len(),
        t.elapsed().as_secs_f64()
    );
    assert!(p.tris.len() > INDEX_LIMIT, "{} texels", p.tris.len());
    assert_eq!(p.tris.coding, IndexCoding::Bits);
    let l = TexLayout::new(4096).unwrap();
    let mut hits = 0;
    for k in (0..want.prim.len()).step_by(5) {
        let (i, j) = (k as u32 % c.width, k as u32 / c.width);
        let ray = c.ray(i, j);
        let (hit, _) = p.intersect(l, &ray, 2560);
        let got = hit.map_or(MISS, |h| h.prim);
        let ok = same_or_tie(mesh, &ray, (want.prim[k], want.depth[k]), got);
        assert!(
            ok,
            "kd decoder, pixel ({i}, {j}): {got} vs {}",
            want.prim[k]
        );
        hits += hit.is_some() as usize;
    }
    assert!(hits > 100, "{hits} sampled pixels hit");
}

/// Every GPU structure and traversal on `mesh` against `want`, and the raster baseline;
/// each structure's layout in a session of its own, so that the driver holds one
/// structure's textures at a time. The naive caster casts [`naive_rays`].
fn check_all_gpu(mesh: &Mesh, b: &GpuBuilt, c: &RayGen, want: &Frame) {
    with_gpu(|s| {
        let t = Instant::now();
        let rays = naive_rays(c, want);
        let opts = GpuOptions {
            iters_per_pass: 1 << 22,
            ..Default::default()
        };
        let only: Vec<Ray> = rays.iter().map(|r| r.0).collect();
        let got = s.trace_rays(mesh, GpuTarget::Naive, &only, &opts).unwrap();
        for ((ray, w), hit) in rays.iter().zip(&got.hits) {
            let got = hit.map_or(MISS, |h| h.prim);
            assert!(same_or_tie(mesh, ray, *w, got), "gpu naive: {got} vs {w:?}");
        }
        eprintln!("  gpu naive, 16 rays: {:.1} s", t.elapsed().as_secs_f64());
    });
    let with = |kd_traversal, bvh_traversal| GpuOptions {
        kd_traversal,
        bvh_traversal,
        ..Default::default()
    };
    let thesis = with(KdTraversal::Restart, BvhTraversal::Escape);
    let groups: [(&Built, &[(&str, GpuOptions)]); 4] = [
        (&b.grid, &[("gpu grid", thesis.clone())]),
        (
            &b.kd,
            &[
                ("gpu kd restart", thesis.clone()),
                (
                    "gpu kd short-stack",
                    with(KdTraversal::ShortStack, BvhTraversal::Escape),
                ),
            ],
        ),
        (&b.bvh, &[("gpu bvh escape", thesis.clone())]),
        (
            &b.bvh,
            &[(
                "gpu bvh ordered",
                with(KdTraversal::Restart, BvhTraversal::Ordered),
            )],
        ),
    ];
    for (built, configs) in groups {
        with_gpu(|s| {
            for (what, opts) in configs {
                let t = Instant::now();
                let f = s.render(mesh, GpuTarget::from(built), c, opts).unwrap();
                assert_eq!(f.unfinished, 0, "{what}");
                assert_eq!(wrong_ids(mesh, c, want, &f.frame), 0, "{what}");
                eprintln!("  {what}: {:.1} s", t.elapsed().as_secs_f64());
            }
        });
    }
    with_gpu(|s| {
        let t = Instant::now();
        let f = s.render(mesh, GpuTarget::Raster, c, &thesis).unwrap();
        let a = raster_agreement(mesh, c, want, &f.frame);
        eprintln!(
            "  raster: ids agree on {a:.4} ({:.1} s)",
            t.elapsed().as_secs_f64()
        );
        assert!(a >= 0.97, "raster ids agree on {a}");
    });
}

/// 2M triangles on every CPU structure and build, every GPU structure and traversal and
/// the raster baseline.
#[test]
fn two_million_triangles_render_on_every_structure_and_unit() {
    let t0 = Instant::now();
    let mesh = dragons(COPIES);
    assert!(mesh.tris.len() > 2_000_000, "{}", mesh.tris.len());
    let c = Camera::default_for(&mesh.bounds).raygen(64, 64).unwrap();
    eprintln!(
        "{} triangles ({:.1} s)",
        mesh.tris.len(),
        t0.elapsed().as_secs_f64()
    );
    // The reference: the thesis' BVH, one ray at a time.
    let want = cpu_frame(
        &build(Kind::Bvh, Method::Faithful, &mesh),
        Traversal::Scalar,
        &mesh,
        &c,
    );
    let hits = want.prim.iter().filter(|&&p| p != MISS).count();
    assert!(hits > 500, "{hits} of 4096 pixels hit the scene");
    let b = check_cpu(&mesh, &c, &want);
    check_kd_decoder(&mesh, &b.kd, &c, &want);
    check_all_gpu(&mesh, &b, &c, &want);
    eprintln!("total {:.1} s", t0.elapsed().as_secs_f64());
}

/// A GPU configuration of [`indices_as_bits_give_the_thesis_frames`]: the naive caster,
/// the raster baseline, or structure `k` of the built ones, with its options.
enum Config {
    Naive,
    Raster,
    Built(usize, GpuOptions),
}

impl Config {
    /// What it casts with, over `built` (grid, Kd-tree, BVH), and its options.
    fn target<'a>(&self, built: &'a [Built; 3]) -> (GpuTarget<'a>, GpuOptions) {
        match self {
            Config::Naive => (GpuTarget::Naive, GpuOptions::default()),
            Config::Raster => (GpuTarget::Raster, GpuOptions::default()),
            Config::Built(k, o) => (GpuTarget::from(&built[*k]), o.clone()),
        }
    }
}

/// Every GPU configuration: each traversal, both ray–triangle tests of the thesis'
/// traversals, the raster baseline, and the naive caster where it is cheap.
fn configs(naive: bool) -> Vec<(String, Config)> {
    use wattcast::base::intersect::Intersect;
    let mut v = Vec::new();
    if naive {
        v.push(("naive".to_string(), Config::Naive));
    }
    v.push(("raster".to_string(), Config::Raster));
    for intersect in Intersect::ALL {
        for (k, name) in ["grid", "kd", "bvh"].iter().enumerate() {
            let opts = GpuOptions {
                intersect,
                ..Default::default()
            };
            v.push((format!("{name} {intersect:?}"), Config::Built(k, opts)));
        }
    }
    let ss = GpuOptions {
        kd_traversal: KdTraversal::ShortStack,
        ..Default::default()
    };
    let ordered = GpuOptions {
        bvh_traversal: BvhTraversal::Ordered,
        ..Default::default()
    };
    v.push(("kd short-stack".to_string(), Config::Built(1, ss)));
    v.push(("bvh ordered".to_string(), Config::Built(2, ordered)));
    v
}

/// `a` and `b` are the same frame: every id, distance (bit for bit), cost and grey level.
fn assert_same(a: &GpuFrame, b: &GpuFrame, at: &str) {
    let bits = |d: &[f32]| d.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    assert_eq!(a.frame.prim, b.frame.prim, "{at}: ids");
    assert_eq!(bits(&a.frame.depth), bits(&b.frame.depth), "{at}: depths");
    assert_eq!(a.frame.cost, b.frame.cost, "{at}: costs");
    assert_eq!(a.frame.rgba, b.frame.rgba, "{at}: shading");
    assert_eq!((a.passes, a.unfinished), (b.passes, b.unfinished), "{at}");
}

/// Every GPU configuration gives the same frame with indices stored as bits as with the
/// thesis' floats, on built-in scenes, in one pass and in many short ones (7 loop
/// iterations each, 997 for the naive caster), so that the states' coding round-trips.
#[test]
fn indices_as_bits_give_the_thesis_frames() {
    with_gpu(|s| {
        for name in ["triangle", "toys", "bunny"] {
            let mesh = wattcast::scene::resolve(name).unwrap();
            let p = BuildParams::default();
            let built = [Kind::Grid, Kind::Kd, Kind::Bvh].map(|k| Built::new(k, &mesh, &p));
            let c = Camera::default_for(&mesh.bounds)
                .rotated(30.0)
                .raygen(48, 40)
                .unwrap();
            let (mut frames, mut hits) = (0, 0);
            for (what, config) in configs(mesh.active.len() <= 20_000) {
                for iters in [2560, 7] {
                    let naive = matches!(config, Config::Naive);
                    let (target, base) = config.target(&built);
                    let opts = GpuOptions {
                        iters_per_pass: if naive && iters < 100 { 997 } else { iters },
                        ..base
                    };
                    let f = s.render(&mesh, target, &c, &opts).unwrap();
                    let bits = GpuOptions {
                        index_bits: true,
                        ..opts
                    };
                    let b = s.render(&mesh, config.target(&built).0, &c, &bits).unwrap();
                    assert_same(
                        &f,
                        &b,
                        &format!("{name} {what}, {iters} iterations per pass"),
                    );
                    frames += 2;
                    hits = hits.max(f.frame.prim.iter().filter(|&&p| p != MISS).count());
                }
            }
            eprintln!("{name}: {frames} frames the same in both codings ({hits} pixels hit)");
            assert!(hits > 0);
        }
    });
}
