//! The eight-wide BVH (`--cpu-traversal wide`) gives the scalar BVH traversal's frames: the
//! same primitive and distance in every pixel but on a tie (two triangles hit within a
//! relative 1e-6 of each other, where the two visiting orders may keep either), on every
//! built-in scene, both builds, default, turned and odd-sized views, with and without the
//! skipping rectangle, on both lane sets; the naive caster's hits on random soups and rays
//! (property test); and through `CpuCaster` with its fallbacks.

mod common;

use proptest::prelude::*;
use wattcast::accel::bvh::tile::Lanes;
use wattcast::accel::bvh::wide::WideBvh;
use wattcast::accel::bvh::Bvh;
use wattcast::accel::naive::Naive;
use wattcast::accel::{Accel, BuildParams, Counters, Kind, Method};
use wattcast::base::camera::{Camera, RayGen};
use wattcast::base::geom::{Hit, Ray};
use wattcast::base::intersect::Intersect;
use wattcast::cpu::{self, Caster, CpuOptions, Traversal};
use wattcast::scene::{self, soup, Mesh};

fn params(method: Method, leaf: usize) -> BuildParams {
    BuildParams {
        method,
        sah_leaf_size: leaf,
        ..BuildParams::default()
    }
}

/// `Ok` when `got` is `want`, or a tie: another triangle really hit within a relative 1e-6.
fn agrees(mesh: &Mesh, ray: &Ray, want: Option<Hit>, got: Option<Hit>) -> Result<bool, String> {
    match (want, got) {
        (w, g) if w == g => Ok(false),
        (Some(w), Some(g)) => {
            let tg = Intersect::Mt.hit(ray, &mesh.tris[g.prim as usize]);
            if tg == Some(g.t) && (g.t - w.t).abs() <= 1e-6 * w.t.abs() {
                Ok(true)
            } else {
                Err(format!("want {w:?}, got {g:?}"))
            }
        }
        (w, g) => Err(format!("want {w:?}, got {g:?}")),
    }
}

/// The frame through `wide` against the scalar one, pixel by pixel; returns (hits, ties).
fn same_frames(
    mesh: &Mesh,
    bvh: &Bvh,
    wide: &WideBvh,
    cam: &RayGen,
    opts: &CpuOptions,
) -> (usize, usize) {
    let pool = cpu::pool(Some(2)).unwrap();
    let want = cpu::render_with(bvh, &mesh.tris, cam, &pool, opts);
    let got = cpu::render_frame(Caster::Scalar(wide), &mesh.tris, cam, &pool, opts);
    let (w, g) = (&want.frame, &got.frame);
    let mut ties = 0;
    for k in 0..w.prim.len() {
        let (i, j) = (k as u32 % cam.width, k as u32 / cam.width);
        let hit = |f: &wattcast::base::output::Frame| {
            (f.prim[k] != wattcast::base::geom::MISS).then(|| Hit {
                t: f.depth[k],
                prim: f.prim[k],
            })
        };
        let ray = cam.ray(i, j);
        ties += agrees(mesh, &ray, hit(w), hit(g))
            .unwrap_or_else(|e| panic!("{} {}: pixel ({i}, {j}): {e}", mesh.name, wide.describe()))
            as usize;
    }
    assert_eq!(want.counters.rays, got.counters.rays);
    (g.hits(), ties)
}

#[test]
fn wide_frames_equal_scalar_on_the_builtin_scenes() {
    let mut ties = 0;
    for name in scene::builtin::NAMES {
        let mesh = scene::resolve(name).unwrap();
        for (method, leaf) in [(Method::Faithful, 2), (Method::Sah, 4)] {
            let bvh = Bvh::build_with(&mesh, &params(method, leaf));
            for lanes in [Lanes::Avx2, Lanes::Plain] {
                let wide = WideBvh::with_lanes(&bvh, lanes);
                for (deg, (w, h)) in [(0.0, (128, 128)), (33.0, (203, 117)), (250.0, (37, 23))] {
                    let cam = Camera::default_for(&mesh.bounds)
                        .rotated(deg)
                        .raygen(w, h)
                        .unwrap();
                    let (hits, t) = same_frames(&mesh, &bvh, &wide, &cam, &CpuOptions::faithful());
                    assert!(hits > 0, "{name}: the view shows nothing");
                    ties += t;
                    let skip = CpuOptions::skipping(mesh.bounds);
                    ties += same_frames(&mesh, &bvh, &wide, &cam, &skip).1;
                }
            }
        }
    }
    // Ties are rare: none at all in these views when this test was written.
    assert!(ties <= 10, "{ties} tied pixels");
}

/// Random soups and rays from every side: the naive caster's hit, ties allowed.
fn check_soup(seed: u64, n: usize, size: f32, method: Method) -> Result<(), String> {
    let mesh = soup::soup(seed, n, size);
    let bvh = Bvh::build_with(&mesh, &params(method, 1 + (seed % 4) as usize));
    let naive = Naive::build_with(&mesh, &BuildParams::default());
    for lanes in [Lanes::Avx2, Lanes::Plain] {
        let wide = WideBvh::with_lanes(&bvh, lanes);
        for (k, ray) in soup::rays(seed, 400).iter().enumerate() {
            let want = naive.intersect(ray, &mut Counters::default());
            let got = wide.intersect(ray, &mut Counters::default());
            agrees(&mesh, ray, want, got)
                .map_err(|e| format!("soup {seed} n {n} {method:?} ray {k}: {e}"))?;
        }
    }
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]
    #[test]
    fn random_soups_through_the_wide_bvh_agree_with_naive(
        seed in 0u64..1_000_000, n in 1usize..1500, size in 0.001f32..1.0, sah in any::<bool>()
    ) {
        let method = if sah { Method::Sah } else { Method::Faithful };
        prop_assert!(check_soup(seed, n, size, method).is_ok(), "{:?}", check_soup(seed, n, size, method));
    }
}

/// `CpuCaster` with `wide`: the wide BVH for the BVH built for Möller–Trumbore, the binary
/// traversal for a watertight one, one ray at a time for the other structures, each saying
/// so, every frame the scalar one's.
#[test]
fn the_caster_says_what_runs_wide() {
    common::caster_frames_equal_scalar(Traversal::Wide, |kind, intersect, d| {
        match (kind, intersect) {
            (Kind::Bvh, Intersect::Mt) => assert!(d.starts_with("wide (8-wide BVH"), "{d}"),
            (Kind::Bvh, _) => assert!(d.contains("needs --intersect mt"), "{d}"),
            _ => assert_eq!(d, "scalar (the wide layout is for the BVH)"),
        }
    });
}
