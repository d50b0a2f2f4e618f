//! Axes and planes: axis-parallel and subnormal directions (zero or tiny direction
//! components), and triangles on the grid's cell planes and the Kd-tree's split planes, where
//! a slab test, a 3D-DDA or a traversal decision meets its edge cases.

use super::shapes::{corners, quad, tiny_tri};
use super::{Case, Check, Gen, Must};
use crate::base::geom::{Ray, Triangle, Vec3};
use crate::scene::soup::{self, Pcg};

/// Axis-parallel rays (one or two zero components, +0.0 and -0.0) from origins on the
/// planes `k / 8` of every axis.
fn axis_rays(r: &mut Pcg, n: usize) -> Vec<Ray> {
    let z = [0.0f32, -0.0];
    let sign = |r: &mut Pcg| if r.next_u32() % 2 == 0 { 1.0 } else { -1.0 };
    (0..n)
        .map(|k| {
            let mut o = r.vec_in(Vec3::splat(-0.1), Vec3::splat(1.1));
            let a = k % 3;
            o[a] = (r.next_u32() % 9) as f32 / 8.0;
            if k % 5 == 0 {
                o[(a + 1) % 3] = (r.next_u32() % 9) as f32 / 8.0;
            }
            let s = sign(r);
            let mut d = Vec3::new(z[k % 2], z[(k / 2) % 2], z[(k / 4) % 2]);
            let b = (k / 3) % 3;
            d[b] = s;
            if k % 7 == 0 {
                d[(b + 1) % 3] = sign(r);
            }
            // Pull the origin out of the scene along -d so that the ray crosses it.
            let d = d.normalize();
            Ray::new(o - d * 1.5, d)
        })
        .collect()
}

pub fn axis_parallel(g: &mut Gen) -> Vec<Case> {
    let n = g.size(4000, 50_000);
    let rays = axis_rays(&mut g.rng, n);
    vec![Case::new("axis-parallel", soup::soup(11, 300, 0.25), rays, Must::All, Check::Reference)
        .about(
            "300-triangle soup in [0,1]^3; rays with one or two zero direction components (+0.0 and -0.0), origins on the planes k/8 (grid, slab and split planes)",
            "NaN from 0 * inf in the slab test and the DDA, hangs, wrong side of a split plane",
            "no NaN, no hang, the reference's answers",
        )]
}

/// 4 x 4 x 4 voxels of size 1 (47 triangles: Havran's rule gives 4 segments).
pub fn diagonal_dda(_: &mut Gen) -> Vec<Case> {
    let mut t = vec![
        Triangle::new(
            Vec3::ZERO,
            Vec3::new(0.01, 0.0, 0.0),
            Vec3::new(0.0, 0.01, 0.0),
        ),
        Triangle::new(
            Vec3::splat(4.0),
            Vec3::new(3.99, 4.0, 4.0),
            Vec3::new(4.0, 3.99, 4.0),
        ),
    ];
    let mut rays = Vec::new();
    let d2 = Vec3::new(1.0, 1.0, 0.0).normalize();
    let d3 = Vec3::ONE.normalize();
    for x in 1..4 {
        for y in 1..4 {
            for c in [1, 2] {
                let p = Vec3::new(x as f32, y as f32, c as f32 + 0.5);
                t.push(tiny_tri(p + d2 * 0.07, d2, 0.02));
                rays.push(Ray::new(p - Vec3::new(0.5, 0.5, 0.0), d2));
            }
            for z in 1..4 {
                let p = Vec3::new(x as f32, y as f32, z as f32);
                t.push(tiny_tri(p + d3 * 0.05, d3, 0.02));
                rays.push(Ray::new(p - Vec3::splat(0.5), d3));
            }
        }
    }
    vec![Case::from_tris("diagonal-dda", t, rays, Must::All, Check::AllHit).about(
        "a 4^3 grid of unit voxels; rays along (1,1,0) through voxel edges and (1,1,1) through voxel corners, each aimed at a tiny triangle just inside the diagonal neighbour voxel",
        "a 3D-DDA that skips the diagonal neighbour when the ray crosses two or three planes at once",
        "every ray finds its triangle",
    )]
}

pub fn planes_on_splits(g: &mut Gen) -> Vec<Case> {
    let mut t: Vec<Triangle> = soup::soup(12, 120, 0.2).tris.to_vec();
    t.extend(corners());
    for k in 1..8 {
        let s = k as f32 / 8.0;
        let (a, b) = (0.1 + 0.1 * (k % 3) as f32, 0.6 + 0.1 * (k % 2) as f32);
        t.push(Triangle::new(
            Vec3::new(s, a, a),
            Vec3::new(s, b, a),
            Vec3::new(s, a, b),
        ));
        t.push(Triangle::new(
            Vec3::new(a, s, a),
            Vec3::new(b, s, a),
            Vec3::new(a, s, b),
        ));
        t.push(Triangle::new(
            Vec3::new(a, a, s),
            Vec3::new(b, a, s),
            Vec3::new(a, b, s),
        ));
    }
    let mut rays = soup::rays(13, g.size(3000, 50_000));
    let n = g.size(2000, 20_000);
    rays.extend(axis_rays(&mut g.rng, n));
    vec![Case::from_tris("planes-on-splits", t, rays, Must::All, Check::Reference).about(
        "axis-aligned triangles exactly on the planes k/8 of each axis of [0,1]^3 (grid planes, the Kd-tree's spatial-median planes) among a soup; random and axis-parallel rays",
        "triangles on a cell or split plane listed on one side only",
        "every structure gives the reference's answer",
    )]
}

