//! `wattcast stress`: a catalogue of adversarial cases for the CPU structures and the two
//! intersection tests, each with its construction, the failure it exposes and its expected
//! outcome, marked "must" (for all configurations, or for the watertight ones only) or
//! "report".
//!
//! Configurations: `naive-mt` (Möller–Trumbore, every triangle), `naive-wt` (the watertight
//! test of [`crate::intersect::watertight`], every triangle), `grid`, `kd`, `bvh` (faithful
//! builds) and `kd-sah`, `bvh-sah`. The naive casters test every triangle when triangles x
//! rays is small; above that they take their candidates from the float64 reference BVH,
//! whose conservative boxes cull no triangle the ray touches (same answers, affordable on
//! the 2M-triangle quads). The structures call Möller–Trumbore directly, so cases that need
//! watertight traversal are "must" for `naive-wt` and "report" for the rest.
//!
//! A case's answer per ray is wrong when (check `reference`) it disagrees with the float64
//! reference beyond a tie ([`crate::accuracy::judge`]), (check `all-hit`) it misses, or
//! (check `no-hit`) it hits. Every (case, configuration) runs under a time budget: rays
//! not cast when it runs out are "unfinished" and fail the row; a panic in a traversal
//! counts as a wrong answer.

use crate::accel::{self, Accel, BuildParams, Counters, Kind, Method};
use crate::accuracy::{judge, Outcome};
use crate::error::{Error, Result};
use crate::geom::{Ray, Triangle, Vec3};
use crate::reference::{mt64, Hit64, Ray64, RefBvh};
use crate::scene::Mesh;
use crate::soup::Pcg;
use rayon::prelude::*;
use std::time::{Duration, Instant};

/// What a case demands.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Must {
    /// Every configuration must pass.
    All,
    /// The watertight configurations must pass; the others are reported.
    Watertight,
    /// Every Möller–Trumbore configuration must pass; the watertight test is reported
    /// (pbrt's conservative t bound rejects some true hits, see the case).
    MtOnly,
    /// Reported only.
    Report,
}

/// How a ray's answer is judged.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Check {
    Reference,
    AllHit,
    NoHit,
}

/// One adversarial case.
pub struct Case {
    pub name: String,
    pub construction: String,
    pub exposes: &'static str,
    pub expected: &'static str,
    pub must: Must,
    pub check: Check,
    pub mesh: Mesh,
    pub rays: Vec<Ray>,
}

/// The configurations a case runs on.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Config {
    NaiveMt,
    NaiveWt,
    Grid,
    Kd,
    Bvh,
    KdSah,
    BvhSah,
}

impl Config {
    pub const ALL: [Config; 7] = [
        Config::NaiveMt,
        Config::NaiveWt,
        Config::Grid,
        Config::Kd,
        Config::Bvh,
        Config::KdSah,
        Config::BvhSah,
    ];
    pub fn name(self) -> &'static str {
        match self {
            Config::NaiveMt => "naive-mt",
            Config::NaiveWt => "naive-wt",
            Config::Grid => "grid",
            Config::Kd => "kd",
            Config::Bvh => "bvh",
            Config::KdSah => "kd-sah",
            Config::BvhSah => "bvh-sah",
        }
    }
    pub fn watertight(self) -> bool {
        self == Config::NaiveWt
    }
}

/// One row of the table.
#[derive(Clone, Debug)]
pub struct Row {
    pub case: String,
    pub config: &'static str,
    pub rays: usize,
    pub wrong: usize,
    pub unfinished: usize,
    /// "pass", "FAIL" (a must case failed) or "report".
    pub verdict: &'static str,
    pub must: bool,
    pub ms: f64,
}

// ---------------------------------------------------------------- constructions

fn mesh(name: &str, tris: Vec<Triangle>) -> Mesh {
    Mesh::new(name, format!("stress case {name}"), tris).expect("stress meshes have area")
}

/// `2 n^2` triangles tiling the square `offset + [0, size]^2` in the z = offset.z plane,
/// with every shared vertex computed once (so shared edges are bit-identical).
fn quad(n: usize, offset: Vec3, size: f32) -> (Vec<Triangle>, Vec<Vec3>) {
    let mut v = Vec::with_capacity((n + 1) * (n + 1));
    for j in 0..=n {
        for i in 0..=n {
            let f = |k: usize| k as f32 / n as f32 * size;
            v.push(offset + Vec3::new(f(i), f(j), 0.0));
        }
    }
    let at = |i: usize, j: usize| v[j * (n + 1) + i];
    let mut t = Vec::with_capacity(2 * n * n);
    for j in 0..n {
        for i in 0..n {
            t.push(Triangle::new(at(i, j), at(i + 1, j), at(i + 1, j + 1)));
            t.push(Triangle::new(at(i, j), at(i + 1, j + 1), at(i, j + 1)));
        }
    }
    (t, v)
}

