//! The SAH Kd-tree of [`super::sah`], built in O(n log n): the same tree node for node and
//! leaf list for leaf list (tested below against [`super::sah::build`]), with the edge
//! events sorted once at the root (after Wald and Havran 2006) instead of at every node.
//!
//! Every decision is [`super::sah`]'s, computed with the same float32 operations: the
//! candidate planes (the triangles' unclipped box faces), the sweep that counts the
//! triangles below and above each plane with equal positions taken together, the cost and
//! its ties (the first cheapest, axis by axis, position by position), the classification
//! and the leaf rules. What changes is the bookkeeping:
//!
//! - each node holds its triangles' edge events per axis already sorted, so the sweep is a
//!   linear pass; a split partitions the three lists stably into its children's, which stay
//!   sorted, and since the boxes are not clipped a child's events are its parent's;
//! - a triangle is named in the events by its index in the node's own list (global ids
//!   ascending, as [`super::sah`]'s lists are), so classification reads a small array of
//!   the node's, not the scene's triangle boxes;
//! - subtrees below [`PAR_MIN`] triangles are built depth-first on one stack of lists (a
//!   node's children are pushed above its own and popped once built) with scratch arrays
//!   reused from node to node, so they allocate nothing per node, and are written straight
//!   into one node array in the final layout; the levels built in parallel are assembled
//!   once at the end, instead of every level copying its children's arrays.

use super::sah::{sweep, AxisCost, Edge, BAD_REFINES, C_ISECT, END, FLAT, START};
use super::{KdNode, KdTree, LEAF};
use crate::accel::StructId;
use crate::base::geom::Aabb;
use crate::scene::Mesh;
use rayon::prelude::*;
use std::ops::Range;

/// Nodes with at least this many triangles split their children on their own rayon tasks.
pub const PAR_MIN: usize = 4096;
/// Event codes hold a triangle's index in its node's list above two bits of kind.
const MAX_TRIS: usize = 1 << 30;

/// An edge event: a triangle's box face on one axis (`code = local index << 2 | kind`).
#[derive(Clone, Copy)]
struct Ev {
    pos: f32,
    code: u32,
}

impl Ev {
    fn local(self) -> usize {
        (self.code >> 2) as usize
    }
}

impl Edge for Ev {
    fn pos(&self) -> f32 {
        self.pos
    }
    fn kind(&self) -> u8 {
        (self.code & 3) as u8
    }
}

/// Triangle lists (global ids, ascending) and event lists (each sorted by position) of
/// nodes, which name their parts by [`Node`]'s ranges.
#[derive(Default)]
struct Store {
    ids: Vec<u32>,
    ev: Vec<Ev>,
}

/// A node to build: its box and its lists' ranges in a [`Store`].
struct Node {
    bounds: Aabb,
    ids: Range<usize>,
    /// The X, Y and Z events, one after another.
    ev: [Range<usize>; 3],
}

impl Node {
    fn len(&self) -> usize {
        self.ids.len()
    }
}

/// The arrays of a split, reused from node to node: each triangle's sides, its index in
/// each child's list, and the children's lists before they are placed.
#[derive(Default)]
struct Scratch {
    sides: Vec<u8>,
    local: Vec<[u32; 2]>,
    below: Store,
    above: Store,
}

/// A subtree in the final layout with indices local to it (its root is node 0).
#[derive(Default)]
struct Seq {
    nodes: Vec<KdNode>,
    leaf_tris: Vec<u32>,
    depth: usize,
}

/// The upper levels, built in parallel, assembled once at the end.
enum Part {
    Seq(Seq),
    Join(usize, f32, Box<Part>, Box<Part>),
}

