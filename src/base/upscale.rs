//! Reduced resolution with upscaling (`render --upscale N`, a `tradeoff` approximation):
//! the frame is cast at `ceil(W / N) x ceil(H / N)` pixels over the same image plane
//! ([`RayGen::resized`]), about 1/N^2 of the rays, and every pixel of the full frame is
//! filled from the low frame's nearest sample ([`fill`]): its primitive id, and its own
//! ray's distance to that triangle's plane and shade, so a pixel whose nearest sample saw
//! the right triangle gets (up to rounding) the exact frame's distance and shade. Pixels
//! near silhouettes and small triangles take a wrong id; `tradeoff` measures how many
//! against the float64 reference.

use crate::base::camera::RayGen;
use crate::base::geom::{Triangle, MISS};
use crate::base::output::{shade, Frame};

/// The low frame's size for `cam` cast `factor` times coarser on each axis.
pub fn low_size(cam: &RayGen, factor: u32) -> (u32, u32) {
    let f = factor.max(1);
    (cam.width.div_ceil(f), cam.height.div_ceil(f))
}

/// The full frame of `cam` from `low`, a frame of the same view at fewer pixels
/// ([`RayGen::resized`] of `cam`): each pixel takes the primitive of the low pixel whose
/// centre is nearest its own (the one it falls in), the distance along its own ray to that
/// triangle's plane (the low sample's distance if its ray is parallel to the plane or
/// meets it behind the eye) and the head-light shade of its own ray; a miss stays a miss.
/// The cost map is the low pixel's: the work of the ray that filled the pixel.
pub fn fill(low: &Frame, cam: &RayGen, tris: &[Triangle]) -> Frame {
    use rayon::prelude::*;
    let (w, h) = (cam.width as usize, cam.height as usize);
    let n = w * h;
    let mut f = Frame {
        width: cam.width,
        height: cam.height,
        prim: vec![MISS; n],
        depth: vec![f32::INFINITY; n],
        cost: vec![0; n],
        rgba: [0u8, 0, 0, 255].repeat(n),
    };
    let table = cam.table();
    // Rows in parallel (on the rayon pool the caller installed).
    f.prim
        .par_chunks_mut(w)
        .zip(f.depth.par_chunks_mut(w))
        .zip(f.cost.par_chunks_mut(w))
        .zip(f.rgba.par_chunks_mut(4 * w))
        .enumerate()
        .for_each(|(y, (((prim, depth), cost), rgba))| {
            let ly = nearest(y, h, low.height as usize);
            for x in 0..w {
                let l = ly * low.width as usize + nearest(x, w, low.width as usize);
                cost[x] = low.cost[l];
                let p = low.prim[l];
                if p == MISS {
                    continue;
                }
                let d = table.dir(x as u32, y as u32);
                let tri = &tris[p as usize];
                prim[x] = p;
                depth[x] = plane_distance(tri, cam, d).unwrap_or(low.depth[l]);
                rgba[x * 4..x * 4 + 3].fill(shade(tri, d));
            }
        });
    f
}

/// The low pixel (of `small` along an axis) whose area holds the centre of pixel `x` of
/// `big`.
fn nearest(x: usize, big: usize, small: usize) -> usize {
    ((2 * x + 1) * small / (2 * big)).min(small - 1)
}

/// The distance along `d` from the eye to the plane of `tri`, in float64, where it is
/// finite and ahead of the eye.
pub(crate) fn plane_distance(tri: &Triangle, cam: &RayGen, d: glam::Vec3) -> Option<f32> {
    let n = tri.normal().as_dvec3();
    let denom = n.dot(d.as_dvec3());
    let t = n.dot(tri.v[0].as_dvec3() - cam.eye.as_dvec3()) / denom;
    (t.is_finite() && t > 0.0).then_some(t as f32)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::base::camera::Camera;
    use crate::base::geom::{Aabb, Vec3};

    /// One big triangle facing the camera.
    fn wall() -> (Vec<Triangle>, RayGen) {
        let tri = Triangle::new(
            Vec3::new(-100.0, -100.0, 0.0),
            Vec3::new(100.0, -100.0, 0.0),
            Vec3::new(0.0, 100.0, 0.0),
        );
        let b = Aabb::new(Vec3::new(-1.0, -1.0, 0.0), Vec3::new(1.0, 1.0, 0.0));
        (vec![tri], Camera::default_for(&b).raygen(7, 5).unwrap())
    }

    #[test]
    fn resized_keeps_the_image_plane() {
        let (_, cam) = wall();
        for (w, h) in [(7, 5), (4, 3), (1, 1), (14, 10)] {
            let low = cam.resized(w, h).unwrap();
            // The corners of the image plane are where they were.
            let edge = |c: &RayGen, i: f64, j: f64| {
                let (cw, ch) = (c.width as f64, c.height as f64);
                let x = (2.0 * i / cw - 1.0) * c.tan_half * cw / ch;
                let y = (1.0 - 2.0 * j / ch) * c.tan_half;
                c.right * x + c.up2 * y
            };
            let far = edge(&low, w as f64, h as f64) - edge(&cam, 7.0, 5.0);
            assert!(far.length() < 1e-12, "{w}x{h}: {far:?}");
        }
        assert!(cam.resized(0, 3).is_none());
    }

    #[test]
    fn a_wall_upscales_to_its_own_frame() {
        let (tris, cam) = wall();
        let ray = |c: &RayGen| {
            let mut f = Frame {
                width: c.width,
                height: c.height,
                prim: vec![0; (c.width * c.height) as usize],
                depth: vec![0.0; (c.width * c.height) as usize],
                cost: (0..c.width * c.height).collect(),
                rgba: vec![0; (c.width * c.height * 4) as usize],
            };
            for k in 0..(c.width * c.height) as usize {
                let d = c.ray(k as u32 % c.width, k as u32 / c.width).d;
                f.depth[k] = plane_distance(&tris[0], c, d).unwrap();
            }
            f
        };
        let (lw, lh) = low_size(&cam, 2);
        assert_eq!((lw, lh), (4, 3));
        let low = ray(&cam.resized(lw, lh).unwrap());
        let full = fill(&low, &cam, &tris);
        let exact = ray(&cam);
        assert!(full.prim.iter().all(|&p| p == 0));
        assert_eq!(full.depth, exact.depth);
        // Pixel (x, y) took the low pixel it falls in.
        assert_eq!(full.cost[0], 0);
        assert_eq!(full.cost[6], 3);
        assert_eq!(full.cost[7 * 4 + 6], 11);
        // Misses stay misses.
        let mut none = low.clone();
        none.prim.fill(MISS);
        assert_eq!(fill(&none, &cam, &tris).hits(), 0);
    }
}
