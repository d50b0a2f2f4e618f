//! The pinhole camera every unit shares (README, "Camera convention").
//!
//! ```text
//! forward = normalize(target - eye); right = normalize(cross(forward, up)); up2 = cross(right, forward)
//! pixel (i, j), i the column from the left, j the row from the top, W x H pixels, vertical fov:
//!   x = (2 (i + 0.5) / W - 1) tan(fov / 2) W / H
//!   y = (1 - 2 (j + 0.5) / H) tan(fov / 2)
//!   direction = normalize(x right + y up2 + forward), origin = eye, t in (0, inf)
//! ```
//!
//! The basis and the directions are computed in float64 and rounded to float32 once, as the
//! Embree reference script does, so that every caster starts from bit-identical rays.
//! Default view: target = bounding-box centre, eye = target + (0, 0, r / sin(fov / 2)) with r
//! half the box diagonal, up = +y, fov = 45 degrees. Frame N turns the eye N degrees about
//! the up axis through the target (counter-clockwise seen from above, right-handed).

use crate::base::error::{Error, Result};
use crate::base::geom::{Aabb, Ray, Vec3};
use glam::DVec3;

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Camera {
    pub eye: DVec3,
    pub target: DVec3,
    pub up: DVec3,
    /// Vertical field of view in degrees.
    pub fov: f64,
}

/// A validated camera with its basis precomputed for one image size.
#[derive(Clone, Copy, Debug)]
pub struct RayGen {
    pub eye: Vec3,
    pub eye64: DVec3,
    pub forward: DVec3,
    pub right: DVec3,
    pub up2: DVec3,
    pub tan_half: f64,
    pub width: u32,
    pub height: u32,
}

impl Camera {
    pub const DEFAULT_FOV: f64 = 45.0;

    /// The thesis' default view of a scene with bounds `b`.
    pub fn default_for(b: &Aabb) -> Camera {
        let target = b.center().as_dvec3();
        let r = (b.max.as_dvec3() - b.min.as_dvec3()).length() * 0.5;
        let fov = Self::DEFAULT_FOV;
        let dist = r / (fov.to_radians() * 0.5).sin();
        Camera {
            eye: target + DVec3::new(0.0, 0.0, dist),
            target,
            up: DVec3::Y,
            fov,
        }
    }

    /// This camera turned `degrees` about its up axis through the target (frame N of a run).
    pub fn rotated(&self, degrees: f64) -> Camera {
        let axis = self.up.normalize_or_zero();
        if axis == DVec3::ZERO || degrees == 0.0 {
            return *self;
        }
        let rot = glam::DQuat::from_axis_angle(axis, degrees.to_radians());
        Camera {
            eye: self.target + rot * (self.eye - self.target),
            ..*self
        }
    }

    /// Check the camera and precompute its basis for a `width` x `height` image.
    pub fn raygen(&self, width: u32, height: u32) -> Result<RayGen> {
        let finite = |v: DVec3| v.is_finite();
        if !finite(self.eye) || !finite(self.target) || !finite(self.up) || !self.fov.is_finite() {
            return Err(Error::input(format!(
                "camera: eye, target, up and fov must be finite (eye {:?}, target {:?}, up {:?}, fov {})",
                self.eye, self.target, self.up, self.fov
            )));
        }
        if !(self.fov > 0.0 && self.fov < 180.0) {
            return Err(Error::input(format!(
                "camera: fov {} is not between 0 and 180 degrees",
                self.fov
            )));
        }
        let view = self.target - self.eye;
        if view.length() <= f64::EPSILON * self.eye.length().max(1.0) {
            return Err(Error::input(format!(
                "camera: eye {:?} is on the target: no view direction",
                self.eye
            )));
        }
        let forward = view.normalize();
        let up = self.up.normalize_or_zero();
        let side = forward.cross(up);
        if up == DVec3::ZERO || side.length() < 1e-9 {
            return Err(Error::input(format!(
                "camera: up {:?} is parallel to the view direction {:?}",
                self.up, forward
            )));
        }
        let right = side.normalize();
        let up2 = right.cross(forward);
        Ok(RayGen {
            eye: self.eye.as_vec3(),
            eye64: self.eye,
            forward,
            right,
            up2,
            tan_half: (self.fov.to_radians() * 0.5).tan(),
            width,
            height,
        })
    }
}

