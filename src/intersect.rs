//! The two intersection tests every structure shares (thesis sections 3.3 and 4).
//!
//! - [`moller_trumbore`]: the ray–triangle test of Möller and Trumbore (1997) in the vector
//!   form of Thrane and Simonsen (2005), the thesis' Figure 3-2.
//! - [`ray_box`]: the slab ray–box test of Woo (1990), the thesis' Figure 4-1.
//!
//! The GLSL versions in `glsl/intersect.glsl` perform the same operations in the same order.

use crate::geom::{Aabb, Ray, Triangle};

/// Möller–Trumbore: the distance `t > 0` at which `ray` crosses `tri`, if it does.
///
/// Faithful to Figure 3-2: edges from vertex 0, `p = d x e2`, `det = e1 . p`; a zero
/// determinant (ray parallel to the plane, or a degenerate triangle) is a miss. No epsilon
/// is applied to `det`: a fixed epsilon would reject every small triangle of the Stanford
/// models (their determinants are about 1e-7), which the thesis plainly rendered. A hit
/// needs `u >= 0`, `v >= 0`, `u + v <= 1` and `t > 0`.
#[inline(always)]
pub fn moller_trumbore(ray: &Ray, tri: &Triangle) -> Option<f32> {
    let e1 = tri.v[1] - tri.v[0];
    let e2 = tri.v[2] - tri.v[0];
    let p = ray.d.cross(e2);
    let det = e1.dot(p);
    if det == 0.0 {
        return None;
    }
    let inv_det = 1.0 / det;
    let s = ray.o - tri.v[0];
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
        if tn > t0 {
            t0 = tn;
        }
        if tf < t1 {
            t1 = tf;
        }
        if t0 > t1 {
            return None;
        }
    }
    Some((t0, t1))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geom::Vec3;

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
}
