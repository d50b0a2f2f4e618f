//! The Kd-tree on the GPU (thesis section 4.2.3): its texture packing (Figure 4-8), the
//! Kd-restart traversal of Foley and Sugerman (2005) with its resume state (Figure 4-9), and
//! a CPU decoder that walks the packed texels step for step as `glsl/trace_kd.frag` does.
//!
//! ## Packing (Figure 4-8): one texel per node, node `i` at texel `i`, root at 0
//!
//! | node  | r (`KD_INDEX`)          | g (`KD_SPLIT`) | b      | a (`KD_TYPE`)                        |
//! |-------|-------------------------|----------------|--------|--------------------------------------|
//! | inner | left child node index   | split position | unused | `KD_AXIS_X` -2, `KD_AXIS_Y` -3, `KD_AXIS_Z` -4 |
//! | leaf  | first triangle texel    | unused         | unused | triangle count, >= 0                 |
//!
//! The right child is always the node after the left one (`left + 1`). A negative alpha is
//! an inner node; a leaf's alpha is its triangle count. The thesis says a positive count;
//! the median build also makes empty leaves, whose alpha is 0 and which are leaves too.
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

use crate::accel::kdtree::KdTree;
use crate::base::error::{Error, Result};
use crate::base::geom::{keep_closer, Aabb, Hit, Ray, Triangle, Vec3};
use crate::base::intersect::{ray_box, ray_box_conservative, Intersect, T_WIDEN};
use crate::gpu::layout::texels::{
    in_passes, index_f32, TexLayout, Texels, TriTexels, CHANNELS, INDEX_LIMIT,
};

/// Node texel channels.
pub const KD_INDEX: usize = 0;
pub const KD_SPLIT: usize = 1;
pub const KD_TYPE: usize = 3;
/// Inner-node types in `KD_TYPE`: -2 - axis.
pub const KD_AXIS_X: f32 = -2.0;
pub const KD_AXIS_Y: f32 = -3.0;
pub const KD_AXIS_Z: f32 = -4.0;
/// State channels.
pub const KD_FLAG: usize = 0;
pub const KD_NODE: usize = 1;
pub const KD_TMIN: usize = 2;
pub const KD_TMAX: usize = 3;
pub const KD_TRAVERSE: f32 = -1.0;
pub const KD_FINISHED: f32 = -1.0;