/// The same tree as [`super::sah::build`]`(mesh, max_leaf, max_depth)`.
pub fn build(mesh: &Mesh, max_leaf: usize, max_depth: usize) -> KdTree {
    if mesh.active.len() >= MAX_TRIS {
        // More triangles than an event can name: the same tree, built the slow way.
        return super::sah::build(mesh, max_leaf, max_depth);
    }
    let ctx = Ctx {
        max_leaf: max_leaf.max(1),
        max_depth: max_depth.min(64),
    };
    let (store, node) = root(mesh);
    let part = ctx.part(store, node, 0, 0);
    let mut out = Seq::default();
    out.nodes.push(leaf_node(0, 0));
    assemble(part, 0, &mut out);
    KdTree {
        tris: mesh.tris.clone(),
        bounds: mesh.bounds,
        nodes: out.nodes,
        leaf_tris: out.leaf_tris,
        max_depth: ctx.max_depth,
        depth: out.depth,
        id: StructId::fresh(),
        intersect: Default::default(),
    }
}

/// The root: every active triangle, its events sorted once per axis.
fn root(mesh: &Mesh) -> (Store, Node) {
    let ids = mesh.active.clone();
    let boxes: Vec<Aabb> = ids
        .par_iter()
        .map(|&id| mesh.tris[id as usize].bounds())
        .collect();
    let axis_events = |axis: usize| {
        let mut ev = Vec::with_capacity(2 * boxes.len());
        for (k, b) in boxes.iter().enumerate() {
            let code = (k as u32) << 2;
            let (lo, hi) = (b.min[axis], b.max[axis]);
            if lo == hi {
                ev.push(Ev {
                    pos: lo,
                    code: code | FLAT as u32,
                });
            } else {
                ev.push(Ev {
                    pos: lo,
                    code: code | START as u32,
                });
                ev.push(Ev {
                    pos: hi,
                    code: code | END as u32,
                });
            }
        }
        ev.par_sort_unstable_by(|a, b| a.pos.total_cmp(&b.pos));
        ev
    };
    let (mut ev, (y, z)) = rayon::join(
        || axis_events(0),
        || rayon::join(|| axis_events(1), || axis_events(2)),
    );
    let (nx, ny) = (ev.len(), y.len());
    let node = Node {
        bounds: mesh.bounds,
        ids: 0..ids.len(),
        ev: [0..nx, nx..nx + ny, nx + ny..nx + ny + z.len()],
    };
    ev.extend_from_slice(&y);
    ev.extend_from_slice(&z);
    (Store { ids, ev }, node)
}

fn leaf_node(index: u32, count: u32) -> KdNode {
    KdNode {
        split: 0.0,
        axis: LEAF,
        index,
        count,
    }
}

fn inner(axis: usize, split: f32, left: usize) -> KdNode {
    KdNode {
        split,
        axis: axis as u32,
        index: left as u32,
        count: 0,
    }
}

struct Ctx {
    max_leaf: usize,
    max_depth: usize,
}

impl Ctx {
    /// [`super::sah`]'s rules: the plane to split `nd` at (with `scratch.sides`
    /// classified), or `None` for a leaf: when small, deep, without a plane, too costly,
    /// or when the plane leaves every triangle on both sides.
    fn decide(
        &self,
        st: &Store,
        nd: &Node,
        (depth, bad): (usize, u32),
        scratch: &mut Scratch,
    ) -> Option<(usize, f32, u32)> {
        let n = nd.len();
        if n <= self.max_leaf || depth >= self.max_depth {
            return None;
        }
        let (axis, split, cost) = best_plane(st, nd)?;
        let leaf_cost = C_ISECT * n as f32;
        let bad = bad + (cost > leaf_cost) as u32;
        if (cost > 4.0 * leaf_cost && n < 16) || bad >= BAD_REFINES {
            return None;
        }
        classify(&st.ev[nd.ev[axis].clone()], n, split, &mut scratch.sides);
        let (nb, na) = scratch.sides.iter().fold((0, 0), |(b, a), &s| {
            (b + (s & BELOW != 0) as usize, a + (s & ABOVE != 0) as usize)
        });
        (nb < n || na < n).then_some((axis, split, bad))
    }

