//! The float64 reference caster: per pixel (or per ray), the true closest primitive and its
//! distance, for checking every unit against.
//!
//! The rays are the float32 rays the units cast ([`RayGen::ray`]), promoted to float64
//! exactly; the vertices are the mesh's float32 vertices promoted exactly. Möller–Trumbore is
//! then evaluated in float64 over the mesh's `active` triangles, so the only rounding left is
//! float64's own (relative 1e-16, some nine orders of magnitude below float32's): the
//! answer is the exact closest hit of the float32 scene up to ties closer than that.
//!
//! [`exhaustive`] tests every triangle; [`RefBvh`] is a float64 BVH (median split of the
//! centroids along the widest axis, four triangles per leaf) whose box test is conservative
//! (boxes are exact in float64, the far distance is widened by `1 + 2 gamma64(3)` and the
//! pruning against the closest hit keeps a relative margin), so it culls nothing the
//! exhaustive caster would hit; the tests check the two give the same answers.
//!
//! [`mt_t_error_bound`] is the forward error bound on the `t` that float32 Möller–Trumbore
//! computes, used by the accuracy study to call two hits a tie.

use crate::base::camera::RayGen;
use crate::base::geom::{Ray, Triangle, MISS};
use crate::base::intersect::{nearer_first, pop_reached};
use glam::DVec3;
use rayon::prelude::*;
use std::sync::Arc;

/// A float64 ray: the exact promotion of a float32 [`Ray`].
#[derive(Clone, Copy, Debug)]
pub struct Ray64 {
    pub o: DVec3,
    pub d: DVec3,
}

impl Ray64 {
    pub fn from_ray(r: &Ray) -> Ray64 {
        Ray64 {
            o: r.o.as_dvec3(),
            d: r.d.as_dvec3(),
        }
    }
}

/// A float64 hit.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hit64 {
    pub t: f64,
    pub prim: u32,
}

fn closer(a: &Hit64, t: f64, prim: u32) -> bool {
    t < a.t || (t == a.t && prim < a.prim)
}

/// Möller–Trumbore in float64 (the same accept rule as the float32 test: `u, v >= 0`,
/// `u + v <= 1`, `t > 0`, zero determinant a miss).
#[inline]
pub fn mt64(r: &Ray64, tri: &Triangle) -> Option<f64> {
    let v0 = tri.v[0].as_dvec3();
    let e1 = tri.v[1].as_dvec3() - v0;
    let e2 = tri.v[2].as_dvec3() - v0;
    let p = r.d.cross(e2);
    let det = e1.dot(p);
    if det == 0.0 || !det.is_finite() {
        return None;
    }
    let inv = 1.0 / det;
    let s = r.o - v0;
    let u = s.dot(p) * inv;
    if !(0.0..=1.0).contains(&u) {
        return None;
    }
    let q = s.cross(e1);
    let v = r.d.dot(q) * inv;
    if v < 0.0 || u + v > 1.0 {
        return None;
    }
    let t = e2.dot(q) * inv;
    (t > 0.0 && t.is_finite()).then_some(t)
}

/// `gamma(n)` for float32 (`u = 2^-24`) evaluated in float64.
pub fn gamma32(n: i32) -> f64 {
    let u = f32::EPSILON as f64 * 0.5;
    n as f64 * u / (1.0 - n as f64 * u)
}

fn gamma64(n: i32) -> f64 {
    let u = f64::EPSILON * 0.5;
    n as f64 * u / (1.0 - n as f64 * u)
}

fn abs_cross(a: DVec3, b: DVec3) -> DVec3 {
    let (a, b) = (a.abs(), b.abs());
    DVec3::new(
        a.y * b.z + a.z * b.y,
        a.z * b.x + a.x * b.z,
        a.x * b.y + a.y * b.x,
    )
}

