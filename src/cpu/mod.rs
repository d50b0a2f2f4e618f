//! The CPU unit: one primary ray per pixel through any [`Accel`], bands of rows spread over
//! threads with rayon (thesis section 3.2, ray casting only).
//!
//! Two traversals ([`Traversal`], `--cpu-traversal`): `scalar`, the structure's own
//! one-ray traversal (the thesis', and the default with `--faithful`), and `packet`, eight
//! rays of 4 x 2 pixels at a time through the BVH ([`PacketBvh`]) or the Kd-tree
//! ([`KdPackets`]) with AVX2, giving the same hit for every ray (the default otherwise).

use crate::accel::bvh::packet::{Packet, PacketBvh, LANES};
pub use crate::accel::kdtree::packet::KdPackets;
use crate::accel::{Accel, Built, Counters};
use crate::base::camera::RayGen;
use crate::base::error::{Error, Result};
use crate::base::geom::{Aabb, Hit, Ray, Triangle, Vec3, MISS};
use crate::base::output::{headlight, Frame};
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
    render_frame(Caster::Scalar(accel), tris, cam, pool, opts)
}

/// How the CPU casts its primary rays (`--cpu-traversal`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Traversal {
    /// One ray at a time through the structure's own traversal (the thesis'; the default
    /// with `--faithful`).
    #[default]
    Scalar,
    /// Eight rays (4 x 2 pixels) at a time through a BVH ([`PacketBvh`]) or a Kd-tree
    /// ([`KdPackets`]), the same hits ray for ray; the grid and the naive caster cast one ray
    /// at a time.
    Packet,
}

impl Traversal {
    pub fn parse(s: &str) -> Result<Traversal> {
        match s {
            "scalar" => Ok(Traversal::Scalar),
            "packet" => Ok(Traversal::Packet),
            _ => Err(Error::input(format!(
                "--cpu-traversal: unknown traversal '{s}' (scalar, packet)"
            ))),
        }
    }
    /// `--cpu-traversal` as given, or the mode's default: scalar with `--faithful`, packet
    /// otherwise.
    pub fn choose(arg: Option<&str>, faithful: bool) -> Result<Traversal> {
        match arg {
            Some(s) => Traversal::parse(s),
            None if faithful => Ok(Traversal::Scalar),
            None => Ok(Traversal::Packet),
        }
    }
    pub fn name(self) -> &'static str {
        match self {
            Traversal::Scalar => "scalar",
            Traversal::Packet => "packet",
        }
    }
}

/// What the CPU casts through: any structure one ray at a time, or a BVH or Kd-tree in
/// eight-ray packets.
#[derive(Clone, Copy)]
pub enum Caster<'a> {
    Scalar(&'a dyn Accel),
    Packet(&'a PacketBvh<'a>),
    KdPacket(&'a KdPackets<'a>),
}

/// A built structure with the packet layout that `traversal` needs: the BVH's and the
/// Kd-tree's for [`Traversal::Packet`]; the grid and the naive caster (and every structure
/// with [`Traversal::Scalar`]) cast one ray at a time.
pub struct CpuCaster<'a> {
    built: &'a Built,
    bvh: Option<PacketBvh<'a>>,
    kd: Option<KdPackets<'a>>,
}

impl<'a> CpuCaster<'a> {
    pub fn new(built: &'a Built, traversal: Traversal) -> CpuCaster<'a> {
        let packet = traversal == Traversal::Packet;
        CpuCaster {
            built,
            bvh: match built {
                Built::Bvh(b) if packet => Some(PacketBvh::new(b)),
                _ => None,
            },
            kd: match built {
                Built::Kd(k) if packet => Some(KdPackets::new(k)),
                _ => None,
            },
        }
    }
    /// What [`render_caster`] casts through.
    pub fn caster(&self) -> Caster<'_> {
        match (&self.bvh, &self.kd) {
            (Some(b), _) => Caster::Packet(b),
            (_, Some(k)) => Caster::KdPacket(k),
            _ => Caster::Scalar(self.built.accel()),
        }
    }
    /// The traversal that runs: `scalar`, or the packet path's own description (which
    /// says when it falls back to one ray at a time).
    pub fn describe(&self) -> &'static str {
        match (&self.bvh, &self.kd) {
            (Some(b), _) => b.describe(),
            (_, Some(k)) => k.describe(),
            _ => "scalar",
        }
    }
}

/// [`render_with`] that can be abandoned: `stop` is asked before each band of [`BAND`]
/// rows, and once it says yes no further band is cast and `None` is returned. `rows_done`,
/// when given, counts the rows of the bands taken up (the viewer's progress).
pub fn render_interruptible(
    accel: &dyn Accel,
    tris: &[Triangle],
    cam: &RayGen,
    pool: &rayon::ThreadPool,
    opts: &CpuOptions,
    stop: &(dyn Fn() -> bool + Sync),
    rows_done: Option<&AtomicU64>,
) -> Option<CpuFrame> {
    render_caster(
        Caster::Scalar(accel),
        tris,
        cam,
        pool,
        opts,
        stop,
        rows_done,
    )
}