    /// A subtree: split in parallel down to [`PAR_MIN`] triangles, then built in sequence
    /// with `st` as its stack.
    fn part(&self, mut st: Store, nd: Node, depth: usize, bad: u32) -> Part {
        let mut seq = Seq::default();
        seq.nodes.push(leaf_node(0, 0));
        let mut scratch = Scratch::default();
        if nd.len() < PAR_MIN {
            self.seq(&mut st, nd, (depth, bad), 0, &mut seq, &mut scratch);
            return Part::Seq(seq);
        }
        let Some((axis, split, bad)) = self.decide(&st, &nd, (depth, bad), &mut scratch) else {
            leaf(&st, &nd, depth, 0, &mut seq);
            return Part::Seq(seq);
        };
        let (below, above) = partition(&st, &nd, axis, split, &mut scratch);
        drop(st);
        let Scratch {
            below: sb,
            above: sa,
            ..
        } = scratch;
        let (l, r) = rayon::join(
            || self.part(sb, below, depth + 1, bad),
            || self.part(sa, above, depth + 1, bad),
        );
        Part::Join(axis, split, Box::new(l), Box::new(r))
    }

    /// Build `nd` into `seq.nodes[slot]`, its children's pair appended, then the left
    /// subtree's rest, then the right's (the layout of [`super::sah`]'s `join`). The
    /// children's lists are pushed on `st` above `nd`'s, and popped once built.
    fn seq(
        &self,
        st: &mut Store,
        nd: Node,
        (depth, bad): (usize, u32),
        slot: usize,
        seq: &mut Seq,
        scratch: &mut Scratch,
    ) {
        let Some((axis, split, bad)) = self.decide(st, &nd, (depth, bad), scratch) else {
            return leaf(st, &nd, depth, slot, seq);
        };
        let mark = (st.ids.len(), st.ev.len());
        let (below, above) = partition(st, &nd, axis, split, scratch);
        let below = push(st, &scratch.below, below);
        let above = push(st, &scratch.above, above);
        let c = seq.nodes.len();
        seq.nodes[slot] = inner(axis, split, c);
        seq.nodes.extend([leaf_node(0, 0); 2]);
        // The below subtree pops what it pushes, so the above child's lists stay in place.
        self.seq(st, below, (depth + 1, bad), c, seq, scratch);
        self.seq(st, above, (depth + 1, bad), c + 1, seq, scratch);
        st.ids.truncate(mark.0);
        st.ev.truncate(mark.1);
    }
}

fn leaf(st: &Store, nd: &Node, depth: usize, slot: usize, seq: &mut Seq) {
    seq.nodes[slot] = leaf_node(seq.leaf_tris.len() as u32, nd.len() as u32);
    seq.leaf_tris.extend_from_slice(&st.ids[nd.ids.clone()]);
    seq.depth = seq.depth.max(depth);
}

/// Append the lists `nd` names in `from` to `st`; `nd` moved to them.
fn push(st: &mut Store, from: &Store, nd: Node) -> Node {
    let (i0, e0) = (st.ids.len(), st.ev.len());
    st.ids.extend_from_slice(&from.ids[nd.ids.clone()]);
    st.ev
        .extend_from_slice(&from.ev[nd.ev[0].start..nd.ev[2].end]);
    let shift = |r: &Range<usize>| e0 + r.start..e0 + r.end;
    Node {
        bounds: nd.bounds,
        ids: i0 + nd.ids.start..i0 + nd.ids.end,
        ev: [shift(&nd.ev[0]), shift(&nd.ev[1]), shift(&nd.ev[2])],
    }
}

