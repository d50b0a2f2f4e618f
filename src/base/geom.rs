//! Basic geometry shared by every unit: rays, axis-aligned boxes, triangles and hits.

pub use glam::Vec3;

/// A ray `o + t d`. `inv_d` is the per-axis reciprocal of `d` (±inf for a zero component,
/// with the sign of the zero) and `parallel` says which components are zero; the slab test
/// uses both so that axis-parallel rays never produce NaN.
#[derive(Clone, Copy, Debug)]
pub struct Ray {
    pub o: Vec3,
    pub d: Vec3,
    pub inv_d: Vec3,
    pub parallel: [bool; 3],
    /// Some component of `d` is zero (or subnormal): the slab test takes its careful path.
    pub any_parallel: bool,
    /// Per axis, 1 when `d` is negative: the slab test reads the box's far side first.
    pub neg: [usize; 3],
}

impl Ray {
    pub fn new(o: Vec3, d: Vec3) -> Ray {
        let inv_d = Vec3::new(1.0 / d.x, 1.0 / d.y, 1.0 / d.z);
        let parallel = [
            !inv_d.x.is_finite(),
            !inv_d.y.is_finite(),
            !inv_d.z.is_finite(),
        ];
        Ray {
            o,
            d,
            inv_d,
            parallel,
            any_parallel: parallel[0] || parallel[1] || parallel[2],
            neg: [
                (inv_d.x < 0.0) as usize,
                (inv_d.y < 0.0) as usize,
                (inv_d.z < 0.0) as usize,
            ],
        }
    }

    pub fn at(&self, t: f32) -> Vec3 {
        self.o + self.d * t
    }
}

/// An axis-aligned box; `Aabb::EMPTY` has `min > max` and grows with [`Aabb::grow`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Aabb {
    pub min: Vec3,
    pub max: Vec3,
}

impl Aabb {
    pub const EMPTY: Aabb = Aabb {
        min: Vec3::splat(f32::INFINITY),
        max: Vec3::splat(f32::NEG_INFINITY),
    };

    pub fn new(min: Vec3, max: Vec3) -> Aabb {
        Aabb { min, max }
    }

    pub fn grow(&mut self, p: Vec3) {
        self.min = self.min.min(p);
        self.max = self.max.max(p);
    }

    pub fn union(&self, o: &Aabb) -> Aabb {
        Aabb::new(self.min.min(o.min), self.max.max(o.max))
    }

    pub fn is_empty(&self) -> bool {
        self.min.x > self.max.x || self.min.y > self.max.y || self.min.z > self.max.z
    }

    pub fn extent(&self) -> Vec3 {
        self.max - self.min
    }

    pub fn center(&self) -> Vec3 {
        (self.min + self.max) * 0.5
    }

    /// Half the diagonal: the radius of the sphere the default camera frames.
    pub fn radius(&self) -> f32 {
        self.extent().length() * 0.5
    }

    pub fn surface_area(&self) -> f32 {
        if self.is_empty() {
            return 0.0;
        }
        let e = self.extent();
        2.0 * (e.x * e.y + e.y * e.z + e.z * e.x)
    }
}

/// One triangle: its three vertices in file order.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Triangle {
    pub v: [Vec3; 3],
}

impl Triangle {
    pub fn new(a: Vec3, b: Vec3, c: Vec3) -> Triangle {
        Triangle { v: [a, b, c] }
    }

    pub fn bounds(&self) -> Aabb {
        Aabb::new(
            self.v[0].min(self.v[1]).min(self.v[2]),
            self.v[0].max(self.v[1]).max(self.v[2]),
        )
    }

    /// Geometric normal (not normalised; zero for a degenerate triangle).
    pub fn normal(&self) -> Vec3 {
        (self.v[1] - self.v[0]).cross(self.v[2] - self.v[0])
    }

