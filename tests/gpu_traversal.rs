//! The GPU traversals beside the thesis' (`--gpu-traversal short-stack`, `ordered`) and the
//! passes the improved mode skips (scissor, no shading pass), on a real OpenGL context
//! (Mesa's llvmpipe in CI):
//!
//! - the short-stack Kd-tree and the ordered BVH give the CPU structures' primitive ids on
//!   every pixel of every built-in scene at 256x256, the same frame with
//!   `--iters-per-pass 8`, and per pixel the loop iterations their CPU decoders count;
//! - scissoring to the scene's screen rectangle gives the unscissored frame bit for bit, at
//!   several distances and for a scene half off screen or behind the camera;
//! - a frame without the shading pass has the same ids, depths and costs.
//!
//! With no EGL device every test skips by the rule of `common::skip`: a loud SKIPPED line,
//! or a failure under CI or `WATTCAST_REQUIRE_GPU=1`.

mod common;

use common::{wattcast, with_gpu};
use glam::DVec3;
use wattcast::accel::bvh::Bvh;
use wattcast::accel::kdtree::KdTree;
use wattcast::accel::{self, BuildParams, Kind};
use wattcast::base::camera::{Camera, RayGen};
use wattcast::base::geom::MISS;
use wattcast::base::output::Frame;
use wattcast::base::reference::Ray64;
use wattcast::gpu::layout::bvh::BvhWalk;
use wattcast::gpu::layout::texels::TexLayout;
use wattcast::gpu::{BvhTraversal, GpuOptions, GpuTarget, KdTraversal};
use wattcast::scene::Mesh;
use wattcast::study::accuracy::{agreement, verdict, Verdict};

fn cpu_frame(mesh: &Mesh, kind: Kind, c: &RayGen) -> Frame {
    let pool = wattcast::cpu::pool(None).unwrap();
    let a = accel::build(kind, mesh, &BuildParams::default());
    wattcast::cpu::render(a.as_ref(), &mesh.tris, c, &pool).frame
}

fn short_stack() -> GpuOptions {
    GpuOptions {
        kd_traversal: KdTraversal::ShortStack,
        ..Default::default()
    }
}

fn ordered() -> GpuOptions {
    GpuOptions {
        bvh_traversal: BvhTraversal::Ordered,
        ..Default::default()
    }
}

/// The first pixel where two arrays differ, for a short failure message.
fn first_diff<T: PartialEq + std::fmt::Debug>(a: &[T], b: &[T]) -> Option<String> {
    if a.len() != b.len() {
        return Some(format!("lengths {} vs {}", a.len(), b.len()));
    }
    let n = a.iter().zip(b).filter(|(x, y)| x != y).count();
    let k = a.iter().zip(b).position(|(x, y)| x != y)?;
    Some(format!(
        "{n} differ, first at {k}: {:?} vs {:?}",
        a[k], b[k]
    ))
}

/// Ids, distances and colours equal bit for bit; costs too where `cost_rect` is `None`,
/// else inside that rectangle, with no cost outside it in `b`.
fn same_frame(what: &str, a: &Frame, b: &Frame, cost_rect: Option<Option<(u32, u32, u32, u32)>>) {
    let bits = |f: &Frame| f.depth.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    for (field, d) in [
        ("primitive ids", first_diff(&a.prim, &b.prim)),
        ("distances", first_diff(&bits(a), &bits(b))),
        ("colours", first_diff(&a.rgba, &b.rgba)),
    ] {
        assert!(d.is_none(), "{what}: {field}: {}", d.unwrap_or_default());
    }
    let w = a.width;
    let inside = |k: usize| match cost_rect {
        None => true,
        Some(None) => false,
        Some(Some((i0, j0, i1, j1))) => {
            let (i, j) = (k as u32 % w, k as u32 / w);
            (i0..i1).contains(&i) && (j0..j1).contains(&j)
        }
    };
    let bad = (0..a.cost.len())
        .filter(|&k| {
            if inside(k) {
                a.cost[k] != b.cost[k]
            } else {
                b.cost[k] != 0
            }
        })
        .count();
    assert_eq!(bad, 0, "{what}: costs differ on {bad} pixels");
}

