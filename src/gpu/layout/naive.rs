//! The naive caster on the GPU (the thesis' BasicAS): the active triangles once each in the
//! triangle vertex textures ([`TriTexels`], texel k = the k-th active triangle), every ray
//! tested against every texel in order by `glsl/trace_naive.frag`.
//!
//! Resume state: one state texture, r (`NAIVE_NEXT`) the next triangle texel (coded as the
//! layout's [`IndexCoding`], like the primitive ids); g, b, a unused. One loop iteration is
//! one triangle test. Uniform: `u_tri_count`.
//!
//! The triangle test is the shader variant's (`--intersect`): Möller–Trumbore, or the
//! watertight test ([`NaivePack::with_intersect`] makes the decoder run the same).

use crate::base::error::Result;
use crate::base::geom::{keep_closer, Hit, Ray};
use crate::base::intersect::Intersect;
use crate::gpu::layout::texels::{IndexCoding, TexLayout, TriTexels, CHANNELS};
use crate::gpu::program::Uniform;
use crate::scene::Mesh;

/// State channel: the next triangle texel.
pub const NAIVE_NEXT: usize = 0;

/// The texels to test (after the triangle textures, [`crate::gpu::layout::texels::U_TRI`]).
pub const U_TRI_COUNT: Uniform = Uniform::value("u_tri_count");
pub const UNIFORMS: &[Uniform] = &[U_TRI_COUNT];

/// The GLSL constants of this layout.
pub fn glsl_defines() -> String {
    format!("#define NAIVE_NEXT {}\n", CHANNELS[NAIVE_NEXT])
}

#[derive(Clone, Debug)]
pub struct NaivePack {
    pub tris: TriTexels,
    /// The ray–triangle test the decoder runs (the shader's `--intersect` variant).
    pub intersect: Intersect,
}

/// Pack `mesh`'s active triangles, with the thesis' float indices where they are exact.
pub fn pack(mesh: &Mesh) -> Result<NaivePack> {
    pack_with(mesh, false)
}

/// As [`pack`], with the bit coding of indices even where floats would be exact when
/// `force_bits` is set.
pub fn pack_with(mesh: &Mesh, force_bits: bool) -> Result<NaivePack> {
    // Primitive ids below the triangle count, the next texel up to the active count.
    let coding = IndexCoding::for_max(mesh.tris.len(), force_bits, "naive triangles")?;
    Ok(NaivePack {
        tris: TriTexels::pack(&mesh.tris, &mesh.active, coding, "naive triangles")?,
        intersect: Intersect::Mt,
    })
}

impl NaivePack {
    /// The decoder of the `mode` variant of the shader.
    pub fn with_intersect(mut self, mode: Intersect) -> Self {
        self.intersect = mode;
        self
    }

    /// One traversal pass from texel `*next`, at most `iters` tests; returns the iterations.
    pub fn trace(
        &self,
        layout: TexLayout,
        ray: &Ray,
        next: &mut u32,
        best: &mut Option<Hit>,
        iters: u32,
    ) -> u32 {
        let n = self.tris.len() as u32;
        let mut it = 0;
        while it < iters && *next < n {
            it += 1;
            let (tri, prim) = self.tris.fetch(layout, *next);
            if let Some(t) = self.intersect.hit(ray, &tri) {
                keep_closer(best, Hit { t, prim });
            }
            *next += 1;
        }
        it
    }

    /// The closest hit and the iteration count.
    pub fn intersect(&self, layout: TexLayout, ray: &Ray) -> (Option<Hit>, u64) {
        let mut next = 0;
        let mut best = None;
        let it = self.trace(layout, ray, &mut next, &mut best, u32::MAX);
        (best, it as u64)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::accel::naive::Naive;
    use crate::gpu::testkit;

    #[test]
    fn decoder_matches_the_cpu_naive_caster() {
        testkit::check_decoder(
            &[()],
            &[4096, 7],
            testkit::Cost::ActiveTriangles,
            |mesh, ()| (Naive::build(mesh), pack(mesh).unwrap()),
            |p, l, ray| p.intersect(l, ray),
        );
    }

    #[test]
    fn decoder_matches_the_cpu_naive_caster_with_indices_as_bits() {
        testkit::check_decoder(
            &[()],
            &[64],
            testkit::Cost::ActiveTriangles,
            |mesh, ()| {
                let p = pack_with(mesh, true).unwrap();
                assert_eq!(p.tris.coding, IndexCoding::Bits);
                (Naive::build(mesh), p)
            },
            |p, l, ray| p.intersect(l, ray),
        );
    }

    #[test]
    fn watertight_decoder_is_the_watertight_test_over_every_triangle() {
        for mesh in testkit::meshes() {
            let p = pack(&mesh).unwrap().with_intersect(Intersect::Watertight);
            assert_eq!(p.tris.coding, IndexCoding::Float);
            let l = TexLayout::new(7).unwrap();
            for ray in testkit::rays(&mesh) {
                let want = testkit::naive_hit(Intersect::Watertight, &mesh, &ray);
                assert_eq!(p.intersect(l, &ray).0, want, "{}: {ray:?}", mesh.name);
            }
        }
    }
}