impl RayGen {
    /// The same view over the same image plane at `width x height` pixels (`render
    /// --upscale`: fewer rays, then [`crate::base::upscale::fill`]). `right` is scaled by
    /// this camera's aspect over the new one, so that the image's horizontal extent stays
    /// this camera's even where rounding the size changed the aspect. `None` for a zero size.
    pub fn resized(&self, width: u32, height: u32) -> Option<RayGen> {
        if width == 0 || height == 0 {
            return None;
        }
        let (w, h) = (self.width as f64, self.height as f64);
        let k = (w / h) / (width as f64 / height as f64);
        Some(RayGen {
            right: self.right * k,
            width,
            height,
            ..*self
        })
    }

    /// The float64 direction through pixel (i, j), normalised.
    #[inline]
    pub fn dir64(&self, i: u32, j: u32) -> DVec3 {
        let (w, h) = (self.width as f64, self.height as f64);
        let x = (2.0 * (i as f64 + 0.5) / w - 1.0) * self.tan_half * w / h;
        let y = (1.0 - 2.0 * (j as f64 + 0.5) / h) * self.tan_half;
        (self.right * x + self.up2 * y + self.forward).normalize()
    }

    /// The pixels whose rays can reach the box `b`: `Some((i0, j0, i1, j1))`, the half-open
    /// rectangle `i0 <= i < i1`, `j0 <= j < j1`, or `None` when no ray can hit it.
    ///
    /// The eight corners are projected onto the image plane; the box's image lies inside
    /// their bounding rectangle, which is widened by two pixels against rounding. When a
    /// corner is at or behind the eye's plane the whole image is returned (none when all
    /// eight are).
    pub fn screen_rect(&self, b: &Aabb) -> Option<(u32, u32, u32, u32)> {
        let (w, h) = (self.width as f64, self.height as f64);
        let full = Some((0, 0, self.width, self.height));
        if b.is_empty() {
            return None;
        }
        let (mut x0, mut y0, mut x1, mut y1) = (
            f64::INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NEG_INFINITY,
        );
        let mut behind = 0;
        for k in 0..8 {
            let c = DVec3::new(
                if k & 1 == 0 { b.min.x } else { b.max.x } as f64,
                if k & 2 == 0 { b.min.y } else { b.max.y } as f64,
                if k & 4 == 0 { b.min.z } else { b.max.z } as f64,
            );
            let v = c - self.eye64;
            let z = v.dot(self.forward);
            if z <= 1e-9 * v.length().max(1e-300) {
                behind += 1;
                continue;
            }
            // Invert x = (2 (i + 0.5) / W - 1) tan W / H and y = (1 - 2 (j + 0.5) / H) tan.
            let px = v.dot(self.right) / z / (self.tan_half * w / h);
            let py = v.dot(self.up2) / z / self.tan_half;
            let i = (px + 1.0) * 0.5 * w - 0.5;
            let j = (1.0 - py) * 0.5 * h - 0.5;
            x0 = x0.min(i);
            x1 = x1.max(i);
            y0 = y0.min(j);
            y1 = y1.max(j);
        }
        // Every ray moves forward (its direction has a positive `forward` component), so a
        // box wholly behind the eye's plane is never hit; one straddling it may be anywhere.
        if behind == 8 {
            return None;
        }
        if behind > 0 {
            return full;
        }
        let clamp = |v: f64, hi: f64| v.clamp(0.0, hi) as u32;
        let (i0, i1) = (
            clamp((x0 - 2.0).floor(), w),
            clamp((x1 + 2.0).ceil() + 1.0, w),
        );
        let (j0, j1) = (
            clamp((y0 - 2.0).floor(), h),
            clamp((y1 + 2.0).ceil() + 1.0, h),
        );
        (i0 < i1 && j0 < j1).then_some((i0, j0, i1, j1))
    }

    /// The primary ray through pixel (i, j): i the column from the left, j the row from the top.
    #[inline]
    pub fn ray(&self, i: u32, j: u32) -> Ray {
        Ray::new(self.eye, self.dir64(i, j).as_vec3())
    }
}

/// The float64 terms of [`RayGen::dir64`] that depend on the column alone (`right x_i`) and
/// on the row alone (`up2 y_j`), computed once per frame so that a pixel's direction costs
/// two additions, a normalisation and a rounding. The operations per pixel are those of
/// `dir64` in the same order, `normalize(right x + up2 y + forward)` added left to right,
/// so the directions are bit-identical to [`RayGen::ray`]'s (tested below).
#[derive(Clone, Debug)]
pub struct RayTable {
    pub eye: Vec3,
    /// `right * x_i` per column, split by component (structure of arrays).
    cx: Vec<f64>,
    cy: Vec<f64>,
    cz: Vec<f64>,
    /// `up2 * y_j` per row.
    rows: Vec<DVec3>,
    forward: DVec3,
    pub width: u32,
    pub height: u32,
}