/// Place `part` at `out.nodes[slot]`, appending its rest as [`Ctx::seq`] would.
fn assemble(part: Part, slot: usize, out: &mut Seq) {
    match part {
        Part::Join(axis, split, l, r) => {
            let c = out.nodes.len();
            out.nodes[slot] = inner(axis, split, c);
            out.nodes.extend([leaf_node(0, 0); 2]);
            assemble(*l, c, out);
            assemble(*r, c + 1, out);
        }
        Part::Seq(s) => {
            let (base, leaf_off) = (out.nodes.len() as u32, out.leaf_tris.len() as u32);
            out.nodes[slot] = relocate(&s.nodes[0], base, leaf_off);
            out.nodes
                .extend(s.nodes[1..].iter().map(|n| relocate(n, base, leaf_off)));
            out.leaf_tris.extend_from_slice(&s.leaf_tris);
            out.depth = out.depth.max(s.depth);
        }
    }
}

/// A node of a [`Seq`] placed with its local node k >= 1 at `base + k - 1` (local node 0
/// goes to the slot its parent reserved) and its leaf lists at `leaf_off` on.
fn relocate(n: &KdNode, base: u32, leaf_off: u32) -> KdNode {
    let index = match n.axis {
        LEAF => n.index + leaf_off,
        _ => base + n.index - 1,
    };
    KdNode { index, ..*n }
}

/// The cheapest plane by the SAH among the triangles' box faces inside the node: the sweep
/// of [`super::sah`]'s `best_plane`, over lists already sorted.
fn best_plane(st: &Store, nd: &Node) -> Option<(usize, f32, f32)> {
    let n = nd.len();
    let mut best: Option<(usize, f32, f32)> = None;
    for (axis, range) in nd.ev.iter().enumerate() {
        let Some(model) = AxisCost::new(&nd.bounds, axis) else {
            continue;
        };
        sweep(&st.ev[range.clone()], n, axis, &model, &mut best);
    }
    best
}

const BELOW: u8 = 1;
const ABOVE: u8 = 2;

/// Each triangle's sides of the plane at `split` into `sides`, from its events on the
/// split axis: below when its box starts below the plane, above when it ends above, both
/// when it lies in it (as [`super::sah`] classifies a triangle by its box).
fn classify(edges: &[Ev], n: usize, split: f32, sides: &mut Vec<u8>) {
    sides.clear();
    sides.resize(n, 0);
    for e in edges {
        // Branch-free: the kinds come in no predictable order.
        let kind = e.kind();
        let below = ((kind == START) & (e.pos < split)) | ((kind == FLAT) & (e.pos <= split));
        let above = ((kind == END) & (e.pos > split)) | ((kind == FLAT) & (e.pos >= split));
        sides[e.local()] |= (below as u8 * BELOW) | (above as u8 * ABOVE);
    }
}

/// The children of `nd` split at `split` on `axis` (`scratch.sides` classified): their
/// boxes, and their lists written to `scratch.below` and `scratch.above` (stable, so still
/// sorted), each triangle renumbered in its child's list; the nodes returned name ranges
/// of those two stores.
fn partition(
    st: &Store,
    nd: &Node,
    axis: usize,
    split: f32,
    scratch: &mut Scratch,
) -> (Node, Node) {
    let Scratch {
        sides,
        local,
        below,
        above,
    } = scratch;
    local.clear();
    local.resize(nd.len(), [u32::MAX; 2]);
    below.ids.clear();
    above.ids.clear();
    for (k, &id) in st.ids[nd.ids.clone()].iter().enumerate() {
        if sides[k] & BELOW != 0 {
            local[k][0] = below.ids.len() as u32;
            below.ids.push(id);
        }
        if sides[k] & ABOVE != 0 {
            local[k][1] = above.ids.len() as u32;
            above.ids.push(id);
        }
    }
    below.ev.clear();
    above.ev.clear();
    let (mut eb, mut ea) = ([0..0, 0..0, 0..0], [0..0, 0..0, 0..0]);
    for a in 0..3 {
        let (b0, a0) = (below.ev.len(), above.ev.len());
        split_events(
            &st.ev[nd.ev[a].clone()],
            local,
            &mut below.ev,
            &mut above.ev,
        );
        (eb[a], ea[a]) = (b0..below.ev.len(), a0..above.ev.len());
    }
    let (mut lb, mut ub) = (nd.bounds, nd.bounds);
    lb.max[axis] = split;
    ub.min[axis] = split;
    let below = Node {
        bounds: lb,
        ids: 0..below.ids.len(),
        ev: eb,
    };
    let above = Node {
        bounds: ub,
        ids: 0..above.ids.len(),
        ev: ea,
    };
    (below, above)
}