/// Triangles in the Kd-tree's first split planes and rays lying in them (case 12's planes).
pub fn kd_split_planes(g: &mut Gen) -> Vec<Case> {
    let mut rays = soup::rays(42, g.size(2000, 20_000));
    let rng = &mut g.rng;
    let mut t: Vec<Triangle> = soup::soup(41, 200, 0.2).tris.to_vec();
    t.extend(corners());
    for (a, s) in [(0usize, 0.5f32), (1, 0.25), (1, 0.75), (2, 0.125), (2, 0.5)] {
        for _ in 0..6 {
            let mut p = [rng.vec_in(Vec3::splat(0.1), Vec3::splat(0.9)); 3];
            for q in p.iter_mut().skip(1) {
                *q = rng.vec_in(Vec3::splat(0.1), Vec3::splat(0.9));
            }
            for q in &mut p {
                q[a] = s;
            }
            t.push(Triangle::new(p[0], p[1], p[2]));
        }
    }
    // Rays lying in the split planes (tMin = tMax in the Kd-tree's interval logic).
    for k in 0..1000 {
        let (a, s) = [(0usize, 0.5f32), (1, 0.25), (2, 0.5)][k % 3];
        let mut o = rng.vec_in(Vec3::splat(-0.5), Vec3::splat(1.5));
        o[a] = s;
        let mut d = rng.unit();
        d[a] = 0.0;
        rays.push(Ray::new(o, d.normalize()));
    }
    vec![Case::from_tris("kd-split-planes", t, rays, Must::All, Check::Reference).about(
        "triangles lying in the Kd-tree's first split planes (x = 0.5, y = 0.25, 0.75, z = 0.125, 0.5) among a soup; random rays and rays lying in the planes",
        "a restart or stack traversal that skips a triangle in the split plane, or loops on tMin = tMax",
        "no hang, the reference's answers on every configuration, the stackless kd-restart included; the kd-lit-* rows report what the thesis' rules, read literally, get wrong (see the notes)",
    )]
}

pub fn kd_flat_leaves(g: &mut Gen) -> Vec<Case> {
    let t = quad(12, Vec3::new(0.0, 0.0, 0.5), 1.0);
    let rng = &mut g.rng;
    let mut rays = Vec::new();
    for k in 0..2000 {
        let (i, j) = (rng.next_u32() % 12, rng.next_u32() % 12);
        let (u, v) = (0.1 + 0.8 * rng.f32(), 0.1 + 0.8 * rng.f32());
        // Off the cells' diagonal edge.
        let v = if (u - v).abs() < 0.05 { 0.05 } else { v };
        let p = Vec3::new((i as f32 + u) / 12.0, (j as f32 + v) / 12.0, 0.5);
        let d = if k % 3 == 0 {
            Vec3::new(0.0, 0.0, 1.0)
        } else {
            let mut d = rng.unit();
            d.z = d.z.abs() + 0.1;
            d.normalize()
        };
        rays.push(Ray::new(p - d, d));
    }
    vec![Case::from_tris("kd-flat-leaves", t, rays, Must::All, Check::Reference).about(
        "288 triangles in the plane z = 0.5 (every Kd-tree leaf flat, tMin = tMax on each); rays at cell interiors",
        "flat leaves skipped when the entry and exit distances are equal",
        "the reference's answers",
    )]
}

pub fn subnormal_dir(g: &mut Gen) -> Vec<Case> {
    let rng = &mut g.rng;
    let mut rays = Vec::new();
    for k in 0..2000 {
        let mut d = rng.unit();
        let s = if k % 2 == 0 { 1e-40 } else { -1e-40 };
        d[k % 3] = s;
        if k % 5 == 0 {
            d[(k + 1) % 3] = -s;
        }
        let d = d.normalize();
        let o = rng.vec_in(Vec3::splat(0.2), Vec3::splat(0.8)) - d * 2.0;
        rays.push(Ray::new(o, d));
    }
    vec![Case::new(
        "subnormal-dir",
        soup::soup(81, 300, 0.25),
        rays,
        Must::All,
        Check::Reference,
    )
    .about(
        "300-triangle soup; rays with subnormal (+-1e-40) direction components",
        "reciprocals that overflow to inf and 0 * inf in the slab test",
        "the reference's answers",
    )]
}