#[test]
fn new_traversals_give_the_cpu_ids_on_every_pixel_of_every_builtin_scene() {
    with_gpu(|s| {
        for name in wattcast::scene::builtin::NAMES {
            let mesh = wattcast::scene::resolve(name).unwrap();
            let p = BuildParams::default();
            let kd = KdTree::build(&mesh, &p);
            let bvh = Bvh::build(&mesh);
            let c = Camera::default_for(&mesh.bounds).raygen(256, 256).unwrap();
            for (kind, target, opts) in [
                (Kind::Kd, GpuTarget::Kd(&kd), short_stack()),
                (Kind::Bvh, GpuTarget::Bvh(&bvh), ordered()),
            ] {
                let cpu = cpu_frame(&mesh, kind, &c);
                let f = s.render(&mesh, target, &c, &opts).unwrap();
                let same = cpu
                    .prim
                    .iter()
                    .zip(&f.frame.prim)
                    .filter(|(a, b)| a == b)
                    .count();
                eprintln!(
                    "{name} {}: {same} of {} ids equal, {} passes, {:.1} ms",
                    kind.name(),
                    cpu.prim.len(),
                    f.passes,
                    f.wall_ms
                );
                assert_eq!(f.unfinished, 0, "{name} {}", kind.name());
                // Every id the CPU's where the session is bit-exact; elsewhere the agreement
                // rule (study::accuracy::agreement) as for the thesis' traversals.
                let a = agreement(&mesh, &c, &cpu, &f.frame).unwrap();
                match s.info().bit_exact() {
                    true => assert_eq!(same, cpu.prim.len(), "{name} {}", kind.name()),
                    false => assert!(
                        a.share() >= 0.9999 && a.differs <= a.pixels / 10_000,
                        "{name} {}: {a}",
                        kind.name()
                    ),
                }
                // Resumed every 8 iterations: the same frame, after more passes.
                let target = match kind {
                    Kind::Kd => GpuTarget::Kd(&kd),
                    _ => GpuTarget::Bvh(&bvh),
                };
                let eight = GpuOptions {
                    iters_per_pass: 8,
                    ..opts.clone()
                };
                let g = s.render(&mesh, target, &c, &eight).unwrap();
                eprintln!("  --iters-per-pass 8: {} passes", g.passes);
                assert_eq!(g.unfinished, 0);
                assert!(g.passes > f.passes || f.passes == 1 && g.passes == 1);
                same_frame(
                    &format!("{name} {} resumed", kind.name()),
                    &f.frame,
                    &g.frame,
                    None,
                );
            }
        }
    });
}

