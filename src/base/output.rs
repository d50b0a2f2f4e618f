//! What a frame produces on any unit, and the writers for it: the shaded PNG, `--prim-out`
//! and `--depth-out` (`.npy`), and the `--cost-out` heat map.

use crate::base::error::{Error, Result};
use crate::base::geom::{Hit, Triangle, Vec3, MISS};
use npyz::WriterBuilder;
use std::path::Path;

/// One rendered frame, row-major with row 0 at the top (pixel (i, j) at `j * width + i`).
#[derive(Clone, Debug)]
pub struct Frame {
    pub width: u32,
    pub height: u32,
    /// Closest primitive id per pixel, [`MISS`] for a miss.
    pub prim: Vec<u32>,
    /// Distance `t` along the normalised ray, `inf` for a miss.
    pub depth: Vec<f32>,
    /// Per-pixel work: nodes/voxels visited plus triangle tests (CPU) or loop iterations (GPU).
    pub cost: Vec<u32>,
    /// Shaded colour, RGBA8.
    pub rgba: Vec<u8>,
}

impl Frame {
    /// A `width` x `height` frame of misses (black, no work), every page of every buffer
    /// written: a zeroed allocation would take its page faults on first write, inside
    /// whatever is timed next.
    pub fn blank(width: u32, height: u32) -> Frame {
        let n = width as usize * height as usize;
        #[allow(clippy::slow_vector_initialization)]
        let cost = {
            let mut c = Vec::with_capacity(n);
            c.resize(n, 0u32);
            c
        };
        Frame {
            width,
            height,
            prim: vec![MISS; n],
            depth: vec![f32::INFINITY; n],
            cost,
            rgba: [0u8, 0, 0, 255].repeat(n),
        }
    }

    /// A `width` x `height` frame with no pixels (every buffer empty): a GPU frame that was
    /// not read back (`GpuOptions::read_back`).
    pub fn unread(width: u32, height: u32) -> Frame {
        Frame {
            width,
            height,
            prim: Vec::new(),
            depth: Vec::new(),
            cost: Vec::new(),
            rgba: Vec::new(),
        }
    }

    pub fn pixels(&self) -> usize {
        self.width as usize * self.height as usize
    }

    pub fn hits(&self) -> usize {
        self.prim.iter().filter(|&&p| p != MISS).count()
    }

    /// Rows `rows` of the frame in bands of `band` rows (the last may be shorter), each band
    /// its four buffers' slices, for threads to write in parallel: `(band index, rows)`.
    pub fn par_bands(
        &mut self,
        rows: std::ops::Range<usize>,
        band: usize,
    ) -> impl rayon::iter::IndexedParallelIterator<Item = (usize, Rows<'_>)> {
        use rayon::prelude::*;
        let w = self.width as usize;
        let (a, b, len) = (rows.start * w, rows.end * w, band * w);
        self.prim[a..b]
            .par_chunks_mut(len)
            .zip(self.depth[a..b].par_chunks_mut(len))
            .zip(self.cost[a..b].par_chunks_mut(len))
            .zip(self.rgba[a * 4..b * 4].par_chunks_mut(len * 4))
            .map(move |(((prim, depth), cost), rgba)| Rows {
                width: w,
                prim,
                depth,
                cost,
                rgba,
            })
            .enumerate()
    }
}

/// Some rows of a [`Frame`], its four buffers' slices of them ([`Frame::par_bands`]).
pub struct Rows<'f> {
    pub width: usize,
    pub prim: &'f mut [u32],
    pub depth: &'f mut [f32],
    pub cost: &'f mut [u32],
    pub rgba: &'f mut [u8],
}

impl Rows<'_> {
    /// Pixel `k` of the rows: its work, and its hit (a miss leaves the pixel as it is)
    /// shaded by the head light along `d` ([`shade`] of its triangle in `tris`).
    #[inline]
    pub fn put(&mut self, k: usize, tris: &[Triangle], d: Vec3, hit: Option<Hit>, work: u64) {
        self.cost[k] = work.min(u32::MAX as u64) as u32;
        if let Some(hit) = hit {
            self.prim[k] = hit.prim;
            self.depth[k] = hit.t;
            self.rgba[k * 4..k * 4 + 3].fill(shade(&tris[hit.prim as usize], d));
        }
    }
}

impl Rows<'_> {
    /// [`Rows::put`] with the scene's unit geometric normals given by primitive id
    /// (`normals[p]` = `tris[p].normal().normalize()`, as [`unit_normals`] makes them): the
    /// same bytes, without the normal's cross product and square root per hit.
    #[inline]
    pub fn put_unit(&mut self, k: usize, normals: &[Vec3], d: Vec3, hit: Option<Hit>, work: u64) {
        self.cost[k] = work.min(u32::MAX as u64) as u32;
        if let Some(hit) = hit {
            self.prim[k] = hit.prim;
            self.depth[k] = hit.t;
            self.rgba[k * 4..k * 4 + 3].fill(headlight(normals[hit.prim as usize].dot(d)));
        }
    }
}

/// Each triangle's unit geometric normal, by primitive id, as [`shade`] computes it.
pub fn unit_normals(tris: &[Triangle]) -> Vec<Vec3> {
    tris.iter().map(|t| t.normal().normalize()).collect()
}

/// The flat head-light shade of a hit: `0.15 + 0.85 |cos|` between the ray and the
/// geometric normal, as an 8-bit grey level. Misses are black. Shared by every unit so
/// that images compare pixel for pixel.
pub fn headlight(cos: f32) -> u8 {
    let s = 0.15 + 0.85 * cos.abs().min(1.0);
    (s * 255.0 + 0.5) as u8
}