/// Rays at interior vertices, interior edge midpoints and random interior edge points of
/// the quad (at most `cap` of each kind), half perpendicular and half oblique.
fn quad_rays(n: usize, offset: Vec3, size: f32, cap: usize, seed: u64) -> Vec<Ray> {
    let mut r = Pcg::new(seed);
    let p = |x: f32, y: f32| offset + Vec3::new(x / n as f32 * size, y / n as f32 * size, 0.0);
    let mut pts = Vec::new();
    let sample = |r: &mut Pcg, k: usize| -> Vec<usize> {
        if k <= cap {
            (0..k).collect()
        } else {
            (0..cap).map(|_| r.next_u32() as usize % k).collect()
        }
    };
    let m = n - 1; // interior vertex lines 1..n-1
    for s in sample(&mut r, m * m) {
        pts.push(p((s % m + 1) as f32, (s / m + 1) as f32));
    }
    // Interior edges: horizontal (i + t, j) with 1 <= j <= n-1, vertical, diagonal.
    let e = n * m;
    for s in sample(&mut r, e) {
        pts.push(p((s % n) as f32 + 0.5, (s / n + 1) as f32));
        pts.push(p((s / n + 1) as f32, (s % n) as f32 + 0.5));
    }
    for s in sample(&mut r, n * n) {
        let (i, j) = ((s % n) as f32, (s / n) as f32);
        pts.push(p(i + 0.5, j + 0.5));
        let u = r.f32();
        pts.push(p(i + u, j + u));
        let u = r.f32();
        pts.push(p(i + u, (s / n + 1).min(n - 1).max(1) as f32));
    }
    let h = size;
    pts.iter()
        .enumerate()
        .map(|(k, &q)| {
            if k % 2 == 0 {
                Ray::new(q + Vec3::new(0.0, 0.0, h), Vec3::new(0.0, 0.0, -1.0))
            } else {
                let mut d = r.unit();
                d.z = -d.z.abs() - 0.5;
                let d = d.normalize();
                Ray::new(q - d * h, d)
            }
        })
        .collect()
}

fn sphere(stacks: usize, slices: usize) -> (Vec<Triangle>, Vec<Vec3>) {
    let mut v = vec![Vec3::new(0.0, 0.0, 1.0)];
    for i in 1..stacks {
        let th = std::f32::consts::PI * i as f32 / stacks as f32;
        for j in 0..slices {
            let ph = 2.0 * std::f32::consts::PI * j as f32 / slices as f32;
            v.push(Vec3::new(
                th.sin() * ph.cos(),
                th.sin() * ph.sin(),
                th.cos(),
            ));
        }
    }
    v.push(Vec3::new(0.0, 0.0, -1.0));
    let ring = |i: usize, j: usize| 1 + (i - 1) * slices + j % slices;
    let last = v.len() - 1;
    let mut t = Vec::new();
    for j in 0..slices {
        t.push(Triangle::new(v[0], v[ring(1, j)], v[ring(1, j + 1)]));
        t.push(Triangle::new(
            v[last],
            v[ring(stacks - 1, j + 1)],
            v[ring(stacks - 1, j)],
        ));
    }
    for i in 1..stacks - 1 {
        for j in 0..slices {
            let (a, b, c, d) = (
                ring(i, j),
                ring(i, j + 1),
                ring(i + 1, j + 1),
                ring(i + 1, j),
            );
            t.push(Triangle::new(v[a], v[b], v[c]));
            t.push(Triangle::new(v[a], v[c], v[d]));
        }
    }
    (t, v)
}

fn tiny_tri(c: Vec3, n: Vec3, s: f32) -> Triangle {
    let a = n.any_orthonormal_vector();
    let b = n.cross(a);
    Triangle::new(c + a * s, c - a * s * 0.5 + b * s, c - a * s * 0.5 - b * s)
}

fn point_in(r: &mut Pcg, t: &Triangle) -> Vec3 {
    let (mut u, mut v) = (r.f32(), r.f32());
    if u + v > 1.0 {
        u = 1.0 - u;
        v = 1.0 - v;
    }
    t.v[0] + (t.v[1] - t.v[0]) * u + (t.v[2] - t.v[0]) * v
}

/// Rays from random directions (from distance `dist`) at random points of random triangles.
fn aimed(r: &mut Pcg, tris: &[Triangle], n: usize, dist: f32) -> Vec<Ray> {
    (0..n)
        .map(|_| {
            let t = &tris[r.next_u32() as usize % tris.len()];
            let p = point_in(r, t);
            let d = r.unit();
            Ray::new(p - d * dist, d)
        })
        .collect()
}

fn scaled(m: &Mesh, rays: &[Ray], s: f32) -> (Vec<Triangle>, Vec<Ray>) {
    let tris = m
        .tris
        .iter()
        .map(|t| Triangle::new(t.v[0] * s, t.v[1] * s, t.v[2] * s))
        .collect();
    let rays = rays.iter().map(|r| Ray::new(r.o * s, r.d)).collect();
    (tris, rays)
}

/// Axis-parallel rays (one or two zero components, +0.0 and -0.0) from origins on the
/// planes `k / 8` of every axis.
fn axis_rays(r: &mut Pcg, n: usize) -> Vec<Ray> {
    let z = [0.0f32, -0.0];
    (0..n)
        .map(|k| {
            let mut o = r.vec_in(Vec3::splat(-0.1), Vec3::splat(1.1));
            let a = k % 3;
            o[a] = (r.next_u32() % 9) as f32 / 8.0;
            if k % 5 == 0 {
                o[(a + 1) % 3] = (r.next_u32() % 9) as f32 / 8.0;
            }
            let s = if r.next_u32() % 2 == 0 { 1.0 } else { -1.0 };
            let mut d = Vec3::new(z[k % 2], z[(k / 2) % 2], z[(k / 4) % 2]);
            let b = (k / 3) % 3;
            d[b] = s;
            if k % 7 == 0 {
                d[(b + 1) % 3] = if r.next_u32() % 2 == 0 { 1.0 } else { -1.0 };
            }
            // Pull the origin out of the scene along -d so that the ray crosses it.
            let d = d.normalize();
            Ray::new(o - d * 1.5, d)
        })
        .collect()
}

