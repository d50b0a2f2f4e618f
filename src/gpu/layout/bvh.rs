//! The BVH on the GPU (thesis section 4.3.3, after Thrane and Simonsen 2005): its texture
//! packing (Figure 4-13), the stackless escape-index traversal (Figure 4-14) with its resume
//! state (Figure 4-15), and a CPU decoder that walks the packed texels step for step as
//! `glsl/trace_bvh.frag` does.
//!
//! ## Packing (Figure 4-13): three textures, one texel sequence
//!
//! The tree is written in depth-first order, left subtree before right (the order of
//! [`Bvh::nodes`]): an inner node takes one texel, a leaf takes one texel per triangle
//! (one or two) and has no texel of its own; its triangles are stored inline.
//!
//! | texel     | texture 1 (`u_bvh0`)          | texture 2 (`u_bvh1`)                          | texture 3 (`u_bvh2`) |
//! |-----------|-------------------------------|-----------------------------------------------|----------------------|
//! | inner     | box min xyz, `BVH_FLAG` = `BVH_BOX` (1) | box max xyz, `BVH_ESCAPE`: texels in the subtree | unused (0) |
//! | triangle  | v0 xyz, `BVH_FLAG` = `BVH_TRI` (0)      | v1 xyz, `BVH_PRIM`: primitive id       | v2 xyz, unused (0)   |
//!
//! (`BVH_ESCAPE` and `BVH_PRIM` are the same channel, alpha of texture 2, read according to
//! the flag.) The escape offset of an inner node is the number of texels of its subtree
//! (`2N - 1` for N triangles when every leaf holds one): added to the node's index it jumps
//! past the subtree. Uniform: `u_bvh_count`, the number of texels.
//!
//! `BVH_ESCAPE`, `BVH_PRIM` and the state's `BVH_NEXT` are integers in the layout's
//! [`IndexCoding`] (the thesis' floats unless the texels or the triangles reach 2^24;
//! [`crate::gpu::layout::texels`]); `BVH_FLAG` is the float 0 or 1 in both codings.
//! [`seq_texels`] writes a texel and [`texel_of`] reads it as the shaders do.
//!
//! ## Traversal
//!
//! From texel 0: at an inner node the ray is tested against the box (Woo's slab test over
//! `[0, closest hit so far]`); a hit goes to the next texel (the left child), a miss jumps
//! by the escape offset. A triangle texel is intersected and the ray goes to the next texel.
//! The ray is finished when the index reaches `u_bvh_count`.
//!
//! ## Resume state (Figure 4-15): one state texture
//!
//! r (`BVH_NEXT`): the index of the next texel to visit; g, b, a unused. One loop iteration
//! is one texel visited (a box test or a triangle test).
//!
//! ## Watertight (`--intersect watertight`, `WATERTIGHT` in the shader)
//!
//! The same texels and state; boxes are tested with [`ray_box_conservative`] (each exit
//! distance widened by `1 + 2 gamma(3)`, pbrt-v4) and triangles with
//! [`crate::base::intersect::watertight`].

use crate::accel::bvh::Bvh;
use crate::base::error::Result;
use crate::base::geom::{keep_closer, Aabb, Hit, Ray, Triangle, Vec3};
use crate::base::intersect::{ray_box, ray_box_conservative, Intersect};
use crate::gpu::layout::texels::{in_passes, IndexCoding, TexLayout, Texels, CHANNELS};
use crate::gpu::program::Uniform;

/// Texture 1 alpha: what the texel is.
pub const BVH_FLAG: usize = 3;
pub const BVH_TRI: f32 = 0.0;
pub const BVH_BOX: f32 = 1.0;
/// Texture 2 alpha: the escape offset (inner node) or the primitive id (triangle).
pub const BVH_ESCAPE: usize = 3;
pub const BVH_PRIM: usize = 3;
/// State channel: the next texel.
pub const BVH_NEXT: usize = 0;

/// The three textures of Figure 4-13 and the texel count (of one thread, for the ordered
/// walk).
pub const U_BVH: [Uniform; 3] = [
    Uniform::sampler("u_bvh0"),
    Uniform::sampler("u_bvh1"),
    Uniform::sampler("u_bvh2"),
];
pub const U_BVH_COUNT: Uniform = Uniform::value("u_bvh_count");
pub const UNIFORMS: &[Uniform] = &[U_BVH[0], U_BVH[1], U_BVH[2], U_BVH_COUNT];

/// The GLSL constants of this layout.
pub fn glsl_defines() -> String {
    format!(
        "#define BVH_FLAG {}\n#define BVH_TRI {:.1}\n#define BVH_BOX {:.1}\n#define BVH_ESCAPE {}\n#define BVH_PRIM {}\n#define BVH_NEXT {}\n",
        CHANNELS[BVH_FLAG],
        BVH_TRI,
        BVH_BOX,
        CHANNELS[BVH_ESCAPE],
        CHANNELS[BVH_PRIM],
        CHANNELS[BVH_NEXT]
    )
}

