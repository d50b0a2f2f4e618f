//! Every structure's texture layout in one place (thesis chapter 4): how the triangles, grid
//! cells, Kd-tree nodes and BVH nodes are packed into float textures, each documented in the
//! module that writes it, with a CPU decoder that walks the packed texels as the shader does.
//! Each layout's integers are the thesis' floats where they are exact and bit patterns where
//! an index reaches 2^24 ([`texels::IndexCoding`]); each `pack` picks, `pack_with` can force
//! the bits.
//!
//! - [`texels`]: Equation 3-1's linear index to texel mapping, the triangle, normal and ray
//!   textures every pass shares, and the GL upload helpers.
//! - [`naive`]: the triangle list alone (the thesis' BasicAS).
//! - [`grid`]: the uniform grid's cell and list textures (Figures 4-2 to 4-4).
//! - [`kd`]: the Kd-tree's node texels (Figure 4-8) and Kd-restart's resume state.
//! - [`kd_shortstack`]: the same nodes under a short-stack traversal.
//! - [`bvh`]: the BVH's node texels with escape indices (Figure 4-13).
//! - [`bvh_ordered`]: the same nodes walked nearer child first.

pub mod bvh;
pub mod bvh_ordered;
pub mod grid;
pub mod kd;
pub mod kd_shortstack;
pub mod naive;
pub mod texels;

/// Every traversal of a shared layout, through the same checks: its decoder against the CPU
/// structure, and resuming that changes nothing.
#[cfg(test)]
mod tests {
    use crate::gpu::testkit;

    #[test]
    fn both_bvh_walks_decode_as_the_cpu_bvh_and_resume_alike() {
        testkit::check_bvh_layout(super::bvh::pack);
        testkit::check_bvh_layout(super::bvh_ordered::pack);
    }

    /// The same with every integer stored as bits (as a layout with an index of 2^24 or
    /// more is packed).
    #[test]
    fn both_bvh_walks_decode_alike_with_indices_as_bits() {
        testkit::check_bvh_layout(|b, t| super::bvh::pack_with(b, t, true));
        testkit::check_bvh_layout(|b, t| super::bvh_ordered::pack_with(b, t, true));
    }

    #[test]
    fn both_kd_traversals_decode_as_the_cpu_kd_tree_and_resume_alike() {
        for bits in [false, true] {
            let pack = |t: &_, tris: &_| super::kd::pack_with(t, tris, bits);
            testkit::check_kd_layout(pack, |p, l, ray, iters| p.intersect(l, ray, iters));
            testkit::check_kd_layout(pack, |p, l, ray, iters| {
                p.intersect_short_stack(l, ray, iters)
            });
        }
    }
}
