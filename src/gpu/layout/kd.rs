//! The Kd-tree on the GPU (thesis section 4.2.3): its texture packing (Figure 4-8), the
//! Kd-restart traversal of Foley and Sugerman (2005) with its resume state (Figure 4-9), and
//! a CPU decoder that walks the packed texels step for step as `glsl/trace_kd.frag` does.
//!
//! ## Packing (Figure 4-8): one texel per node, node `i` at texel `i`, root at 0
//!
//! | node  | r (`KD_INDEX`)          | g (`KD_SPLIT`) | b      | a (`KD_TYPE`)                        |
//! |-------|-------------------------|----------------|--------|--------------------------------------|
//! | inner | left child node index   | split position | unused | `KD_AXIS_X` - axis: -2 x, -3 y, -4 z |
//! | leaf  | first triangle texel    | unused         | unused | triangle count, >= 0                 |
//!
//! The right child is always the node after the left one (`left + 1`). A negative alpha is
//! an inner node; a leaf's alpha is its triangle count. The thesis says a positive count;
//! the median build also makes empty leaves, whose alpha is 0 and which are leaves too.
//! `KD_INDEX` and `KD_TYPE` (the axis types and counts alike), the primitive ids and the
//! state's `KD_FLAG` and `KD_NODE` are integers in the layout's [`IndexCoding`]: the
//! thesis' floats unless the triangle count, the nodes or the triangle texels reach 2^24
//! (as the faithful tree of a 2M-triangle scene does), then bits
//! ([`crate::gpu::layout::texels`]). [`node_texel`] writes a node texel and
//! [`node_of_texel`] reads it as the shaders do.
//! The triangle vertex textures ([`TriTexels`]) hold `leaf_tris` in order, each leaf's
//! triangles consecutively (a triangle repeated in every leaf it reaches). Uniforms:
//! `u_kd_min`, `u_kd_max`, the tree's box.
//!
//! ## Kd-restart
//!
//! No stack: a ray descends from the root over the segment `[tMin, tMax]` of its path that
//! is still to be searched, keeping only the near child at each node (Figure 4-7's cases,
//! as the CPU decides them: near only when the split is beyond `tMax` or behind the origin,
//! far only when it is at or before `tMin`, otherwise near with `tMax` cut to the split).
//! After a leaf, a hit no further than the leaf's `tMax` ends the ray; otherwise the ray
//! restarts from the root with `tMin` = the leaf's `tMax` and `tMax` = the box exit, and
//! ends when the leaf reached the box exit. Every leaf search strictly advances `tMin`.
//!
//! ## Resume state (Figure 4-9): one state texture
//!
//! | r (`KD_FLAG`)                                     | g (`KD_NODE`)                         | b      | a      |
//! |---------------------------------------------------|---------------------------------------|--------|--------|
//! | `KD_TRAVERSE` (-1), or k >= 0: testing triangle k of the leaf | node index, or `KD_FINISHED` (-1) | tMin   | tMax   |
//!
//! On the first pass the state is initialised from the box test (a ray that misses the box
//! is finished at once). One loop iteration is one node visit or one triangle test.
//!
//! ## Watertight (`--intersect watertight`, `WATERTIGHT` in the shader)
//!
//! The same texels and state; triangles are tested with [`crate::base::intersect::watertight`],
//! the tree's box with [`ray_box_conservative`], and two decisions are widened by
//! [`T_WIDEN`] (pbrt-v4's `1 + 2 gamma(3)`) towards visiting more, as the CPU tree's
//! watertight traversal does: near only when `tSplit > tMax W` (a split within rounding
//! beyond `tMax` sends the ray into both children), and a leaf's hit ends the ray when
//! `t <= tMax W`. The far-only rule stays the thesis' `tSplit <= tMin`: the CPU stack
//! traversal's widened `tSplit W < tMin` cannot be used with restarts, because a restart
//! sets `tMin` to a `tSplit`, and at that node the widened rule would send the ray into the
//! near child again, for ever; with `tSplit <= tMin` every leaf still strictly advances
//! `tMin`.