/// The head-light shade of `tri` seen along the ray direction `d`: [`headlight`] of its
/// unit geometric normal against `d`, as every CPU frame, upscaled frame and the reference's
/// shading compute it.
pub fn shade(tri: &Triangle, d: Vec3) -> u8 {
    headlight(tri.normal().normalize().dot(d))
}

/// A file that cannot be written is the user's to fix (a path, a permission, a full disk):
/// an input error naming it.
fn io_err(path: &Path, e: impl std::fmt::Display) -> Error {
    Error::input(format!("{}: cannot write: {e}", path.display()))
}

pub fn write_png(path: &Path, frame: &Frame) -> Result<()> {
    image::save_buffer(
        path,
        &frame.rgba,
        frame.width,
        frame.height,
        image::ExtendedColorType::Rgba8,
    )
    .map_err(|e| io_err(path, e))
}

fn write_npy<T: npyz::Serialize + npyz::AutoSerialize + Copy>(
    path: &Path,
    data: &[T],
    w: u32,
    h: u32,
) -> Result<()> {
    let file = std::fs::File::create(path).map_err(|e| io_err(path, e))?;
    let mut out = std::io::BufWriter::new(file);
    let mut writer = npyz::WriteOptions::new()
        .default_dtype()
        .shape(&[h as u64, w as u64])
        .writer(&mut out)
        .begin_nd()
        .map_err(|e| io_err(path, e))?;
    writer
        .extend(data.iter().copied())
        .map_err(|e| io_err(path, e))?;
    writer.finish().map_err(|e| io_err(path, e))
}

/// `--prim-out`: uint32, shape (H, W), 0xFFFFFFFF on a miss.
pub fn write_prim_npy(path: &Path, frame: &Frame) -> Result<()> {
    write_npy(path, &frame.prim, frame.width, frame.height)
}

/// `--depth-out`: float32, shape (H, W), inf on a miss; in the user's units, `scale` per
/// unit of the frame's (a power of two: exact, see `Mesh::scale`).
pub fn write_depth_npy(path: &Path, frame: &Frame, scale: f64) -> Result<()> {
    if scale == 1.0 {
        return write_npy(path, &frame.depth, frame.width, frame.height);
    }
    let depth: Vec<f32> = frame
        .depth
        .iter()
        .map(|&t| (t as f64 * scale) as f32)
        .collect();
    write_npy(path, &depth, frame.width, frame.height)
}

/// Read a (H, W) `.npy` written by the writers above (or by the Embree reference script).
pub fn read_npy<T: npyz::Deserialize>(path: &Path) -> Result<(Vec<T>, Vec<u64>)> {
    crate::base::system::regular_file(path)?;
    let bytes =
        std::fs::read(path).map_err(|e| Error::input(format!("{}: {e}", path.display())))?;
    let npy = npyz::NpyFile::new(&bytes[..])
        .map_err(|e| Error::input(format!("{}: not a .npy file: {e}", path.display())))?;
    let shape = npy.shape().to_vec();
    let data = npy
        .into_vec::<T>()
        .map_err(|e| Error::input(format!("{}: unexpected contents: {e}", path.display())))?;
    Ok((data, shape))
}

/// Colour ramp for cost maps: black, blue, magenta, orange, yellow, white as `x` goes 0..1.
pub fn heat(x: f32) -> [u8; 3] {
    const STOPS: [[f32; 3]; 6] = [
        [0.0, 0.0, 0.0],
        [0.1, 0.1, 0.8],
        [0.8, 0.1, 0.7],
        [1.0, 0.5, 0.0],
        [1.0, 0.9, 0.1],
        [1.0, 1.0, 1.0],
    ];
    let x = x.clamp(0.0, 1.0) * (STOPS.len() - 1) as f32;
    let k = (x.floor() as usize).min(STOPS.len() - 2);
    let f = x - k as f32;
    let mut c = [0u8; 3];
    for (ch, out) in c.iter_mut().enumerate() {
        let v = STOPS[k][ch] * (1.0 - f) + STOPS[k + 1][ch] * f;
        *out = (v * 255.0 + 0.5) as u8;
    }
    c
}

/// Height in pixels of the scale bar drawn under a cost map.
pub const COST_BAR: u32 = 12;

/// `--cost-out`: the per-pixel work as a heat map scaled to `max` (the frame's maximum when
/// `None`), with a colour bar under the image that runs from 0 at the left to `max` at the
/// right. Returns the maximum used, which the caller prints as the map's scale.
pub fn write_cost_png(path: &Path, frame: &Frame, max: Option<u32>) -> Result<u32> {
    let max = max
        .unwrap_or_else(|| frame.cost.iter().copied().max().unwrap_or(0))
        .max(1);
    let (w, h) = (frame.width, frame.height);
    let mut img = image::RgbImage::new(w, h + COST_BAR);
    for (k, &c) in frame.cost.iter().enumerate() {
        let (i, j) = (k as u32 % w, k as u32 / w);
        img.put_pixel(i, j, image::Rgb(heat(c as f32 / max as f32)));
    }
    for i in 0..w {
        let col = heat((i as f32 + 0.5) / w as f32);
        for j in h + 2..h + COST_BAR {
            img.put_pixel(i, j, image::Rgb(col));
        }
    }
    img.save(path).map_err(|e| io_err(path, e))?;
    Ok(max)
}
