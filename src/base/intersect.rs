//! The two intersection tests every structure shares (thesis sections 3.3 and 4).
//!
//! - [`moller_trumbore`]: the ray–triangle test of Möller and Trumbore (1997) in the vector
//!   form of Thrane and Simonsen (2005), the thesis' Figure 3-2.
//! - [`ray_box`]: the slab ray–box test of Woo (1990), the thesis' Figure 4-1.
//!
//! The GLSL versions in `glsl/intersect.glsl` perform the same operations in the same order.

use crate::base::geom::{Aabb, Ray, Triangle, Vec3};

/// Which ray–triangle test a unit uses (`--intersect mt|watertight`): the thesis'
/// Möller–Trumbore (the default) or the watertight test of Woop, Benthin and Wald (2013)
/// with pbrt-v4's conservative bounds.
#[derive(
    Clone,
    Copy,
    Debug,
    Default,
    PartialEq,
    Eq,
    Hash,
    clap::ValueEnum,
    serde::Serialize,
    serde::Deserialize,
)]
#[serde(rename_all = "lowercase")]
pub enum Intersect {
    #[default]
    Mt,
    #[value(alias = "wt")]
    Watertight,
}

impl Intersect {
    pub const ALL: [Intersect; 2] = [Intersect::Mt, Intersect::Watertight];

    pub fn name(self) -> &'static str {
        match self {
            Intersect::Mt => "mt",
            Intersect::Watertight => "watertight",
        }
    }

    /// The distance along `ray.d` at which `ray` crosses `tri` with this test, if it does.
    #[inline(always)]
    pub fn hit(self, ray: &Ray, tri: &Triangle) -> Option<f32> {
        match self {
            Intersect::Mt => moller_trumbore(ray, tri),
            Intersect::Watertight => watertight(ray, tri),
        }
    }
}

/// Möller–Trumbore: the distance `t > 0` at which `ray` crosses `tri`, if it does.
///
/// Faithful to Figure 3-2: edges from vertex 0, `p = d x e2`, `det = e1 . p`; a zero
/// determinant (ray parallel to the plane, or a degenerate triangle) is a miss. No epsilon
/// is applied to `det`: a fixed epsilon would reject every small triangle of the Stanford
/// models (their determinants are about 1e-7), which the thesis plainly rendered. A hit
/// needs `u >= 0`, `v >= 0`, `u + v <= 1` and `t > 0`.
#[inline(always)]
pub fn moller_trumbore(ray: &Ray, tri: &Triangle) -> Option<f32> {
    moller_trumbore_edges(ray, tri.v[0], tri.v[1] - tri.v[0], tri.v[2] - tri.v[0])
}

/// [`moller_trumbore`] of the triangle with first vertex `v0` and edges `e1 = v1 - v0`,
/// `e2 = v2 - v0` computed beforehand (the same float32 values, so the same answer).
#[inline(always)]
pub fn moller_trumbore_edges(ray: &Ray, v0: Vec3, e1: Vec3, e2: Vec3) -> Option<f32> {
    let p = ray.d.cross(e2);
    let det = e1.dot(p);
    if det == 0.0 {
        return None;
    }
    let inv_det = 1.0 / det;
    let s = ray.o - v0;
    let u = s.dot(p) * inv_det;
    if !(0.0..=1.0).contains(&u) {
        return None;
    }
    let q = s.cross(e1);
    let v = ray.d.dot(q) * inv_det;
    if v < 0.0 || u + v > 1.0 {
        return None;
    }
    let t = e2.dot(q) * inv_det;
    (t > 0.0).then_some(t)
}

/// The distance at which `ray` crosses `tri` with the test chosen at compile time: the
/// watertight test when `WT`, else the thesis' Möller–Trumbore (the traversals' `const WT`).
#[inline(always)]
pub fn hit_by<const WT: bool>(ray: &Ray, tri: &Triangle) -> Option<f32> {
    if WT {
        watertight(ray, tri)
    } else {
        moller_trumbore(ray, tri)
    }
}

