//! The binned SAH BVH of [`super::sah`], built faster: the same hierarchy node for node and
//! primitive for primitive (tested below against [`super::sah::build`]), in a fraction of the
//! time.
//!
//! Every decision is [`super::sah`]'s, computed with the same float32 operations: the
//! centroid bounds, the bins of [`BINS`] per axis, the cost sweep with its ties resolved in
//! the same order, the leaf test, the halving fallback and the two-pointer partition (so
//! that leaves list their triangles in the same order). What changes is the bookkeeping:
//!
//! - the three axes are binned in one pass over the triangles (SSE boxes, [`Vec3A`]);
//! - a child's box is the union of the bins on its side (a union of minima and maxima,
//!   exact in any order, so equal to folding its triangles' boxes) and its centroid bounds
//!   are gathered while partitioning, so no node reads its triangles to find them;
//! - subtrees below [`PAR_MIN`] triangles are built depth-first straight into one node
//!   array, and the subtrees built in parallel are copied into the final array once at the
//!   end, instead of every level concatenating its children's arrays.

use super::sah::{BINS, C_ISECT, C_TRAV, MAX_SAH_DEPTH};
use super::{Bvh, BvhNode};
use crate::accel::StructId;
use crate::base::geom::{Aabb, Vec3};
use crate::scene::Mesh;
use glam::Vec3A;
use rayon::prelude::*;

/// Subtrees with at least this many triangles are split on their own rayon tasks.
pub const PAR_MIN: usize = 2048;

#[derive(Clone, Copy)]
struct Item {
    min: Vec3A,
    max: Vec3A,
    id: u32,
}

impl Item {
    /// `Aabb::center`: `(min + max) * 0.5`, lane by lane.
    #[inline(always)]
    fn centroid(&self) -> Vec3A {
        (self.min + self.max) * 0.5
    }
}

/// A box as two SSE vectors; converted to [`Aabb`] wherever its area is taken.
#[derive(Clone, Copy)]
struct Box3 {
    min: Vec3A,
    max: Vec3A,
}

impl Box3 {
    const EMPTY: Box3 = Box3 {
        min: Vec3A::splat(f32::INFINITY),
        max: Vec3A::splat(f32::NEG_INFINITY),
    };
    #[inline(always)]
    fn union(self, o: Box3) -> Box3 {
        Box3 {
            min: self.min.min(o.min),
            max: self.max.max(o.max),
        }
    }
    #[inline(always)]
    fn grow(&mut self, p: Vec3A) {
        self.min = self.min.min(p);
        self.max = self.max.max(p);
    }
    fn aabb(self) -> Aabb {
        Aabb::new(Vec3::from(self.min), Vec3::from(self.max))
    }
    /// [`Aabb::surface_area`] of a non-empty box, the same float operations in the same
    /// order (`2 ((x y + y z) + z x)` of the extent) on the SSE lanes.
    #[inline(always)]
    fn area(self) -> f32 {
        let e = self.max - self.min;
        let p = e * Vec3A::new(e.y, e.z, e.x);
        2.0 * (p.x + p.y + p.z)
    }
}

/// A split: the left count and both sides' boxes and centroid bounds.
struct Split {
    mid: usize,
    left: (Box3, Box3),
    right: (Box3, Box3),
}

/// Nodes and prims of a subtree, with indices local to it.
#[derive(Default)]
struct Seq {
    nodes: Vec<BvhNode>,
    prims: Vec<u32>,
    depth: usize,
}

/// The upper levels, built in parallel, assembled once at the end.
enum Part {
    Seq(Seq),
    Join(Aabb, Box<Part>, Box<Part>),
}