/// The GLSL constants of this layout.
pub fn glsl_defines() -> String {
    format!(
        "#define KD_INDEX {}\n#define KD_SPLIT {}\n#define KD_TYPE {}\n#define KD_AXIS_X {:.1}\n#define KD_AXIS_Y {:.1}\n#define KD_AXIS_Z {:.1}\n#define KD_FLAG {}\n#define KD_NODE {}\n#define KD_TMIN {}\n#define KD_TMAX {}\n#define KD_TRAVERSE {:.1}\n#define KD_FINISHED {:.1}\n",
        CHANNELS[KD_INDEX],
        CHANNELS[KD_SPLIT],
        CHANNELS[KD_TYPE],
        KD_AXIS_X,
        KD_AXIS_Y,
        KD_AXIS_Z,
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

/// Pack `tree` built over `tris` (the mesh's triangles).
pub fn pack(tree: &KdTree, tris: &[Triangle]) -> Result<KdPack> {
    if tree.nodes.len() >= INDEX_LIMIT {
        return Err(Error::unavailable(format!(
            "kd-tree: {} nodes are more than a float32 index can address exactly (2^24 = {INDEX_LIMIT})",
            tree.nodes.len()
        )));
    }
    let axis_type = [KD_AXIS_X, KD_AXIS_Y, KD_AXIS_Z];
    let mut nodes = Texels::with_capacity(tree.nodes.len());
    for n in &tree.nodes {
        let mut t = [0.0f32; 4];
        if n.is_leaf() {
            t[KD_INDEX] = index_f32(n.index as usize, "kd-tree triangle texel")?;
            t[KD_TYPE] = index_f32(n.count as usize, "kd-tree leaf count")?;
        } else {
            t[KD_INDEX] = index_f32(n.index as usize, "kd-tree node")?;
            t[KD_SPLIT] = n.split;
            t[KD_TYPE] = axis_type[n.axis as usize];
        }
        nodes.push(t);
    }
    Ok(KdPack {
        min: tree.bounds.min,
        max: tree.bounds.max,
        nodes,
        tris: TriTexels::pack(tris, &tree.leaf_tris, "kd-tree triangles")?,
        intersect: Intersect::Mt,
    })
}

/// The resume state of one ray (Figure 4-9), plus whether the first pass has run.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct KdState {
    pub first_pass: bool,
    pub flag: f32,
    pub node: f32,
    pub t_min: f32,
    pub t_max: f32,
}

impl Default for KdState {
    fn default() -> Self {
        KdState {
            first_pass: true,
            flag: KD_TRAVERSE,
            node: 0.0,
            t_min: 0.0,
            t_max: 0.0,
        }
    }
}

impl KdState {
    pub fn finished(&self) -> bool {
        !self.first_pass && self.node == KD_FINISHED
    }
}

impl KdPack {
    /// The decoder of the `mode` variant of the shader.
    pub fn with_intersect(mut self, mode: Intersect) -> Self {
        self.intersect = mode;
        self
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
        let wt = self.intersect == Intersect::Watertight;
        let widen = if wt { T_WIDEN } else { 1.0 };
        let root = Aabb::new(self.min, self.max);
        let bx = if wt {
            ray_box_conservative(ray, &root, 0.0, f32::INFINITY)
        } else {
            ray_box(ray, &root, 0.0, f32::INFINITY)
        };
        let t_exit = bx.map_or(0.0, |b| b.1);
        if st.first_pass {
            st.first_pass = false;
            match bx {
                None => {
                    st.node = KD_FINISHED;
                    return 0;
                }
                Some((t0, t1)) => {
                    st.flag = KD_TRAVERSE;
                    st.node = 0.0;
                    st.t_min = t0;
                    st.t_max = t1;
                }
            }
        }
        let mut node = st.node as i32;
        let mut flag = st.flag as i32;
        let (mut t_min, mut t_max) = (st.t_min, st.t_max);
        // The current leaf's triangles, when resuming inside a leaf.
        let (mut first, mut count) = (0i32, 0i32);
        if node >= 0 && flag >= 0 {
            let t = self.nodes.fetch(layout, node as u32);
            first = t[KD_INDEX] as i32;
            count = t[KD_TYPE] as i32;
        }
        let mut it = 0;
        while it < iters && node >= 0 {
            it += 1;
            let mut leaf_done = false;
            if flag < 0 {
                // Step: visit a node.
                let t = self.nodes.fetch(layout, node as u32);
                if t[KD_TYPE] < 0.0 {
                    let a = (-t[KD_TYPE]) as usize - 2;
                    let split = t[KD_SPLIT];
                    let left = t[KD_INDEX] as i32;
                    let (o, d) = (ray.o[a], ray.d[a]);
                    let below = o < split || (o == split && d <= 0.0);
                    let (near, far) = if below {
                        (left, left + 1)
                    } else {
                        (left + 1, left)
                    };
                    if ray.parallel[a] {
                        node = near;
                    } else {
                        let t_split = (split - o) * ray.inv_d[a];
                        let t_beyond = if wt { t_max * widen } else { t_max };
                        if t_split > t_beyond || t_split <= 0.0 {
                            node = near;
                        } else if t_split <= t_min {
                            node = far;
                        } else {
                            node = near;
                            t_max = t_split;
                        }
                    }
                } else {
                    first = t[KD_INDEX] as i32;
                    count = t[KD_TYPE] as i32;
                    flag = 0;
                    leaf_done = count == 0;
                }
            } else {
                // Step: test the leaf's next triangle.
                let (tri, prim) = self.tris.fetch(layout, (first + flag) as u32);
                if let Some(t) = self.intersect.hit(ray, &tri) {
                    keep_closer(best, Hit { t, prim });
                }
                flag += 1;
                leaf_done = flag >= count;
            }
            if leaf_done {
                // Step: end of a leaf: finish, or restart past it.
                let t_accept = if wt { t_max * widen } else { t_max };
                if matches!(best, Some(h) if h.t <= t_accept) || t_max >= t_exit {
                    node = KD_FINISHED as i32;
                } else {
                    t_min = t_max;
                    t_max = t_exit;
                    node = 0;
                    flag = KD_TRAVERSE as i32;
                }
            }
        }
        st.flag = flag as f32;
        st.node = node as f32;
        st.t_min = t_min;
        st.t_max = t_max;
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::accel::{Accel, BuildParams, Counters};
    use crate::gpu::testkit;

    #[test]
    fn decoder_matches_the_cpu_kd_tree() {
        testkit::check_decoder(
            &testkit::kd_builds(),
            &[4096, 3],
            testkit::Cost::Unchecked,
            |mesh, params| {
                let tree = KdTree::build_with(mesh, params);
                let p = pack(&tree, &mesh.tris).unwrap();
                assert_eq!(p.nodes.len(), tree.nodes.len());
                (tree, p)
            },
            |p, l, ray| p.intersect(l, ray, u32::MAX),
        );
    }

    #[test]
    fn resuming_gives_the_same_answer_and_cost() {
        testkit::check_resume(
            |mesh| pack(&KdTree::build(mesh, &BuildParams::default()), &mesh.tris).unwrap(),
            |p, l, ray, iters| p.intersect(l, ray, iters),
        );
    }

    #[test]
    fn node_texels_follow_figure_4_8() {
        let mesh = &testkit::meshes()[0];
        let tree = KdTree::build(mesh, &BuildParams::default());
        let p = pack(&tree, &mesh.tris).unwrap();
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
