//! An eight-wide BVH for rays that are not coherent (`--cpu-traversal wide`): one ray at a
//! time, all eight children's boxes tested in one SIMD vector (AVX2, or eight lanes of
//! portable Rust), beside the packets and tiles, which need a camera's coherent rays.
//!
//! **Layout.** The binary [`Bvh`] collapsed (after Wald et al. 2008 and Embree's BVH8): a
//! node's children are its binary node's two children, and while fewer than eight, the
//! inner child of largest surface area (the first on a tie) is replaced by its own two. A
//! child is a binary node's box and either a wide node or a binary leaf's triangles, which
//! stay in the hierarchy's leaf order with their edges computed once ([`TTri`]). The
//! children's boxes are stored plane by plane ([`WideNode::planes`]) so that one load gives
//! one plane of all eight; an unused slot's box runs from +inf to -inf, which no ray
//! enters.
//!
//! **Traversal.** At a node the ray's slab test of [`crate::base::intersect::ray_box`] runs
//! on the eight boxes at once, with the same float32 operations per lane (no fused
//! multiply-add) and `t_max` the closest hit so far. The children hit are entered nearest
//! first by entry distance (a tie: the lower slot first), the others pushed with their
//! entry; a popped child whose entry lies beyond the closest hit is dropped, as in the
//! binary traversal. Leaves test their triangles with
//! [`crate::base::intersect::moller_trumbore`] (on the same edges) and keep the least
//! `(t, prim id)` ([`Hit::closer_than`]).
//!
//! **Same answer.** Every box test is the binary traversal's test of that box, with
//! `t_max` the closest hit so far; a box inside another gives a float interval inside the
//! other's (`(x - o) * inv` is monotone in `x`), and a larger `t_max` passes whatever a
//! smaller one passes. So where one traversal tests a triangle that the other never tests,
//! the other dropped its leaf with a `t_max` at least the closest hit it returns: if that
//! triangle's hit were the nearer, the leaf's own slab test would fail at that hit's
//! distance, that is the hit would lie outside its leaf's box by rounding. The two visit
//! the leaves in different orders, so their answers can differ only there, or where two
//! triangles are hit within rounding of each other (checked pixel by pixel against the
//! binary traversal and against the naive caster, ties allowed as in
//! `tests/crosscheck.rs`: no pixel differed in the views tested). Rays with a zero or
//! subnormal direction component (the slab test's careful path), every ray of a hierarchy
//! built for `--intersect watertight`, a hierarchy that is one leaf and one with a leaf of
//! more than [`MAX_LEAF`] triangles go through [`Bvh`]'s own traversal.
//!
//! **Work counters**: one box test per child in use of each node visited, one test per
//! triangle.

use super::tile::{Lanes, TTri};
use super::{Bvh, BvhNode};
#[cfg(target_arch = "x86_64")]
use crate::accel::simd::Avx2;
use crate::accel::simd::{Plain, Simd};
use crate::accel::stack::Stack;
use crate::accel::{Accel, BuildStats, Counters};
use crate::base::geom::{Aabb, Hit, Ray, MISS};
use crate::base::intersect::{moller_trumbore_edges, Intersect};

/// Children per node.
pub const WIDTH: usize = 8;
/// The most triangles a leaf of the wide layout holds (its count is 16 bits).
pub const MAX_LEAF: usize = u16::MAX as usize;

/// One node of the wide BVH: up to [`WIDTH`] children in slots `0..len`.
#[repr(C, align(64))]
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WideNode {
    /// `planes[2 a][k]` and `planes[2 a + 1][k]`: child `k`'s box from and to along axis `a`
    /// (an unused slot: from +inf to -inf).
    pub planes: [[f32; WIDTH]; 6],
    /// Child `k`: a node's index (`count[k] == 0`), or its first triangle in leaf order.
    pub child: [u32; WIDTH],
    /// Child `k`'s triangles, 0 for a node (and for an unused slot, which is never entered).
    pub count: [u16; WIDTH],
    /// Slots in use.
    pub len: u32,
}

const _: () = assert!(std::mem::size_of::<WideNode>() == 256);

impl WideNode {
    const EMPTY: WideNode = WideNode {
        planes: [
            [f32::INFINITY; WIDTH],
            [f32::NEG_INFINITY; WIDTH],
            [f32::INFINITY; WIDTH],
            [f32::NEG_INFINITY; WIDTH],
            [f32::INFINITY; WIDTH],
            [f32::NEG_INFINITY; WIDTH],
        ],
        child: [0; WIDTH],
        count: [0; WIDTH],
        len: 0,
    };

