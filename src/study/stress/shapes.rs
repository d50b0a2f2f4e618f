//! The constructions several themes share: a case's mesh, the tiled square, tiny
//! triangles, points on triangles and rays aimed at them.

use crate::base::geom::{Ray, Triangle, Vec3};
use crate::scene::soup::Pcg;
use crate::scene::Mesh;

/// The mesh of a case (every case's triangles have area).
pub fn mesh(name: &str, tris: Vec<Triangle>) -> Mesh {
    Mesh::new(name, format!("stress case {name}"), tris).expect("stress meshes have area")
}

/// The triangle (0,0,0), (1,0,0), (0,1,0).
pub fn unit_triangle() -> Triangle {
    Triangle::new(Vec3::ZERO, Vec3::X, Vec3::Y)
}

/// Two tiny triangles in the corners (0,0,0) and (1,1,1), which make a soup's box exactly
/// `[0,1]^3` (so that the planes `k / 8` are the grid's and the Kd-tree's planes).
pub fn corners() -> [Triangle; 2] {
    [
        Triangle::new(
            Vec3::ZERO,
            Vec3::new(0.01, 0.0, 0.0),
            Vec3::new(0.0, 0.01, 0.0),
        ),
        Triangle::new(
            Vec3::ONE,
            Vec3::new(0.99, 1.0, 1.0),
            Vec3::new(1.0, 0.99, 1.0),
        ),
    ]
}

/// `2 n^2` triangles tiling the square `offset + [0, size]^2` in the z = offset.z plane,
/// with every shared vertex computed once (so shared edges are bit-identical).
pub fn quad(n: usize, offset: Vec3, size: f32) -> Vec<Triangle> {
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
    t
}

/// An equilateral-ish triangle of size `s` about `c`, facing `n`.
pub fn tiny_tri(c: Vec3, n: Vec3, s: f32) -> Triangle {
    let a = n.any_orthonormal_vector();
    let b = n.cross(a);
    Triangle::new(c + a * s, c - a * s * 0.5 + b * s, c - a * s * 0.5 - b * s)
}

/// A uniformly random point of `t`.
pub fn point_in(r: &mut Pcg, t: &Triangle) -> Vec3 {
    let (mut u, mut v) = (r.f32(), r.f32());
    if u + v > 1.0 {
        u = 1.0 - u;
        v = 1.0 - v;
    }
    t.v[0] + (t.v[1] - t.v[0]) * u + (t.v[2] - t.v[0]) * v
}

/// Rays from random directions (from distance `dist`) at random points of random triangles.
pub fn aimed(r: &mut Pcg, tris: &[Triangle], n: usize, dist: f32) -> Vec<Ray> {
    (0..n)
        .map(|_| {
            let t = &tris[r.next_u32() as usize % tris.len()];
            let p = point_in(r, t);
            let d = r.unit();
            Ray::new(p - d * dist, d)
        })
        .collect()
}