/// A bound on `|t32 - t|`, the error of float32 Möller–Trumbore's `t` for `ray` and `tri`
/// against the exact `t` of the float32 data, evaluated in float64 (first order in `u`).
///
/// Derivation (Higham's `gamma(n) = n u / (1 - n u)`, `u = 2^-24`, `|x|` componentwise, `a x|b|`
/// the cross product with every product's absolute value, i.e. `|a| x+ |b|`):
/// - `e1 = v1 - v0`, `e2 = v2 - v0`, `s = o - v0`: one rounding each, `gamma(1)` relative.
/// - `p = d x e2`: two products and a difference on a `gamma(1)` input: `gamma(3)` of
///   `|d| x+ |e2|` (d exact); `det = e1 . p`: three products, two sums: `gamma(7)` of
///   `D = |e1| . (|d| x+ |e2|)`.
/// - `q = s x e1`: `gamma(4)` of `|s| x+ |e1|`; `num = e2 . q`: `gamma(8)` of
///   `N = |e2| . (|s| x+ |e1|)`.
/// - `t = num (1/det)`: with the reciprocal and the product two more roundings, to first
///   order `|t32 - t| <= (gamma(8) N + gamma(7) D |t|) / |det| + gamma(2) |t|`.
///
/// `|det|` is taken from the float64 evaluation, shrunk by the same `gamma(7) D` (when that
/// leaves nothing the bound is infinite: the float32 determinant may have any sign).
pub fn mt_t_error_bound(r: &Ray64, tri: &Triangle) -> f64 {
    let v0 = tri.v[0].as_dvec3();
    let e1 = tri.v[1].as_dvec3() - v0;
    let e2 = tri.v[2].as_dvec3() - v0;
    let s = r.o - v0;
    let det = e1.dot(r.d.cross(e2));
    let num = e2.dot(s.cross(e1));
    let dd = e1.abs().dot(abs_cross(r.d, e2));
    let nn = e2.abs().dot(abs_cross(s, e1));
    let det_lo = det.abs() - gamma32(7) * dd;
    if det_lo.partial_cmp(&0.0) != Some(std::cmp::Ordering::Greater) {
        return f64::INFINITY;
    }
    let t = (num / det).abs();
    (gamma32(8) * nn + gamma32(7) * dd * t) / det_lo + gamma32(2) * t
}

/// Closest hit over the triangles `active` of `tris` (the definition of the reference; a
/// mesh passes its `tris` and `active`).
pub fn exhaustive(tris: &[Triangle], active: &[u32], r: &Ray64) -> Option<Hit64> {
    let mut best: Option<Hit64> = None;
    for &id in active {
        if let Some(t) = mt64(r, &tris[id as usize]) {
            match &best {
                Some(b) if !closer(b, t, id) => {}
                _ => best = Some(Hit64 { t, prim: id }),
            }
        }
    }
    best
}

#[derive(Clone, Copy, Debug)]
struct Node {
    min: DVec3,
    max: DVec3,
    /// Leaf: first index into `ids`; inner: index of the right child (left is next).
    index: u32,
    /// Leaf: number of triangles; inner: 0.
    count: u32,
}

/// The float64 BVH over a mesh's active triangles.
pub struct RefBvh {
    nodes: Vec<Node>,
    ids: Vec<u32>,
    tris: std::sync::Arc<[Triangle]>,
}

const LEAF: usize = 4;

/// Box padding for float32 leaf tests in [`RefBvh::closest_by`] (64 float32 ulps).
pub const F32_SLACK: f64 = 64.0 * f32::EPSILON as f64;

