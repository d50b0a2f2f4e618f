//! Scales: tiny triangles far from the origin, a soup scaled from 1e-12 to 1e12, a soup
//! stretched along one axis and one huge triangle beside small ones, where float32's range
//! and precision run out.

use super::shapes::{aimed, tiny_tri};
use super::{Case, Check, Gen, Must};
use crate::base::geom::{Ray, Triangle, Vec3};
use crate::scene::{soup, Mesh};

/// `tiny-at-1e2` (a must) and `tiny-at-1e4` (reported: not representable in float32).
pub fn tiny_at(g: &mut Gen) -> Vec<Case> {
    let rng = &mut g.rng;
    let mut cases = Vec::new();
    for (off, must) in [(1e2f32, Must::All), (1e4f32, Must::Report)] {
        let mut t = Vec::new();
        for _ in 0..300 {
            let c = Vec3::splat(off) + rng.vec_in(Vec3::ZERO, Vec3::splat(0.05));
            t.push(tiny_tri(c, rng.unit(), 1e-4));
        }
        let t: Vec<Triangle> = t.into_iter().filter(|x| !x.is_degenerate()).collect();
        if t.is_empty() {
            continue;
        }
        let kept = t.len();
        let rays = aimed(rng, &t, 2000, 0.5);
        cases.push(
            Case::from_tris(&format!("tiny-at-{off:e}"), t, rays, must, Check::Reference).about(
                format!("300 triangles with edges 1e-4 at offset {off:e} ({kept} keep area in float32); rays at random points of them from 0.5 away"),
                "vertex quantisation (float32 ulp at 1e4 is 1e-3, ten times the edge)",
                "the reference's primitive (at 1e4 reported: the scene is not representable)",
            ),
        );
    }
    cases
}

/// The mesh's triangles and the rays' origins scaled by `s`.
fn scaled(m: &Mesh, rays: &[Ray], s: f32) -> (Vec<Triangle>, Vec<Ray>) {
    let tris = m
        .tris
        .iter()
        .map(|t| Triangle::new(t.v[0] * s, t.v[1] * s, t.v[2] * s))
        .collect();
    let rays = rays.iter().map(|r| Ray::new(r.o * s, r.d)).collect();
    (tris, rays)
}

/// `scale-S`: one soup and its rays at every scale S from 1e-30 to 1e30.
///
/// In float32 as given, below about 1e-10 the squared length of every triangle's cross
/// product (fourth power of the scale) underflows, and above about 1e12 the cubic products
/// of Möller–Trumbore approach float32's 3.4e38. The mesh is rescaled by a power of two
/// (see `Mesh::new`), so every scale must give the reference's answers.
pub fn scales(g: &mut Gen) -> Vec<Case> {
    let m = soup::soup(21, 200, 0.3);
    let r = soup::rays(22, g.size(1000, 20_000));
    let mut cases = Vec::new();
    for s in [
        1e-30f32, 1e-20, 1e-12, 1e-10, 1e-8, 1e-4, 1.0, 1e4, 1e8, 1e12, 1e20, 1e30,
    ] {
        let (t, rays) = scaled(&m, &r, s);
        let name = format!("scale-{s:e}");
        let scene =
            Mesh::new(name.as_str(), "stress case", t).expect("the soup has area at any scale");
        cases.push(Case::new(&name, scene, rays, Must::All, Check::Reference).about(
            format!("200-triangle soup and its rays scaled by {s:e}"),
            "underflow (products of three coordinates below 1e-38 go subnormal) and overflow (above 3e38) inside Möller–Trumbore, unless the mesh is rescaled",
            "the reference's answers",
        ));
    }
    cases
}

pub fn long_thin(g: &mut Gen) -> Vec<Case> {
    let stretch = Vec3::new(1e4, 1.0, 1.0);
    let t: Vec<Triangle> = soup::soup(91, 400, 0.2)
        .tris
        .iter()
        .map(|t| Triangle::new(t.v[0] * stretch, t.v[1] * stretch, t.v[2] * stretch))
        .collect();
    let rays = aimed(&mut g.rng, &t, 3000, 3.0);
    vec![Case::from_tris("long-thin", t, rays, Must::MtOnly, Check::Reference).about(
        "a 400-triangle soup stretched 1e4 times along x; rays at its triangles",
        "badly shaped voxels (the grid uses the same segment count on every axis); for the watertight test, pbrt's deltaT bound grows with the triangle's extent along the ray (|z| up to 2000 here) and rejects true hits at t ~ 3",
        "the reference's answers (watertight: misses reported)",
    )]
}

pub fn mixed_scale(_: &mut Gen) -> Vec<Case> {
    let rays = soup::rays(96, 3000);
    let mut t: Vec<Triangle> = soup::soup(95, 300, 0.02).tris.to_vec();
    t.push(Triangle::new(
        Vec3::new(-1e6, -1e6, -5.0),
        Vec3::new(1e6, -1e6, -5.0),
        Vec3::new(0.0, 1e6, -5.0),
    ));
    vec![
        Case::from_tris("mixed-scale", t, rays, Must::All, Check::Reference).about(
            "a 300-triangle soup of small triangles (edges 0.02) beside one triangle 2e6 across",
            "one huge triangle swamping the grid and the trees' boxes",
            "the reference's answers",
        ),
    ]
}
