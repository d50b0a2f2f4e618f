//! Scenes: triangle meshes loaded from OBJ or PLY files, and the thesis' five built-in
//! scenes (section 5.1).
//!
//! A [`Mesh`] keeps every triangle in file order; a triangle's index in `tris` is its
//! primitive id everywhere (CPU, GPU, `--prim-out`). Zero-area triangles keep their id but
//! are listed in `active` only if they have area, and every structure is built over
//! `active` alone.

pub mod builtin;
pub mod load;
pub mod quantize;
pub mod soup;

use crate::base::error::{Error, Result};
use crate::base::geom::{exponent, pow2, Aabb, Triangle};
use std::sync::Arc;

#[derive(Clone, Debug)]
pub struct Mesh {
    /// Short name: the built-in scene name or the file stem.
    pub name: String,
    /// Where it came from: a path, or a description of the built-in scene and its credit.
    pub source: String,
    /// Every triangle in file order (fan-triangulated polygons: (v0, vk, vk+1)).
    pub tris: Arc<[Triangle]>,
    /// Ids of the triangles with non-zero area, ascending: what the structures are built over.
    pub active: Vec<u32>,
    /// Bounds of the active triangles.
    pub bounds: Aabb,
    /// The user's units per unit of `tris`: a power of two, 1 unless the file's coordinates
    /// reach outside [`UNSCALED`] (see [`Mesh::new`]).
    pub scale: f64,
}

/// Largest coordinates (in absolute value) within which a mesh is kept as given:
/// `2^-20 ..= 2^20`. Every built-in scene and any mesh of ordinary size lies within, so their
/// structures and images are exactly the thesis'. Inside this range the ray-triangle tests'
/// products of up to three coordinates (2^60) stay far from float32's limits (2^±126).
pub const UNSCALED: (f32, f32) = (1.0 / (1 << 20) as f32, (1 << 20) as f32);

impl Mesh {
    /// Assemble a mesh, dropping zero-area triangles from `active` (with a warning naming how
    /// many). Fails when no triangle has area. Coordinates must already be finite: the
    /// loaders check that element by element so that they can name the line.
    ///
    /// A mesh whose largest coordinate lies outside [`UNSCALED`] (a model in metres of a
    /// molecule or of a galaxy) is rescaled by the power of two that brings that coordinate
    /// into [1, 2). Scaling by a power of two is exact in floating point, so its triangles
    /// keep their shape bit for bit (apart from coordinates below 2^-126, which float32
    /// itself already held only approximately) and every unit casts the same primitives as
    /// at unit size; [`Mesh::scale`] turns distances back into the user's units.
    pub fn new(
        name: impl Into<String>,
        source: impl Into<String>,
        mut tris: Vec<Triangle>,
    ) -> Result<Mesh> {
        let name = name.into();
        let source = source.into();
        let scale = rescale(&mut tris);
        let mut active = Vec::with_capacity(tris.len());
        let mut bounds = Aabb::EMPTY;
        for (k, t) in tris.iter().enumerate() {
            if !t.is_degenerate() {
                active.push(k as u32);
                bounds = bounds.union(&t.bounds());
            }
        }
        let degenerate = tris.len() - active.len();
        if active.is_empty() {
            return Err(Error::input(format!(
                "{source}: the mesh has no triangles with area ({} triangles, {degenerate} of zero area)",
                tris.len()
            )));
        }
        if tris.len() > u32::MAX as usize - 1 {
            return Err(Error::input(format!(
                "{source}: {} triangles is more than wattcast can number",
                tris.len()
            )));
        }
        if degenerate > 0 {
            log::warn!(
                "{source}: {degenerate} of {} triangles have zero area and are kept out of every structure",
                tris.len()
            );
        }
        Ok(Mesh {
            name,
            source,
            tris: tris.into(),
            active,
            bounds,
            scale,
        })
    }

    /// A distance along a ray of this mesh (a `t`), in the user's units.
    pub fn user_distance(&self, t: f32) -> f32 {
        (t as f64 * self.scale) as f32
    }

    /// A point in the user's units (a camera position), in the mesh's own.
    pub fn from_user(&self, p: glam::DVec3) -> glam::DVec3 {
        p / self.scale
    }

    pub fn degenerate(&self) -> usize {
        self.tris.len() - self.active.len()
    }
}

/// Scale `tris` by a power of two when their largest coordinate lies outside [`UNSCALED`],
/// and return the user's units per unit of the result (1 when left as they are).
fn rescale(tris: &mut [Triangle]) -> f64 {
    let m = tris
        .iter()
        .flat_map(|t| t.v)
        .map(|v| v.abs().max_element())
        .filter(|m| m.is_finite())
        .fold(0.0f32, f32::max);
    if m == 0.0 || (UNSCALED.0..=UNSCALED.1).contains(&m) {
        return 1.0;
    }
    let k = exponent(m);
    let s = -k;
    let (a, b) = (pow2(s / 2), pow2(s - s / 2));
    for t in tris.iter_mut() {
        for v in &mut t.v {
            *v = *v * a * b;
        }
    }
    2f64.powi(k)
}

/// Resolve `--scene`: a built-in name (see [`builtin::NAMES`]) or a path to a `.obj` or
/// `.ply` file.
pub fn resolve(spec: &str) -> Result<Mesh> {
    if let Some(m) = builtin::load(spec)? {
        return Ok(m);
    }
    let path = std::path::Path::new(spec);
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(|e| e.to_ascii_lowercase());
    match ext.as_deref() {
        Some("obj") | Some("ply") => load::load_file(path),
        _ if !path.exists() => Err(Error::input(format!(
            "unknown scene '{spec}': not a built-in scene ({}) and not an existing .obj or .ply file",
            builtin::NAMES.join(", ")
        ))),
        _ => Err(Error::input(format!(
            "{spec}: unsupported file type (wattcast reads .obj and .ply)"
        ))),
    }
}

/// Write `mesh` as a Wavefront OBJ with one `v` line per triangle corner and one `f` line per
/// triangle, in primitive-id order (so the file numbers triangles exactly as the mesh does;
/// float32 values are written in their shortest exact form and read back bit for bit).
pub fn write_obj(mesh: &Mesh, path: &std::path::Path) -> Result<()> {
    use std::io::Write;
    let err = |e: std::io::Error| Error::other(format!("{}: cannot write: {e}", path.display()));
    let file = std::fs::File::create(path).map_err(err)?;
    let mut w = std::io::BufWriter::new(file);
    writeln!(
        w,
        "# {} ({} triangles): {}",
        mesh.name,
        mesh.tris.len(),
        mesh.source
    )
    .map_err(err)?;
    // In the user's units: scaling back by a power of two is exact.
    let s = mesh.scale as f32;
    for t in mesh.tris.iter() {
        for v in &t.v {
            let v = *v * s;
            writeln!(w, "v {} {} {}", v.x, v.y, v.z).map_err(err)?;
        }
    }
    for k in 0..mesh.tris.len() {
        writeln!(w, "f {} {} {}", 3 * k + 1, 3 * k + 2, 3 * k + 3).map_err(err)?;
    }
    w.flush().map_err(err)
}