impl RayGen {
    /// The per-frame tables of [`RayTable`].
    pub fn table(&self) -> RayTable {
        let (w, h) = (self.width as f64, self.height as f64);
        let mut t = RayTable {
            eye: self.eye,
            cx: Vec::with_capacity(self.width as usize),
            cy: Vec::with_capacity(self.width as usize),
            cz: Vec::with_capacity(self.width as usize),
            rows: Vec::with_capacity(self.height as usize),
            forward: self.forward,
            width: self.width,
            height: self.height,
        };
        for i in 0..self.width {
            let x = (2.0 * (i as f64 + 0.5) / w - 1.0) * self.tan_half * w / h;
            let c = self.right * x;
            t.cx.push(c.x);
            t.cy.push(c.y);
            t.cz.push(c.z);
        }
        for j in 0..self.height {
            let y = (1.0 - 2.0 * (j as f64 + 0.5) / h) * self.tan_half;
            t.rows.push(self.up2 * y);
        }
        t
    }
}

impl RayTable {
    /// The float32 direction through pixel (i, j), equal to `RayGen::ray(i, j).d`.
    #[inline]
    pub fn dir(&self, i: u32, j: u32) -> Vec3 {
        let (i, r) = (i as usize, self.rows[j as usize]);
        (DVec3::new(self.cx[i], self.cy[i], self.cz[i]) + r + self.forward)
            .normalize()
            .as_vec3()
    }

