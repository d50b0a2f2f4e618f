//! Procedural test geometry shared by tests, benches and the stress suite: a small
//! deterministic random generator, random triangle soups and random rays.

use crate::base::geom::{Ray, Triangle, Vec3};
use crate::scene::Mesh;

/// PCG32 (O'Neill): small, fast and the same on every machine for a given seed.
#[derive(Clone, Debug)]
pub struct Pcg(u64);

impl Pcg {
    pub fn new(seed: u64) -> Pcg {
        let mut p = Pcg(seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407));
        p.next_u32();
        p
    }

    pub fn next_u32(&mut self) -> u32 {
        let old = self.0;
        self.0 = old
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        let xorshifted = (((old >> 18) ^ old) >> 27) as u32;
        let rot = (old >> 59) as u32;
        xorshifted.rotate_right(rot)
    }

    /// Uniform in [0, 1).
    pub fn f32(&mut self) -> f32 {
        (self.next_u32() >> 8) as f32 * (1.0 / (1u32 << 24) as f32)
    }

    /// Uniform in [lo, hi).
    pub fn range(&mut self, lo: f32, hi: f32) -> f32 {
        lo + (hi - lo) * self.f32()
    }

    pub fn vec_in(&mut self, lo: Vec3, hi: Vec3) -> Vec3 {
        Vec3::new(
            self.range(lo.x, hi.x),
            self.range(lo.y, hi.y),
            self.range(lo.z, hi.z),
        )
    }

    /// A uniformly distributed unit vector.
    pub fn unit(&mut self) -> Vec3 {
        loop {
            let v = self.vec_in(Vec3::splat(-1.0), Vec3::splat(1.0));
            let l = v.length_squared();
            if l > 1e-6 && l <= 1.0 {
                return v / l.sqrt();
            }
        }
    }
}

/// `n` random triangles in the unit cube with edges up to `size` long.
pub fn soup(seed: u64, n: usize, size: f32) -> Mesh {
    let mut r = Pcg::new(seed);
    let tris = (0..n)
        .map(|_| {
            let a = r.vec_in(Vec3::ZERO, Vec3::ONE);
            Triangle::new(
                a,
                a + r.unit() * r.range(0.0, size),
                a + r.unit() * r.range(0.0, size),
            )
        })
        .collect();
    Mesh::new(
        format!("soup{seed}"),
        format!("random soup (seed {seed}, {n} triangles)"),
        tris,
    )
    .expect("a random soup has triangles with area")
}

/// `n` random rays: origins on a sphere of radius 2 around the unit cube's centre, aimed at
/// random points inside the cube.
pub fn rays(seed: u64, n: usize) -> Vec<Ray> {
    let mut r = Pcg::new(seed ^ 0x9e37_79b9_7f4a_7c15);
    let c = Vec3::splat(0.5);
    (0..n)
        .map(|_| {
            let o = c + r.unit() * 2.0;
            let t = r.vec_in(Vec3::ZERO, Vec3::ONE);
            Ray::new(o, (t - o).normalize())
        })
        .collect()
}