impl RefBvh {
    /// The BVH over the triangles `active` of `tris` (a mesh's `tris` and `active`).
    pub fn build(tris: Arc<[Triangle]>, active: &[u32]) -> RefBvh {
        let mut ids = active.to_vec();
        let cent: Vec<DVec3> = tris
            .iter()
            .map(|t| (t.v[0].as_dvec3() + t.v[1].as_dvec3() + t.v[2].as_dvec3()) / 3.0)
            .collect();
        let mut nodes = Vec::with_capacity(2 * ids.len() / LEAF + 1);
        // Iterative build: (node slot, range start, range end).
        let mut tasks = vec![(usize::MAX, 0usize, ids.len())];
        while let Some((parent, lo, hi)) = tasks.pop() {
            let slot = nodes.len();
            if parent != usize::MAX {
                nodes[parent] = Node {
                    index: slot as u32,
                    ..nodes[parent]
                };
            }
            let (mut mn, mut mx) = (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY));
            let (mut cmn, mut cmx) = (mn, mx);
            for &id in &ids[lo..hi] {
                for v in &tris[id as usize].v {
                    mn = mn.min(v.as_dvec3());
                    mx = mx.max(v.as_dvec3());
                }
                cmn = cmn.min(cent[id as usize]);
                cmx = cmx.max(cent[id as usize]);
            }
            let ext = cmx - cmn;
            if hi - lo <= LEAF || ext.max_element() <= 0.0 {
                nodes.push(Node {
                    min: mn,
                    max: mx,
                    index: lo as u32,
                    count: (hi - lo) as u32,
                });
                continue;
            }
            let axis = if ext.x >= ext.y && ext.x >= ext.z {
                0
            } else if ext.y >= ext.z {
                1
            } else {
                2
            };
            let mid = (lo + hi) / 2;
            ids[lo..hi].select_nth_unstable_by(mid - lo, |a, b| {
                cent[*a as usize][axis].total_cmp(&cent[*b as usize][axis])
            });
            nodes.push(Node {
                min: mn,
                max: mx,
                index: 0,
                count: 0,
            });
            // Right pushed first so that the left child is built next, at slot + 1.
            tasks.push((slot, mid, hi));
            tasks.push((usize::MAX, lo, mid));
        }
        RefBvh { nodes, ids, tris }
    }

    /// Number of nodes (for reports).
    pub fn nodes(&self) -> usize {
        self.nodes.len()
    }

    /// Conservative slab test in float64: the far distance widened by `1 + 2 gamma64(3)`,
    /// zero direction components tested by the origin alone.
    fn slab(&self, n: &Node, r: &Ray64, inv: DVec3, t_max: f64, slack: f64) -> Option<f64> {
        let widen = 1.0 + 2.0 * gamma64(3);
        let pad = if slack > 0.0 {
            slack * (n.min.abs().max(n.max.abs()).max_element() + r.o.abs().max_element())
        } else {
            0.0
        };
        let (bmin, bmax) = (n.min - DVec3::splat(pad), n.max + DVec3::splat(pad));
        let (mut t0, mut t1) = (0.0f64, t_max);
        for a in 0..3 {
            if r.d[a] == 0.0 {
                if r.o[a] < bmin[a] || r.o[a] > bmax[a] {
                    return None;
                }
                continue;
            }
            let tn = (bmin[a] - r.o[a]) * inv[a];
            let tf = (bmax[a] - r.o[a]) * inv[a];
            let (tn, tf) = if tn > tf { (tf, tn) } else { (tn, tf) };
            t0 = t0.max(tn);
            t1 = t1.min(tf * widen);
            if !matches!(
                t0.partial_cmp(&t1),
                Some(std::cmp::Ordering::Less | std::cmp::Ordering::Equal)
            ) {
                return None;
            }
        }
        Some(t0)
    }

    /// Closest hit of `r` under any leaf test: `test(id, tri)` returns the distance of a hit.
    /// Nodes are visited nearer first and pruned when their entry lies beyond the closest
    /// hit by more than a relative `1e-5` (so that a float32 leaf test, whose distances may
    /// be a few ulps off, loses nothing a linear scan would find: the pruning margin is far
    /// above float32's error on `t`). `slack` pads every box by that share of its largest
    /// coordinate magnitude plus the origin's: a float32 leaf test may report a hit up to a
    /// few float32 ulps outside its triangle (a ray through a shared vertex), which an exact
    /// box would cull; 0 for float64 leaf tests, [`F32_SLACK`] for float32 ones.
    pub fn closest_by(
        &self,
        r: &Ray64,
        slack: f64,
        mut test: impl FnMut(u32, &Triangle) -> Option<f64>,
    ) -> Option<Hit64> {
        if self.nodes.is_empty() || !r.o.is_finite() || !r.d.is_finite() {
            return None;
        }
        let inv = DVec3::ONE / r.d;
        let mut best = Hit64 {
            t: f64::INFINITY,
            prim: MISS,
        };
        let bound = |b: &Hit64| b.t * (1.0 + 1e-5);
        let mut stack: Vec<(u32, f64)> = Vec::with_capacity(64);
        self.slab(&self.nodes[0], r, inv, f64::INFINITY, slack)?;
        let mut i = 0usize;
        loop {
            let n = self.nodes[i];
            if n.count > 0 {
                let lo = n.index as usize;
                for &id in &self.ids[lo..lo + n.count as usize] {
                    if let Some(t) = test(id, &self.tris[id as usize]) {
                        if closer(&best, t, id) {
                            best = Hit64 { t, prim: id };
                        }
                    }
                }
            } else {
                let (l, rr) = (i + 1, n.index as usize);
                let tl = self.slab(&self.nodes[l], r, inv, bound(&best), slack);
                let tr = self.slab(&self.nodes[rr], r, inv, bound(&best), slack);
                if let Some((near, far)) = nearer_first((l, tl), (rr, tr)) {
                    stack.extend(far);
                    i = near;
                    continue;
                }
            }
            match pop_reached(|| stack.pop(), bound(&best)) {
                Some(n) => i = n,
                None => return (best.prim != MISS).then_some(best),
            }
        }
    }

    /// The float64 reference hit of `r`.
    pub fn closest(&self, r: &Ray64) -> Option<Hit64> {
        self.closest_by(r, 0.0, |_, tri| mt64(r, tri))
    }
}

