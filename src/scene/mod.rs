//! Scenes: triangle meshes loaded from OBJ or PLY files, and the thesis' five built-in
//! scenes (section 5.1).
//!
//! A [`Mesh`] keeps every triangle in file order; a triangle's index in `tris` is its
//! primitive id everywhere (CPU, GPU, `--prim-out`). Zero-area triangles keep their id but
//! are listed in `active` only if they have area, and every structure is built over
//! `active` alone.

pub mod builtin;
pub mod load;
pub mod soup;

use crate::base::error::{Error, Result};
use crate::base::geom::{Aabb, Triangle};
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
}

impl Mesh {
    /// Assemble a mesh, dropping zero-area triangles from `active` (with a warning naming how
    /// many). Fails when no triangle has area. Coordinates must already be finite: the
    /// loaders check that element by element so that they can name the line.
    pub fn new(
        name: impl Into<String>,
        source: impl Into<String>,
        tris: Vec<Triangle>,
    ) -> Result<Mesh> {
        let name = name.into();
        let source = source.into();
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
        })
    }

    pub fn degenerate(&self) -> usize {
        self.tris.len() - self.active.len()
    }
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
    for t in mesh.tris.iter() {
        for v in &t.v {
            writeln!(w, "v {} {} {}", v.x, v.y, v.z).map_err(err)?;
        }
    }
    for k in 0..mesh.tris.len() {
        writeln!(w, "f {} {} {}", 3 * k + 1, 3 * k + 2, 3 * k + 3).map_err(err)?;
    }
    w.flush().map_err(err)
}