use crate::accel::kdtree::KdNode;
use crate::accel::kdtree::KdTree;
use crate::base::error::Result;
use crate::base::geom::{keep_closer, Aabb, Hit, Ray, Triangle, Vec3};
use crate::base::intersect::{ray_box, ray_box_conservative, Intersect, T_WIDEN};
use crate::gpu::layout::texels::{in_passes, IndexCoding, TexLayout, Texels, TriTexels, CHANNELS};
use crate::gpu::program::Uniform;

/// Node texel channels.
pub const KD_INDEX: usize = 0;
pub const KD_SPLIT: usize = 1;
pub const KD_TYPE: usize = 3;
/// The inner-node type in `KD_TYPE` of a split along X; along axis `a` it is
/// `KD_AXIS_X - a` ([`kd_type`]; Y -3, Z -4), so that `KD_AXIS_X - type` is the axis
/// ([`kd_axis`], `KD_AXIS_OF` in the shaders).
pub const KD_AXIS_X: i32 = -2;
/// State channels.
pub const KD_FLAG: usize = 0;
pub const KD_NODE: usize = 1;
pub const KD_TMIN: usize = 2;
pub const KD_TMAX: usize = 3;
pub const KD_TRAVERSE: i32 = -1;
pub const KD_FINISHED: i32 = -1;

/// The node texture and the tree's box.
pub const U_KD_NODES: Uniform = Uniform::sampler("u_kd_nodes");
pub const U_KD_MIN: Uniform = Uniform::value("u_kd_min");
pub const U_KD_MAX: Uniform = Uniform::value("u_kd_max");
pub const UNIFORMS: &[Uniform] = &[U_KD_NODES, U_KD_MIN, U_KD_MAX];

/// The `KD_TYPE` of an inner node split along axis `a`.
pub fn kd_type(a: usize) -> i32 {
    KD_AXIS_X - a as i32
}

/// The split axis of an inner node of type `ty` (`KD_AXIS_OF` in the shaders).
pub fn kd_axis(ty: i32) -> usize {
    (KD_AXIS_X - ty) as usize
}

/// The GLSL constants of this layout.
pub fn glsl_defines() -> String {
    format!(
        "#define KD_INDEX {}\n#define KD_SPLIT {}\n#define KD_TYPE {}\n#define KD_AXIS_X {}\n#define KD_AXIS_OF(t) (KD_AXIS_X - (t))\n#define KD_FLAG {}\n#define KD_NODE {}\n#define KD_TMIN {}\n#define KD_TMAX {}\n#define KD_TRAVERSE {}\n#define KD_FINISHED {}\n",
        CHANNELS[KD_INDEX],
        CHANNELS[KD_SPLIT],
        CHANNELS[KD_TYPE],
        KD_AXIS_X,
        CHANNELS[KD_FLAG],
        CHANNELS[KD_NODE],
        CHANNELS[KD_TMIN],
        CHANNELS[KD_TMAX],
        KD_TRAVERSE,
        KD_FINISHED
    )
}

/// A Kd-tree packed into textures.
#[derive(Clone, Debug)]
pub struct KdPack {
    pub min: Vec3,
    pub max: Vec3,
    pub nodes: Texels,
    pub tris: TriTexels,
    /// The shader variant the decoder runs (see "Watertight" above).
    pub intersect: Intersect,
}

/// The texel of node `n` (Figure 4-8), its integers coded with `coding`.
pub fn node_texel(n: &KdNode, coding: IndexCoding) -> Result<[f32; 4]> {
    let mut t = [0.0f32; 4];
    if n.is_leaf() {
        t[KD_INDEX] = coding.put(n.index as i64, "kd-tree triangle texel")?;
        t[KD_TYPE] = coding.put(n.count as i64, "kd-tree leaf count")?;
    } else {
        t[KD_INDEX] = coding.put(n.index as i64, "kd-tree node")?;
        t[KD_SPLIT] = n.split;
        t[KD_TYPE] = coding.code(kd_type(n.axis as usize) as i64);
    }
    Ok(t)
}