/// A BVH packed into its three textures.
#[derive(Clone, Debug)]
pub struct BvhPack {
    pub tex: [Texels; 3],
    /// How the integers are stored.
    pub coding: IndexCoding,
    /// The shader variant the decoder runs: `Intersect::Watertight` tests boxes with
    /// [`ray_box_conservative`] and triangles with the watertight test.
    pub intersect: Intersect,
}

/// Texels per subtree of `bvh` (a leaf's triangles, an inner node's one texel and its
/// children's): the escape offsets, whatever order the children are written in.
pub(super) fn subtree_texels(bvh: &Bvh) -> Vec<usize> {
    let n = bvh.nodes.len();
    // Children after their parent in depth-first order.
    let mut size = vec![0usize; n];
    for i in (0..n).rev() {
        let node = &bvh.nodes[i];
        size[i] = if node.is_leaf() {
            node.count as usize
        } else {
            1 + size[i + 1] + size[node.index as usize]
        };
    }
    size
}

/// One texel of a Figure 4-13 sequence, as the shaders read it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum SeqTexel {
    /// An inner node: its box, and the texels of its subtree.
    Box { bounds: Aabb, escape: i64 },
    /// A leaf's triangle and its primitive id.
    Tri { tri: Triangle, prim: u32 },
}

/// The texels of `x` in the three textures, its integers coded with `coding`.
pub fn seq_texels(x: &SeqTexel, coding: IndexCoding) -> Result<[[f32; 4]; 3]> {
    Ok(match *x {
        SeqTexel::Box { bounds, escape } => {
            let (lo, hi) = (bounds.min, bounds.max);
            let mut a = [lo.x, lo.y, lo.z, 0.0];
            let mut b = [hi.x, hi.y, hi.z, 0.0];
            a[BVH_FLAG] = BVH_BOX;
            b[BVH_ESCAPE] = coding.put(escape, "bvh escape offset")?;
            [a, b, [0.0; 4]]
        }
        SeqTexel::Tri { tri: t, prim } => {
            let mut a = [t.v[0].x, t.v[0].y, t.v[0].z, 0.0];
            let mut b = [t.v[1].x, t.v[1].y, t.v[1].z, 0.0];
            a[BVH_FLAG] = BVH_TRI;
            b[BVH_PRIM] = coding.put(prim as i64, "bvh primitive id")?;
            [a, b, [t.v[2].x, t.v[2].y, t.v[2].z, 0.0]]
        }
    })
}

/// The texels `t` of the three textures decoded by the flag of the first.
pub fn texel_of(t: [[f32; 4]; 3], coding: IndexCoding) -> SeqTexel {
    let [a, b, c] = t.map(|x| Vec3::new(x[0], x[1], x[2]));
    if t[0][BVH_FLAG] == BVH_BOX {
        SeqTexel::Box {
            bounds: Aabb::new(a, b),
            escape: coding.get(t[1][BVH_ESCAPE]),
        }
    } else {
        SeqTexel::Tri {
            tri: Triangle::new(a, b, c),
            prim: coding.get(t[1][BVH_PRIM]) as u32,
        }
    }
}

/// Append node `i` of `bvh` (built over `tris`) to `tex` as Figure 4-13 lays it out: a
/// leaf's triangles inline, or an inner node's box with escape offset `escape`.
pub(super) fn push_node(
    tex: &mut [Texels; 3],
    bvh: &Bvh,
    i: usize,
    tris: &[Triangle],
    (escape, coding): (usize, IndexCoding),
) -> Result<()> {
    let node = &bvh.nodes[i];
    let mut push = |x: SeqTexel| -> Result<()> {
        for (t, texel) in tex.iter_mut().zip(seq_texels(&x, coding)?) {
            t.push(texel);
        }
        Ok(())
    };
    if node.is_leaf() {
        for &id in &bvh.prims[node.index as usize..(node.index + node.count) as usize] {
            push(SeqTexel::Tri {
                tri: tris[id as usize],
                prim: id,
            })?;
        }
    } else {
        push(SeqTexel::Box {
            bounds: node.bounds,
            escape: escape as i64,
        })?;
    }
    Ok(())
}

/// Three empty textures with room for `n` texels each.
pub(super) fn textures(n: usize) -> [Texels; 3] {
    [
        Texels::with_capacity(n),
        Texels::with_capacity(n),
        Texels::with_capacity(n),
    ]
}

