//! Degenerate geometry: a box of zero thickness, a one-triangle scene, slivers, a thousand
//! copies of one triangle and coplanar overlaps, where builds divide by zero, never stop
//! splitting, or order equal hits differently.

use super::shapes::aimed;
use super::{Case, Check, Gen, Must};
use crate::base::geom::{Ray, Triangle, Vec3};
use crate::scene::soup;

/// The quad [0,1]^2 at z = 0.5 as two triangles.
fn flat() -> [Triangle; 2] {
    let (a, c) = (Vec3::new(0.0, 0.0, 0.5), Vec3::new(1.0, 1.0, 0.5));
    [
        Triangle::new(a, Vec3::new(1.0, 0.0, 0.5), c),
        Triangle::new(a, c, Vec3::new(0.0, 1.0, 0.5)),
    ]
}

pub fn flat_quad(g: &mut Gen) -> Vec<Case> {
    let rng = &mut g.rng;
    let mut rays = Vec::new();
    for k in 0..2000 {
        let p = Vec3::new(0.02 + 0.96 * rng.f32(), 0.02 + 0.96 * rng.f32(), 0.5);
        let d = if k % 2 == 0 {
            Vec3::new(0.0, 0.0, -1.0)
        } else {
            let mut d = rng.unit();
            d.z = -d.z.abs() - 0.2;
            d.normalize()
        };
        rays.push(Ray::new(p - d, d));
    }
    vec![Case::from_tris("flat-quad", flat().to_vec(), rays, Must::All, Check::Reference).about(
        "one axis-aligned quad (2 triangles, zero-thickness root box); perpendicular and oblique rays at interior points",
        "a zero-extent axis: division by zero in grid voxel sizes, empty slab intervals",
        "the reference's answers",
    )]
}

/// The flat quad's first triangle alone.
pub fn single_triangle(g: &mut Gen) -> Vec<Case> {
    let one = vec![flat()[0]];
    let rays = aimed(&mut g.rng, &one, 1000, 1.0);
    vec![
        Case::from_tris("single-triangle", one, rays, Must::All, Check::Reference).about(
            "the single triangle; rays at random points of it from random directions",
            "a root that is a leaf; one-triangle grids",
            "the reference's answers",
        ),
    ]
}

pub fn slivers(g: &mut Gen) -> Vec<Case> {
    let n = g.size(2000, 20_000);
    let rng = &mut g.rng;
    let mut t = Vec::new();
    for k in 0..200 {
        let c = rng.vec_in(Vec3::ZERO, Vec3::ONE);
        let a = rng.unit();
        let w = rng.unit().cross(a).normalize() * 1e-6;
        t.push(Triangle::new(
            c - a * 0.5,
            c + a * 0.5,
            c + w + a * (k as f32 / 400.0),
        ));
    }
    let rays = aimed(rng, &t, n, 2.0);
    vec![
        Case::from_tris("slivers", t, rays, Must::Report, Check::Reference).about(
            "200 slivers of length 1 and width 1e-6 (aspect 1e6); rays at random points of them",
            "tiny determinants and barycentric rounding",
            "the reference's primitive (differences reported)",
        ),
    ]
}

pub fn copies(g: &mut Gen) -> Vec<Case> {
    let tri = Triangle::new(
        Vec3::new(0.1, 0.1, 0.5),
        Vec3::new(0.9, 0.2, 0.5),
        Vec3::new(0.5, 0.9, 0.6),
    );
    let k = g.size(1000, 10_000);
    let rays = soup::rays(31, g.size(2000, 20_000));
    let name = format!("copies-{k}");
    vec![
        Case::from_tris(&name, vec![tri; k], rays, Must::All, Check::Reference).about(
            format!("{k} copies of one triangle; random rays"),
            "unbounded build depth or memory when nothing can be split",
            "builds finish; answers agree (exact ties: smallest id)",
        ),
    ]
}

pub fn coplanar_overlap(g: &mut Gen) -> Vec<Case> {
    let rng = &mut g.rng;
    let mut t: Vec<Triangle> = soup::soup(71, 100, 0.2).tris.to_vec();
    for _ in 0..50 {
        let a = rng.vec_in(Vec3::ZERO, Vec3::ONE);
        let (e1, e2) = (rng.unit() * 0.2, rng.unit() * 0.2);
        t.push(Triangle::new(a, a + e1, a + e2));
        // A second, overlapping triangle in exactly the same plane (shares two points).
        t.push(Triangle::new(a + e1 * 0.25, a + e1, a + e2));
    }
    let rays = aimed(rng, &t, 3000, 2.0);
    vec![
        Case::from_tris("coplanar-overlap", t, rays, Must::All, Check::Reference).about(
            "pairs of overlapping triangles in one plane among a soup; rays at them",
            "structures that order equal-t hits differently (ties broken by primitive id)",
            "the reference's primitive or a tie",
        ),
    ]
}