/// The catalogue. `full` uses the sizes (N up to 1024, 10^4 copies, long fuzz);
/// the default sizes fit the test suite.
pub fn catalogue(full: bool) -> Vec<Case> {
    let mut cases = Vec::new();
    let mut rng = Pcg::new(0x5eed);
    let cap = if full { 20_000 } else { 1500 };
    let ns: &[usize] = if full { &[64, 256, 1024] } else { &[16, 64] };
    for &n in ns {
        let (t, _) = quad(n, Vec3::ZERO, 1.0);
        cases.push(Case {
            name: format!("quad-{n}"),
            construction: format!("{} triangles tiling [0,1]^2 at z = 0; rays through interior vertices, edge midpoints and random edge points, perpendicular and oblique", 2 * n * n),
            exposes: "cracks along shared edges and at shared vertices (non-watertight test)",
            expected: "watertight: every ray hits; Möller–Trumbore: misses reported",
            must: Must::Watertight,
            check: Check::AllHit,
            rays: quad_rays(n, Vec3::ZERO, 1.0, cap, n as u64),
            mesh: mesh(&format!("quad-{n}"), t),
        });
    }
    for &n in ns.iter().take(2) {
        let off = Vec3::new(148376.0, 1234.0, -223423.0);
        let (t, _) = quad(n, off, 1024.0);
        cases.push(Case {
            name: format!("quad-far-{n}"),
            construction: format!("quad-{n} of side 1024 moved to (148376, 1234, -223423)"),
            exposes: "cracks from the loss of precision far from the origin",
            expected: "watertight: every ray hits",
            must: Must::Watertight,
            check: Check::AllHit,
            rays: quad_rays(n, off, 1024.0, cap, 7 + n as u64),
            mesh: mesh(&format!("quad-far-{n}"), t),
        });
    }
    {
        let (t, v) = sphere(if full { 64 } else { 24 }, if full { 128 } else { 48 });
        let mut rays = Vec::new();
        let n = if full { 20_000 } else { 3000 };
        for k in 0..n {
            let o = if k % 2 == 0 {
                Vec3::ZERO
            } else {
                rng.unit() * 0.5 * rng.f32()
            };
            let d = if k % 3 == 0 {
                (v[rng.next_u32() as usize % v.len()] - o).normalize()
            } else {
                rng.unit()
            };
            rays.push(Ray::new(o, d));
        }
        cases.push(Case {
            name: "sphere-inside".into(),
            construction: format!("closed UV sphere of {} triangles with shared vertices; rays from the centre and random interior points, random and aimed at vertices", t.len()),
            exposes: "escape through cracks of a closed mesh",
            expected: "every ray hits something",
            must: Must::Watertight,
            check: Check::AllHit,
            rays,
            mesh: mesh("sphere-inside", t),
        });
    }
    {
        let (o, z1) = (Vec3::ZERO, Vec3::Z);
        let t = vec![
            Triangle::new(o, z1, Vec3::X + Vec3::Z * 0.5),
            Triangle::new(o, Vec3::Y + Vec3::Z * 0.5, z1),
        ];
        let mut rays = Vec::new();
        for k in 0..2000 {
            let p = Vec3::new(0.0, 0.0, 0.05 + 0.9 * rng.f32());
            // Directions in the xy plane from inside the fold (angles 0..90 degrees, with
            // grazing angles near 0 and 90) and from the outside quadrant.
            let e = 10f32.powf(-6.0 * rng.f32());
            let a = match k % 4 {
                0 => e,
                1 => std::f32::consts::FRAC_PI_2 - e,
                2 => std::f32::consts::FRAC_PI_2 * rng.f32(),
                _ => std::f32::consts::PI + std::f32::consts::FRAC_PI_2 * rng.f32(),
            };
            let dir_from = Vec3::new(a.cos(), a.sin(), 0.2 * (rng.f32() - 0.5)).normalize();
            rays.push(Ray::new(p + dir_from * 2.0, -dir_from));
        }
        cases.push(Case {
            name: "fold-graze".into(),
            construction: "two triangles folded at 90 degrees along the z axis; rays aimed at the shared edge, grazing either face and from outside the fold".into(),
            exposes: "cracks along a non-planar shared edge at grazing angles",
            expected: "every ray hits one of the two",
            must: Must::Watertight,
            check: Check::AllHit,
            rays,
            mesh: mesh("fold-graze", t),
        });
    }
    {
        let m = crate::soup::soup(11, 300, 0.25);
        let rays = axis_rays(&mut rng, if full { 50_000 } else { 4000 });
        cases.push(Case {
            name: "axis-parallel".into(),
            construction: "300-triangle soup in [0,1]^3; rays with one or two zero direction components (+0.0 and -0.0), origins on the planes k/8 (grid, slab and split planes)".into(),
            exposes: "NaN from 0 * inf in the slab test and the DDA, hangs, wrong side of a split plane",
            expected: "no NaN, no hang, the reference's answers",
            must: Must::All,
            check: Check::Reference,
            rays,
            mesh: m,
        });
    }
    {
        // 4 x 4 x 4 voxels of size 1 (47 triangles: Havran's rule gives 4 segments).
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
        cases.push(Case {
            name: "diagonal-dda".into(),
            construction: "a 4^3 grid of unit voxels; rays along (1,1,0) through voxel edges and (1,1,1) through voxel corners, each aimed at a tiny triangle just inside the diagonal neighbour voxel".into(),
            exposes: "a 3D-DDA that skips the diagonal neighbour when the ray crosses two or three planes at once",
            expected: "every ray finds its triangle",
            must: Must::All,
            check: Check::AllHit,
            rays,
            mesh: mesh("diagonal-dda", t),
        });
    }
    {
        let mut t: Vec<Triangle> = crate::soup::soup(12, 120, 0.2).tris.to_vec();
        t.push(Triangle::new(
            Vec3::ZERO,
            Vec3::new(0.01, 0.0, 0.0),
            Vec3::new(0.0, 0.01, 0.0),
        ));
        t.push(Triangle::new(
            Vec3::ONE,
            Vec3::new(0.99, 1.0, 1.0),
            Vec3::new(1.0, 0.99, 1.0),
        ));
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
        let mut rays = crate::soup::rays(13, if full { 50_000 } else { 3000 });
        rays.extend(axis_rays(&mut rng, if full { 20_000 } else { 2000 }));
        cases.push(Case {
            name: "planes-on-splits".into(),
            construction: "axis-aligned triangles exactly on the planes k/8 of each axis of [0,1]^3 (grid planes, the Kd-tree's spatial-median planes) among a soup; random and axis-parallel rays".into(),
            exposes: "triangles on a cell or split plane listed on one side only",
            expected: "every structure gives the reference's answer",
            must: Must::All,
            check: Check::Reference,
            rays,
            mesh: mesh("planes-on-splits", t),
        });
    }
    {
        let q = vec![
            Triangle::new(
                Vec3::new(0.0, 0.0, 0.5),
                Vec3::new(1.0, 0.0, 0.5),
                Vec3::new(1.0, 1.0, 0.5),
            ),
            Triangle::new(
                Vec3::new(0.0, 0.0, 0.5),
                Vec3::new(1.0, 1.0, 0.5),
                Vec3::new(0.0, 1.0, 0.5),
            ),
        ];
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
        let one = vec![q[0]];
        let rays1: Vec<Ray> = aimed(&mut rng, &one, 1000, 1.0);
        cases.push(Case {
            name: "flat-quad".into(),
            construction: "one axis-aligned quad (2 triangles, zero-thickness root box); perpendicular and oblique rays at interior points".into(),
            exposes: "a zero-extent axis: division by zero in grid voxel sizes, empty slab intervals",
            expected: "the reference's answers",
            must: Must::All,
            check: Check::Reference,
            rays,
            mesh: mesh("flat-quad", q),
        });
        cases.push(Case {
            name: "single-triangle".into(),
            construction: "the single triangle; rays at random points of it from random directions"
                .into(),
            exposes: "a root that is a leaf; one-triangle grids",
            expected: "the reference's answers",
            must: Must::All,
            check: Check::Reference,
            rays: rays1,
            mesh: mesh("single-triangle", one),
        });
    }
    {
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
        let rays = aimed(&mut rng, &t, if full { 20_000 } else { 2000 }, 2.0);
        cases.push(Case {
            name: "slivers".into(),
            construction:
                "200 slivers of length 1 and width 1e-6 (aspect 1e6); rays at random points of them"
                    .into(),
            exposes: "tiny determinants and barycentric rounding",
            expected: "the reference's primitive (differences reported)",
            must: Must::Report,
            check: Check::Reference,
            rays,
            mesh: mesh("slivers", t),
        });
    }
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
        let rays = aimed(&mut rng, &t, 2000, 0.5);
        cases.push(Case {
            name: format!("tiny-at-{off:e}"),
            construction: format!("300 triangles with edges 1e-4 at offset {off:e} ({kept} keep area in float32); rays at random points of them from 0.5 away"),
            exposes: "vertex quantisation (float32 ulp at 1e4 is 1e-3, ten times the edge)",
            expected: "the reference's primitive (at 1e4 reported: the scene is not representable)",
            must,
            check: Check::Reference,
            rays,
            mesh: mesh(&format!("tiny-at-{off:e}"), t),
        });
    }
    {
        let m = crate::soup::soup(21, 200, 0.3);
        let r = crate::soup::rays(22, if full { 20_000 } else { 1000 });
        // Below about 1e-10 the squared length of every triangle's float32 cross product
        // (fourth power of the scale) underflows and the mesh drops them all as zero-area
        // (such a scale is skipped: there is no scene); above about 1e12 the cubic
        // products of Möller–Trumbore approach float32's 3.4e38. Both ends are reported.
        for s in [1e-12f32, 1e-10, 1e-8, 1e-4, 1.0, 1e4, 1e8, 1e12] {
            let (t, rays) = scaled(&m, &r, s);
            let representable = (1e-8..=1e8).contains(&s);
            let Ok(scene) = Mesh::new(format!("scale-{s:e}"), "stress case", t) else {
                continue; // every triangle's float32 area underflowed: not a scene at all
            };
            cases.push(Case {
                name: format!("scale-{s:e}"),
                construction: format!("200-triangle soup and its rays scaled by {s:e}"),
                exposes: "underflow (products of three coordinates below 1e-38 go subnormal) and overflow (above 3e38) inside Möller–Trumbore",
                expected: if representable { "the reference's answers" } else { "reported: float32 Möller–Trumbore's cubic products leave the float32 range" },
                must: if representable { Must::All } else { Must::Report },
                check: Check::Reference,
                rays,
                mesh: scene,
            });
        }
    }
    {
        let k = if full { 10_000 } else { 1000 };
        let tri = Triangle::new(
            Vec3::new(0.1, 0.1, 0.5),
            Vec3::new(0.9, 0.2, 0.5),
            Vec3::new(0.5, 0.9, 0.6),
        );
        cases.push(Case {
            name: format!("copies-{k}"),
            construction: format!("{k} copies of one triangle; random rays"),
            exposes: "unbounded build depth or memory when nothing can be split",
            expected: "builds finish; answers agree (exact ties: smallest id)",
            must: Must::All,
            check: Check::Reference,
            rays: crate::soup::rays(31, if full { 20_000 } else { 2000 }),
            mesh: mesh(&format!("copies-{k}"), vec![tri; k]),
        });
    }
    {
        let mut t: Vec<Triangle> = crate::soup::soup(41, 200, 0.2).tris.to_vec();
        t.push(Triangle::new(
            Vec3::ZERO,
            Vec3::new(0.01, 0.0, 0.0),
            Vec3::new(0.0, 0.01, 0.0),
        ));
        t.push(Triangle::new(
            Vec3::ONE,
            Vec3::new(0.99, 1.0, 1.0),
            Vec3::new(1.0, 0.99, 1.0),
        ));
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
        let mut rays = crate::soup::rays(42, if full { 20_000 } else { 2000 });
        // Rays lying in the split planes (tMin = tMax in the Kd-tree's interval logic).
        for k in 0..1000 {
            let (a, s) = [(0usize, 0.5f32), (1, 0.25), (2, 0.5)][k % 3];
            let mut o = rng.vec_in(Vec3::splat(-0.5), Vec3::splat(1.5));
            o[a] = s;
            let mut d = rng.unit();
            d[a] = 0.0;
            rays.push(Ray::new(o, d.normalize()));
        }
        cases.push(Case {
            name: "kd-split-planes".into(),
            construction: "triangles lying in the Kd-tree's first split planes (x = 0.5, y = 0.25, 0.75, z = 0.125, 0.5) among a soup; random rays and rays lying in the planes".into(),
            exposes: "a restart or stack traversal that skips a triangle in the split plane, or loops on tMin = tMax",
            expected: "no hang, the reference's answers (the stack traversal here replaces the thesis' restart)",
            must: Must::All,
            check: Check::Reference,
            rays,
            mesh: mesh("kd-split-planes", t),
        });
    }
    {
        let (t, _) = quad(12, Vec3::new(0.0, 0.0, 0.5), 1.0);
        let mut rays = Vec::new();
        for k in 0..2000 {
            let (i, j) = (rng.next_u32() % 12, rng.next_u32() % 12);
            let (u, v) = (0.1 + 0.8 * rng.f32(), 0.1 + 0.8 * rng.f32());
            let (u, v) = if (u - v).abs() < 0.05 {
                (u, 0.05)
            } else {
                (u, v)
            };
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
        cases.push(Case {
            name: "kd-flat-leaves".into(),
            construction: "288 triangles in the plane z = 0.5 (every Kd-tree leaf flat, tMin = tMax on each); rays at cell interiors".into(),
            exposes: "flat leaves skipped when the entry and exit distances are equal",
            expected: "the reference's answers",
            must: Must::All,
            check: Check::Reference,
            rays,
            mesh: mesh("kd-flat-leaves", t),
        });
    }
    {
        let m = crate::soup::soup(51, 300, 0.2);
        let mut rays = Vec::new();
        for _ in 0..2000 {
            let t = &m.tris[rng.next_u32() as usize % m.tris.len()];
            rays.push(Ray::new(point_in(&mut rng, t), rng.unit()));
        }
        cases.push(Case {
            name: "start-on-surface".into(),
            construction: "300-triangle soup; rays starting at random points on its triangles, random directions".into(),
            exposes: "self-intersection at t ~ 0",
            expected: "reported: the reference itself may see the origin's triangle at t ~ 1e-17",
            must: Must::Report,
            check: Check::Reference,
            rays,
            mesh: m.clone(),
        });
        let mut away = Vec::new();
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
            away.push(Ray::new(o, d));
        }
        let mut bad = vec![
            Ray::new(Vec3::splat(f32::NAN), Vec3::Z),
            Ray::new(Vec3::new(0.5, 0.5, -1.0), Vec3::new(f32::NAN, 0.0, 1.0)),
            Ray::new(Vec3::new(0.5, 0.5, f32::INFINITY), -Vec3::Z),
            Ray::new(
                Vec3::new(0.5, 0.5, -1.0),
                Vec3::new(f32::INFINITY, 0.0, 1.0),
            ),
            Ray::new(Vec3::new(0.5, 0.5, -1.0), Vec3::ZERO),
        ];
        bad.extend(away);
        cases.push(Case {
            name: "inactive-rays".into(),
            construction: "300-triangle soup; rays starting outside its box and pointing away (empty t interval), NaN, infinite and zero rays".into(),
            exposes: "hangs or NaN-driven indexing on empty intervals and bad input",
            expected: "no hit, no hang, no panic",
            must: Must::All,
            check: Check::NoHit,
            rays: bad,
            mesh: m,
        });
    }
    {
        let (n, nr) = if full { (20_000, 100_000) } else { (500, 4000) };
        cases.push(Case {
            name: "soup-fuzz".into(),
            construction: format!("random soup of {n} triangles, {nr} random rays (seeds 61, 62)"),
            exposes: "any disagreement with the float64 reference (differential fuzzing)",
            expected: "the reference's answers",
            must: Must::All,
            check: Check::Reference,
            rays: crate::soup::rays(62, nr),
            mesh: crate::soup::soup(61, n, 0.1),
        });
    }
    {
        let slices = 64;
        let mut t = Vec::new();
        let c = Vec3::new(0.5, 0.5, 0.5);
        let rim: Vec<Vec3> = (0..slices)
            .map(|j| {
                let a = 2.0 * std::f32::consts::PI * j as f32 / slices as f32;
                c + Vec3::new(a.cos(), a.sin(), 0.0) * 0.4
            })
            .collect();
        for j in 0..slices {
            t.push(Triangle::new(c, rim[j], rim[(j + 1) % slices]));
        }
        let mut rays = Vec::new();
        for k in 0..2000 {
            let mut d = rng.unit();
            d.z = -d.z.abs() - 0.05;
            let d = d.normalize();
            let p = if k % 2 == 0 {
                c
            } else {
                c + (rim[k % slices] - c) * rng.f32()
            };
            rays.push(Ray::new(p - d, d));
        }
        cases.push(Case {
            name: "fan-vertex".into(),
            construction: "a disc of 64 triangles around one shared vertex; rays through the vertex and along the spokes from random directions".into(),
            exposes: "a hole at a high-valence vertex",
            expected: "every ray hits",
            must: Must::Watertight,
            check: Check::AllHit,
            rays,
            mesh: mesh("fan-vertex", t),
        });
    }
    {
        let mut t: Vec<Triangle> = crate::soup::soup(71, 100, 0.2).tris.to_vec();
        for _ in 0..50 {
            let a = rng.vec_in(Vec3::ZERO, Vec3::ONE);
            let (e1, e2) = (rng.unit() * 0.2, rng.unit() * 0.2);
            t.push(Triangle::new(a, a + e1, a + e2));
            // A second, overlapping triangle in exactly the same plane (shares two points).
            t.push(Triangle::new(a + e1 * 0.25, a + e1, a + e2));
        }
        let rays = aimed(&mut rng, &t, 3000, 2.0);
        cases.push(Case {
            name: "coplanar-overlap".into(),
            construction: "pairs of overlapping triangles in one plane among a soup; rays at them"
                .into(),
            exposes: "structures that order equal-t hits differently (ties broken by primitive id)",
            expected: "the reference's primitive or a tie",
            must: Must::All,
            check: Check::Reference,
            rays,
            mesh: mesh("coplanar-overlap", t),
        });
    }
    {
        let t = vec![Triangle::new(
            Vec3::ZERO,
            Vec3::new(1.0, 0.0, 0.0),
            Vec3::new(0.0, 1.0, 0.0),
        )];
        let mut rays = Vec::new();
        for k in 0..2000 {
            let p = point_in(&mut rng, &t[0]);
            let ang = 10f32.powf(-1.0 - 6.0 * (k as f32 / 2000.0));
            let az = 2.0 * std::f32::consts::PI * rng.f32();
            let d = Vec3::new(ang.cos() * az.cos(), ang.cos() * az.sin(), -ang.sin()).normalize();
            rays.push(Ray::new(p - d * 0.5, d));
        }
        cases.push(Case {
            name: "grazing-plane".into(),
            construction:
                "one triangle; rays at its interior points at angles 1e-1 to 1e-7 rad to its plane"
                    .into(),
            exposes: "determinants near zero at grazing incidence",
            expected: "reported: distance and hit/miss errors against the reference",
            must: Must::Report,
            check: Check::Reference,
            rays,
            mesh: mesh("grazing-plane", t),
        });
    }
    {
        let m = crate::soup::soup(81, 300, 0.25);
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
        cases.push(Case {
            name: "subnormal-dir".into(),
            construction: "300-triangle soup; rays with subnormal (+-1e-40) direction components"
                .into(),
            exposes: "reciprocals that overflow to inf and 0 * inf in the slab test",
            expected: "the reference's answers",
            must: Must::All,
            check: Check::Reference,
            rays,
            mesh: m,
        });
    }
    {
        let m = crate::soup::soup(91, 400, 0.2);
        let t: Vec<Triangle> = m
            .tris
            .iter()
            .map(|t| {
                Triangle::new(
                    t.v[0] * Vec3::new(1e4, 1.0, 1.0),
                    t.v[1] * Vec3::new(1e4, 1.0, 1.0),
                    t.v[2] * Vec3::new(1e4, 1.0, 1.0),
                )
            })
            .collect();
        let rays = aimed(&mut rng, &t, 3000, 3.0);
        cases.push(Case {
            name: "long-thin".into(),
            construction: "a 400-triangle soup stretched 1e4 times along x; rays at its triangles".into(),
            exposes: "badly shaped voxels (the grid uses the same segment count on every axis); for the watertight test, pbrt's deltaT bound grows with the triangle's extent along the ray (|z| up to 2000 here) and rejects true hits at t ~ 3",
            expected: "the reference's answers (watertight: misses reported)",
            must: Must::MtOnly,
            check: Check::Reference,
            rays,
            mesh: mesh("long-thin", t),
        });
    }
    {
        let t = vec![Triangle::new(
            Vec3::ZERO,
            Vec3::new(1.0, 0.0, 0.0),
            Vec3::new(0.0, 1.0, 0.0),
        )];
        let mut rays = Vec::new();
        for _ in 0..1000 {
            let p = point_in(&mut rng, &t[0]);
            let a = 2.0 * std::f32::consts::PI * rng.f32();
            let d = Vec3::new(a.cos(), a.sin(), 0.0);
            rays.push(Ray::new(p - d * 2.0, d));
        }
        cases.push(Case {
            name: "edge-on".into(),
            construction: "one triangle in z = 0; rays in its plane through its interior".into(),
            exposes: "a zero determinant (ray in the triangle's plane)",
            expected: "reported: zero-measure hits, the tests call them misses",
            must: Must::Report,
            check: Check::Reference,
            rays,
            mesh: mesh("edge-on", t),
        });
    }
    {
        let mut t: Vec<Triangle> = crate::soup::soup(95, 300, 0.02).tris.to_vec();
        t.push(Triangle::new(
            Vec3::new(-1e6, -1e6, -5.0),
            Vec3::new(1e6, -1e6, -5.0),
            Vec3::new(0.0, 1e6, -5.0),
        ));
        let rays = crate::soup::rays(96, 3000);
        cases.push(Case {
            name: "mixed-scale".into(),
            construction:
                "a 300-triangle soup of small triangles (edges 0.02) beside one triangle 2e6 across"
                    .into(),
            exposes: "one huge triangle swamping the grid and the trees' boxes",
            expected: "the reference's answers",
            must: Must::All,
            check: Check::Reference,
            rays,
            mesh: mesh("mixed-scale", t),
        });
    }
    cases
}

