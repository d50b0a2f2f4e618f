//! The kernel measurement (`render --trace-only`): the traversal alone, timed apart from
//! the frame.
//!
//! A whole CPU frame ([`super::render_frame`], the figure a user sees) makes its rays in
//! double precision, casts them, counts their work and shades every hit into four buffers
//! (cost, id, depth, grey). [`trace_only`] times what a ray-tracing kernel's benchmark
//! times: every ray of the frame is made before the clock starts ([`FrameRays`]: one flat
//! array per direction component, the same float32 directions bit for bit as the frame's),
//! and the clock runs around the traversal and the writes of each ray's primitive id and
//! distance alone; nothing is counted or shaded. The casters, the bands spread over the
//! threads, the packets (4 x 2 pixels) and tiles (8 x 8) and the cast rectangle are the
//! frame's, so the ids and distances are the frame's bit for bit (tested below).

use super::{Caster, CpuOptions, Rect, BAND, TILE};
use crate::accel::bvh::tile::Tile;
use crate::accel::packet::{Hits, Packet, LANES};
use crate::accel::{Accel, Counters};
use crate::base::camera::RayGen;
use crate::base::geom::{Ray, Vec3, MISS};
use rayon::prelude::*;
use std::time::Instant;

/// Every pixel's primary ray, made beforehand: row-major (pixel (i, j) at `j * width + i`),
/// one array per direction component, each direction equal to the frame's
/// ([`crate::base::camera::RayTable::row`]).
pub struct FrameRays {
    pub eye: Vec3,
    pub width: usize,
    pub height: usize,
    pub dx: Vec<f32>,
    pub dy: Vec<f32>,
    pub dz: Vec<f32>,
}

impl FrameRays {
    pub fn new(cam: &RayGen) -> FrameRays {
        let (w, h) = (cam.width as usize, cam.height as usize);
        let table = cam.table();
        let (mut dx, mut dy, mut dz) = (vec![0f32; w * h], vec![0f32; w * h], vec![0f32; w * h]);
        for j in 0..h {
            let s = j * w..(j + 1) * w;
            table.row(
                j as u32,
                0,
                &mut dx[s.clone()],
                &mut dy[s.clone()],
                &mut dz[s],
            );
        }
        FrameRays {
            eye: cam.eye,
            width: w,
            height: h,
            dx,
            dy,
            dz,
        }
    }

    #[inline]
    fn get(&self, k: usize) -> Vec3 {
        Vec3::new(self.dx[k], self.dy[k], self.dz[k])
    }
}

/// What [`trace_only`] writes: each pixel's closest primitive id ([`MISS`] for a miss) and
/// distance (`inf` for a miss), row-major as [`crate::base::output::Frame`]'s, and the
/// milliseconds of the traversal and these writes.
pub struct Traced {
    pub prim: Vec<u32>,
    pub depth: Vec<f32>,
    pub trace_ms: f64,
}

/// The kernel of one frame: `rays` cast through `caster` on `pool`, the pixels `opts` does
/// not skip, only the ids and distances written (both buffers written in full before the
/// clock starts).
pub fn trace_only(
    caster: Caster,
    rays: &FrameRays,
    pool: &rayon::ThreadPool,
    opts: &CpuOptions,
    cam: &RayGen,
) -> Traced {
    let (w, h) = (rays.width, rays.height);
    let (mut prim, mut depth) = (vec![MISS; w * h], vec![f32::INFINITY; w * h]);
    let band_rows = caster.band_rows();
    let rect = Rect::new(cam, opts, band_rows);
    let (r0, r1) = ((rect.b0 * band_rows).min(h), (rect.b1 * band_rows).min(h));
    let start = Instant::now();
    pool.install(|| {
        prim[r0 * w..r1 * w]
            .par_chunks_mut(band_rows * w)
            .zip(depth[r0 * w..r1 * w].par_chunks_mut(band_rows * w))
            .enumerate()
            .for_each(|(k, (p, d))| {
                let jb = (rect.b0 + k) * band_rows;
                let band = Band::new(rays, &rect, jb, p.len() / w);
                let mut out = Out {
                    w,
                    prim: p,
                    depth: d,
                };
                match caster {
                    Caster::Scalar(a) => band.rays(a, &mut out),
                    Caster::Packet(b) => band.packets(|p| b.intersect(p), &mut out),
                    Caster::KdPacket(kd) => band.packets(|p| kd.intersect(p), &mut out),
                    Caster::Tile(t) => band.tiles(t, &mut out),
                }
            })
    });
    Traced {
        prim,
        depth,
        trace_ms: start.elapsed().as_secs_f64() * 1e3,
    }
}

