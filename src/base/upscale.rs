//! Reduced resolution with upscaling (`render --upscale N`, a `tradeoff` approximation):
//! the frame is cast at `ceil(W / N) x ceil(H / N)` pixels over the same image plane
//! ([`RayGen::resized`]), about 1/N^2 of the rays, and every pixel of the full frame is
//! filled from the low frame's nearest sample ([`fill`]): its primitive id, and its own
//! ray's distance to that triangle's plane and shade, so a pixel whose nearest sample saw
//! the right triangle gets (up to rounding) the exact frame's distance and shade. Pixels
//! near silhouettes and small triangles take a wrong id; `tradeoff` measures how many
//! against the float64 reference.
//!
//! [`Filter::Bilinear`] changes only the shading where the four low samples around a pixel
//! do not all see one triangle (silhouettes, edges between triangles): there the pixel's
//! grey is the bilinear blend of those four samples' greys (a miss is black), so edges are
//! smoothed rather than stepped. Ids and distances are the nearest filter's.

use crate::base::camera::RayGen;
use crate::base::geom::{Hit, Triangle, MISS};
use crate::base::output::Frame;

/// How the full frame's shading is made from the low frame's (`--upscale-filter`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, clap::ValueEnum)]
pub enum Filter {
    /// Every pixel from the low sample it falls in.
    #[default]
    Nearest,
    /// As `nearest`, but the grey of a pixel whose four surrounding samples see different
    /// triangles (or some miss) is their bilinear blend.
    Bilinear,
}

impl Filter {
    pub fn name(self) -> &'static str {
        match self {
            Filter::Nearest => "nearest",
            Filter::Bilinear => "bilinear",
        }
    }
}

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
/// The cost map is the low pixel's: the work of the ray that filled the pixel. With
/// [`Filter::Bilinear`] the grey of edge pixels is blended ([`blend`]).
pub fn fill(low: &Frame, cam: &RayGen, tris: &[Triangle], filter: Filter) -> Frame {
    use rayon::prelude::*;
    let (w, h) = (cam.width as usize, cam.height as usize);
    let mut f = Frame::blank(cam.width, cam.height);
    let table = cam.table();
    // Rows in parallel (on the rayon pool the caller installed).
    f.par_bands(0..h, 1).for_each(|(y, mut px)| {
        let ly = nearest(y, h, low.height as usize);
        for x in 0..w {
            let l = ly * low.width as usize + nearest(x, w, low.width as usize);
            let p = low.prim[l];
            let d = table.dir(x as u32, y as u32);
            // A miss stays a miss; a hit is moved to the pixel's own ray.
            let hit = (p != MISS).then(|| {
                let t = plane_distance(&tris[p as usize], cam, d).unwrap_or(low.depth[l]);
                Hit { t, prim: p }
            });
            px.put(x, tris, d, hit, low.cost[l] as u64);
        }
        if filter == Filter::Bilinear {
            for x in 0..w {
                if let Some(g) = blend(low, (x, w), (y, h)) {
                    px.rgba[x * 4..x * 4 + 3].fill(g);
                }
            }
        }
    });
    f
}

/// The low samples around the centre of pixel `x` of `big` along an axis (`small` of
/// them): the two nearest and the weight of the second.
fn around(x: usize, big: usize, small: usize) -> (usize, usize, f64) {
    let u = ((x as f64 + 0.5) * small as f64 / big as f64 - 0.5).max(0.0);
    let a = (u.floor() as usize).min(small - 1);
    (a, (a + 1).min(small - 1), u - a as f64)
}

/// The bilinear blend of the greys of the four low samples around pixel `(x, y)` of the
/// full frame (`(x, w)`, `(y, h)`), where they do not all see one primitive; `None` where
/// they do (the pixel keeps its own ray's shade).
fn blend(low: &Frame, (x, w): (usize, usize), (y, h): (usize, usize)) -> Option<u8> {
    let (lw, lh) = (low.width as usize, low.height as usize);
    let (x0, x1, fx) = around(x, w, lw);
    let (y0, y1, fy) = around(y, h, lh);
    let at = |i: usize, j: usize| j * lw + i;
    let s = [at(x0, y0), at(x1, y0), at(x0, y1), at(x1, y1)];
    let p = low.prim[s[0]];
    if p != MISS && s.iter().all(|&k| low.prim[k] == p) {
        return None;
    }
    let g = |k: usize| low.rgba[k * 4] as f64;
    let top = g(s[0]) * (1.0 - fx) + g(s[1]) * fx;
    let bottom = g(s[2]) * (1.0 - fx) + g(s[3]) * fx;
    Some((top * (1.0 - fy) + bottom * fy).round() as u8)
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
        let full = fill(&low, &cam, &tris, Filter::Nearest);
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
        assert_eq!(fill(&none, &cam, &tris, Filter::Nearest).hits(), 0);
        // One triangle everywhere: the bilinear filter changes nothing.
        assert_eq!(fill(&low, &cam, &tris, Filter::Bilinear).rgba, full.rgba);
    }

    #[test]
    fn bilinear_blends_the_greys_across_an_edge() {
        // A low frame of 2 x 1: a white hit beside a miss.
        let low = Frame {
            width: 2,
            height: 1,
            prim: vec![0, MISS],
            depth: vec![1.0, f32::INFINITY],
            cost: vec![1, 1],
            rgba: vec![200, 200, 200, 255, 0, 0, 0, 255],
        };
        // Four full pixels per row: centres at low coordinates -0.25, 0.25, 0.75, 1.25.
        let g: Vec<Option<u8>> = (0..4).map(|x| blend(&low, (x, 4), (0, 1))).collect();
        assert_eq!(g, [Some(200), Some(150), Some(50), Some(0)]);
        assert_eq!(around(0, 4, 2), (0, 1, 0.0));
        assert_eq!(around(3, 4, 2), (1, 1, 0.25));
    }
}