// ---------------------------------------------------------------- running

/// Triangles x rays above which the naive casters take their candidates from the float64
/// BVH instead of scanning every triangle.
pub const NAIVE_SCAN_LIMIT: f64 = 5e7;

fn naive_closest(
    case: &Case,
    bvh: &RefBvh,
    ray: &Ray,
    test: fn(&Ray, &Triangle) -> Option<f32>,
) -> Option<(u32, f32)> {
    let scan = (case.mesh.active.len() as f64 * case.rays.len() as f64) <= NAIVE_SCAN_LIMIT;
    if scan {
        let mut best: Option<(u32, f32)> = None;
        for &id in &case.mesh.active {
            if let Some(t) = test(ray, &case.mesh.tris[id as usize]) {
                if best.is_none_or(|(p, bt)| t < bt || (t == bt && id < p)) {
                    best = Some((id, t));
                }
            }
        }
        best
    } else {
        let r = Ray64::from_ray(ray);
        bvh.closest_by(&r, crate::reference::F32_SLACK, |_, tri| {
            test(ray, tri).map(|t| t as f64)
        })
        .map(|h| (h.prim, h.t as f32))
    }
}

/// Run one case on one configuration within `budget`.
pub fn run_case(
    case: &Case,
    cfg: Config,
    bvh: &RefBvh,
    want: &[Option<Hit64>],
    budget: Duration,
) -> Row {
    let start = Instant::now();
    let deadline = start + budget;
    let structure: Option<Box<dyn Accel>> = match cfg {
        Config::NaiveMt | Config::NaiveWt => None,
        _ => {
            let (kind, method) = match cfg {
                Config::Grid => (Kind::Grid, Method::Faithful),
                Config::Kd => (Kind::Kd, Method::Faithful),
                Config::Bvh => (Kind::Bvh, Method::Faithful),
                Config::KdSah => (Kind::Kd, Method::Sah),
                _ => (Kind::Bvh, Method::Sah),
            };
            let params = BuildParams {
                method,
                ..Default::default()
            };
            Some(accel::build(kind, &case.mesh, &params))
        }
    };
    // None: unfinished; Some(wrong).
    let results: Vec<Option<bool>> = case
        .rays
        .par_iter()
        .zip(want.par_iter())
        .map(|(ray, w)| {
            if Instant::now() > deadline {
                return None;
            }
            let got = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| match &structure {
                Some(s) => s
                    .intersect(ray, &mut Counters::default())
                    .map(|h| (h.prim, h.t)),
                None => {
                    let test = if cfg == Config::NaiveWt {
                        crate::intersect::watertight
                    } else {
                        crate::intersect::moller_trumbore
                    };
                    naive_closest(case, bvh, ray, test)
                }
            }));
            let Ok(got) = got else {
                return Some(true);
            };
            if matches!(got, Some((_, t)) if !t.is_finite() || t <= 0.0) {
                return Some(true);
            }
            Some(match case.check {
                Check::AllHit => got.is_none(),
                Check::NoHit => got.is_some(),
                Check::Reference => {
                    let (o, _) = judge(&case.mesh, &Ray64::from_ray(ray), *w, got);
                    matches!(o, Outcome::WrongPrim | Outcome::WrongHitMiss)
                }
            })
        })
        .collect();
    let unfinished = results.iter().filter(|r| r.is_none()).count();
    let wrong = results.iter().filter(|r| **r == Some(true)).count();
    let must = match case.must {
        Must::All => true,
        Must::Watertight => cfg.watertight(),
        Must::MtOnly => !cfg.watertight(),
        Must::Report => false,
    };
    let ok = wrong == 0 && unfinished == 0;
    Row {
        case: case.name.clone(),
        config: cfg.name(),
        rays: case.rays.len(),
        wrong,
        unfinished,
        verdict: match (ok, must) {
            (true, _) => "pass",
            (false, true) => "FAIL",
            (false, false) => "report",
        },
        must,
        ms: start.elapsed().as_secs_f64() * 1e3,
    }
}