/// Cast one frame through `caster` to the end (see [`render_caster`]).
pub fn render_frame(
    caster: Caster,
    tris: &[Triangle],
    cam: &RayGen,
    pool: &rayon::ThreadPool,
    opts: &CpuOptions,
) -> CpuFrame {
    render_caster(caster, tris, cam, pool, opts, &|| false, None)
        .expect("a frame that is never stopped finishes")
}

/// Cast one frame in eight-ray packets through a BVH (the same hits as [`render_with`] on
/// the hierarchy itself).
pub fn render_packets(
    bvh: &PacketBvh,
    tris: &[Triangle],
    cam: &RayGen,
    pool: &rayon::ThreadPool,
    opts: &CpuOptions,
) -> CpuFrame {
    render_frame(Caster::Packet(bvh), tris, cam, pool, opts)
}

/// The fastest of `n` (at least one) renders of the same frame (`render --repeat`).
pub fn fastest(n: u32, mut render: impl FnMut() -> CpuFrame) -> CpuFrame {
    let mut best = render();
    for _ in 1..n {
        let f = render();
        if f.trace_ms < best.trace_ms {
            best = f;
        }
    }
    best
}

/// [`render_packets`] through a Kd-tree.
pub fn render_kd_packets(
    kd: &KdPackets,
    tris: &[Triangle],
    cam: &RayGen,
    pool: &rayon::ThreadPool,
    opts: &CpuOptions,
) -> CpuFrame {
    render_frame(Caster::KdPacket(kd), tris, cam, pool, opts)
}

/// Rows per parallel task: a packet covers two rows.
pub const BAND: usize = 2;