/// Woo's slab test: the parametric interval `[t_near, t_far]` of `ray` inside `b`, clipped
/// to `[t_min, t_max]`, or `None` when it is empty.
///
/// An axis along which the ray does not move (`ray.parallel`, including `-0.0` and
/// subnormal components whose reciprocal overflows) is tested by the origin alone: inside
/// the closed slab, or a miss. No NaN can arise: the only products are of finite numbers.
///
/// When no component is parallel the per-axis entry and exit planes are picked by the sign
/// of the direction (the same products as ordering them after the fact, without the
/// branches); the answer is the same either way.
#[inline(always)]
pub fn ray_box(ray: &Ray, b: &Aabb, t_min: f32, t_max: f32) -> Option<(f32, f32)> {
    if ray.any_parallel {
        return ray_box_careful(ray, b, t_min, t_max);
    }
    let side = [b.min, b.max];
    let (n, o, inv) = (ray.neg, ray.o, ray.inv_d);
    let tx0 = (side[n[0]].x - o.x) * inv.x;
    let tx1 = (side[1 - n[0]].x - o.x) * inv.x;
    let ty0 = (side[n[1]].y - o.y) * inv.y;
    let ty1 = (side[1 - n[1]].y - o.y) * inv.y;
    let tz0 = (side[n[2]].z - o.z) * inv.z;
    let tz1 = (side[1 - n[2]].z - o.z) * inv.z;
    let t0 = t_min.max(tx0).max(ty0).max(tz0);
    let t1 = t_max.min(tx1).min(ty1).min(tz1);
    (t0 <= t1).then_some((t0, t1))
}

/// The slab test one axis at a time, for rays with a zero direction component.
#[inline(never)]
fn ray_box_careful(ray: &Ray, b: &Aabb, t_min: f32, t_max: f32) -> Option<(f32, f32)> {
    slabs::<false>(ray, b, t_min, t_max)
}

/// The slab test one axis at a time: an axis along which the ray does not move is tested by
/// the origin alone. `CONSERVATIVE` widens each exit distance by [`T_WIDEN`] and makes a
/// NaN fail the test ([`ray_box_conservative`]).
#[inline(always)]
fn slabs<const CONSERVATIVE: bool>(
    ray: &Ray,
    b: &Aabb,
    t_min: f32,
    t_max: f32,
) -> Option<(f32, f32)> {
    let mut t0 = t_min;
    let mut t1 = t_max;
    for a in 0..3 {
        if ray.parallel[a] {
            if ray.o[a] < b.min[a] || ray.o[a] > b.max[a] {
                return None;
            }
            continue;
        }
        let tn = (b.min[a] - ray.o[a]) * ray.inv_d[a];
        let tf = (b.max[a] - ray.o[a]) * ray.inv_d[a];
        let (tn, tf) = if tn > tf { (tf, tn) } else { (tn, tf) };
        let tf = if CONSERVATIVE { tf * T_WIDEN } else { tf };
        if tn > t0 {
            t0 = tn;
        }
        if tf < t1 {
            t1 = tf;
        }
        // Conservative: written so that a NaN (0 * inf never occurs here; a NaN origin may)
        // fails the test.
        let empty = if CONSERVATIVE {
            !matches!(
                t0.partial_cmp(&t1),
                Some(std::cmp::Ordering::Less | std::cmp::Ordering::Equal)
            )
        } else {
            t0 > t1
        };
        if empty {
            return None;
        }
    }
    Some((t0, t1))
}

/// The step of a nearer-first traversal of a two-child hierarchy (Figure 4-12): from the
/// children's entry distances (`None`: the box is missed), the child to visit next and, when
/// both are hit, the farther with its entry distance, to push (the left child on a tie).
/// `None` when both are missed.
#[inline(always)]
pub fn nearer_first<T: PartialOrd + Copy>(
    (l, tl): (usize, Option<T>),
    (r, tr): (usize, Option<T>),
) -> Option<(usize, Option<(u32, T)>)> {
    match (tl, tr) {
        (Some(tl), Some(tr)) => Some(if tr < tl {
            (r, Some((l as u32, tl)))
        } else {
            (l, Some((r as u32, tr)))
        }),
        (Some(_), None) => Some((l, None)),
        (None, Some(_)) => Some((r, None)),
        (None, None) => None,
    }
}

/// The next pending node from `pop` whose entry distance is not beyond `t_max` (the closest
/// hit so far); those beyond it are dropped. `None` when none is left.
#[inline(always)]
pub fn pop_reached<T: PartialOrd>(
    mut pop: impl FnMut() -> Option<(u32, T)>,
    t_max: T,
) -> Option<usize> {
    while let Some((n, te)) = pop() {
        if te <= t_max {
            return Some(n as usize);
        }
    }
    None
}