    /// The directions of pixels `i0 .. i0 + dx.len()` of row `j` into `dx`, `dy`, `dz`
    /// (each the same length), bit-identical to [`RayTable::dir`]. Written as one plain
    /// loop over arrays so that it vectorises (four lanes of float64 with AVX2, whose
    /// square root and division round exactly as the scalar ones do).
    pub fn row(&self, j: u32, i0: u32, dx: &mut [f32], dy: &mut [f32], dz: &mut [f32]) {
        #[cfg(target_arch = "x86_64")]
        {
            if std::arch::is_x86_feature_detected!("avx2") {
                // SAFETY: the CPU supports AVX2 (checked just above).
                unsafe { self.row_avx2(j, i0, dx, dy, dz) };
                return;
            }
        }
        self.row_plain(j, i0, dx, dy, dz);
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn row_avx2(&self, j: u32, i0: u32, dx: &mut [f32], dy: &mut [f32], dz: &mut [f32]) {
        self.row_plain(j, i0, dx, dy, dz)
    }

    #[inline(always)]
    fn row_plain(&self, j: u32, i0: u32, dx: &mut [f32], dy: &mut [f32], dz: &mut [f32]) {
        let n = dx.len();
        let i0 = i0 as usize;
        let (dy, dz) = (&mut dy[..n], &mut dz[..n]);
        let (cx, cy, cz) = (
            &self.cx[i0..i0 + n],
            &self.cy[i0..i0 + n],
            &self.cz[i0..i0 + n],
        );
        let r = self.rows[j as usize];
        let f = self.forward;
        for k in 0..n {
            // (right x + up2 y) + forward, then normalize: DVec3's own operations.
            let x = cx[k] + r.x + f.x;
            let y = cy[k] + r.y + f.y;
            let z = cz[k] + r.z + f.z;
            let inv = 1.0 / ((x * x + y * y) + z * z).sqrt();
            dx[k] = (x * inv) as f32;
            dy[k] = (y * inv) as f32;
            dz[k] = (z * inv) as f32;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_view_centres_the_box() {
        let b = Aabb::new(Vec3::splat(-1.0), Vec3::splat(1.0));
        let c = Camera::default_for(&b);
        let g = c.raygen(2, 2).unwrap();
        assert!((g.forward - DVec3::new(0.0, 0.0, -1.0)).length() < 1e-12);
        assert!((g.right - DVec3::X).length() < 1e-12);
        assert!((g.up2 - DVec3::Y).length() < 1e-12);
        // Pixel (0, 0) is top-left: direction has x < 0 and y > 0.
        let d = g.dir64(0, 0);
        assert!(d.x < 0.0 && d.y > 0.0);
        // The framing distance puts the bounding sphere tangent to the view cone.
        let dist = (c.eye - c.target).length();
        assert!((dist - 3f64.sqrt() / (22.5f64.to_radians()).sin()).abs() < 1e-9);
    }

    #[test]
    fn rotation_keeps_distance_and_turns_counterclockwise() {
        let b = Aabb::new(Vec3::splat(-1.0), Vec3::splat(1.0));
        let c = Camera::default_for(&b);
        let r = c.rotated(90.0);
        assert!(((r.eye - r.target).length() - (c.eye - c.target).length()).abs() < 1e-9);
        // +z rotated 90 degrees about +y is +x.
        assert!(r.eye.x > 0.0 && r.eye.z.abs() < 1e-9);
    }

    #[test]
    fn screen_rect_contains_every_hitting_pixel() {
        use crate::base::intersect::ray_box;
        let b = Aabb::new(Vec3::new(0.1, 0.2, 0.3), Vec3::new(0.4, 0.5, 0.35));
        for deg in [0.0, 37.0, 90.0, 200.0] {
            let mut c = Camera::default_for(&Aabb::new(Vec3::ZERO, Vec3::ONE)).rotated(deg);
            c.fov = 60.0;
            let g = c.raygen(64, 48).unwrap();
            let (i0, j0, i1, j1) = g.screen_rect(&b).unwrap();
            assert!(
                i1 - i0 < 64 || j1 - j0 < 48,
                "the box should not fill the view"
            );
            for j in 0..48 {
                for i in 0..64 {
                    let inside = (i0..i1).contains(&i) && (j0..j1).contains(&j);
                    if ray_box(&g.ray(i, j), &b, 0.0, f32::INFINITY).is_some() {
                        assert!(
                            inside,
                            "pixel ({i}, {j}) hits the box outside the rectangle"
                        );
                    }
                }
            }
        }
        // Eye inside the box: the whole image.
        let mut c = Camera::default_for(&b);
        c.eye = b.center().as_dvec3();
        c.target = c.eye + DVec3::Z;
        assert_eq!(c.raygen(8, 8).unwrap().screen_rect(&b), Some((0, 0, 8, 8)));
        // Box behind the camera: nothing.
        let mut c = Camera::default_for(&b);
        c.target = c.eye + (c.eye - c.target);
        assert_eq!(c.raygen(8, 8).unwrap().screen_rect(&b), None);
    }

    #[test]
    fn ray_table_is_bit_identical_to_ray() {
        let b = Aabb::new(Vec3::new(-0.3, 0.1, -2.0), Vec3::new(0.7, 1.9, 0.4));
        for (deg, fov, w, h) in [
            (0.0, 45.0, 64, 48),
            (37.0, 60.0, 33, 17),
            (200.0, 10.0, 7, 130),
            (91.0, 170.0, 1, 1),
        ] {
            let mut c = Camera::default_for(&b).rotated(deg);
            c.fov = fov;
            c.up = DVec3::new(0.1, 1.0, -0.2);
            let g = c.raygen(w, h).unwrap();
            let t = g.table();
            for j in 0..h {
                let (mut dx, mut dy, mut dz) = (
                    vec![0.0; w as usize],
                    vec![0.0; w as usize],
                    vec![0.0; w as usize],
                );
                t.row(j, 0, &mut dx, &mut dy, &mut dz);
                for i in 0..w {
                    let want = g.ray(i, j).d;
                    let k = i as usize;
                    assert_eq!(
                        t.dir(i, j).to_array().map(f32::to_bits),
                        want.to_array().map(f32::to_bits)
                    );
                    assert_eq!(
                        [dx[k], dy[k], dz[k]].map(f32::to_bits),
                        want.to_array().map(f32::to_bits),
                        "pixel ({i}, {j})"
                    );
                }
                // A part of a row.
                if w > 3 {
                    let n = w as usize - 2;
                    t.row(j, 2, &mut dx[..n], &mut dy[..n], &mut dz[..n]);
                    assert_eq!(dx[0].to_bits(), g.ray(2, j).d.x.to_bits());
                }
            }
        }
    }

    #[test]
    fn degenerate_cameras_are_rejected() {
        let mut c = Camera::default_for(&Aabb::new(Vec3::ZERO, Vec3::ONE));
        c.up = c.target - c.eye;
        assert!(matches!(c.raygen(4, 4), Err(Error::Input(_))));
        let mut c = Camera::default_for(&Aabb::new(Vec3::ZERO, Vec3::ONE));
        c.eye = c.target;
        assert!(matches!(c.raygen(4, 4), Err(Error::Input(_))));
        let mut c = Camera::default_for(&Aabb::new(Vec3::ZERO, Vec3::ONE));
        c.fov = f64::NAN;
        assert!(matches!(c.raygen(4, 4), Err(Error::Input(_))));
    }
}
