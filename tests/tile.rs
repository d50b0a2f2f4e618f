//! The tile traversal (`--cpu-traversal tile`) gives the scalar BVH traversal's frames
//! pixel for pixel (primitive id, distance bit for bit, shade) on every built-in scene,
//! with both builds, default and turned views, odd sizes whose tiles the border cuts, with
//! and without the skipping rectangle, on each lane set (AVX-512, AVX2, portable), and
//! through `CpuCaster` with its fallbacks.

mod common;

use wattcast::accel::bvh::tile::{Lanes, TileBvh};
use wattcast::accel::bvh::Bvh;
use wattcast::accel::{BuildParams, Kind, Method};
use wattcast::base::camera::{Camera, RayGen};
use wattcast::base::intersect::Intersect;
use wattcast::cpu::{self, Caster, CpuOptions, Traversal};
use wattcast::scene::{self, Mesh};

fn params(method: Method, leaf: usize) -> BuildParams {
    BuildParams {
        method,
        sah_leaf_size: leaf,
        ..BuildParams::default()
    }
}

/// The frame through `tiles` equals the scalar one in every pixel; returns its hits.
fn same_frames(
    mesh: &Mesh,
    tiles: &TileBvh,
    cam: &RayGen,
    opts: &CpuOptions,
    threads: usize,
) -> usize {
    let pool = cpu::pool(Some(threads)).unwrap();
    let want = cpu::render_with(tiles.structure(), &mesh.tris, cam, &pool, opts);
    let got = cpu::render_frame(Caster::Tile(tiles), &mesh.tris, cam, &pool, opts);
    let (w, g) = (&want.frame, &got.frame);
    for k in 0..w.prim.len() {
        assert_eq!(
            (w.prim[k], w.depth[k].to_bits()),
            (g.prim[k], g.depth[k].to_bits()),
            "{} {}: pixel ({}, {}) differs",
            mesh.name,
            tiles.describe(),
            k as u32 % cam.width,
            k as u32 / cam.width
        );
    }
    assert!(w.rgba == g.rgba, "{}: shades differ", mesh.name);
    assert_eq!(want.counters.rays, got.counters.rays);
    g.hits()
}

#[test]
fn tiles_equal_scalar_on_the_builtin_scenes() {
    for name in scene::builtin::NAMES {
        let mesh = scene::resolve(name).unwrap();
        for (method, leaf) in [(Method::Faithful, 2), (Method::Sah, 4)] {
            let bvh = Bvh::build_with(&mesh, &params(method, leaf));
            for lanes in [Lanes::Avx512, Lanes::Avx2, Lanes::Plain] {
                let tiles = TileBvh::with_lanes(&bvh, lanes);
                for (deg, (w, h)) in [(0.0, (128, 128)), (33.0, (203, 117)), (250.0, (37, 23))] {
                    let cam = Camera::default_for(&mesh.bounds)
                        .rotated(deg)
                        .raygen(w, h)
                        .unwrap();
                    let hits = same_frames(&mesh, &tiles, &cam, &CpuOptions::faithful(), 2);
                    assert!(hits > 0, "{name}: the view shows nothing");
                    same_frames(&mesh, &tiles, &cam, &CpuOptions::skipping(mesh.bounds), 1);
                }
            }
        }
    }
}

#[test]
fn threads_do_not_change_tile_frames() {
    let mesh = scene::resolve("dragon").unwrap();
    let bvh = Bvh::build_with(&mesh, &params(Method::Sah, 4));
    let tiles = TileBvh::new(&bvh);
    let cam = Camera::default_for(&mesh.bounds)
        .rotated(10.0)
        .raygen(160, 99)
        .unwrap();
    let render = |threads| {
        let pool = cpu::pool(Some(threads)).unwrap();
        let opts = CpuOptions::faithful();
        cpu::render_frame(Caster::Tile(&tiles), &mesh.tris, &cam, &pool, &opts)
    };
    let (one, two) = (render(1), render(2));
    assert!(one.frame.prim == two.frame.prim && one.frame.cost == two.frame.cost);
    assert_eq!(one.counters, two.counters);
}

/// `CpuCaster` with `tile`: tiles for the BVH (both tests: watertight ray by ray), packets
/// for the Kd-tree, one ray at a time for the grid and the naive caster, each saying so.
#[test]
fn the_caster_says_what_runs_tiles() {
    common::caster_frames_equal_scalar(Traversal::Tile, |kind, intersect, d| {
        match (kind, intersect) {
            (Kind::Bvh, Intersect::Mt) => assert!(d.starts_with("tile"), "{d}"),
            (Kind::Bvh, _) => assert!(d.starts_with("scalar (tiles need"), "{d}"),
            (Kind::Kd, _) => assert!(d.contains("packet") || d.starts_with("scalar"), "{d}"),
            _ => assert_eq!(d, "scalar (tiles are for the BVH)"),
        }
    });
}
