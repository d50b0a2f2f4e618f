//! The CPU unit: one primary ray per pixel through any [`Accel`], bands of rows spread over
//! threads with rayon (thesis section 3.2, ray casting only).
//!
//! The traversals ([`Traversal`], `--cpu-traversal`): `scalar`, the structure's own
//! one-ray traversal (the thesis', and the default with `--faithful`), and `packet`, eight
//! rays of 4 x 2 pixels at a time through the BVH ([`PacketBvh`]) or the Kd-tree
//! ([`KdPackets`]) with AVX2, giving the same hit for every ray (the default otherwise),
//! and `tile`, 8 x 8 rays at a time through the BVH ([`TileBvh`]: bands of [`TILE`] rows);
//! `wide`, one ray at a time through the BVH collapsed to eight children per node
//! ([`WideBvh`]), for rays that are not coherent;
//! and an approximation, `first-hit`, early termination at the first leaf with a hit.
//! Another approximation, adaptive sampling, is [`adaptive`].

pub mod adaptive;
pub mod kernel;

pub use crate::accel::bvh::tile::TileBvh;
use crate::accel::bvh::tile::{Tile, SIDE as TILE};
pub use crate::accel::bvh::wide::WideBvh;
pub use crate::accel::packet::{KdPackets, PacketBvh};
use crate::accel::packet::{Packet, LANES};
use crate::accel::{Accel, Built, Counters, FirstHit};
use crate::base::camera::{RayGen, RayTable};
use crate::base::error::{Error, Result};
use crate::base::geom::{Aabb, Hit, Ray, Triangle, Vec3};
use crate::base::output::{Frame, Rows};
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
        crate::base::system::check_threads(n).map_err(Error::input)?;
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
#[derive(
    Clone,
    Copy,
    Debug,
    Default,
    PartialEq,
    Eq,
    clap::ValueEnum,
    serde::Serialize,
    serde::Deserialize,
)]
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
    /// Tiles of 8 x 8 rays at a time through a BVH ([`TileBvh`]), culled per node for the
    /// whole tile, the same hits ray for ray; the Kd-tree casts eight-ray packets, the grid
    /// and the naive caster one ray at a time.
    Tile,
    /// One ray at a time through the BVH collapsed to eight children per node, the eight
    /// boxes tested in one SIMD vector ([`WideBvh`]), for rays that are not coherent; the
    /// same hit as `scalar` but on ties within rounding. The Kd-tree, the grid and the naive
    /// caster cast `scalar`.
    Wide,
    /// An approximation, early termination: one ray at a time through the BVH or the
    /// Kd-tree, ending at the first leaf that holds a hit ([`FirstHit`]); not the same hits
    /// where boxes overlap along a ray (`tradeoff` measures how many differ). The grid and
    /// the naive caster cast exactly, one ray at a time.
    #[serde(rename = "first-hit")]
    FirstHit,
}

impl Traversal {
    pub fn name(self) -> &'static str {
        match self {
            Traversal::Scalar => "scalar",
            Traversal::Packet => "packet",
            Traversal::Tile => "tile",
            Traversal::Wide => "wide",
            Traversal::FirstHit => "first-hit",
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
    Tile(&'a TileBvh<'a>),
}

impl Caster<'_> {
    /// Rows per parallel task: a tile's side for tiles, else [`BAND`].
    fn band_rows(&self) -> usize {
        match self {
            Caster::Tile(_) => TILE,
            _ => BAND,
        }
    }
}

/// A built structure with the layout that `traversal` needs: the BVH's and the Kd-tree's
/// packets for [`Traversal::Packet`], the BVH's tiles for [`Traversal::Tile`] (with which
/// the Kd-tree casts packets), the BVH's wide layout for [`Traversal::Wide`]; the grid and
/// the naive caster (and every structure with [`Traversal::Scalar`]) cast one ray at a
/// time.
pub struct CpuCaster<'a> {
    built: &'a Built,
    traversal: Traversal,
    bvh: Option<PacketBvh<'a>>,
    kd: Option<KdPackets<'a>>,
    tile: Option<TileBvh<'a>>,
    wide: Option<WideBvh<'a>>,
    first: Option<FirstHit<'a>>,
}