    /// Child `k`'s box.
    pub fn bounds(&self, k: usize) -> Aabb {
        let p = |j: usize| self.planes[j][k];
        Aabb {
            min: glam::Vec3::new(p(0), p(2), p(4)),
            max: glam::Vec3::new(p(1), p(3), p(5)),
        }
    }

    fn set_bounds(&mut self, k: usize, b: &Aabb) {
        for a in 0..3 {
            (self.planes[2 * a][k], self.planes[2 * a + 1][k]) = (b.min[a], b.max[a]);
        }
    }
}

/// A [`Bvh`] collapsed to eight children per node, with its triangles in leaf order.
pub struct WideBvh<'a> {
    bvh: &'a Bvh,
    /// The root is node 0; empty where the hierarchy casts every ray itself.
    pub nodes: Vec<WideNode>,
    tris: Vec<TTri>,
    /// The lanes the nodes are tested on ([`Lanes::Avx2`] or [`Lanes::Plain`]), or `None`:
    /// every ray through the binary traversal.
    lanes: Option<Lanes>,
}

impl<'a> WideBvh<'a> {
    /// The wide layout of `bvh`, tested on AVX2 where the CPU has it.
    pub fn new(bvh: &'a Bvh) -> WideBvh<'a> {
        Self::with_lanes(bvh, Lanes::detect())
    }

    /// The wide layout of `bvh` on `lanes` (AVX-512 takes AVX2's eight lanes; a set the
    /// CPU lacks falls back to [`Lanes::Plain`]).
    pub fn with_lanes(bvh: &'a Bvh, lanes: Lanes) -> WideBvh<'a> {
        let lanes = match lanes {
            Lanes::Plain => Lanes::Plain,
            Lanes::Avx512 | Lanes::Avx2 => Lanes::Avx2.supported(),
        };
        let fits = bvh.nodes.iter().all(|n| n.count as usize <= MAX_LEAF);
        let wide = bvh.intersect == Intersect::Mt && bvh.nodes.len() > 1 && fits;
        // Triangles in leaf order with their edges, as the tiles read them.
        let tris = || {
            let tri = |&id: &u32| TTri::new(&bvh.tris[id as usize], id);
            bvh.prims.iter().map(tri).collect()
        };
        let (nodes, tris) = if wide {
            (collapse(&bvh.nodes), tris())
        } else {
            (Vec::new(), Vec::new())
        };
        WideBvh {
            bvh,
            nodes,
            tris,
            lanes: wide.then_some(lanes),
        }
    }

    /// The lanes the nodes are tested on; `None` when every ray takes the binary traversal.
    pub fn lanes(&self) -> Option<Lanes> {
        self.lanes
    }

    /// What casts the rays.
    pub fn describe(&self) -> &'static str {
        match self.lanes {
            Some(Lanes::Plain) => "wide (8-wide BVH, portable)",
            Some(_) => "wide (8-wide BVH, AVX2)",
            None if self.bvh.intersect != Intersect::Mt => {
                "scalar (the wide BVH needs --intersect mt)"
            }
            None => "scalar (a hierarchy of one leaf, or a leaf too large for the wide BVH)",
        }
    }
}

/// The binary nodes that become the children of inner node `i`'s wide node, and how many.
fn children(nodes: &[BvhNode], i: usize) -> ([usize; WIDTH], usize) {
    let mut c = [0; WIDTH];
    (c[0], c[1]) = (i + 1, nodes[i].index as usize);
    let mut n = 2;
    while n < WIDTH {
        let mut open: Option<(usize, f32)> = None;
        for (k, &j) in c[..n].iter().enumerate() {
            let area = nodes[j].bounds.surface_area();
            if !nodes[j].is_leaf() && open.is_none_or(|(_, a)| area > a) {
                open = Some((k, area));
            }
        }
        let Some((k, _)) = open else { break };
        let j = c[k];
        (c[k], c[n]) = (j + 1, nodes[j].index as usize);
        n += 1;
    }
    (c, n)
}

/// The wide nodes of the binary hierarchy `nodes` (whose root is an inner node), built with
/// a work list (no recursion, however deep the hierarchy).
fn collapse(nodes: &[BvhNode]) -> Vec<WideNode> {
    let mut wide = vec![WideNode::EMPTY];
    // (wide node to fill, the binary inner node it stands for)
    let mut todo = vec![(0usize, 0usize)];
    while let Some((w, b)) = todo.pop() {
        let (c, n) = children(nodes, b);
        let mut node = WideNode::EMPTY;
        node.len = n as u32;
        for (k, &j) in c[..n].iter().enumerate() {
            let bn = &nodes[j];
            node.set_bounds(k, &bn.bounds);
            if bn.is_leaf() {
                (node.child[k], node.count[k]) = (bn.index, bn.count as u16);
            } else {
                node.child[k] = wide.len() as u32;
                wide.push(WideNode::EMPTY);
                todo.push((node.child[k] as usize, j));
            }
        }
        wide[w] = node;
    }
    wide
}

impl Accel for WideBvh<'_> {
    fn name(&self) -> &'static str {
        self.bvh.name()
    }
    fn intersect(&self, ray: &Ray, c: &mut Counters) -> Option<Hit> {
        match self.lanes {
            Some(lanes) if !ray.any_parallel => {
                c.rays += 1;
                match lanes {
                    // SAFETY: `lanes` is AVX2 only where the CPU has it (`with_lanes`).
                    #[cfg(target_arch = "x86_64")]
                    Lanes::Avx2 => unsafe { trace_avx2(&self.nodes, &self.tris, ray, c) },
                    _ => trace_plain(&self.nodes, &self.tris, ray, c),
                }
            }
            _ => self.bvh.intersect(ray, c),
        }
    }
    fn test(&self) -> Intersect {
        self.bvh.intersect
    }
    fn stats(&self) -> BuildStats {
        self.bvh.stats()
    }
}