#[test]
fn the_shaders_count_what_their_cpu_decoders_count() {
    with_gpu(|s| {
        let p = common::root().join("scenes/bun_zipper_res4.ply");
        let mesh = wattcast::scene::load::load_file(&p).unwrap();
        let kd = KdTree::build(&mesh, &BuildParams::default());
        let bvh = Bvh::build(&mesh);
        let kp = wattcast::gpu::layout::kd::pack(&kd, &mesh.tris).unwrap();
        let bp = wattcast::gpu::layout::bvh_ordered::pack(&bvh, &mesh.tris).unwrap();
        let l = TexLayout::new(4096).unwrap();
        let c = Camera::default_for(&mesh.bounds)
            .rotated(30.0)
            .raygen(48, 48)
            .unwrap();
        let fk = s
            .render(&mesh, GpuTarget::Kd(&kd), &c, &short_stack())
            .unwrap();
        let fb = s
            .render(&mesh, GpuTarget::Bvh(&bvh), &c, &ordered())
            .unwrap();
        let exact = s.info().bit_exact();
        let (mut differ, mut counts_equal, mut answers) = (0, 0, 0);
        for j in 0..48 {
            for i in 0..48 {
                let k = (j * 48 + i) as usize;
                let ray = c.ray(i, j);
                let (hk, ck) = kp.intersect_short_stack(l, &ray, 2560);
                let (hb, cb) = bp.intersect(l, &ray, 2560);
                if exact {
                    assert_eq!(fk.frame.cost[k] as u64, ck, "kd pixel ({i}, {j})");
                    assert_eq!(fb.frame.cost[k] as u64, cb, "bvh pixel ({i}, {j})");
                    assert_eq!(fk.frame.prim[k], hk.map_or(MISS, |h| h.prim));
                    assert_eq!(fb.frame.prim[k], hb.map_or(MISS, |h| h.prim));
                    continue;
                }
                // Not bit-exact (float32 rays, perturbed division, a GPU that rounds
                // otherwise): the decoders are the shaders' arithmetic on the CPU's rays,
                // the GPU's rays may differ from them in the last bits, so the ids are
                // judged by the agreement rule and the counts compared in total.
                let r64 = Ray64::from_ray(&ray);
                for (f, h, cost) in [(&fk.frame, hk, ck), (&fb.frame, hb, cb)] {
                    let got = (f.prim[k] != MISS).then(|| (f.prim[k], f.depth[k]));
                    let v = verdict(&mesh, &r64, h.map(|h| (h.prim, h.t)), got);
                    differ += (v == Verdict::Differs) as usize;
                    counts_equal += (f.cost[k] as u64 == cost) as usize;
                    answers += 1;
                }
            }
        }
        if !exact {
            eprintln!(
                "not bit-exact ({}): {differ} of {answers} ids differ from the decoders' by the agreement rule, {counts_equal} counts equal",
                s.info().why_not_bit_exact().unwrap_or_default()
            );
            // As check_frame (tests/gpu.rs) allows float32 rays: none at 48 x 48.
            assert!(
                differ <= answers / 20_000,
                "{differ} of {answers} ids differ"
            );
            // A count changes only where a ray a last bit off the CPU's passes a split
            // plane or box face on the other side: rare.
            assert!(
                counts_equal * 100 >= answers * 99,
                "{counts_equal} of {answers} counts equal"
            );
        }
    });
}

#[test]
fn scissoring_gives_the_same_frame() {
    with_gpu(|s| {
        for name in ["triangle", "toys", "bunny"] {
            let mesh = wattcast::scene::resolve(name).unwrap();
            let p = BuildParams::default();
            let grid = wattcast::accel::grid::Grid::build(&mesh, &p);
            let kd = KdTree::build(&mesh, &p);
            let bvh = Bvh::build(&mesh);
            let base = Camera::default_for(&mesh.bounds);
            let mut views = Vec::new();
            for far in [1.0, 2.0, 4.0] {
                let mut v = base;
                v.eye = v.target + (v.eye - v.target) * far;
                views.push((format!("{far}x away"), v));
            }
            let mut half = base;
            let r = (mesh.bounds.max.as_dvec3() - mesh.bounds.min.as_dvec3()).length();
            half.target += DVec3::new(0.45 * r, 0.0, 0.0);
            half.eye += DVec3::new(0.45 * r, 0.0, 0.0);
            views.push(("half off screen".into(), half));
            let mut behind = base;
            behind.target = behind.eye + (behind.eye - base.target);
            views.push(("looking away".into(), behind));
            for (what, v) in &views {
                let c = v.rotated(20.0).raygen(96, 80).unwrap();
                let mut targets = vec![
                    ("grid", GpuTarget::Grid(&grid), GpuOptions::default()),
                    ("kd", GpuTarget::Kd(&kd), GpuOptions::default()),
                    ("kd short-stack", GpuTarget::Kd(&kd), short_stack()),
                    ("bvh", GpuTarget::Bvh(&bvh), GpuOptions::default()),
                    ("bvh ordered", GpuTarget::Bvh(&bvh), ordered()),
                ];
                if mesh.tris.len() < 20_000 {
                    targets.push(("naive", GpuTarget::Naive, GpuOptions::default()));
                }
                for (sname, target, opts) in targets {
                    let full = s.render(&mesh, clone_target(&target), &c, &opts).unwrap();
                    let cut = s
                        .render(
                            &mesh,
                            target,
                            &c,
                            &GpuOptions {
                                scissor: true,
                                ..opts
                            },
                        )
                        .unwrap();
                    // The same frame; the cost map counts only the rays cast.
                    same_frame(
                        &format!("{name} {sname} {what}"),
                        &full.frame,
                        &cut.frame,
                        Some(c.screen_rect(&mesh.bounds)),
                    );
                    if what == "looking away" {
                        assert_eq!(cut.passes, 0, "{name} {sname}: nothing to trace");
                        assert_eq!(full.frame.hits(), 0);
                    }
                }
            }
        }
    });
}