/// The reference answers of a case's rays (float64 Möller–Trumbore through the float64 BVH).
pub fn reference(case: &Case, bvh: &RefBvh) -> Vec<Option<Hit64>> {
    case.rays
        .par_iter()
        .map(|r| {
            let r64 = Ray64::from_ray(r);
            if !r64.o.is_finite() || !r64.d.is_finite() || r64.d == glam::DVec3::ZERO {
                return None;
            }
            bvh.closest_by(&r64, 0.0, |_, tri| mt64(&r64, tri))
        })
        .collect()
}

/// Run the catalogue (cases whose name contains `filter`) on every configuration.
pub fn run_all(cases: &[Case], filter: Option<&str>, budget: Duration) -> Vec<Row> {
    let mut rows = Vec::new();
    for case in cases {
        if filter.is_some_and(|f| !case.name.contains(f)) {
            continue;
        }
        let bvh = RefBvh::build(&case.mesh);
        let want = reference(case, &bvh);
        for cfg in Config::ALL {
            rows.push(run_case(case, cfg, &bvh, &want, budget));
        }
    }
    rows
}

/// Format the table of `rows`.
pub fn table(rows: &[Row]) -> String {
    let mut s = format!(
        "{:<20} {:<9} {:>7} {:>7} {:>10} {:<7} {:>8}\n",
        "case", "config", "rays", "wrong", "unfinished", "verdict", "ms"
    );
    for r in rows {
        s.push_str(&format!(
            "{:<20} {:<9} {:>7} {:>7} {:>10} {:<7} {:>8.1}\n",
            r.case,
            r.config,
            r.rays,
            r.wrong,
            r.unfinished,
            if r.verdict == "report" {
                "report"
            } else {
                r.verdict
            },
            r.ms
        ));
    }
    s
}