/// Pack `bvh` built over `tris` (the mesh's triangles), with the thesis' float indices
/// where they are exact.
pub fn pack(bvh: &Bvh, tris: &[Triangle]) -> Result<BvhPack> {
    pack_with(bvh, tris, false)
}

/// As [`pack`], with the bit coding of indices even where floats would be exact when
/// `force_bits` is set.
pub fn pack_with(bvh: &Bvh, tris: &[Triangle], force_bits: bool) -> Result<BvhPack> {
    let size = subtree_texels(bvh);
    let total = size.first().copied().unwrap_or(0);
    // Escape offsets and the next texel up to the texel count; primitive ids.
    let coding = IndexCoding::for_max(total.max(tris.len()), force_bits, "bvh")?;
    let mut tex = textures(total);
    for (i, &escape) in size.iter().enumerate() {
        push_node(&mut tex, bvh, i, tris, (escape, coding))?;
    }
    debug_assert_eq!(tex[0].len(), total);
    Ok(BvhPack {
        tex,
        coding,
        intersect: Intersect::Mt,
    })
}

/// The resume state of one ray (Figure 4-15, decoded): the next texel.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct BvhState {
    pub next: u32,
}

/// One Figure 4-13 texel sequence: `count` texels of `tex` from texel `base`, its integers
/// coded with `coding`, walked as Figure 4-14 with the ray–box and ray–triangle tests of
/// `intersect`.
#[derive(Clone, Copy, Debug)]
pub struct Sequence<'a> {
    pub tex: &'a [Texels; 3],
    pub base: u32,
    pub count: usize,
    pub coding: IndexCoding,
    pub intersect: Intersect,
}

/// A BVH texture layout whose decoder walks, for each ray, one sequence of it as Figure 4-14
/// does (the escape layout's one, or the thread of the ray's octant).
pub trait BvhWalk {
    /// The sequence `ray` walks.
    fn sequence(&self, ray: &Ray) -> Sequence<'_>;

    /// One traversal pass of at most `iters` loop iterations, exactly as the shaders run it;
    /// returns the iterations used. The ray is finished when `st.next` reaches the count.
    fn trace(
        &self,
        layout: TexLayout,
        ray: &Ray,
        st: &mut BvhState,
        best: &mut Option<Hit>,
        iters: u32,
    ) -> u32 {
        let s = self.sequence(ray);
        let mut i = st.next as i64;
        let mut it = 0;
        while it < iters && i < s.count as i64 {
            it += 1;
            let k = s.base + i as u32;
            match texel_of(s.tex.each_ref().map(|t| t.fetch(layout, k)), s.coding) {
                SeqTexel::Box { bounds, escape } => {
                    // Step: test the box; enter it, or jump past the subtree.
                    let far = best.map_or(f32::INFINITY, |h| h.t);
                    let hit = match s.intersect {
                        Intersect::Mt => ray_box(ray, &bounds, 0.0, far),
                        Intersect::Watertight => ray_box_conservative(ray, &bounds, 0.0, far),
                    };
                    i += if hit.is_some() { 1 } else { escape };
                }
                SeqTexel::Tri { tri, prim } => {
                    // Step: intersect the inline triangle.
                    if let Some(t) = s.intersect.hit(ray, &tri) {
                        keep_closer(best, Hit { t, prim });
                    }
                    i += 1;
                }
            }
        }
        st.next = i as u32;
        it
    }

    /// The closest hit and the iteration count, in passes of `iters` iterations.
    fn intersect(&self, layout: TexLayout, ray: &Ray, iters: u32) -> (Option<Hit>, u64) {
        let count = self.sequence(ray).count;
        in_passes(
            |st, best| self.trace(layout, ray, st, best, iters),
            |st: &BvhState| st.next as usize >= count,
        )
    }
}

impl BvhPack {
    /// The decoder of the `mode` variant of the shader.
    pub fn with_intersect(mut self, mode: Intersect) -> Self {
        self.intersect = mode;
        self
    }

    /// Texels in the sequence (`u_bvh_count`).
    pub fn count(&self) -> usize {
        self.tex[0].len()
    }
}