/// `gamma(n) = n u / (1 - n u)` with `u = 2^-24` (float32 unit roundoff): the bound of
/// Higham's Theorem 3.1 on the relative error of `n` float32 roundings (pbrt's `gamma`).
#[inline(always)]
pub const fn gamma32(n: i32) -> f32 {
    let u = f32::EPSILON * 0.5;
    (n as f32 * u) / (1.0 - n as f32 * u)
}

/// `1 + 2 gamma(3)`: pbrt-v4's factor for widening a float32 slab distance so that rounding
/// never puts a point the ray really reaches beyond it (`Bounds3::IntersectP`). The
/// watertight traversals apply it to every "is this hit within the node / voxel" and
/// "does the ray reach this split" decision.
pub const T_WIDEN: f32 = 1.0 + 2.0 * gamma32(3);

/// The watertight ray–triangle test of Woop, Benthin and Wald (JCGT 2(1), 2013) with
/// pbrt-v4's conservative bound on `t` (`IntersectTriangle`, pbrt-v4 `shapes.h`).
///
/// The vertices are translated to the ray origin, the axes permuted so that the largest
/// `|d|` component becomes z, and the vertices sheared so that the ray runs along +z; the
/// three 2D edge functions of the sheared vertices then decide the hit exactly the same way
/// for the two triangles sharing an edge (each edge function is computed from that edge's
/// two transformed vertices alone, and `a b - c d = -(c d - a b)` holds bit for bit in
/// IEEE arithmetic), so a ray through a shared edge hits at least one of them: no cracks.
/// An edge function that rounds to exactly 0 is recomputed in float64. The products are
/// plain (not pbrt's FMA-compensated difference of products, which is more accurate but not
/// exactly antisymmetric). A hit needs all three edge functions of one sign (zeros
/// allowed), a non-zero determinant, and `t` greater than pbrt's bound `deltaT` on the
/// rounding error of `t` (so that a hit at the origin's own surface is not reported).
/// Returns `t` along `ray.d` (as [`moller_trumbore`] does).
#[inline]
pub fn watertight(ray: &Ray, tri: &Triangle) -> Option<f32> {
    // Degenerate triangles are misses (as in pbrt).
    if tri.is_degenerate() {
        return None;
    }
    let d = ray.d;
    let ad = d.abs();
    let kz = if ad.x > ad.y {
        if ad.x > ad.z {
            0
        } else {
            2
        }
    } else if ad.y > ad.z {
        1
    } else {
        2
    };
    let kx = (kz + 1) % 3;
    let ky = (kx + 1) % 3;
    let dz = d[kz];
    if dz == 0.0 || !dz.is_finite() {
        return None;
    }
    let sx = -d[kx] / dz;
    let sy = -d[ky] / dz;
    let sz = 1.0 / dz;
    // Translated, permuted and sheared vertices (x, y, z).
    let mut p = [[0f32; 3]; 3];
    for (k, v) in tri.v.iter().enumerate() {
        let q = *v - ray.o;
        let z = q[kz];
        p[k] = [q[kx] + sx * z, q[ky] + sy * z, z];
    }
    let edge = |a: [f32; 3], b: [f32; 3]| a[0] * b[1] - a[1] * b[0];
    let mut e0 = edge(p[1], p[2]);
    let mut e1 = edge(p[2], p[0]);
    let mut e2 = edge(p[0], p[1]);
    if e0 == 0.0 || e1 == 0.0 || e2 == 0.0 {
        let e64 = |a: [f32; 3], b: [f32; 3]| {
            (a[0] as f64 * b[1] as f64 - a[1] as f64 * b[0] as f64) as f32
        };
        e0 = e64(p[1], p[2]);
        e1 = e64(p[2], p[0]);
        e2 = e64(p[0], p[1]);
    }
    if (e0 < 0.0 || e1 < 0.0 || e2 < 0.0) && (e0 > 0.0 || e1 > 0.0 || e2 > 0.0) {
        return None;
    }
    let det = e0 + e1 + e2;
    if det == 0.0 || !det.is_finite() {
        return None;
    }
    let z0 = p[0][2] * sz;
    let z1 = p[1][2] * sz;
    let z2 = p[2][2] * sz;
    let t_scaled = e0 * z0 + e1 * z1 + e2 * z2;
    if (det < 0.0 && t_scaled >= 0.0) || (det > 0.0 && t_scaled <= 0.0) {
        return None;
    }
    let inv_det = 1.0 / det;
    let t = t_scaled * inv_det;
    // pbrt-v4's conservative bound on the error of t: a hit closer than it may lie behind
    // the origin and is rejected.
    let max_zt = z0.abs().max(z1.abs()).max(z2.abs());
    let delta_z = gamma32(3) * max_zt;
    let max_xt = p[0][0].abs().max(p[1][0].abs()).max(p[2][0].abs());
    let max_yt = p[0][1].abs().max(p[1][1].abs()).max(p[2][1].abs());
    let delta_x = gamma32(5) * (max_xt + max_zt);
    let delta_y = gamma32(5) * (max_yt + max_zt);
    let delta_e = 2.0 * (gamma32(2) * max_xt * max_yt + delta_y * max_xt + delta_x * max_yt);
    let max_e = e0.abs().max(e1.abs()).max(e2.abs());
    let delta_t =
        3.0 * (gamma32(3) * max_e * max_zt + delta_e * max_zt + delta_z * max_e) * inv_det.abs();
    (t > delta_t && t.is_finite()).then_some(t)
}