/// `wattcast stress`.
#[derive(clap::Args, Debug, Clone)]
pub struct StressArgs {
    /// The full sizes (quads up to N = 1024, longer fuzzing) instead of the quick ones.
    #[arg(long)]
    pub full: bool,
    /// Run only the cases whose name contains this.
    #[arg(long)]
    pub case: Option<String>,
    /// Seconds each (case, configuration) may run before its remaining rays count as
    /// unfinished.
    #[arg(long, default_value_t = 60.0)]
    pub budget_s: f64,
    /// Print the catalogue (construction, what it exposes, expected outcome) and exit.
    #[arg(long)]
    pub list: bool,
    /// CPU threads (default: one per core).
    #[arg(long)]
    pub threads: Option<usize>,
}

/// `wattcast stress`: print the table; fail (one line) when a "must" case fails.
pub fn stress(args: &StressArgs) -> Result<()> {
    if !(args.budget_s > 0.0 && args.budget_s.is_finite()) {
        return Err(Error::input(
            "--budget-s: must be a positive number of seconds",
        ));
    }
    let pool = crate::cpu::pool(args.threads)?;
    let cases = catalogue(args.full);
    if args.list {
        for c in &cases {
            let must = match c.must {
                Must::All => "must (all configurations)",
                Must::Watertight => "must (watertight), report (Möller–Trumbore)",
                Must::MtOnly => "must (Möller–Trumbore), report (watertight)",
                Must::Report => "report",
            };
            println!(
                "{}\n  construction: {}\n  exposes: {}\n  expected: {}\n  {}\n",
                c.name, c.construction, c.exposes, c.expected, must
            );
        }
        return Ok(());
    }
    if let Some(f) = args.case.as_deref() {
        if !cases.iter().any(|c| c.name.contains(f)) {
            return Err(Error::input(format!(
                "--case: no case name contains '{f}' (wattcast stress --list shows them)"
            )));
        }
    }
    let rows = pool.install(|| {
        run_all(
            &cases,
            args.case.as_deref(),
            Duration::from_secs_f64(args.budget_s),
        )
    });
    print!("{}", table(&rows));
    println!("note: the grid, kd and bvh rows use Möller–Trumbore (the structures cannot switch tests yet); watertight traversal is covered by naive-wt");
    summarise(&rows)
}

/// `Ok` when every "must" row passed, else one line naming the failures.
pub fn summarise(rows: &[Row]) -> Result<()> {
    let fails: Vec<String> = rows
        .iter()
        .filter(|r| r.verdict == "FAIL")
        .map(|r| {
            format!(
                "{}/{} ({} wrong, {} unfinished)",
                r.case, r.config, r.wrong, r.unfinished
            )
        })
        .collect();
    let reported = rows.iter().filter(|r| r.verdict == "report").count();
    println!(
        "stress: {} rows, {} must rows, {} failed, {} reported differences",
        rows.len(),
        rows.iter().filter(|r| r.must).count(),
        fails.len(),
        reported
    );
    if fails.is_empty() {
        Ok(())
    } else {
        Err(Error::other(format!(
            "stress: {} must cases failed: {}",
            fails.len(),
            fails.join(", ")
        )))
    }
}