/// The fastest of `n` (at least one) kernels of the same frame (`render --trace-only
/// --repeat n`).
pub fn fastest(n: u32, mut trace: impl FnMut() -> Traced) -> Traced {
    let mut best = trace();
    for _ in 1..n {
        let t = trace();
        if t.trace_ms < best.trace_ms {
            best = t;
        }
    }
    best
}

/// The first `n` elements of `src` into `dst`: a packet's row of four or a tile's of eight
/// as one fixed-size copy (no call to `memmove`), a shorter row at the cast rectangle's edge
/// element by element.
#[inline(always)]
fn copy<T: Copy>(dst: &mut [T], src: &[T], n: usize) {
    match n {
        4 => dst[..4].copy_from_slice(&src[..4]),
        8 => dst[..8].copy_from_slice(&src[..8]),
        _ => dst[..n].copy_from_slice(&src[..n]),
    }
}

/// One band's rows of the id and distance buffers (row `r` from the band's first).
struct Out<'a> {
    w: usize,
    prim: &'a mut [u32],
    depth: &'a mut [f32],
}

impl Out<'_> {
    /// `n` lanes of `hits` from lane `l` into the band's row `r` from column `i`.
    #[inline]
    fn put<const N: usize>(&mut self, r: usize, i: usize, hits: &Hits<N>, l: usize, n: usize) {
        let k = r * self.w + i;
        copy(&mut self.prim[k..], &hits.prim[l..], n);
        copy(&mut self.depth[k..], &hits.t[l..], n);
    }
}

/// The rays of one band inside the cast rectangle: its rows `ra..rb` from the band's
/// first row `jb`, columns `i0..i1`.
struct Band<'a> {
    rays: &'a FrameRays,
    jb: usize,
    rows: (usize, usize),
    cols: (usize, usize),
}

impl<'a> Band<'a> {
    fn new(rays: &'a FrameRays, rect: &Rect, jb: usize, rows: usize) -> Band<'a> {
        let (ra, rb) = (
            rect.j0.max(jb) - jb,
            rect.j1.min(jb + rows).saturating_sub(jb),
        );
        let cols = if ra < rb { (rect.i0, rect.i1) } else { (0, 0) };
        Band {
            rays,
            jb,
            rows: (ra, rb),
            cols,
        }
    }

    /// Index of the band's row `r`, column `i` in the frame's rays.
    #[inline]
    fn at(&self, r: usize, i: usize) -> usize {
        (self.jb + r) * self.rays.width + i
    }

    /// Lanes `l..l + n` of `(dx, dy, dz)` from the band's row `r`, column `i`.
    #[inline]
    fn fill(
        &self,
        d: (&mut [f32], &mut [f32], &mut [f32]),
        l: usize,
        r: usize,
        i: usize,
        n: usize,
    ) {
        let k = self.at(r, i);
        copy(&mut d.0[l..], &self.rays.dx[k..], n);
        copy(&mut d.1[l..], &self.rays.dy[k..], n);
        copy(&mut d.2[l..], &self.rays.dz[k..], n);
    }

    /// One ray at a time through the structure's own traversal.
    fn rays(&self, accel: &dyn Accel, out: &mut Out) {
        for r in self.rows.0..self.rows.1 {
            for i in self.cols.0..self.cols.1 {
                let mut c = Counters::default();
                let hit = accel.intersect(
                    &Ray::new(self.rays.eye, self.rays.get(self.at(r, i))),
                    &mut c,
                );
                if let Some(h) = hit {
                    let k = r * out.w + i;
                    (out.prim[k], out.depth[k]) = (h.prim, h.t);
                }
            }
        }
    }

    /// Packets of 4 x 2 pixels (lane `4 r + c`: row `r`, column `c`), as the frame's
    /// `cast_packets` cuts them; each row of a packet copied from the flat arrays at once.
    fn packets(&self, trace: impl Fn(&Packet) -> Hits<LANES>, out: &mut Out) {
        let ((ra, rb), (i0, i1)) = (self.rows, self.cols);
        for i in (i0..i1).step_by(4) {
            let n = (i1 - i).min(4);
            let mut p = Packet::empty(self.rays.eye);
            let row_bits = (1u64 << n) - 1;
            for r in ra..rb.min(ra + 2) {
                let l = 4 * (r - ra);
                self.fill((&mut p.dx, &mut p.dy, &mut p.dz), l, r, i, n);
                p.valid |= row_bits << l;
            }
            let res = trace(&p);
            for r in ra..rb.min(ra + 2) {
                out.put(r, i, &res, 4 * (r - ra), n);
            }
        }
    }

    /// Tiles of [`TILE`] x [`TILE`] pixels (the band's rows), as the frame's `cast_tiles`.
    fn tiles(&self, tb: &crate::accel::bvh::tile::TileBvh, out: &mut Out) {
        let ((ra, rb), (i0, i1)) = (self.rows, self.cols);
        for i in (i0..i1).step_by(TILE) {
            let n = (i1 - i).min(TILE);
            let mut t = Tile::empty(self.rays.eye);
            let row_bits = (1u64 << n) - 1;
            for r in ra..rb {
                self.fill((&mut t.dx, &mut t.dy, &mut t.dz), r * TILE, r, i, n);
                t.valid |= row_bits << (r * TILE);
            }
            let res = tb.intersect(&t);
            for r in ra..rb {
                out.put(r, i, &res, r * TILE, n);
            }
        }
    }
}

const _: () = assert!(BAND == 2 && LANES == 8, "a packet is two rows of four");

#[cfg(test)]
mod tests {
    use super::*;
    use crate::accel::{BuildParams, Built, Kind};
    use crate::base::camera::Camera;
    use crate::base::intersect::Intersect;
    use crate::cpu::{pool, render_frame, CpuCaster, Traversal};