/// A node texel as the shaders read it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum NodeTexel {
    /// Children `left` and `left + 1`, split along `axis` at `split`.
    Inner { left: i32, axis: usize, split: f32 },
    /// `count` triangles from triangle texel `first`.
    Leaf { first: i32, count: i32 },
}

/// Node texel `t` decoded (`KD_TYPE` negative: an inner node).
pub fn node_of_texel(t: [f32; 4], coding: IndexCoding) -> NodeTexel {
    let ty = coding.get(t[KD_TYPE]) as i32;
    let index = coding.get(t[KD_INDEX]) as i32;
    if ty < 0 {
        NodeTexel::Inner {
            left: index,
            axis: kd_axis(ty),
            split: t[KD_SPLIT],
        }
    } else {
        NodeTexel::Leaf {
            first: index,
            count: ty,
        }
    }
}

/// Pack `tree` built over `tris` (the mesh's triangles), with the thesis' float indices
/// where they are exact.
pub fn pack(tree: &KdTree, tris: &[Triangle]) -> Result<KdPack> {
    pack_with(tree, tris, false)
}

/// As [`pack`], with the bit coding of indices even where floats would be exact when
/// `force_bits` is set.
pub fn pack_with(tree: &KdTree, tris: &[Triangle], force_bits: bool) -> Result<KdPack> {
    // Nodes, triangle texels (and so leaf counts) and primitive ids.
    let max = tree.nodes.len().max(tree.leaf_tris.len()).max(tris.len());
    let coding = IndexCoding::for_max(max, force_bits, "kd-tree")?;
    let mut nodes = Texels::with_capacity(tree.nodes.len());
    for n in &tree.nodes {
        nodes.push(node_texel(n, coding)?);
    }
    Ok(KdPack {
        min: tree.bounds.min,
        max: tree.bounds.max,
        nodes,
        tris: TriTexels::pack(tris, &tree.leaf_tris, coding, "kd-tree triangles")?,
        intersect: Intersect::Mt,
    })
}

/// The resume state of one ray (Figure 4-9, its integers decoded), plus whether the first
/// pass has run.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct KdState {
    pub first_pass: bool,
    pub flag: i32,
    pub node: i32,
    pub t_min: f32,
    pub t_max: f32,
}

impl Default for KdState {
    fn default() -> Self {
        KdState {
            first_pass: true,
            flag: KD_TRAVERSE,
            node: 0,
            t_min: 0.0,
            t_max: 0.0,
        }
    }
}

impl KdState {
    pub fn finished(&self) -> bool {
        !self.first_pass && self.node == KD_FINISHED
    }

    /// On the first pass, start at the root over the box interval `bx`, or finish a ray
    /// that misses the box. Whether the ray has anything to do.
    pub(super) fn start(&mut self, bx: Option<(f32, f32)>) -> bool {
        if !self.first_pass {
            return true;
        }
        self.first_pass = false;
        match bx {
            None => {
                self.node = KD_FINISHED;
                false
            }
            Some((t0, t1)) => {
                self.flag = KD_TRAVERSE;
                self.node = 0;
                self.t_min = t0;
                self.t_max = t1;
                true
            }
        }
    }
}

/// Figure 4-7's cases at an inner node, as the CPU decides them.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) enum Descend {
    /// Only this child: the split is beyond the segment or behind the origin, or the ray
    /// does not move along the axis.
    Near(i32),
    /// Only this child: the split is at or before the segment's start.
    Far(i32),
    /// Both: the near child first, over the segment cut at `t_split`.
    Split { near: i32, far: i32, t_split: f32 },
}