    /// True when the triangle has zero area in float32, relative to its own size: its two
    /// edges, scaled by the power of two that brings their largest component into [1, 2)
    /// (exact), have a zero or non-finite cross product. Such triangles are kept out of every
    /// structure. Scaling by a power of two changes no rounding, so for every triangle whose
    /// products neither underflow nor overflow this is the plain float32 test; a tiny or huge
    /// triangle is judged by its shape alone.
    pub fn is_degenerate(&self) -> bool {
        let (e1, e2) = (self.v[1] - self.v[0], self.v[2] - self.v[0]);
        let m = e1.abs().max(e2.abs()).max_element();
        if !(m.is_finite() && m > 0.0) {
            return true;
        }
        let s = -exponent(m);
        let (a, b) = (pow2(s / 2), pow2(s - s / 2));
        let n = (e1 * a * b).cross(e2 * a * b);
        !(n.is_finite() && n.length_squared() > 0.0)
    }
}

/// `floor(log2 x)` of a finite float32 `x > 0`, subnormals included.
pub fn exponent(x: f32) -> i32 {
    let (x, shift) = if x < f32::MIN_POSITIVE {
        (x * pow2(64), -64)
    } else {
        (x, 0)
    };
    ((x.to_bits() >> 23) & 0xff) as i32 - 127 + shift
}

/// `2^k` as a float32, for `k` in -126..=127.
pub fn pow2(k: i32) -> f32 {
    debug_assert!((-126..=127).contains(&k));
    f32::from_bits(((k + 127) as u32) << 23)
}

/// The closest hit along a ray: distance `t` along the (normalised) direction and the
/// primitive id (the triangle's number in file order).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hit {
    pub t: f32,
    pub prim: u32,
}

/// Primitive id written for a miss (matches `--prim-out` and the Embree reference).
pub const MISS: u32 = u32::MAX;

impl Hit {
    /// The one ordering every structure uses to pick between hits: smaller `t` wins and an
    /// exact tie in `t` goes to the smaller primitive id, so that structures visiting
    /// triangles in different orders still return the same answer.
    #[inline]
    pub fn closer_than(&self, t: f32, prim: u32) -> bool {
        self.t < t || (self.t == t && self.prim < prim)
    }
}

/// Keep the closer of `best` and `cand` (see [`Hit::closer_than`]).
#[inline]
pub fn keep_closer(best: &mut Option<Hit>, cand: Hit) {
    match best {
        Some(b) if !cand.closer_than(b.t, b.prim) => {}
        _ => *best = Some(cand),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exponents_and_powers_of_two() {
        for k in -126..=127 {
            assert_eq!(exponent(pow2(k)), k);
        }
        assert_eq!(exponent(1.5), 0);
        assert_eq!(exponent(f32::from_bits(1)), -149);
        assert_eq!(exponent(f32::MAX), 127);
    }

    #[test]
    fn zero_area_is_relative_to_the_triangle() {
        let t = Triangle::new(Vec3::ZERO, Vec3::X, Vec3::Y);
        for s in [1e-30f32, 1e-20, 1e-10, 1.0, 1e10, 1e20, 1e30] {
            let scaled = Triangle::new(t.v[0] * s, t.v[1] * s, t.v[2] * s);
            assert!(!scaled.is_degenerate(), "{s}");
        }
        // Collinear, coincident and non-finite stay degenerate at any scale.
        for s in [1e-30f32, 1.0, 1e30] {
            let line = Triangle::new(Vec3::ZERO, Vec3::X * s, Vec3::X * 2.0 * s);
            assert!(line.is_degenerate(), "{s}");
            let point = Triangle::new(Vec3::ONE * s, Vec3::ONE * s, Vec3::ONE * s);
            assert!(point.is_degenerate(), "{s}");
        }
        let inf = Triangle::new(Vec3::ZERO, Vec3::X * f32::INFINITY, Vec3::Y);
        assert!(inf.is_degenerate());
    }
}