/// The ray's walk through the wide nodes on the lanes `S` (module docs). `ray` has no
/// zero or subnormal direction component.
#[inline(always)]
unsafe fn trace<S: Simd>(
    nodes: &[WideNode],
    tris: &[TTri],
    ray: &Ray,
    c: &mut Counters,
) -> Option<Hit> {
    debug_assert_eq!(S::W, WIDTH);
    let o = [S::splat(ray.o.x), S::splat(ray.o.y), S::splat(ray.o.z)];
    let inv = [
        S::splat(ray.inv_d.x),
        S::splat(ray.inv_d.y),
        S::splat(ray.inv_d.z),
    ];
    // The planes a ray enters and leaves each axis' slab by, as `ray_box` picks them.
    let n = ray.neg;
    let near = [n[0], 2 + n[1], 4 + n[2]];
    let far = [1 - n[0], 3 - n[1], 5 - n[2]];
    let mut best = Hit {
        t: f32::INFINITY,
        prim: MISS,
    };
    // (child, its triangles or 0 for a node, its entry distance)
    let mut stack: Stack<(u32, u16, f32)> = Stack::new();
    let (mut i, mut count) = (0u32, 0u16);
    // Counted here and added to `c` at the end (a store per node otherwise).
    let (mut boxes, mut tests) = (0u64, 0u64);
    loop {
        if count == 0 {
            // Step: test the node's children, enter the nearest, push the others.
            let node = nodes.get_unchecked(i as usize);
            boxes += node.len as u64;
            let slab =
                |p: usize, a: usize| S::mul(S::sub(S::load(node.planes[p].as_ptr()), o[a]), inv[a]);
            let t0 = S::max(S::splat(0.0), slab(near[0], 0));
            let t0 = S::max(S::max(t0, slab(near[1], 1)), slab(near[2], 2));
            let t1 = S::min(S::splat(best.t), slab(far[0], 0));
            let t1 = S::min(S::min(t1, slab(far[1], 1)), slab(far[2], 2));
            let hit = S::bits(S::le(t0, t1));
            if hit != 0 {
                let mut entry = [0.0f32; WIDTH];
                S::store(entry.as_mut_ptr(), t0);
                let k = enter(hit, &entry, &mut stack, node);
                (i, count) = (node.child[k], node.count[k]);
                continue;
            }
        } else {
            // Step: the leaf's triangles.
            let first = i as usize;
            tests += count as u64;
            for tri in tris.get_unchecked(first..first + count as usize) {
                if let Some(t) = moller_trumbore_edges(ray, tri.v0, tri.e1, tri.e2) {
                    if (Hit { t, prim: tri.id }).closer_than(best.t, best.prim) {
                        best = Hit { t, prim: tri.id };
                    }
                }
            }
        }
        // Step: pop the next pending child whose entry is not beyond the closest hit.
        loop {
            let Some((n, nc, te)) = stack.pop() else {
                (c.nodes, c.tri_tests) = (c.nodes + boxes, c.tri_tests + tests);
                return (best.prim != MISS).then_some(best);
            };
            if te <= best.t {
                (i, count) = (n, nc);
                break;
            }
        }
    }
}