impl KdPack {
    /// The decoder of the `mode` variant of the shader.
    pub fn with_intersect(mut self, mode: Intersect) -> Self {
        self.intersect = mode;
        self
    }

    /// The tree's box interval along `ray` (conservative for the watertight test `mode`).
    fn box_interval(&self, ray: &Ray, mode: Intersect) -> Option<(f32, f32)> {
        let root = Aabb::new(self.min, self.max);
        match mode {
            Intersect::Mt => ray_box(ray, &root, 0.0, f32::INFINITY),
            Intersect::Watertight => ray_box_conservative(ray, &root, 0.0, f32::INFINITY),
        }
    }

    /// The walk resumed from `st` (started on the first pass; box and triangle tests of
    /// `mode`) and the ray's box exit, or `None` for a ray that misses the box.
    pub(super) fn resume(
        &self,
        layout: TexLayout,
        ray: &Ray,
        mode: Intersect,
        st: &mut KdState,
    ) -> Option<(f32, Walk)> {
        let bx = self.box_interval(ray, mode);
        let t_exit = bx.map_or(0.0, |b| b.1);
        if !st.start(bx) {
            return None;
        }
        let mut w = Walk {
            node: st.node,
            flag: st.flag,
            t_min: st.t_min,
            t_max: st.t_max,
            mode,
            coding: self.tris.coding,
            first: 0,
            count: 0,
        };
        // The current leaf's triangles, when resuming inside a leaf.
        if w.node >= 0 && w.flag >= 0 {
            w.leaf_texels(self.nodes.fetch(layout, w.node as u32));
        }
        Some((t_exit, w))
    }

    /// Figure 4-7 at the inner node with children `left`, `left + 1` split along axis `a` at
    /// `split`, for the segment `[t_min, t_max]`, the near-only case taken for splits beyond
    /// `t_beyond` (`t_max`, widened for the watertight rule).
    pub(super) fn descend(
        (left, a, split): (i32, usize, f32),
        ray: &Ray,
        t_min: f32,
        t_beyond: f32,
    ) -> Descend {
        let (o, d) = (ray.o[a], ray.d[a]);
        let below = o < split || (o == split && d <= 0.0);
        let (near, far) = if below {
            (left, left + 1)
        } else {
            (left + 1, left)
        };
        if ray.parallel[a] {
            return Descend::Near(near);
        }
        let t_split = (split - o) * ray.inv_d[a];
        if t_split > t_beyond || t_split <= 0.0 {
            Descend::Near(near)
        } else if t_split <= t_min {
            Descend::Far(far)
        } else {
            Descend::Split { near, far, t_split }
        }
    }

    /// One traversal pass of at most `iters` loop iterations, exactly as the shader runs it;
    /// returns the iterations used.
    pub fn trace(
        &self,
        layout: TexLayout,
        ray: &Ray,
        st: &mut KdState,
        best: &mut Option<Hit>,
        iters: u32,
    ) -> u32 {
        // The watertight rules widen two decisions by T_WIDEN (see "Watertight" above).
        let wt = self.intersect == Intersect::Watertight;
        let widen = |t: f32| if wt { t * T_WIDEN } else { t };
        let Some((t_exit, mut w)) = self.resume(layout, ray, self.intersect, st) else {
            return 0;
        };
        let mut it = 0;
        while it < iters && w.node >= 0 {
            it += 1;
            let t_beyond = widen(w.t_max);
            if w.step(self, layout, ray, t_beyond, best, |_, _| {}) {
                // Step: end of a leaf: finish, or restart past it.
                if matches!(best, Some(h) if h.t <= widen(w.t_max)) || w.t_max >= t_exit {
                    w.node = KD_FINISHED;
                } else {
                    w.restart(t_exit);
                    w.flag = KD_TRAVERSE;
                }
            }
        }
        w.store(st);
        it
    }