fn clone_target<'a>(t: &GpuTarget<'a>) -> GpuTarget<'a> {
    match t {
        GpuTarget::Naive => GpuTarget::Naive,
        GpuTarget::Grid(g) => GpuTarget::Grid(g),
        GpuTarget::Kd(k) => GpuTarget::Kd(k),
        GpuTarget::Bvh(b) => GpuTarget::Bvh(b),
        GpuTarget::Raster => GpuTarget::Raster,
    }
}

#[test]
fn without_the_shading_pass_ids_depths_and_costs_stay() {
    with_gpu(|s| {
        let mesh = wattcast::scene::resolve("bunny").unwrap();
        let bvh = Bvh::build(&mesh);
        let c = Camera::default_for(&mesh.bounds).raygen(64, 64).unwrap();
        // Unshaded first, so the normals are not uploaded yet: the pass must not need them.
        let bare = GpuOptions {
            shade: false,
            ..GpuOptions::improved()
        };
        let a = s.render(&mesh, GpuTarget::Bvh(&bvh), &c, &bare).unwrap();
        let b = s
            .render(&mesh, GpuTarget::Bvh(&bvh), &c, &GpuOptions::improved())
            .unwrap();
        assert_eq!(a.frame.prim, b.frame.prim);
        assert_eq!(a.frame.cost, b.frame.cost);
        assert!(a.frame.hits() > 0);
        assert!(a.frame.rgba.chunks(4).all(|p| p == [0, 0, 0, 255]));
        assert!(b.frame.rgba.chunks(4).any(|p| p[0] > 0));
    });
}