/// The same hierarchy as [`super::sah::build`]`(mesh, max_leaf)`.
pub fn build(mesh: &Mesh, max_leaf: usize) -> Bvh {
    let max_leaf = max_leaf.max(1);
    let mut items: Vec<Item> = mesh
        .active
        .par_iter()
        .map(|&id| {
            let b = mesh.tris[id as usize].bounds();
            Item {
                min: b.min.into(),
                max: b.max.into(),
                id,
            }
        })
        .collect();
    let (bounds, cb) = items
        .par_iter()
        .fold(
            || (Box3::EMPTY, Box3::EMPTY),
            |(mut b, mut c), it| {
                b = b.union(Box3 {
                    min: it.min,
                    max: it.max,
                });
                c.grow(it.centroid());
                (b, c)
            },
        )
        .reduce(
            || (Box3::EMPTY, Box3::EMPTY),
            |a, b| (a.0.union(b.0), a.1.union(b.1)),
        );
    let part = build_par(&mut items, bounds, cb, 0, max_leaf);
    let mut out = Seq::default();
    flatten(part, &mut out);
    Bvh {
        tris: mesh.tris.clone(),
        nodes: out.nodes,
        prims: out.prims,
        depth: out.depth,
        max_leaf,
        id: StructId::fresh(),
        intersect: Default::default(),
    }
}

fn build_par(items: &mut [Item], bounds: Box3, cb: Box3, depth: usize, max_leaf: usize) -> Part {
    if items.len() < PAR_MIN {
        let mut s = Seq::default();
        build_seq(items, bounds, cb, depth, max_leaf, &mut s);
        return Part::Seq(s);
    }
    match choose(items, bounds, cb, depth, max_leaf) {
        None => {
            let mut s = Seq::default();
            leaf(items, bounds, depth, &mut s);
            Part::Seq(s)
        }
        Some(sp) => {
            let (l, r) = items.split_at_mut(sp.mid);
            let (a, b) = rayon::join(
                || build_par(l, sp.left.0, sp.left.1, depth + 1, max_leaf),
                || build_par(r, sp.right.0, sp.right.1, depth + 1, max_leaf),
            );
            Part::Join(bounds.aabb(), Box::new(a), Box::new(b))
        }
    }
}

fn leaf(items: &[Item], bounds: Box3, depth: usize, out: &mut Seq) {
    out.nodes.push(BvhNode {
        bounds: bounds.aabb(),
        index: out.prims.len() as u32,
        count: items.len() as u32,
    });
    out.prims.extend(items.iter().map(|it| it.id));
    out.depth = out.depth.max(depth);
}

fn build_seq(
    items: &mut [Item],
    bounds: Box3,
    cb: Box3,
    depth: usize,
    max_leaf: usize,
    out: &mut Seq,
) {
    let split = if items.len() <= 1 {
        None
    } else {
        choose(items, bounds, cb, depth, max_leaf)
    };
    let Some(sp) = split else {
        return leaf(items, bounds, depth, out);
    };
    let me = out.nodes.len();
    out.nodes.push(BvhNode {
        bounds: bounds.aabb(),
        index: 0,
        count: 0,
    });
    let (l, r) = items.split_at_mut(sp.mid);
    build_seq(l, sp.left.0, sp.left.1, depth + 1, max_leaf, out);
    out.nodes[me].index = out.nodes.len() as u32;
    build_seq(r, sp.right.0, sp.right.1, depth + 1, max_leaf, out);
}

