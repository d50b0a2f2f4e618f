//! `--gpu-tiles` (thesis section 7.1, after Purcell et al.): the fragment pipeline's quad
//! cut into N x N tiles, each with its own traversal, mark passes and occlusion query,
//! gives the one quad's frame bit for bit: ids, depths, costs and shade, its pass count
//! and its unfinished rays, on every built-in scene and structure, scissored or not, with
//! and without a query lag. GPU tests: one context at a time, skipped (failed under CI)
//! without one.

mod common;

use common::with_gpu;
use wattcast::accel::bvh::Bvh;
use wattcast::accel::grid::Grid;
use wattcast::accel::kdtree::KdTree;
use wattcast::accel::{BuildParams, Kind};
use wattcast::base::camera::{Camera, RayGen};
use wattcast::base::error::Error;
use wattcast::gpu::{GpuFrame, GpuOptions, GpuSession, GpuTarget};
use wattcast::scene::{self, Mesh};

fn cam(mesh: &Mesh, w: u32, h: u32) -> RayGen {
    Camera::default_for(&mesh.bounds).raygen(w, h).unwrap()
}

struct Built {
    grid: Grid,
    kd: KdTree,
    bvh: Bvh,
}

impl Built {
    fn new(mesh: &Mesh) -> Built {
        let p = BuildParams::default();
        Built {
            grid: Grid::build(mesh, &p),
            kd: KdTree::build_with(mesh, &p),
            bvh: Bvh::build_with(mesh, &p),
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

/// Assert that `b` is `a`'s frame bit for bit, with its passes and unfinished rays.
fn same(a: &GpuFrame, b: &GpuFrame, what: &str) {
    assert_eq!(a.passes, b.passes, "{what}: passes");
    assert_eq!(a.unfinished, b.unfinished, "{what}: unfinished");
    assert!(a.frame.prim == b.frame.prim, "{what}: ids");
    let bits = |f: &GpuFrame| {
        f.frame
            .depth
            .iter()
            .map(|d| d.to_bits())
            .collect::<Vec<_>>()
    };
    assert!(bits(a) == bits(b), "{what}: depths");
    assert!(a.frame.cost == b.frame.cost, "{what}: costs");
    assert!(a.frame.rgba == b.frame.rgba, "{what}: shade");
}

/// One scene's frames: per structure and scissor setting, the one quad against 2, 3 and 7
/// tiles, and 3 and 7 with a query lag of 2. Few iterations per pass (the naive caster's
/// default), so that the tiles finish after different numbers of passes.
fn check_scene(s: &mut GpuSession, name: &str, size: u32) {
    let mesh = scene::resolve(name).unwrap();
    let built = Built::new(&mesh);
    let c = cam(&mesh, size, size);
    for kind in Kind::ALL {
        let iters = if kind == Kind::Naive { 2560 } else { 16 };
        for scissor in [false, true] {
            let base = GpuOptions {
                iters_per_pass: iters,
                scissor,
                ..Default::default()
            };
            let a = s.render(&mesh, built.target(kind), &c, &base).unwrap();
            for (tiles, query_lag) in [(2, 0), (3, 0), (7, 0), (3, 2), (7, 2)] {
                let o = GpuOptions {
                    tiles,
                    query_lag,
                    ..base
                };
                let b = s.render(&mesh, built.target(kind), &c, &o).unwrap();
                let what = format!(
                    "{name} {} scissor {scissor} tiles {tiles} lag {query_lag}",
                    kind.name()
                );
                same(&a, &b, &what);
                assert!(b.idle_passes <= query_lag * tiles * tiles, "{what}");
            }
        }
    }
}

#[test]
fn tiles_give_the_one_quad_s_frame_on_the_small_scenes() {
    with_gpu(|s| {
        for name in ["triangle", "toys"] {
            check_scene(s, name, 128);
        }
    });
}

#[test]
fn tiles_give_the_one_quad_s_frame_on_the_scanned_scenes() {
    with_gpu(|s| {
        for name in ["dragon", "bunny", "complex"] {
            check_scene(s, name, 96);
        }
    });
}

/// A tile count outside 1 to 64 is bad input, named.
#[test]
fn tiles_out_of_range_are_refused() {
    with_gpu(|s| {
        let mesh = scene::resolve("triangle").unwrap();
        let c = cam(&mesh, 8, 8);
        for tiles in [0, 65, 1000] {
            let o = GpuOptions {
                tiles,
                ..Default::default()
            };
            match s.render(&mesh, GpuTarget::Naive, &c, &o) {
                Err(Error::Input(m)) => assert!(m.contains("--gpu-tiles"), "{m}"),
                other => panic!("tiles {tiles}: {:?}", other.map(|f| f.passes)),
            }
        }
        let o = GpuOptions {
            tiles: 64,
            ..Default::default()
        };
        s.render(&mesh, GpuTarget::Naive, &c, &o).unwrap();
    });
}

/// Cut off by `--max-passes`, the tiles leave the one quad's rays unfinished, no more: each
/// tile's mark pass counts only its own rays (its draws are scissored to it).
#[test]
fn tiles_count_only_their_own_rays() {
    with_gpu(|s| {
        let mesh = scene::resolve("toys").unwrap();
        let bvh = Bvh::build_with(&mesh, &BuildParams::default());
        let c = cam(&mesh, 64, 64);
        let base = GpuOptions {
            iters_per_pass: 8,
            max_passes: 2,
            ..Default::default()
        };
        let a = s.render(&mesh, GpuTarget::Bvh(&bvh), &c, &base).unwrap();
        assert!(
            a.unfinished > 0 && a.passes == 2,
            "{} unfinished",
            a.unfinished
        );
        for tiles in [2, 5] {
            let o = GpuOptions { tiles, ..base };
            let b = s.render(&mesh, GpuTarget::Bvh(&bvh), &c, &o).unwrap();
            same(&a, &b, &format!("toys bvh cut at 2 passes, tiles {tiles}"));
            assert_eq!(b.unfinished_px, a.unfinished_px);
        }
    });
}

/// The frame time of 1, 2, 4 and 8 tiles per side on every built-in scene at 512 x 512,
/// BVH, the improved options: interleaved rounds, medians of the GPU time (and of the
/// wall time) printed as a table. A measurement, not a check:
/// `cargo test --release --test gpu_tiles -- --ignored --nocapture`.
#[test]
#[ignore]
fn measure_tiles_frame_time() {
    const ROUNDS: usize = 7;
    with_gpu(|s| {
        println!("scene     tiles  gpu_ms(median)  wall_ms(median)  vs 1 tile  passes");
        for name in scene::builtin::NAMES {
            let mesh = scene::resolve(name).unwrap();
            let bvh = Bvh::build_with(&mesh, &BuildParams::default());
            let c = cam(&mesh, 512, 512);
            let counts = [1u32, 2, 4, 8];
            let opts = |tiles| GpuOptions {
                tiles,
                ..GpuOptions::improved()
            };
            let mut times = vec![(Vec::new(), Vec::new(), 0); counts.len()];
            for &n in &counts {
                s.render(&mesh, GpuTarget::Bvh(&bvh), &c, &opts(n)).unwrap();
            }
            for _ in 0..ROUNDS {
                for (k, &n) in counts.iter().enumerate() {
                    let f = s.render(&mesh, GpuTarget::Bvh(&bvh), &c, &opts(n)).unwrap();
                    times[k].0.push(f.gpu_ms.unwrap_or(f.wall_ms));
                    times[k].1.push(f.wall_ms);
                    times[k].2 = f.passes;
                }
            }
            let median = |v: &mut Vec<f64>| {
                v.sort_by(f64::total_cmp);
                v[v.len() / 2]
            };
            let one = median(&mut times[0].0.clone());
            for (k, &n) in counts.iter().enumerate() {
                let (g, w) = (median(&mut times[k].0), median(&mut times[k].1));
                println!(
                    "{name:<9} {n:>5}  {g:>14.1}  {w:>15.1}  {:>9.2}  {}",
                    g / one,
                    times[k].2
                );
            }
        }
    });
}