impl<'a> CpuCaster<'a> {
    pub fn new(built: &'a Built, traversal: Traversal) -> CpuCaster<'a> {
        let (packet, tile) = (traversal == Traversal::Packet, traversal == Traversal::Tile);
        CpuCaster {
            built,
            traversal,
            bvh: match built {
                Built::Bvh(b) if packet => Some(PacketBvh::new(b)),
                _ => None,
            },
            kd: match built {
                Built::Kd(k) if packet || tile => Some(KdPackets::new(k)),
                _ => None,
            },
            tile: match built {
                Built::Bvh(b) if tile => Some(TileBvh::new(b)),
                _ => None,
            },
            wide: match built {
                Built::Bvh(b) if traversal == Traversal::Wide => Some(WideBvh::new(b)),
                _ => None,
            },
            first: (traversal == Traversal::FirstHit).then_some(FirstHit(built)),
        }
    }
    /// What [`render_frame`] casts through.
    pub fn caster(&self) -> Caster<'_> {
        if let Some(f) = &self.first {
            return Caster::Scalar(f);
        }
        if let Some(w) = &self.wide {
            return Caster::Scalar(w);
        }
        match (&self.bvh, &self.kd, &self.tile) {
            (_, _, Some(t)) => Caster::Tile(t),
            (Some(b), _, _) => Caster::Packet(b),
            (_, Some(k), _) => Caster::KdPacket(k),
            _ => Caster::Scalar(self.built.accel()),
        }
    }
    /// The traversal that runs: `scalar`, or the packet or tile path's own description
    /// (which says when it falls back to one ray at a time), and with `tile` on a structure
    /// other than the BVH, that tiles are for the BVH.
    pub fn describe(&self) -> &'static str {
        match &self.first {
            Some(f) if f.applies() => return "first-hit",
            Some(_) => return "scalar (first-hit is for the BVH and the Kd-tree)",
            None => {}
        }
        match &self.wide {
            Some(w) => return w.describe(),
            None if self.traversal == Traversal::Wide => {
                return "scalar (the wide layout is for the BVH)"
            }
            None => {}
        }
        let tile = self.traversal == Traversal::Tile;
        match (&self.bvh, &self.kd, &self.tile) {
            (_, _, Some(t)) => t.describe(),
            (Some(b), _, _) => b.describe(),
            (_, Some(k), _) if tile && k.is_packet() => "packet (tiles are for the BVH)",
            (_, Some(k), _) => k.describe(),
            _ if tile => "scalar (tiles are for the BVH)",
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
    let progress = Progress::new(stop, rows_done);
    render_caster(Caster::Scalar(accel), tris, cam, pool, opts, &progress)
}

/// Cast one frame through `caster` to the end, ray by ray or in packets (the same hits
/// either way).
pub fn render_frame(
    caster: Caster,
    tris: &[Triangle],
    cam: &RayGen,
    pool: &rayon::ThreadPool,
    opts: &CpuOptions,
) -> CpuFrame {
    let progress = Progress::new(&|| false, None);
    render_caster(caster, tris, cam, pool, opts, &progress)
        .expect("a frame that is never stopped finishes")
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

/// Rows per parallel task: a packet covers two rows.
pub const BAND: usize = 2;

/// What may end a frame early, and what counts its rows (the viewer's progress).
struct Progress<'p> {
    stop: &'p (dyn Fn() -> bool + Sync),
    rows_done: Option<&'p AtomicU64>,
    stopped: AtomicBool,
}

impl<'p> Progress<'p> {
    fn new(stop: &'p (dyn Fn() -> bool + Sync), rows_done: Option<&'p AtomicU64>) -> Self {
        Progress {
            stop,
            rows_done,
            stopped: AtomicBool::new(false),
        }
    }

    /// Whether a band may still be cast: `stop` is asked until it first says yes.
    fn go_on(&self) -> bool {
        if self.stopped.load(Ordering::Relaxed) || (self.stop)() {
            self.stopped.store(true, Ordering::Relaxed);
            return false;
        }
        true
    }