/// Lay the parallel parts out as `[node, left subtree, right subtree]`: the joins placed
/// and every sequential part's offsets found in one walk, then the parts copied into
/// their places on the pool's threads.
fn flatten(p: Part, out: &mut Seq) {
    let mut plan = Plan::default();
    plan.walk(p);
    let blank = BvhNode {
        bounds: Aabb::EMPTY,
        index: 0,
        count: 0,
    };
    // Filled in parallel first, so that the fresh pages are touched on both threads.
    out.nodes
        .par_extend(rayon::iter::repeat_n(blank, plan.nodes));
    out.prims.par_extend(rayon::iter::repeat_n(0, plan.prims));
    for &(k, node) in &plan.joins {
        out.nodes[k] = node;
    }
    // Each part's own slices of the arrays, in order.
    let (mut nodes, mut prims) = (&mut out.nodes[..], &mut out.prims[..]);
    let (mut at_node, mut at_prim) = (0, 0);
    let mut jobs = Vec::with_capacity(plan.seqs.len());
    for (no, po, s) in &plan.seqs {
        let (_, rest) = std::mem::take(&mut nodes).split_at_mut(no - at_node);
        let (mine, rest) = rest.split_at_mut(s.nodes.len());
        let (pm, prest) = std::mem::take(&mut prims).split_at_mut(s.prims.len());
        debug_assert_eq!(*po, at_prim);
        (nodes, prims, at_node, at_prim) = (rest, prest, no + s.nodes.len(), po + s.prims.len());
        jobs.push((mine, pm, *no as u32, *po as u32, s));
    }
    jobs.into_par_iter().for_each(|(mine, pm, no, po, s)| {
        for (d, n) in mine.iter_mut().zip(&s.nodes) {
            *d = BvhNode {
                index: n.index + if n.is_leaf() { po } else { no },
                ..*n
            };
        }
        pm.copy_from_slice(&s.prims);
    });
    out.depth = plan.seqs.iter().map(|(_, _, s)| s.depth).max().unwrap_or(0);
}

/// Where [`flatten`] puts each part: the join nodes (their slot and contents), each
/// sequential part's first node and first prim, and the totals.
#[derive(Default)]
struct Plan {
    joins: Vec<(usize, BvhNode)>,
    seqs: Vec<(usize, usize, Seq)>,
    nodes: usize,
    prims: usize,
}

impl Plan {
    fn walk(&mut self, p: Part) {
        match p {
            Part::Seq(s) => {
                let (n, k) = (s.nodes.len(), s.prims.len());
                self.seqs.push((self.nodes, self.prims, s));
                (self.nodes, self.prims) = (self.nodes + n, self.prims + k);
            }
            Part::Join(bounds, l, r) => {
                let me = self.nodes;
                self.nodes += 1;
                self.walk(*l);
                let right = self.nodes as u32;
                self.walk(*r);
                let node = BvhNode {
                    bounds,
                    index: right,
                    count: 0,
                };
                self.joins.push((me, node));
            }
        }
    }
}

/// Halve `items` by count along `axis` (sorted by centroid, then id) and gather both halves'
/// boxes.
fn halve(items: &mut [Item], axis: usize) -> Split {
    items.sort_unstable_by(|a, b| {
        a.centroid()[axis]
            .total_cmp(&b.centroid()[axis])
            .then(a.id.cmp(&b.id))
    });
    let mid = items.len() / 2;
    let gather = |part: &[Item]| {
        part.iter()
            .fold((Box3::EMPTY, Box3::EMPTY), |(b, mut c), it| {
                c.grow(it.centroid());
                (
                    b.union(Box3 {
                        min: it.min,
                        max: it.max,
                    }),
                    c,
                )
            })
    };
    Split {
        mid,
        left: gather(&items[..mid]),
        right: gather(&items[mid..]),
    }
}

/// `(x as usize).min(BINS - 1)` for each lane, `sah`'s bin of a scaled centroid offset
/// (negative and NaN to bin 0, beyond the last bin to the last), with one clamp instead of
/// three saturating conversions.
#[inline(always)]
fn bin3(x: Vec3A) -> [usize; 3] {
    // `max` with zero first: SSE `max` returns its second operand (0) for a NaN lane, and
    // the scalar fallback returns the number; either way every lane is in [0, BINS - 1].
    let c = x.max(Vec3A::ZERO).min(Vec3A::splat((BINS - 1) as f32));
    // SAFETY: every lane is a finite number in [0, BINS - 1], representable as u32.
    unsafe {
        [
            c.x.to_int_unchecked::<u32>() as usize,
            c.y.to_int_unchecked::<u32>() as usize,
            c.z.to_int_unchecked::<u32>() as usize,
        ]
    }
}

/// [`bin3`] for one number.
#[inline(always)]
fn bin1(x: f32) -> usize {
    bin3(Vec3A::splat(x))[0]
}