/// Append each event of `edges` to the side(s) its triangle belongs to, renumbered.
/// Branch-free: every event is written to both sides, and a side's end moves on only
/// where the triangle belongs to it (one spare slot takes the last write).
fn split_events(edges: &[Ev], local: &[[u32; 2]], b: &mut Vec<Ev>, a: &mut Vec<Ev>) {
    let blank = Ev { pos: 0.0, code: 0 };
    let (mut nb, mut na) = (b.len(), a.len());
    b.resize(nb + edges.len() + 1, blank);
    a.resize(na + edges.len() + 1, blank);
    for e in edges {
        let [lb, la] = local[e.local()];
        let kind = e.code & 3;
        b[nb] = Ev {
            pos: e.pos,
            code: lb << 2 | kind,
        };
        a[na] = Ev {
            pos: e.pos,
            code: la << 2 | kind,
        };
        nb += (lb != u32::MAX) as usize;
        na += (la != u32::MAX) as usize;
    }
    b.truncate(nb);
    a.truncate(na);
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::base::geom::{Triangle, Vec3};

    fn same(mesh: &Mesh, leaf: usize, depth: usize) {
        let a = super::super::sah::build(mesh, leaf, depth);
        let b = build(mesh, leaf, depth);
        assert_eq!(a.nodes.len(), b.nodes.len(), "{}: node count", mesh.name);
        assert!(a.nodes == b.nodes, "{}: nodes differ", mesh.name);
        assert_eq!(a.leaf_tris, b.leaf_tris, "{}: leaf lists differ", mesh.name);
        assert_eq!(a.depth, b.depth, "{}: depth", mesh.name);
    }

    #[test]
    fn same_tree_as_sah_on_the_builtin_scenes() {
        for name in ["triangle", "toys", "bunny", "complex"] {
            let mesh = crate::scene::builtin::load(name).unwrap().unwrap();
            let depth = KdTree::default_max_depth(mesh.active.len());
            for leaf in [1, 4] {
                same(&mesh, leaf, depth);
            }
            same(&mesh, 1, 6);
        }
    }

    /// Flat and coincident triangles (events of one position, triangles in the plane) and
    /// random soups, including ones large enough to be split in parallel.
    #[test]
    fn same_tree_as_sah_on_flat_stacked_and_random_soups() {
        let v = |x: f32, y: f32, z: f32| Vec3::new(x, y, z);
        let mut tris = Vec::new();
        for k in 0..40 {
            let z = (k % 5) as f32;
            tris.push(Triangle::new(
                v(0.0, 0.0, z),
                v(1.0, 0.0, z),
                v(0.0, 1.0, z),
            ));
            tris.push(Triangle::new(
                v(k as f32, 0.0, 0.0),
                v(k as f32, 1.0, 0.0),
                v(k as f32, 0.0, 1.0),
            ));
        }
        let flat = Mesh::new("flat", "flat and stacked triangles", tris).unwrap();
        same(&flat, 1, 20);
        for (seed, n) in [(1u64, 300usize), (2, 5000), (3, 20000)] {
            let soup = crate::scene::soup::soup(seed, n, 0.05);
            same(&soup, 2, KdTree::default_max_depth(n));
        }
    }
}