    fn add_rows(&self, n: usize) {
        if let Some(r) = self.rows_done {
            r.fetch_add(n as u64, Ordering::Relaxed);
        }
    }
}

/// The frame loop shared by every caster. The image is cut into bands of [`BAND`] rows
/// ([`TILE`] for tiles),
/// spread over the pool's threads; each band's directions come from the camera's
/// [`RayTable`] (the same rays bit for bit as [`RayGen::ray`]). Only the bands that meet
/// the cast rectangle are handed to the threads (all of them without skipping), so the rows
/// above and below it cost nothing, not even a task each; they count as done at once.
fn render_caster(
    caster: Caster,
    tris: &[Triangle],
    cam: &RayGen,
    pool: &rayon::ThreadPool,
    opts: &CpuOptions,
    progress: &Progress,
) -> Option<CpuFrame> {
    // Every page written before the clock starts (the GPU's render targets are likewise
    // allocated outside its timing).
    let mut frame = Frame::blank(cam.width, cam.height);
    let start = Instant::now();
    let table = cam.table();
    let band_rows = caster.band_rows();
    let rect = Rect::new(cam, opts, band_rows);
    let (w, h) = (cam.width as usize, cam.height as usize);
    let rows = |b: usize| (b * band_rows).min(h);
    let (r0, r1) = (rows(rect.b0), rows(rect.b1));
    progress.add_rows(h - (r1 - r0));
    let band = |(k, rows): (usize, Rows<'_>)| {
        if !progress.go_on() {
            return Counters::default();
        }
        progress.add_rows(rows.prim.len() / w);
        let mut px = BandPixels { tris, rows };
        cast_band(caster, &table, &rect, rect.b0 + k, &mut px)
    };
    let counters = pool.install(|| {
        frame
            .par_bands(r0..r1, band_rows)
            .map(band)
            .reduce(Counters::default, |mut a, b| {
                a.add(&b);
                a
            })
    });
    let trace_ms = start.elapsed().as_secs_f64() * 1e3;
    if progress.stopped.load(Ordering::Relaxed) {
        return None;
    }
    Some(CpuFrame {
        frame,
        counters,
        trace_ms,
    })
}

/// The pixels that are cast: columns `i0..i1` of rows `j0..j1` (the whole image, the
/// scene's screen rectangle when skipping, or nothing), and the bands `b0..b1` meeting them.
struct Rect {
    i0: usize,
    j0: usize,
    i1: usize,
    j1: usize,
    b0: usize,
    b1: usize,
}

impl Rect {
    fn new(cam: &RayGen, opts: &CpuOptions, band: usize) -> Rect {
        let rect = match opts.skip_outside {
            None => Some((0, 0, cam.width, cam.height)),
            Some(b) => cam.screen_rect(&b),
        };
        let (i0, j0, i1, j1) = rect.map_or((0, 0, 0, 0), |(a, b, c, d)| {
            (a as usize, b as usize, c as usize, d as usize)
        });
        let (b0, b1) = if i0 < i1 && j0 < j1 {
            (j0 / band, j1.div_ceil(band))
        } else {
            (0, 0)
        };
        Rect {
            i0,
            j0,
            i1,
            j1,
            b0,
            b1,
        }
    }
}

/// One band's rows of the frame's buffers.
struct BandPixels<'f> {
    /// The scene's triangles, for shading.
    tris: &'f [Triangle],
    rows: Rows<'f>,
}

impl BandPixels<'_> {
    /// Pixel `(i, r)` of the band (row `r` from the band's first): its work, and its hit
    /// shaded by the head light along `d`.
    #[inline]
    fn put(&mut self, r: usize, i: usize, d: Vec3, hit: Option<Hit>, work: u64) {
        let k = r * self.rows.width + i;
        self.rows.put(k, self.tris, d, hit, work);
    }
}

/// The rays of a band's rows `ra..rb` (from the band's first), columns `i0..i1`: the eye,
/// and the directions from the camera's table (structure of arrays: each row's x, then y,
/// then z components).
struct BandDirs {
    eye: Vec3,
    v: Vec<f32>,
    rows: (usize, usize),
    cols: (usize, usize),
    m: usize,
}

impl BandDirs {
    fn new(
        table: &RayTable,
        jb: usize,
        (ra, rb): (usize, usize),
        (i0, i1): (usize, usize),
    ) -> Self {
        let m = i1 - i0;
        let mut v = vec![0f32; 3 * rb * m];
        for r in ra..rb {
            let (dx, rest) = v[3 * r * m..3 * (r + 1) * m].split_at_mut(m);
            let (dy, dz) = rest.split_at_mut(m);
            table.row((jb + r) as u32, i0 as u32, dx, dy, dz);
        }
        BandDirs {
            eye: table.eye,
            v,
            rows: (ra, rb),
            cols: (i0, i1),
            m,
        }
    }