/// The slab test with pbrt-v4's conservative far distance: each axis' exit distance is
/// widened by `1 + 2 gamma(3)` before the interval is clipped, so that rounding never culls
/// a box the ray touches (pbrt-v4 `Bounds3::IntersectP`). Same contract as [`ray_box`].
#[inline]
pub fn ray_box_conservative(ray: &Ray, b: &Aabb, t_min: f32, t_max: f32) -> Option<(f32, f32)> {
    slabs::<true>(ray, b, t_min, t_max)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::base::geom::Vec3;

    fn tri() -> Triangle {
        Triangle::new(
            Vec3::new(0.0, 0.0, 0.0),
            Vec3::new(1.0, 0.0, 0.0),
            Vec3::new(0.0, 1.0, 0.0),
        )
    }

    #[test]
    fn mt_hits_and_misses() {
        let r = Ray::new(Vec3::new(0.25, 0.25, 1.0), Vec3::new(0.0, 0.0, -1.0));
        assert_eq!(moller_trumbore(&r, &tri()), Some(1.0));
        let r = Ray::new(Vec3::new(0.75, 0.75, 1.0), Vec3::new(0.0, 0.0, -1.0));
        assert_eq!(moller_trumbore(&r, &tri()), None);
        // Behind the origin: no hit.
        let r = Ray::new(Vec3::new(0.25, 0.25, 1.0), Vec3::new(0.0, 0.0, 1.0));
        assert_eq!(moller_trumbore(&r, &tri()), None);
        // Parallel to the plane: no hit, no NaN.
        let r = Ray::new(Vec3::new(0.25, 0.25, 0.0), Vec3::new(1.0, 0.0, 0.0));
        assert_eq!(moller_trumbore(&r, &tri()), None);
    }

    #[test]
    fn mt_small_triangles_hit() {
        let s = 1e-4;
        let t = Triangle::new(Vec3::ZERO, Vec3::new(s, 0.0, 0.0), Vec3::new(0.0, s, 0.0));
        let r = Ray::new(Vec3::new(s / 4.0, s / 4.0, 1.0), Vec3::new(0.0, 0.0, -1.0));
        assert_eq!(moller_trumbore(&r, &t), Some(1.0));
    }

    #[test]
    fn slab_axis_parallel_and_on_plane() {
        let b = Aabb::new(Vec3::ZERO, Vec3::ONE);
        // Origin on the x = 0 slab plane, moving along +z only: inside the x and y slabs.
        let r = Ray::new(Vec3::new(0.0, 0.5, -1.0), Vec3::new(0.0, 0.0, 1.0));
        assert_eq!(ray_box(&r, &b, 0.0, f32::INFINITY), Some((1.0, 2.0)));
        let r = Ray::new(Vec3::new(0.0, 0.5, -1.0), Vec3::new(-0.0, 0.0, 1.0));
        assert_eq!(ray_box(&r, &b, 0.0, f32::INFINITY), Some((1.0, 2.0)));
        // Just outside the slab: a miss.
        let r = Ray::new(Vec3::new(-1e-6, 0.5, -1.0), Vec3::new(0.0, 0.0, 1.0));
        assert_eq!(ray_box(&r, &b, 0.0, f32::INFINITY), None);
        // Origin inside: the interval starts at t_min.
        let r = Ray::new(Vec3::splat(0.5), Vec3::new(1.0, 0.0, 0.0));
        assert_eq!(ray_box(&r, &b, 0.0, f32::INFINITY), Some((0.0, 0.5)));
        // Subnormal direction component: treated as parallel, no NaN.
        let r = Ray::new(Vec3::new(0.0, 0.5, -1.0), Vec3::new(1e-40, 0.0, 1.0));
        assert!(r.parallel[0]);
        assert_eq!(ray_box(&r, &b, 0.0, f32::INFINITY), Some((1.0, 2.0)));
        // Flat box (zero thickness along z), ray crossing it.
        let f = Aabb::new(Vec3::new(0.0, 0.0, 0.5), Vec3::new(1.0, 1.0, 0.5));
        let r = Ray::new(Vec3::new(0.5, 0.5, 0.0), Vec3::new(0.0, 0.0, 1.0));
        assert_eq!(ray_box(&r, &f, 0.0, f32::INFINITY), Some((0.5, 0.5)));
    }

    #[test]
    fn watertight_hits_and_misses() {
        let r = Ray::new(Vec3::new(0.25, 0.25, 1.0), Vec3::new(0.0, 0.0, -1.0));
        assert_eq!(watertight(&r, &tri()), Some(1.0));
        let r = Ray::new(Vec3::new(0.75, 0.75, 1.0), Vec3::new(0.0, 0.0, -1.0));
        assert_eq!(watertight(&r, &tri()), None);
        let r = Ray::new(Vec3::new(0.25, 0.25, 1.0), Vec3::new(0.0, 0.0, 1.0));
        assert_eq!(watertight(&r, &tri()), None);
        let r = Ray::new(Vec3::new(0.25, 0.25, 0.0), Vec3::new(1.0, 0.0, 0.0));
        assert_eq!(watertight(&r, &tri()), None);
        // Back faces hit too (no culling), oblique with -0.0 components.
        let r = Ray::new(Vec3::new(0.25, 0.25, -2.0), Vec3::new(-0.0, 0.0, 1.0));
        assert_eq!(watertight(&r, &tri()), Some(2.0));
        let d = Vec3::new(0.3, -0.2, -1.0).normalize();
        let o = Vec3::new(0.2, 0.3, 0.0) - d * 3.0;
        let t = watertight(&Ray::new(o, d), &tri()).unwrap();
        assert!((t - 3.0).abs() < 1e-5, "{t}");
    }

    #[test]
    fn watertight_shared_edge_and_vertex() {
        // Two triangles sharing the diagonal of the unit square; rays exactly on it.
        let a = Triangle::new(Vec3::ZERO, Vec3::X, Vec3::ONE.with_z(0.0));
        let b = Triangle::new(Vec3::ZERO, Vec3::ONE.with_z(0.0), Vec3::Y);
        for k in 0..=64 {
            let s = k as f32 / 64.0;
            let r = Ray::new(Vec3::new(s, s, 1.0), Vec3::new(0.0, 0.0, -1.0));
            assert!(watertight(&r, &a).is_some() || watertight(&r, &b).is_some());
        }
        // On the origin's own surface: t = 0 is not a hit.
        let r = Ray::new(Vec3::new(0.25, 0.1, 0.0), Vec3::new(0.0, 0.0, 1.0));
        assert_eq!(watertight(&r, &a), None);
    }

    #[test]
    fn conservative_box_contains_plain() {
        let b = Aabb::new(Vec3::ZERO, Vec3::ONE);
        let r = Ray::new(Vec3::new(-1.0, 0.5, 0.5), Vec3::new(1.0, 0.0, 0.0));
        let (t0, t1) = ray_box_conservative(&r, &b, 0.0, f32::INFINITY).unwrap();
        assert_eq!(t0, 1.0);
        assert!(t1 >= 2.0);
        let r = Ray::new(Vec3::new(-1.0, 1.5, 0.5), Vec3::new(1.0, 0.0, 0.0));
        assert_eq!(ray_box_conservative(&r, &b, 0.0, f32::INFINITY), None);
    }
}
