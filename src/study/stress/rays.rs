//! Rays: origins on the surface, rays that never enter the scene or are not rays at all
//! (NaN, infinite, zero), random fuzzing against the reference, and rays at or in the plane
//! of one triangle, where determinants vanish.

use super::shapes::{point_in, unit_triangle};
use super::{Case, Check, Gen, Must};
use crate::base::geom::{Ray, Vec3};
use crate::scene::soup::{self, Pcg};
use std::f32::consts::PI;

pub fn start_on_surface(g: &mut Gen) -> Vec<Case> {
    let rng = &mut g.rng;
    let m = soup::soup(51, 300, 0.2);
    let mut rays = Vec::new();
    for _ in 0..2000 {
        let t = &m.tris[rng.next_u32() as usize % m.tris.len()];
        rays.push(Ray::new(point_in(rng, t), rng.unit()));
    }
    vec![
        Case::new("start-on-surface", m, rays, Must::Report, Check::Reference).about(
            "300-triangle soup; rays starting at random points on its triangles, random directions",
            "self-intersection at t ~ 0",
            "reported: the reference itself may see the origin's triangle at t ~ 1e-17",
        ),
    ]
}

/// Rays that cannot hit: non-finite and zero rays, and rays leaving the soup's box.
pub fn inactive_rays(g: &mut Gen) -> Vec<Case> {
    let rng = &mut g.rng;
    let mut rays = vec![
        Ray::new(Vec3::splat(f32::NAN), Vec3::Z),
        Ray::new(Vec3::new(0.5, 0.5, -1.0), Vec3::new(f32::NAN, 0.0, 1.0)),
        Ray::new(Vec3::new(0.5, 0.5, f32::INFINITY), -Vec3::Z),
        Ray::new(
            Vec3::new(0.5, 0.5, -1.0),
            Vec3::new(f32::INFINITY, 0.0, 1.0),
        ),
        Ray::new(Vec3::new(0.5, 0.5, -1.0), Vec3::ZERO),
    ];
    for k in 0..2000 {
        let d = rng.unit();
        let o = Vec3::splat(0.5) + d * (2.0 + rng.f32());
        let d = if k % 4 == 0 {
            // Axis-parallel away from the box.
            let a = d.abs().max_position();
            let mut e = Vec3::ZERO;
            e[a] = d[a].signum();
            e
        } else {
            d
        };
        rays.push(Ray::new(o, d));
    }
    let m = soup::soup(51, 300, 0.2);
    vec![Case::new("inactive-rays", m, rays, Must::All, Check::NoHit).about(
        "300-triangle soup; rays starting outside its box and pointing away (empty t interval), NaN, infinite and zero rays",
        "hangs or NaN-driven indexing on empty intervals and bad input",
        "no hit, no hang, no panic",
    )]
}

pub fn soup_fuzz(g: &mut Gen) -> Vec<Case> {
    let (n, nr) = (g.size(500, 20_000), g.size(4000, 100_000));
    let (m, rays) = (soup::soup(61, n, 0.1), soup::rays(62, nr));
    vec![
        Case::new("soup-fuzz", m, rays, Must::All, Check::Reference).about(
            format!("random soup of {n} triangles, {nr} random rays (seeds 61, 62)"),
            "any disagreement with the float64 reference (differential fuzzing)",
            "the reference's answers",
        ),
    ]
}

/// `n` rays at random points of the unit triangle, each from `back` away along
/// `dir(k, azimuth)` (the azimuth uniform in `[0, 2 pi)`).
fn at_unit_triangle(
    rng: &mut Pcg,
    n: usize,
    back: f32,
    dir: impl Fn(usize, f32) -> Vec3,
) -> Vec<Ray> {
    let t = unit_triangle();
    (0..n)
        .map(|k| {
            let p = point_in(rng, &t);
            let d = dir(k, 2.0 * PI * rng.f32());
            Ray::new(p - d * back, d)
        })
        .collect()
}

/// A reported case of the unit triangle alone.
fn on_unit_triangle(name: &str, rays: Vec<Ray>) -> Case {
    Case::from_tris(
        name,
        vec![unit_triangle()],
        rays,
        Must::Report,
        Check::Reference,
    )
}

pub fn grazing_plane(g: &mut Gen) -> Vec<Case> {
    let rays = at_unit_triangle(&mut g.rng, 2000, 0.5, |k, az| {
        let ang = 10f32.powf(-1.0 - 6.0 * (k as f32 / 2000.0));
        Vec3::new(ang.cos() * az.cos(), ang.cos() * az.sin(), -ang.sin()).normalize()
    });
    vec![on_unit_triangle("grazing-plane", rays).about(
        "one triangle; rays at its interior points at angles 1e-1 to 1e-7 rad to its plane",
        "determinants near zero at grazing incidence",
        "reported: distance and hit/miss errors against the reference",
    )]
}

pub fn edge_on(g: &mut Gen) -> Vec<Case> {
    let rays = at_unit_triangle(&mut g.rng, 1000, 2.0, |_, az| {
        Vec3::new(az.cos(), az.sin(), 0.0)
    });
    vec![on_unit_triangle("edge-on", rays).about(
        "one triangle in z = 0; rays in its plane through its interior",
        "a zero determinant (ray in the triangle's plane)",
        "reported: zero-measure hits, the tests call them misses",
    )]
}
