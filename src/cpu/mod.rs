//! The CPU unit: one primary ray per pixel through any [`Accel`], rows spread over threads
//! with rayon (thesis section 3.2, ray casting only).

use crate::accel::{Accel, Counters};
use crate::camera::RayGen;
use crate::error::{Error, Result};
use crate::geom::{Aabb, Triangle, MISS};
use crate::output::{headlight, Frame};
use rayon::prelude::*;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::Instant;

/// A rendered CPU frame with its totals.
pub struct CpuFrame {
    pub frame: Frame,
    pub counters: Counters,
    pub trace_ms: f64,
}

/// A rayon pool of `threads` workers (`None`: one per core). `Some(1)` reproduces the
/// thesis' single-core CPU runs.
pub fn pool(threads: Option<usize>) -> Result<rayon::ThreadPool> {
    let mut b = rayon::ThreadPoolBuilder::new();
    if let Some(n) = threads {
        if n == 0 {
            return Err(Error::input("--threads: must be at least 1"));
        }
        b = b.num_threads(n);
    }
    b.build()
        .map_err(|e| Error::other(format!("cannot start {threads:?} threads: {e}")))
}

/// What the CPU may skip. [`CpuOptions::faithful`] skips nothing, as the thesis' caster.
#[derive(Clone, Copy, Debug, Default)]
pub struct CpuOptions {
    /// Cast no ray outside the screen rectangle of this box (the scene's bounds): those
    /// pixels are misses with zero cost. The image is the same; only the work differs.
    pub skip_outside: Option<Aabb>,
}

impl CpuOptions {
    pub fn faithful() -> CpuOptions {
        CpuOptions::default()
    }
    /// Skip the rays that cannot reach `bounds`.
    pub fn skipping(bounds: Aabb) -> CpuOptions {
        CpuOptions {
            skip_outside: Some(bounds),
        }
    }
}

/// Cast one frame as the thesis does: one ray per pixel, nothing skipped.
pub fn render(
    accel: &dyn Accel,
    tris: &[Triangle],
    cam: &RayGen,
    pool: &rayon::ThreadPool,
) -> CpuFrame {
    render_with(accel, tris, cam, pool, &CpuOptions::faithful())
}

/// Cast one frame: every pixel's closest primitive, distance, work and head-light shade.
pub fn render_with(
    accel: &dyn Accel,
    tris: &[Triangle],
    cam: &RayGen,
    pool: &rayon::ThreadPool,
    opts: &CpuOptions,
) -> CpuFrame {
    render_interruptible(accel, tris, cam, pool, opts, &|| false, None)
        .expect("a frame that is never stopped finishes")
}

/// [`render_with`] that can be abandoned: `stop` is asked before each row, and once it
/// says yes no further row is cast and `None` is returned. `rows_done`, when given, counts
/// finished rows (the viewer's progress).
pub fn render_interruptible(
    accel: &dyn Accel,
    tris: &[Triangle],
    cam: &RayGen,
    pool: &rayon::ThreadPool,
    opts: &CpuOptions,
    stop: &(dyn Fn() -> bool + Sync),
    rows_done: Option<&AtomicU64>,
) -> Option<CpuFrame> {
    let stopped = AtomicBool::new(false);
    let (w, h) = (cam.width as usize, cam.height as usize);
    let n = w * h;
    let mut prim = vec![MISS; n];
    let mut depth = vec![f32::INFINITY; n];
    let mut cost = vec![0u32; n];
    let mut rgba = vec![0u8; n * 4];
    let start = Instant::now();
    let rect = match opts.skip_outside {
        None => Some((0, 0, cam.width, cam.height)),
        Some(b) => cam.screen_rect(&b),
    };
    let (i0, j0, i1, j1) = rect.map_or((0, 0, 0, 0), |(a, b, c, d)| {
        (a as usize, b as usize, c as usize, d as usize)
    });
    let counters = pool.install(|| {
        prim.par_chunks_mut(w)
            .zip(depth.par_chunks_mut(w))
            .zip(cost.par_chunks_mut(w))
            .zip(rgba.par_chunks_mut(w * 4))
            .enumerate()
            .map(|(j, (((prow, drow), crow), rgbrow))| {
                let mut total = Counters::default();
                for px in rgbrow.chunks_mut(4) {
                    px[3] = 255;
                }
                if stopped.load(Ordering::Relaxed) || stop() {
                    stopped.store(true, Ordering::Relaxed);
                    return total;
                }
                if let Some(r) = rows_done {
                    r.fetch_add(1, Ordering::Relaxed);
                }
                if j < j0 || j >= j1 {
                    return total;
                }
                for i in i0..i1 {
                    let ray = cam.ray(i as u32, j as u32);
                    let mut c = Counters::default();
                    let hit = accel.intersect(&ray, &mut c);
                    crow[i] = c.work().min(u32::MAX as u64) as u32;
                    total.add(&c);
                    let px = &mut rgbrow[i * 4..i * 4 + 4];
                    if let Some(hit) = hit {
                        prow[i] = hit.prim;
                        drow[i] = hit.t;
                        let nrm = tris[hit.prim as usize].normal().normalize();
                        let g = headlight(nrm.dot(ray.d));
                        px[..3].fill(g);
                    }
                }
                total
            })
            .reduce(Counters::default, |mut a, b| {
                a.add(&b);
                a
            })
    });
    let trace_ms = start.elapsed().as_secs_f64() * 1e3;
    if stopped.load(Ordering::Relaxed) {
        return None;
    }
    Some(CpuFrame {
        frame: Frame {
            width: cam.width,
            height: cam.height,
            prim,
            depth,
            cost,
            rgba,
        },
        counters,
        trace_ms,
    })
}
