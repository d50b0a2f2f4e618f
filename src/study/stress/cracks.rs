//! Cracks: rays through the shared edges and vertices of tiled and closed meshes, which
//! a watertight test never lets through (a must for the watertight configurations; the
//! Möller–Trumbore misses are reported).

use super::shapes::quad;
use super::{Case, Check, Gen, Must};
use crate::base::geom::{Ray, Triangle, Vec3};
use crate::scene::soup::Pcg;
use std::f32::consts::{FRAC_PI_2, PI};

/// `quad-N`: the tiled unit square at each side count N.
pub fn quads(g: &mut Gen) -> Vec<Case> {
    let cap = g.size(1500, 20_000);
    g.quad_sides()
        .iter()
        .map(|&n| {
            let name = format!("quad-{n}");
            let rays = quad_rays(n, Vec3::ZERO, 1.0, cap, n as u64);
            Case::from_tris(&name, quad(n, Vec3::ZERO, 1.0), rays, Must::Watertight, Check::AllHit)
                .about(
                    format!("{} triangles tiling [0,1]^2 at z = 0; rays through interior vertices, edge midpoints and random edge points, perpendicular and oblique", 2 * n * n),
                    "cracks along shared edges and at shared vertices (non-watertight test)",
                    "watertight: every ray hits; Möller–Trumbore: misses reported",
                )
        })
        .collect()
}

/// `quad-far-N`: the two smallest quads, of side 1024, far from the origin.
pub fn far_quads(g: &mut Gen) -> Vec<Case> {
    let cap = g.size(1500, 20_000);
    let off = Vec3::new(148376.0, 1234.0, -223423.0);
    g.quad_sides()
        .iter()
        .take(2)
        .map(|&n| {
            let name = format!("quad-far-{n}");
            let rays = quad_rays(n, off, 1024.0, cap, 7 + n as u64);
            Case::from_tris(
                &name,
                quad(n, off, 1024.0),
                rays,
                Must::Watertight,
                Check::AllHit,
            )
            .about(
                format!("quad-{n} of side 1024 moved to (148376, 1234, -223423)"),
                "cracks from the loss of precision far from the origin",
                "watertight: every ray hits",
            )
        })
        .collect()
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
    for s in sample(&mut r, n * m) {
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

/// A closed UV sphere of radius 1 about the origin (`stacks` x `slices`, shared vertices):
/// its triangles and vertices.
fn sphere(stacks: usize, slices: usize) -> (Vec<Triangle>, Vec<Vec3>) {
    let mut v = vec![Vec3::new(0.0, 0.0, 1.0)];
    for i in 1..stacks {
        let th = PI * i as f32 / stacks as f32;
        for j in 0..slices {
            let ph = 2.0 * PI * j as f32 / slices as f32;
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
            let (a, b) = (ring(i, j), ring(i, j + 1));
            let (c, d) = (ring(i + 1, j + 1), ring(i + 1, j));
            t.push(Triangle::new(v[a], v[b], v[c]));
            t.push(Triangle::new(v[a], v[c], v[d]));
        }
    }
    (t, v)
}

pub fn sphere_inside(g: &mut Gen) -> Vec<Case> {
    let (t, v) = sphere(g.size(24, 64), g.size(48, 128));
    let n = g.size(3000, 20_000);
    let rng = &mut g.rng;
    let mut rays = Vec::new();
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
    let construction = format!("closed UV sphere of {} triangles with shared vertices; rays from the centre and random interior points, random and aimed at vertices", t.len());
    vec![
        Case::from_tris("sphere-inside", t, rays, Must::Watertight, Check::AllHit).about(
            construction,
            "escape through cracks of a closed mesh",
            "every ray hits something",
        ),
    ]
}

pub fn fold_graze(g: &mut Gen) -> Vec<Case> {
    let (o, z1) = (Vec3::ZERO, Vec3::Z);
    let t = vec![
        Triangle::new(o, z1, Vec3::X + Vec3::Z * 0.5),
        Triangle::new(o, Vec3::Y + Vec3::Z * 0.5, z1),
    ];
    let rng = &mut g.rng;
    let mut rays = Vec::new();
    for k in 0..2000 {
        let p = Vec3::new(0.0, 0.0, 0.05 + 0.9 * rng.f32());
        // Directions in the xy plane from inside the fold (angles 0..90 degrees, with
        // grazing angles near 0 and 90) and from the outside quadrant.
        let e = 10f32.powf(-6.0 * rng.f32());
        let a = match k % 4 {
            0 => e,
            1 => FRAC_PI_2 - e,
            2 => FRAC_PI_2 * rng.f32(),
            _ => PI + FRAC_PI_2 * rng.f32(),
        };
        let dir_from = Vec3::new(a.cos(), a.sin(), 0.2 * (rng.f32() - 0.5)).normalize();
        rays.push(Ray::new(p + dir_from * 2.0, -dir_from));
    }
    vec![Case::from_tris("fold-graze", t, rays, Must::Watertight, Check::AllHit)
        .about(
            "two triangles folded at 90 degrees along the z axis; rays aimed at the shared edge, grazing either face and from outside the fold",
            "cracks along a non-planar shared edge at grazing angles",
            "every ray hits one of the two",
        )]
}

pub fn fan_vertex(g: &mut Gen) -> Vec<Case> {
    let slices = 64;
    let c = Vec3::new(0.5, 0.5, 0.5);
    let rim: Vec<Vec3> = (0..slices)
        .map(|j| {
            let a = 2.0 * PI * j as f32 / slices as f32;
            c + Vec3::new(a.cos(), a.sin(), 0.0) * 0.4
        })
        .collect();
    let t = (0..slices)
        .map(|j| Triangle::new(c, rim[j], rim[(j + 1) % slices]))
        .collect();
    let rng = &mut g.rng;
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
    vec![Case::from_tris("fan-vertex", t, rays, Must::Watertight, Check::AllHit)
        .about(
            "a disc of 64 triangles around one shared vertex; rays through the vertex and along the spokes from random directions",
            "a hole at a high-valence vertex",
            "every ray hits",
        )]
}