/// The reference answers for one frame, row-major like [`crate::base::output::Frame`].
#[derive(Clone, Debug)]
pub struct Reference {
    pub width: u32,
    pub height: u32,
    /// True closest primitive, [`MISS`] for a miss.
    pub prim: Vec<u32>,
    /// Its float64 distance, `inf` for a miss.
    pub t: Vec<f64>,
}

impl Reference {
    pub fn hits(&self) -> usize {
        self.prim.iter().filter(|&&p| p != MISS).count()
    }
}

fn frame_of(cam: &RayGen, f: impl Fn(&Ray64) -> Option<Hit64> + Sync) -> Reference {
    let (w, h) = (cam.width, cam.height);
    let hits: Vec<Option<Hit64>> = (0..w * h)
        .into_par_iter()
        .map(|k| f(&Ray64::from_ray(&cam.ray(k % w, k / w))))
        .collect();
    Reference {
        width: w,
        height: h,
        prim: hits.iter().map(|h| h.map_or(MISS, |h| h.prim)).collect(),
        t: hits
            .iter()
            .map(|h| h.map_or(f64::INFINITY, |h| h.t))
            .collect(),
    }
}

/// The reference frame through the float64 BVH (on the current rayon pool).
pub fn render(tris: Arc<[Triangle]>, active: &[u32], cam: &RayGen) -> Reference {
    let bvh = RefBvh::build(tris, active);
    frame_of(cam, |r| bvh.closest(r))
}

/// The reference frame by testing every triangle per pixel (slow: for checks).
pub fn render_exhaustive(tris: &[Triangle], active: &[u32], cam: &RayGen) -> Reference {
    frame_of(cam, |r| exhaustive(tris, active, r))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::base::geom::Vec3;

    #[test]
    fn mt64_matches_known_hit_and_bound_is_small() {
        let tri = Triangle::new(Vec3::ZERO, Vec3::X, Vec3::Y);
        let r = Ray64::from_ray(&Ray::new(Vec3::new(0.25, 0.25, 1.0), -Vec3::Z));
        assert_eq!(mt64(&r, &tri), Some(1.0));
        let b = mt_t_error_bound(&r, &tri);
        assert!(b > 0.0 && b < 1e-5, "{b}");
    }

    #[test]
    fn bvh_matches_exhaustive_on_soup() {
        let mesh = crate::scene::soup::soup(3, 400, 0.2);
        let bvh = RefBvh::build(mesh.tris.clone(), &mesh.active);
        for ray in crate::scene::soup::rays(4, 2000) {
            let r = Ray64::from_ray(&ray);
            assert_eq!(bvh.closest(&r), exhaustive(&mesh.tris, &mesh.active, &r));
        }
    }
}