/// Cast one frame through `caster`, ray by ray or in packets (the same hits either way).
///
/// The frame loop shared by every caster. The image is cut into bands of [`BAND`] rows,
/// spread over the pool's threads; each band's directions come from the camera's
/// [`crate::base::camera::RayTable`] (the same rays bit for bit as [`RayGen::ray`]).
pub fn render_caster(
    caster: Caster,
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
    // Every buffer is written before the clock starts: a zeroed allocation would otherwise
    // take its page faults inside the timed loop, where the threads contend for them (the
    // GPU's render targets are likewise allocated outside its timing).
    let mut prim = vec![MISS; n];
    let mut depth = vec![f32::INFINITY; n];
    // Not `vec![0; n]`: that is a zeroed allocation whose pages fault in on first write.
    #[allow(clippy::slow_vector_initialization)]
    let mut cost = {
        let mut c = Vec::with_capacity(n);
        c.resize(n, 0u32);
        c
    };
    let mut rgba = [0u8, 0, 0, 255].repeat(n);
    let start = Instant::now();
    let table = cam.table();
    let rect = match opts.skip_outside {
        None => Some((0, 0, cam.width, cam.height)),
        Some(b) => cam.screen_rect(&b),
    };
    let (i0, j0, i1, j1) = rect.map_or((0, 0, 0, 0), |(a, b, c, d)| {
        (a as usize, b as usize, c as usize, d as usize)
    });
    // Only the bands that meet the rectangle are handed to the threads (all of them without
    // skipping), so the rows above and below it cost nothing, not even a task each.
    let (b0, b1) = if i0 < i1 && j0 < j1 {
        (j0 / BAND, j1.div_ceil(BAND))
    } else {
        (0, 0)
    };
    let rows = |b: usize| (b * BAND).min(h);
    if let Some(r) = rows_done {
        r.fetch_add((h - (rows(b1) - rows(b0))) as u64, Ordering::Relaxed);
    }
    let span = |px: usize| rows(b0) * w * px..rows(b1) * w * px;
    let counters = pool.install(|| {
        prim[span(1)]
            .par_chunks_mut(w * BAND)
            .zip(depth[span(1)].par_chunks_mut(w * BAND))
            .zip(cost[span(1)].par_chunks_mut(w * BAND))
            .zip(rgba[span(4)].par_chunks_mut(w * 4 * BAND))
            .enumerate()
            .map(|(k, (((prow, drow), crow), rgbrow))| {
                let band = b0 + k;
                let mut total = Counters::default();
                if stopped.load(Ordering::Relaxed) || stop() {
                    stopped.store(true, Ordering::Relaxed);
                    return total;
                }
                let rows = prow.len() / w;
                if let Some(r) = rows_done {
                    r.fetch_add(rows as u64, Ordering::Relaxed);
                }
                let jb = band * BAND;
                // The band's rows inside the rectangle, as offsets 0..rows.
                let (ra, rb) = (j0.max(jb) - jb, j1.min(jb + rows).saturating_sub(jb));
                if ra >= rb || i0 >= i1 {
                    return total;
                }
                let m = i1 - i0;
                let mut dirs = vec![0f32; 3 * BAND * m];
                for r in ra..rb {
                    let (dx, rest) = dirs[3 * r * m..3 * (r + 1) * m].split_at_mut(m);
                    let (dy, dz) = rest.split_at_mut(m);
                    table.row((jb + r) as u32, i0 as u32, dx, dy, dz);
                }
                let dir = |r: usize, i: usize| {
                    let b = 3 * r * m + (i - i0);
                    Vec3::new(dirs[b], dirs[b + m], dirs[b + 2 * m])
                };
                let mut put = |r: usize, i: usize, d: Vec3, hit: Option<Hit>, work: u64| {
                    let k = r * w + i;
                    crow[k] = work.min(u32::MAX as u64) as u32;
                    if let Some(hit) = hit {
                        prow[k] = hit.prim;
                        drow[k] = hit.t;
                        let nrm = tris[hit.prim as usize].normal().normalize();
                        rgbrow[k * 4..k * 4 + 3].fill(headlight(nrm.dot(d)));
                    }
                };
                match caster {
                    Caster::Scalar(accel) => {
                        for r in ra..rb {
                            for i in i0..i1 {
                                let d = dir(r, i);
                                let ray = Ray::new(table.eye, d);
                                let mut c = Counters::default();
                                let hit = accel.intersect(&ray, &mut c);
                                total.add(&c);
                                put(r, i, d, hit, c.work());
                            }
                        }
                    }
                    Caster::Packet(_) | Caster::KdPacket(_) => {
                        let trace = |p: &Packet| match caster {
                            Caster::KdPacket(k) => k.intersect(p),
                            Caster::Packet(b) => b.intersect(p),
                            Caster::Scalar(_) => unreachable!("a packet caster"),
                        };
                        // 4 x 2 pixels per packet; lanes outside the rectangle carry no ray.
                        for i in (i0..i1).step_by(4) {
                            let mut p = Packet {
                                o: table.eye,
                                dx: [0.0; LANES],
                                dy: [0.0; LANES],
                                dz: [0.0; LANES],
                                valid: 0,
                            };
                            for l in 0..LANES {
                                let (r, x) = (ra + l / 4, i + l % 4);
                                if r < rb && x < i1 {
                                    let d = dir(r, x);
                                    (p.dx[l], p.dy[l], p.dz[l]) = (d.x, d.y, d.z);
                                    p.valid |= 1 << l;
                                }
                            }
                            let res = trace(&p);
                            for l in 0..LANES {
                                if p.valid & (1 << l) == 0 {
                                    continue;
                                }
                                let (r, x) = (ra + l / 4, i + l % 4);
                                let c = Counters {
                                    rays: 1,
                                    nodes: res.nodes[l] as u64,
                                    tri_tests: res.tri_tests[l] as u64,
                                };
                                total.add(&c);
                                put(
                                    r,
                                    x,
                                    Vec3::new(p.dx[l], p.dy[l], p.dz[l]),
                                    res.hit(l),
                                    c.work(),
                                );
                            }
                        }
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::accel::bvh::Bvh;
    use crate::base::camera::Camera;

    /// Skipping casts only the rectangle's bands, yet reports every row done (the viewer's
    /// progress) and gives the frame the unskipped caster gives.
    #[test]
    fn skipping_counts_every_row_and_changes_no_pixel() {
        let mesh = crate::scene::resolve("bunny").unwrap();
        let bvh = Bvh::build(&mesh);
        let pool = pool(Some(2)).unwrap();
        for (w, h) in [(61, 37), (64, 64), (9, 100)] {
            // The default view and one widened so that whole bands lie outside.
            for widen in [1.0, 3.0] {
                let mut c = Camera::default_for(&mesh.bounds);
                c.fov = (2.0 * ((c.fov.to_radians() * 0.5).tan() * widen).atan()).to_degrees();
                let cam = c.raygen(w, h).unwrap();
                let rows = AtomicU64::new(0);
                let skip = CpuOptions::skipping(mesh.bounds);
                let a = render_caster(
                    Caster::Scalar(&bvh),
                    &mesh.tris,
                    &cam,
                    &pool,
                    &skip,
                    &|| false,
                    Some(&rows),
                )
                .unwrap();
                assert_eq!(rows.load(Ordering::Relaxed), h as u64, "{w}x{h} x{widen}");
                let b = render_with(&bvh, &mesh.tris, &cam, &pool, &CpuOptions::faithful());
                assert_eq!(a.frame.prim, b.frame.prim, "{w}x{h} x{widen}");
                assert_eq!(a.frame.rgba, b.frame.rgba, "{w}x{h} x{widen}");
                assert!(a.frame.hits() > 0);
                let (i0, j0, i1, j1) = cam.screen_rect(&mesh.bounds).unwrap();
                let inside = ((i1 - i0) * (j1 - j0)) as u64;
                assert_eq!(
                    a.counters.rays, inside,
                    "only the rectangle's rays are cast"
                );
                assert_eq!(b.counters.rays, (w * h) as u64);
            }
        }
    }
}