/// [`super::sah`]'s `choose_split`, step for step; `None` makes a leaf.
fn choose(
    items: &mut [Item],
    bounds: Box3,
    cb: Box3,
    depth: usize,
    max_leaf: usize,
) -> Option<Split> {
    let n = items.len();
    let ext = Vec3::from(cb.max) - Vec3::from(cb.min);
    if depth >= MAX_SAH_DEPTH || ext.max_element() <= 0.0 {
        if n <= max_leaf {
            return None;
        }
        return Some(halve(items, ext.max_position()));
    }
    let leaf_cost = n as f32 * C_ISECT;
    let parent_area = bounds.aabb().surface_area().max(f32::MIN_POSITIVE);
    let scale = Vec3A::new(
        BINS as f32 / ext.x,
        BINS as f32 / ext.y,
        BINS as f32 / ext.z,
    );
    let mut counts = [[0u32; BINS]; 3];
    let mut boxes = [[Box3::EMPTY; BINS]; 3];
    // Each axis' non-empty bins as bits, so that small nodes visit only those.
    let mut occupied = [0u32; 3];
    for it in items.iter() {
        // An axis with no extent gives NaN or infinite bins here; it is not used below.
        let bins = bin3((it.centroid() - cb.min) * scale);
        let b = Box3 {
            min: it.min,
            max: it.max,
        };
        for a in 0..3 {
            let k = bins[a];
            counts[a][k] += 1;
            boxes[a][k] = boxes[a][k].union(b);
            occupied[a] |= 1 << k;
        }
    }
    // The cost sweep of `sah` evaluated only at the boundaries just after a non-empty bin:
    // between two of them the sides, and so the cost, do not change, and `sah` keeps the
    // first boundary of such a run (a later one is never strictly cheaper).
    let mut best = (f32::INFINITY, 0usize, 0usize); // cost, axis, bin boundary
    for axis in 0..3 {
        if ext[axis] <= 0.0 {
            continue;
        }
        let (counts, boxes) = (&counts[axis], &boxes[axis]);
        let mut used = [0usize; BINS];
        let mut m = 0;
        let mut bits = occupied[axis];
        while bits != 0 {
            used[m] = bits.trailing_zeros() as usize;
            bits &= bits - 1;
            m += 1;
        }
        // right[q]: area and count of the non-empty bins from the q-th on.
        let mut right_area = [0f32; BINS + 1];
        let mut right_count = [0usize; BINS + 1];
        let (mut acc, mut cnt) = (Box3::EMPTY, 0usize);
        for q in (1..m).rev() {
            acc = acc.union(boxes[used[q]]);
            cnt += counts[used[q]] as usize;
            right_area[q] = acc.area();
            right_count[q] = cnt;
        }
        let (mut acc, mut cnt) = (Box3::EMPTY, 0usize);
        for q in 0..m.saturating_sub(1) {
            let k = used[q];
            acc = acc.union(boxes[k]);
            cnt += counts[k] as usize;
            let cost = C_TRAV
                + (acc.area() * cnt as f32 + right_area[q + 1] * right_count[q + 1] as f32)
                    / parent_area
                    * C_ISECT;
            if cost < best.0 {
                best = (cost, axis, k + 1);
            }
        }
    }
    if n <= max_leaf && leaf_cost <= best.0 {
        return None;
    }
    if !best.0.is_finite() {
        return Some(halve(items, ext.max_position()));
    }
    let (_, axis, boundary) = best;
    let scale = BINS as f32 / ext[axis];
    let lo = cb.min[axis];
    let (mut lb, mut rb) = (Box3::EMPTY, Box3::EMPTY);
    let mut bits = occupied[axis];
    while bits != 0 {
        let k = bits.trailing_zeros() as usize;
        bits &= bits - 1;
        match k < boundary {
            true => lb = lb.union(boxes[axis][k]),
            false => rb = rb.union(boxes[axis][k]),
        }
    }
    // The two-pointer partition of `sah`, gathering each side's centroid bounds.
    let (mut lc, mut rc) = (Box3::EMPTY, Box3::EMPTY);
    let mut i = 0;
    let mut j = n;
    while i < j {
        let c = items[i].centroid();
        let bin = bin1((c[axis] - lo) * scale);
        if bin < boundary {
            lc.grow(c);
            i += 1;
        } else {
            rc.grow(c);
            j -= 1;
            items.swap(i, j);
        }
    }
    Some(Split {
        mid: i,
        left: (lb, lc),
        right: (rb, rc),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::base::geom::Triangle;

    fn same(mesh: &Mesh, leaf: usize) {
        let a = super::super::sah::build(mesh, leaf);
        let b = build(mesh, leaf);
        assert_eq!(a.nodes.len(), b.nodes.len(), "{}: node count", mesh.name);
        assert!(a.nodes == b.nodes, "{}: nodes differ", mesh.name);
        assert_eq!(a.prims, b.prims, "{}: prims differ", mesh.name);
        assert_eq!(a.depth, b.depth);
        b.validate(mesh).unwrap();
    }

    #[test]
    fn same_hierarchy_as_sah_on_the_builtin_scenes() {
        for name in ["triangle", "toys", "dragon", "complex"] {
            let mesh = crate::scene::builtin::load(name).unwrap().unwrap();
            for leaf in [1, 4] {
                same(&mesh, leaf);
            }
        }
    }

    /// Build times of both builds (`cargo test --release --lib fast_build -- --ignored
    /// --nocapture`): the best of 7 (`WATTCAST_BUILD_REPS`) on the rayon global pool, scenes from
    /// `WATTCAST_BUILD_SCENES`.
    #[test]
    #[ignore]
    fn build_times() {
        let scenes = std::env::var("WATTCAST_BUILD_SCENES")
            .unwrap_or_else(|_| "toys,dragon,bunny,complex".into());
        let reps: usize = std::env::var("WATTCAST_BUILD_REPS")
            .ok()
            .and_then(|s| s.parse().ok())
            .unwrap_or(7);
        for name in scenes.split(',') {
            let mesh = crate::scene::builtin::load(name).unwrap().unwrap();
            let time = |f: &dyn Fn() -> Bvh| {
                (0..reps)
                    .map(|_| {
                        let t = std::time::Instant::now();
                        std::hint::black_box(f());
                        t.elapsed().as_secs_f64() * 1e3
                    })
                    .fold(f64::INFINITY, f64::min)
            };
            let old = time(&|| super::super::sah::build(&mesh, 4));
            let new = time(&|| build(&mesh, 4));
            eprintln!(
                "{name}: {} triangles, {} threads: sah {old:.1} ms, fast_build {new:.1} ms",
                mesh.tris.len(),
                rayon::current_num_threads()
            );
        }
    }

    #[test]
    fn same_hierarchy_on_degenerate_layouts() {
        // Coincident centroids (halving), a flat layer, and a long thin line of triangles.
        let t = |c: Vec3, s: f32| {
            Triangle::new(
                c,
                c + Vec3::new(s, 0.0, 0.0),
                c + Vec3::new(0.0, s, s * 0.5),
            )
        };
        let mut stack = Vec::new();
        for k in 0..5000 {
            stack.push(t(Vec3::ZERO, 1.0 + (k % 3) as f32 * 1e-3));
        }
        let flat: Vec<Triangle> = (0..4000)
            .map(|k| t(Vec3::new((k % 63) as f32, (k / 63) as f32, 0.0), 0.5))
            .collect();
        let line: Vec<Triangle> = (0..3000)
            .map(|k| t(Vec3::new(k as f32 * 1e-3, 0.0, 0.0), 1e-4))
            .collect();
        for (name, tris) in [("stack", stack), ("flat", flat), ("line", line)] {
            let mesh = Mesh::new(name, "test", tris).unwrap();
            for leaf in [1, 2, 4, 8] {
                same(&mesh, leaf);
            }
        }
    }
}