impl BvhWalk for BvhPack {
    /// The one sequence, with the shader variant's tests.
    fn sequence(&self, _: &Ray) -> Sequence<'_> {
        Sequence {
            tex: &self.tex,
            base: 0,
            count: self.count(),
            coding: self.coding,
            intersect: self.intersect,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::accel::{Accel, Counters};
    use crate::gpu::testkit;

    #[test]
    fn texel_sequence_follows_figures_4_13_and_4_14() {
        for mesh in testkit::meshes() {
            let bvh = Bvh::build(&mesh);
            let p = pack(&bvh, &mesh.tris).unwrap();
            // One texel per inner node and per triangle; every triangle exactly once.
            let inner = bvh.nodes.iter().filter(|n| !n.is_leaf()).count();
            assert_eq!(p.count(), inner + mesh.active.len());
            let mut prims: Vec<u32> = (0..p.count())
                .filter(|&k| p.tex[0].data[k][BVH_FLAG] == BVH_TRI)
                .map(|k| p.tex[1].data[k][BVH_PRIM] as u32)
                .collect();
            prims.sort_unstable();
            assert_eq!(prims, mesh.active);
            // The root's escape offset jumps to the end.
            if p.tex[0].data[0][BVH_FLAG] == BVH_BOX {
                assert_eq!(p.tex[1].data[0][BVH_ESCAPE] as usize, p.count());
            }
            assert_eq!(p.coding, IndexCoding::Float);
        }
    }

    /// Escape offsets and primitive ids beyond 2^24 (texels coded alone, no tree of that
    /// size built) decode to the same values in the bit coding; the float coding refuses
    /// them.
    #[test]
    fn texels_hold_escapes_and_ids_beyond_2_24() {
        use crate::gpu::layout::texels::{BITS_LIMIT, INDEX_LIMIT};
        let bounds = Aabb::new(Vec3::ZERO, Vec3::ONE);
        let tri = Triangle::new(Vec3::ZERO, Vec3::X, Vec3::Y);
        for v in [INDEX_LIMIT, 16_786_357, (1 << 30) + 1, BITS_LIMIT - 1] {
            for x in [
                SeqTexel::Box {
                    bounds,
                    escape: v as i64,
                },
                SeqTexel::Tri {
                    tri,
                    prim: v as u32,
                },
            ] {
                let t = seq_texels(&x, IndexCoding::Bits).unwrap();
                assert_eq!(texel_of(t, IndexCoding::Bits), x);
                assert!(seq_texels(&x, IndexCoding::Float).is_err());
            }
        }
        // A box missed jumps by the decoded escape offset: past the end of a sequence
        // whose count lies beyond 2^24.
        let count = INDEX_LIMIT + 9;
        let mut tex = textures(1);
        let t = seq_texels(
            &SeqTexel::Box {
                bounds,
                escape: count as i64,
            },
            IndexCoding::Bits,
        )
        .unwrap();
        for (x, texel) in tex.iter_mut().zip(t) {
            x.push(texel);
        }
        let s = Sequence {
            tex: &tex,
            base: 0,
            count,
            coding: IndexCoding::Bits,
            intersect: Intersect::Mt,
        };
        struct One<'a>(Sequence<'a>);
        impl BvhWalk for One<'_> {
            fn sequence(&self, _: &Ray) -> Sequence<'_> {
                self.0
            }
        }
        let away = Ray::new(Vec3::splat(-1.0), Vec3::new(-1.0, 0.0, 0.0));
        let mut st = BvhState::default();
        assert_eq!(
            One(s).trace(TexLayout::new(4096).unwrap(), &away, &mut st, &mut None, 8),
            1
        );
        assert_eq!(st.next as usize, count);
    }

    /// The watertight decoder against the CPU BVH's watertight traversal and the watertight
    /// test over every triangle, axis-parallel rays from box faces included.
    #[test]
    fn watertight_decoder_matches_the_cpu_bvh_and_naive() {
        for method in [crate::accel::Method::Faithful, crate::accel::Method::Sah] {
            let params = crate::accel::BuildParams {
                intersect: Intersect::Watertight,
                method,
                ..Default::default()
            };
            for mesh in testkit::meshes() {
                let bvh = Bvh::build_with(&mesh, &params);
                let p = pack(&bvh, &mesh.tris)
                    .unwrap()
                    .with_intersect(Intersect::Watertight);
                let mut planes: [Vec<f32>; 3] = Default::default();
                for n in &bvh.nodes {
                    for (a, pa) in planes.iter_mut().enumerate() {
                        pa.push(n.bounds.min[a]);
                        pa.push(n.bounds.max[a]);
                    }
                }
                let l = TexLayout::new(3).unwrap();
                let mut rays = testkit::rays(&mesh);
                rays.extend(testkit::axis_rays(&planes));
                for ray in &rays {
                    let (got, _) = p.intersect(l, ray, u32::MAX);
                    let want = bvh.intersect(ray, &mut Counters::default());
                    assert!(
                        testkit::agree_with(Intersect::Watertight, &mesh, ray, want, got),
                        "{}: {ray:?}: CPU {want:?} vs {got:?}",
                        mesh.name
                    );
                    let naive = testkit::naive_hit(Intersect::Watertight, &mesh, ray);
                    assert!(
                        testkit::agree_with(Intersect::Watertight, &mesh, ray, naive, got),
                        "{}: {ray:?}: naive {naive:?} vs {got:?}",
                        mesh.name
                    );
                }
            }
        }
    }
}