    #[inline]
    fn get(&self, r: usize, i: usize) -> Vec3 {
        let b = 3 * r * self.m + (i - self.cols.0);
        Vec3::new(self.v[b], self.v[b + self.m], self.v[b + 2 * self.m])
    }
}

/// Cast band `band`'s pixels inside `rect` through `caster`, returning the work done.
fn cast_band(
    caster: Caster,
    table: &RayTable,
    rect: &Rect,
    band: usize,
    px: &mut BandPixels,
) -> Counters {
    let rows = px.rows.prim.len() / px.rows.width;
    let jb = band * caster.band_rows();
    // The band's rows inside the rectangle, as offsets 0..rows.
    let (ra, rb) = (
        rect.j0.max(jb) - jb,
        rect.j1.min(jb + rows).saturating_sub(jb),
    );
    if ra >= rb || rect.i0 >= rect.i1 {
        return Counters::default();
    }
    let dirs = BandDirs::new(table, jb, (ra, rb), (rect.i0, rect.i1));
    match caster {
        Caster::Scalar(accel) => cast_rays(accel, &dirs, px),
        Caster::Packet(b) => cast_packets(|p| b.intersect(p), b.normals(), &dirs, px),
        Caster::KdPacket(k) => cast_packets(|p| k.intersect(p), k.normals(), &dirs, px),
        Caster::Tile(t) => cast_tiles(t, &dirs, px),
    }
}

/// The band's rays one at a time through the structure's own traversal.
fn cast_rays(accel: &dyn Accel, dirs: &BandDirs, px: &mut BandPixels) -> Counters {
    let ((ra, rb), (i0, i1)) = (dirs.rows, dirs.cols);
    let mut total = Counters::default();
    for r in ra..rb {
        for i in i0..i1 {
            let d = dirs.get(r, i);
            let mut c = Counters::default();
            let hit = accel.intersect(&Ray::new(dirs.eye, d), &mut c);
            total.add(&c);
            px.put(r, i, d, hit, c.work());
        }
    }
    total
}

/// The band's rays in packets of 4 x 2 pixels through `trace`, shaded from the structure's
/// unit `normals`; lanes outside the band's rows or columns carry no ray.
fn cast_packets(
    trace: impl Fn(&Packet) -> crate::accel::packet::PacketHits,
    normals: &[Vec3],
    dirs: &BandDirs,
    px: &mut BandPixels,
) -> Counters {
    debug_assert_eq!(normals.len(), px.tris.len(), "the structure's triangles");
    let ((ra, rb), (i0, i1)) = (dirs.rows, dirs.cols);
    let mut total = Counters::default();
    let pixel = |i: usize, l: usize| (ra + l / 4, i + l % 4);
    for i in (i0..i1).step_by(4) {
        let mut p = Packet::empty(dirs.eye);
        for l in 0..LANES {
            let (r, x) = pixel(i, l);
            if r < rb && x < i1 {
                p.set(l, dirs.get(r, x));
            }
        }
        let res = trace(&p);
        for l in (0..LANES).filter(|&l| p.has(l)) {
            let (r, x) = pixel(i, l);
            let c = res.counters(l);
            total.add(&c);
            let k = r * px.rows.width + x;
            px.rows.put_unit(k, normals, p.dir(l), res.hit(l), c.work());
        }
    }
    total
}

/// The band's rays in tiles of [`TILE`] x [`TILE`] pixels (the band's rows) through `tb`;
/// lanes outside the band's rows or columns carry no ray.
fn cast_tiles(tb: &TileBvh, dirs: &BandDirs, px: &mut BandPixels) -> Counters {
    let ((ra, rb), (i0, i1)) = (dirs.rows, dirs.cols);
    let mut total = Counters::default();
    let pixel = |i: usize, l: usize| (l / TILE, i + l % TILE);
    for i in (i0..i1).step_by(TILE) {
        let mut t = Tile::empty(dirs.eye);
        for r in ra..rb {
            for x in i..(i + TILE).min(i1) {
                t.set(r * TILE + x - i, dirs.get(r, x));
            }
        }
        let res = tb.intersect(&t);
        for l in (0..TILE * TILE).filter(|&l| t.has(l)) {
            let (r, x) = pixel(i, l);
            let c = res.counters(l);
            total.add(&c);
            px.put(r, x, t.dir(l), res.hit(l), c.work());
        }
    }
    total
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
                let a = render_interruptible(
                    &bvh,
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