    /// The kernel's ids and distances are the whole frame's bit for bit, for every caster,
    /// skipping or not, on sizes that leave partial packets and tiles.
    #[test]
    fn trace_only_gives_the_frames_ids_and_depths() {
        let pool = pool(Some(2)).unwrap();
        let sah = |intersect| BuildParams {
            method: crate::accel::Method::Sah,
            intersect,
            ..BuildParams::default()
        };
        let builds = [
            (Kind::Bvh, sah(Intersect::Mt)),
            (Kind::Bvh, sah(Intersect::Watertight)),
            (Kind::Bvh, BuildParams::default()),
            (Kind::Kd, sah(Intersect::Mt)),
            (Kind::Grid, BuildParams::default()),
        ];
        for scene in ["bunny", "toys"] {
            let mesh = crate::scene::resolve(scene).unwrap();
            for (kind, params) in &builds {
                let built = Built::try_new(*kind, &mesh, params).unwrap();
                for trav in [Traversal::Scalar, Traversal::Packet, Traversal::Tile] {
                    let caster = CpuCaster::new(&built, trav);
                    for (w, h, deg) in [(61, 37, 0.0), (64, 64, 90.0), (9, 23, 30.0)] {
                        let cam = Camera::default_for(&mesh.bounds)
                            .rotated(deg)
                            .raygen(w, h)
                            .unwrap();
                        let rays = FrameRays::new(&cam);
                        for opts in [CpuOptions::faithful(), CpuOptions::skipping(mesh.bounds)] {
                            let f = render_frame(caster.caster(), &mesh.tris, &cam, &pool, &opts);
                            let k = trace_only(caster.caster(), &rays, &pool, &opts, &cam);
                            let what =
                                format!("{scene} {kind:?} {params:?} {trav:?} {w}x{h} {deg}");
                            assert_eq!(k.prim, f.frame.prim, "{what}");
                            let bits =
                                |d: &[f32]| d.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                            assert_eq!(bits(&k.depth), bits(&f.frame.depth), "{what}");
                            assert!(f.frame.hits() > 0, "{what}");
                        }
                    }
                }
            }
        }
    }

    /// The flat rays are the camera's own, bit for bit.
    #[test]
    fn frame_rays_are_the_cameras() {
        let mesh = crate::scene::resolve("bunny").unwrap();
        let cam = Camera::default_for(&mesh.bounds).raygen(13, 7).unwrap();
        let rays = FrameRays::new(&cam);
        for j in 0..7 {
            for i in 0..13 {
                let d = rays.get(j as usize * 13 + i as usize);
                assert_eq!(
                    d.to_array().map(f32::to_bits),
                    cam.ray(i, j).d.to_array().map(f32::to_bits)
                );
            }
        }
    }
}