    /// The closest hit and the iteration count, in passes of `iters` iterations.
    pub fn intersect(&self, layout: TexLayout, ray: &Ray, iters: u32) -> (Option<Hit>, u64) {
        in_passes(
            |st, best| self.trace(layout, ray, st, best, iters),
            KdState::finished,
        )
    }
}

/// A ray's walk through the tree within one pass: the current node (or `KD_FINISHED`),
/// the flag (`KD_TRAVERSE`, or the next triangle of the leaf), the segment, the
/// ray–triangle test, the layout's index coding, and the current leaf's triangle texels.
pub(super) struct Walk {
    pub node: i32,
    pub flag: i32,
    pub t_min: f32,
    pub t_max: f32,
    mode: Intersect,
    coding: IndexCoding,
    first: i32,
    count: i32,
}

impl Walk {
    /// The triangle texels of the leaf of texel `t` (resuming inside it: it is a leaf).
    fn leaf_texels(&mut self, t: [f32; 4]) {
        if let NodeTexel::Leaf { first, count } = node_of_texel(t, self.coding) {
            self.first = first;
            self.count = count;
        }
    }

    /// One loop iteration: visit the current node (Figure 4-7, splits beyond `t_beyond`
    /// sending the ray to the near child only; where both children are to be searched,
    /// `far(child, t_max)` hears of the far one before the ray goes on to the near one), or
    /// test the leaf's next triangle. Whether a leaf has just been finished.
    pub fn step(
        &mut self,
        kd: &KdPack,
        layout: TexLayout,
        ray: &Ray,
        t_beyond: f32,
        best: &mut Option<Hit>,
        mut far: impl FnMut(i32, f32),
    ) -> bool {
        if self.flag >= 0 {
            // Step: test the leaf's next triangle.
            return self.test(kd, layout, ray, best);
        }
        // Step: visit a node.
        let (left, axis, split) =
            match node_of_texel(kd.nodes.fetch(layout, self.node as u32), self.coding) {
                NodeTexel::Leaf { first, count } => return self.leaf(first, count),
                NodeTexel::Inner { left, axis, split } => (left, axis, split),
            };
        match KdPack::descend((left, axis, split), ray, self.t_min, t_beyond) {
            Descend::Near(n) | Descend::Far(n) => self.node = n,
            Descend::Split {
                near,
                far: other,
                t_split,
            } => {
                far(other, self.t_max);
                self.node = near;
                self.t_max = t_split;
            }
        }
        false
    }

    /// Reach the leaf of `count` triangles from texel `first`; whether it is done already
    /// (empty).
    fn leaf(&mut self, first: i32, count: i32) -> bool {
        self.first = first;
        self.count = count;
        self.flag = 0;
        self.count == 0
    }

    /// Test the leaf's next triangle; whether the leaf is done.
    pub fn test(
        &mut self,
        kd: &KdPack,
        layout: TexLayout,
        ray: &Ray,
        best: &mut Option<Hit>,
    ) -> bool {
        let (tri, prim) = kd.tris.fetch(layout, (self.first + self.flag) as u32);
        if let Some(t) = self.mode.hit(ray, &tri) {
            keep_closer(best, Hit { t, prim });
        }
        self.flag += 1;
        self.flag >= self.count
    }

    /// Go on from the root past the leaf just searched, up to the box exit `t_exit`.
    pub fn restart(&mut self, t_exit: f32) {
        self.t_min = self.t_max;
        self.t_max = t_exit;
        self.node = 0;
    }