/// Not a check: the measurement harness behind the tuned `--iters-per-pass`, the
/// `--structure auto` table and the scissor figures (run with `--ignored --nocapture`).
/// Environment: `MEASURE_SCENES` (bunny,dragon), `MEASURE_SIZES` (512,1024),
/// `MEASURE_ITERS` (2560), `MEASURE_CONFIGS` (grid,kd,kd-ss,bvh,bvh-o,naive),
/// `MEASURE_AWAY` (1: distances from the default view, times), `MEASURE_SCISSOR` (0/1),
/// `MEASURE_REPS` (3). Prints one line per cell: the fastest of the repetitions after one
/// unmeasured frame, and their median.
#[test]
#[ignore]
fn measure() {
    let var = |k: &str, d: &str| std::env::var(k).unwrap_or_else(|_| d.to_string());
    let list = |k: &str, d: &str| -> Vec<String> {
        var(k, d).split(',').map(|s| s.trim().to_string()).collect()
    };
    let reps: usize = var("MEASURE_REPS", "3").parse().unwrap();
    with_gpu(|s| {
        eprintln!("renderer: {}", s.renderer());
        for name in list("MEASURE_SCENES", "bunny,dragon") {
            // "soup:N": N random triangles of the unit cube (the naive threshold).
            let mesh = match name.strip_prefix("soup:") {
                Some(n) => wattcast::scene::soup::soup(1, n.parse().unwrap(), 0.3),
                None => wattcast::scene::resolve(&name).unwrap(),
            };
            let p = BuildParams::default();
            let grid = wattcast::accel::grid::Grid::build(&mesh, &p);
            let kd = KdTree::build(&mesh, &p);
            let bvh = Bvh::build(&mesh);
            for size in list("MEASURE_SIZES", "512,1024") {
                let n: u32 = size.parse().unwrap();
                for away in list("MEASURE_AWAY", "1") {
                    let away: f64 = away.parse().unwrap();
                    let mut v = Camera::default_for(&mesh.bounds);
                    v.eye = v.target + (v.eye - v.target) * away;
                    let c = v.raygen(n, n).unwrap();
                    let rect = c.screen_rect(&mesh.bounds);
                    let cover = rect.map_or(0.0, |(i0, j0, i1, j1)| {
                        ((i1 - i0) * (j1 - j0)) as f64 / (n * n) as f64
                    });
                    for scissor in list("MEASURE_SCISSOR", "0") {
                        for cfg in list("MEASURE_CONFIGS", "grid,kd,kd-ss,bvh,bvh-o") {
                            for iters in list("MEASURE_ITERS", "2560") {
                                let opts = GpuOptions {
                                    iters_per_pass: iters.parse().unwrap(),
                                    scissor: scissor == "1",
                                    kd_traversal: if cfg == "kd-ss" {
                                        KdTraversal::ShortStack
                                    } else {
                                        KdTraversal::Restart
                                    },
                                    bvh_traversal: if cfg == "bvh-o" {
                                        BvhTraversal::Ordered
                                    } else {
                                        BvhTraversal::Escape
                                    },
                                    ..Default::default()
                                };
                                let target = || match cfg.as_str() {
                                    "grid" => GpuTarget::Grid(&grid),
                                    "kd" | "kd-ss" => GpuTarget::Kd(&kd),
                                    "bvh" | "bvh-o" => GpuTarget::Bvh(&bvh),
                                    "naive" => GpuTarget::Naive,
                                    _ => panic!("MEASURE_CONFIGS: unknown {cfg}"),
                                };
                                let f = s.render(&mesh, target(), &c, &opts).unwrap();
                                let mut ms: Vec<f64> = (0..reps)
                                    .map(|_| s.render(&mesh, target(), &c, &opts).unwrap().wall_ms)
                                    .collect();
                                ms.sort_by(f64::total_cmp);
                                println!(
                                    "{name} {n} away {away} cover {cover:.4} hits {} scissor {scissor} {cfg} iters {iters}: passes {} unfinished {} min {:.1} ms median {:.1} ms {:.3} Mrays/s",
                                    f.frame.hits(),
                                    f.passes,
                                    f.unfinished,
                                    ms[0],
                                    ms[ms.len() / 2],
                                    (n * n) as f64 / ms[0] / 1e3
                                );
                            }
                        }
                    }
                }
            }
        }
    });
}

/// `wattcast render --scene <scene> --structure auto --size 16x16 --json`, which must succeed:
/// its JSON.
fn render_auto(scene: &str) -> serde_json::Value {
    let out = wattcast(&[
        "render",
        "--scene",
        scene,
        "--structure",
        "auto",
        "--size",
        "16x16",
        "--json",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

#[test]
fn structure_auto_says_what_it_picked_and_why() {
    let r = render_auto("triangle");
    assert_eq!(r["structure"], "naive");
    assert!(r["structure_auto"]
        .as_str()
        .unwrap()
        .starts_with("naive: 1 triangles"));
    let r = render_auto("toys");
    assert_eq!(r["structure"], "bvh");
    assert!(r["structure_auto"].as_str().unwrap().contains("CPU"));
}

#[test]
fn a_gpu_traversal_for_another_structure_is_a_one_line_error() {
    for (args, want) in [
        (
            &["--structure", "grid", "--gpu-traversal", "ordered"][..],
            "--gpu-traversal ordered: none of these is a traversal of --structure grid",
        ),
        (
            &["--structure", "kd", "--gpu-traversal", "stack"][..],
            "invalid value 'stack' for '--gpu-traversal <GPU_TRAVERSAL>'",
        ),
    ] {
        let mut a = vec![
            "render", "--unit", "gpu", "--scene", "triangle", "--size", "8x8",
        ];
        a.extend_from_slice(args);
        let out = wattcast(&a);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{err}");
        assert!(err.contains(want), "{err}");
        assert_eq!(err.trim().lines().count(), 1, "{err}");
    }
}