/// Of the children in `hit` (a bit per slot, at least one), the slot to enter: the nearest
/// by `entry` (the lower slot on a tie); the others are pushed farthest first.
#[inline(always)]
fn enter(
    hit: u32,
    entry: &[f32; WIDTH],
    stack: &mut Stack<(u32, u16, f32)>,
    node: &WideNode,
) -> usize {
    let first = hit.trailing_zeros() as usize;
    let rest = hit & (hit - 1);
    if rest == 0 {
        return first;
    }
    let push =
        |stack: &mut Stack<_>, k: usize| stack.push((node.child[k], node.count[k], entry[k]));
    let second = rest.trailing_zeros() as usize;
    if rest & (rest - 1) == 0 {
        // Two children, the most common case after one.
        let (near, far) = if entry[second] < entry[first] {
            (second, first)
        } else {
            (first, second)
        };
        push(stack, far);
        return near;
    }
    // Insertion sort by entry, nearest first; equal entries keep slot order.
    let mut order = [0usize; WIDTH];
    let mut m = 0;
    let mut bits = hit;
    while bits != 0 {
        let k = bits.trailing_zeros() as usize;
        bits &= bits - 1;
        let mut j = m;
        while j > 0 && entry[k] < entry[order[(j - 1) % WIDTH]] {
            order[j % WIDTH] = order[(j - 1) % WIDTH];
            j -= 1;
        }
        order[j % WIDTH] = k;
        m += 1;
    }
    for &k in order[1..m].iter().rev() {
        push(stack, k);
    }
    order[0]
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn trace_avx2(
    nodes: &[WideNode],
    tris: &[TTri],
    ray: &Ray,
    c: &mut Counters,
) -> Option<Hit> {
    trace::<Avx2>(nodes, tris, ray, c)
}

fn trace_plain(nodes: &[WideNode], tris: &[TTri], ray: &Ray, c: &mut Counters) -> Option<Hit> {
    // SAFETY: the portable lanes run on any CPU.
    unsafe { trace::<Plain>(nodes, tris, ray, c) }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::accel::{BuildParams, Method};
    use crate::base::camera::Camera;
    use crate::scene::{soup, Mesh};

    fn bvh(mesh: &Mesh, method: Method, leaf: usize) -> Bvh {
        Bvh::build_with(
            mesh,
            &BuildParams {
                method,
                sah_leaf_size: leaf,
                ..Default::default()
            },
        )
    }

    /// Every binary leaf is one child of one wide node, with its box and triangles; every
    /// wide node but the root is one child of one node; children sit inside their parent's
    /// binary box; unused slots stay empty.
    fn check_layout(b: &Bvh, w: &WideBvh) {
        if w.nodes.is_empty() {
            return;
        }
        let mut leaves: Vec<(u32, u32, Aabb)> = Vec::new();
        let mut parents = vec![0u32; w.nodes.len()];
        for node in &w.nodes {
            assert!((2..=WIDTH as u32).contains(&node.len));
            for k in 0..WIDTH {
                if k >= node.len as usize {
                    assert_eq!(node.bounds(k).min, glam::Vec3::INFINITY);
                    assert_eq!(node.count[k], 0);
                } else if node.count[k] > 0 {
                    leaves.push((node.child[k], node.count[k] as u32, node.bounds(k)));
                } else {
                    parents[node.child[k] as usize] += 1;
                }
            }
        }
        assert_eq!(parents[0], 0);
        assert!(parents[1..].iter().all(|&p| p == 1));
        let mut want: Vec<(u32, u32, Aabb)> = b
            .nodes
            .iter()
            .filter(|n| n.is_leaf())
            .map(|n| (n.index, n.count, n.bounds))
            .collect();
        let key = |l: &(u32, u32, Aabb)| l.0;
        leaves.sort_by_key(key);
        want.sort_by_key(key);
        assert!(leaves == want, "the wide leaves are not the binary leaves");
    }

    /// Same hit as the binary traversal (or a tie within rounding), on both lanes, which
    /// agree with each other bit for bit.
    fn same(b: &Bvh, rays: &[Ray], what: &str) -> usize {
        let (avx, plain) = (
            WideBvh::with_lanes(b, Lanes::Avx2),
            WideBvh::with_lanes(b, Lanes::Plain),
        );
        check_layout(b, &plain);
        let mut ties = 0;
        for (k, ray) in rays.iter().enumerate() {
            let want = b.intersect(ray, &mut Counters::default());
            let got = plain.intersect(ray, &mut Counters::default());
            assert_eq!(
                avx.intersect(ray, &mut Counters::default()),
                got,
                "{what}: ray {k}"
            );
            match (want, got) {
                (w, g) if w == g => {}
                (Some(w), Some(g)) => {
                    let tg = crate::base::intersect::moller_trumbore(ray, &b.tris[g.prim as usize]);
                    assert!(
                        tg == Some(g.t) && (g.t - w.t).abs() <= 1e-6 * w.t.abs(),
                        "{what}: ray {k}: binary {w:?}, wide {g:?}"
                    );
                    ties += 1;
                }
                (w, g) => panic!("{what}: ray {k}: binary {w:?}, wide {g:?}"),
            }
        }
        ties
    }

    fn camera_rays(mesh: &Mesh, deg: f64, w: u32, h: u32) -> Vec<Ray> {
        let cam = Camera::default_for(&mesh.bounds)
            .rotated(deg)
            .raygen(w, h)
            .unwrap();
        (0..h)
            .flat_map(|j| (0..w).map(move |i| (i, j)))
            .map(|(i, j)| cam.ray(i, j))
            .collect()
    }

    #[test]
    fn wide_equals_binary_on_the_builtin_scenes_turned() {
        for name in ["triangle", "toys", "bunny", "complex"] {
            let mesh = crate::scene::resolve(name).unwrap();
            for (method, leaf) in [(Method::Faithful, 2), (Method::Sah, 4), (Method::Sah, 1)] {
                let b = bvh(&mesh, method, leaf);
                for frame in [0.0, 90.0, 200.0] {
                    let rays = camera_rays(&mesh, frame, 61, 47);
                    let ties = same(&b, &rays, &format!("{name} {method:?} @{frame}"));
                    assert!(ties <= rays.len() / 1000, "{name}: {ties} ties");
                }
            }
        }
    }

    #[test]
    fn wide_equals_binary_on_random_soups() {
        for (seed, n, size) in [(1u64, 3, 0.5), (2, 40, 0.3), (3, 700, 0.2), (4, 5000, 0.05)] {
            let mesh = soup::soup(seed, n, size);
            let rays = soup::rays(seed, 3000);
            for method in [Method::Faithful, Method::Sah] {
                same(
                    &bvh(&mesh, method, 3),
                    &rays,
                    &format!("soup {seed} {method:?}"),
                );
            }
        }
    }

    #[test]
    fn rays_along_an_axis_and_watertight_hierarchies_take_the_binary_traversal() {
        let mesh = soup::soup(9, 400, 0.3);
        let b = bvh(&mesh, Method::Sah, 4);
        let w = WideBvh::new(&b);
        for d in [
            glam::Vec3::X,
            -glam::Vec3::Y,
            glam::Vec3::new(0.0, 1.0, -1.0),
        ] {
            let ray = Ray::new(glam::Vec3::splat(0.5) - d, d);
            let (mut cb, mut cw) = (Counters::default(), Counters::default());
            assert_eq!(b.intersect(&ray, &mut cb), w.intersect(&ray, &mut cw));
            assert_eq!(cb, cw, "the binary traversal's own work");
        }
        let wt = Bvh::build_with(
            &mesh,
            &BuildParams {
                intersect: Intersect::Watertight,
                ..Default::default()
            },
        );
        let w = WideBvh::new(&wt);
        assert_eq!(w.lanes(), None);
        assert!(w.describe().contains("needs --intersect mt"));
    }

    #[test]
    fn a_one_leaf_hierarchy_casts_itself() {
        let mesh = crate::scene::resolve("triangle").unwrap();
        let b = bvh(&mesh, Method::Faithful, 2);
        let w = WideBvh::new(&b);
        assert!(w.nodes.is_empty() && w.lanes().is_none());
    }
}