    /// Write the walk back into the resume state.
    pub fn store(&self, st: &mut KdState) {
        st.flag = self.flag;
        st.node = self.node;
        st.t_min = self.t_min;
        st.t_max = self.t_max;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::accel::{Accel, BuildParams, Counters};
    use crate::gpu::testkit;

    #[test]
    fn node_texels_follow_figure_4_8() {
        let mesh = &testkit::meshes()[0];
        let tree = KdTree::build(mesh, &BuildParams::default());
        let p = pack(&tree, &mesh.tris).unwrap();
        assert_eq!(p.tris.coding, IndexCoding::Float);
        for (n, t) in tree.nodes.iter().zip(&p.nodes.data) {
            if n.is_leaf() {
                assert!(t[KD_TYPE] >= 0.0);
                assert_eq!(t[KD_TYPE] as u32, n.count);
                assert_eq!(t[KD_INDEX] as u32, n.index);
            } else {
                assert_eq!(t[KD_TYPE], -2.0 - n.axis as f32);
                assert_eq!(t[KD_SPLIT], n.split);
                assert_eq!(t[KD_INDEX] as u32, n.index);
            }
        }
    }

    /// Node texels with children, triangle texels and counts beyond 2^24 (coded alone, no
    /// tree of that size built) decode to the same node in the bit coding, and the float
    /// coding refuses them.
    #[test]
    fn node_texels_hold_indices_beyond_2_24() {
        use crate::gpu::layout::texels::{BITS_LIMIT, INDEX_LIMIT};
        let big = [
            INDEX_LIMIT as u32,
            16_786_356,
            (1 << 30) + 3,
            BITS_LIMIT as u32 - 2,
        ];
        for &index in &big {
            for axis in 0..3 {
                let n = KdNode {
                    split: 0.25,
                    axis,
                    index,
                    count: 0,
                };
                let want = NodeTexel::Inner {
                    left: index as i32,
                    axis: axis as usize,
                    split: 0.25,
                };
                let t = node_texel(&n, IndexCoding::Bits).unwrap();
                assert_eq!(node_of_texel(t, IndexCoding::Bits), want);
                assert!(node_texel(&n, IndexCoding::Float).is_err());
            }
            for count in [0, 1, 10, index] {
                let n = KdNode {
                    split: 0.0,
                    axis: crate::accel::kdtree::LEAF,
                    index,
                    count,
                };
                let t = node_texel(&n, IndexCoding::Bits).unwrap();
                let want = NodeTexel::Leaf {
                    first: index as i32,
                    count: count as i32,
                };
                assert_eq!(node_of_texel(t, IndexCoding::Bits), want);
            }
        }
    }

    /// The watertight decoder against the watertight test over every triangle (the CPU
    /// tree's stack traversal may name the other primitive of an exact tie), axis-parallel
    /// rays from split planes included; resuming changes nothing.
    #[test]
    fn watertight_decoder_matches_naive() {
        for mesh in testkit::meshes() {
            for method in [crate::accel::Method::Faithful, crate::accel::Method::Sah] {
                let params = BuildParams {
                    intersect: Intersect::Watertight,
                    method,
                    ..Default::default()
                };
                let tree = KdTree::build_with(&mesh, &params);
                let p = pack(&tree, &mesh.tris)
                    .unwrap()
                    .with_intersect(Intersect::Watertight);
                let mut planes: [Vec<f32>; 3] = Default::default();
                for n in tree.nodes.iter().filter(|n| !n.is_leaf()) {
                    planes[n.axis as usize].push(n.split);
                }
                let l = TexLayout::new(3).unwrap();
                let mut rays = testkit::rays(&mesh);
                rays.extend(testkit::axis_rays(&planes));
                for ray in &rays {
                    let (got, cost) = p.intersect(l, ray, u32::MAX);
                    let naive = testkit::naive_hit(Intersect::Watertight, &mesh, ray);
                    assert!(
                        testkit::agree_with(Intersect::Watertight, &mesh, ray, naive, got),
                        "{}: {ray:?}: naive {naive:?} vs {got:?}",
                        mesh.name
                    );
                    let cpu = tree.intersect(ray, &mut Counters::default());
                    assert!(
                        testkit::agree_with(Intersect::Watertight, &mesh, ray, cpu, got),
                        "{}: {ray:?}: CPU tree {cpu:?} vs {got:?}",
                        mesh.name
                    );
                    assert_eq!(p.intersect(l, ray, 2), (got, cost));
                }
            }
        }
    }
}
