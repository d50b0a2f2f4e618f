//! What [`super::GpuSession`] uploads for one structure: each layout's packing
//! (src/gpu/layout) turned into GL textures ([`StructTex`]), what a traversal pass binds
//! from them ([`StructTex::trace_data`]), the [`Key`] the session's cache keys them by,
//! and the texel counts checked against `GL_MAX_TEXTURE_SIZE` before anything is packed.

use super::layout::texels::{IndexCoding, TexLayout, Texels, TriTexels, U_TRI};
use super::layout::{bvh, bvh_ordered, grid, kd, naive};
use super::program::Value;
use super::programs::{self, TraceData};
use super::texture::GlTexture;
use super::{GpuTarget, KdTraversal};
use crate::base::error::Result;
use crate::scene::Mesh;

/// What the session's cache keys a structure's textures by (with the mesh's triangle
/// array and the texture width): which layout, whether indices are stored as bits, and the
/// structure's identity ([`crate::accel::StructId`], unique in the process, so no frame hashes the
/// structure's arrays), or for the naive caster a hash of the mesh's active triangles.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Key {
    layout: u8,
    index_bits: bool,
    what: u64,
}

/// The key of what `target` (the ordered BVH layout with `bvh_ordered`, indices as bits
/// with `index_bits`) packs from `mesh`.
pub fn key(mesh: &Mesh, target: &GpuTarget<'_>, (bvh_ordered, index_bits): (bool, bool)) -> Key {
    let (layout, what) = match target {
        GpuTarget::Naive => (1, active_hash(&mesh.active)),
        GpuTarget::Grid(g) => (2, g.id().get()),
        GpuTarget::Kd(k) => (3, k.id().get()),
        GpuTarget::Bvh(b) if bvh_ordered => (6, b.id().get()),
        GpuTarget::Bvh(b) => (4, b.id().get()),
        GpuTarget::Raster => (5, 0),
    };
    Key {
        layout,
        index_bits,
        what,
    }
}

/// FNV-1a over the active triangle ids and their count (a mesh's active list is a small
/// part of a naive frame's work).
fn active_hash(active: &[u32]) -> u64 {
    let word = |h: u64, w: u32| (h ^ w as u64).wrapping_mul(0x0000_0100_0000_01b3);
    let h = active
        .iter()
        .fold(0xcbf2_9ce4_8422_2325, |h, &w| word(h, w));
    word(h, active.len() as u32)
}

/// The texel count of each data texture `target` uploads (the layouts' sizes, computed
/// without packing), for the size check before upload.
pub fn texel_counts(mesh: &Mesh, target: &GpuTarget<'_>) -> Vec<(&'static str, usize)> {
    match target {
        GpuTarget::Naive => vec![("naive triangles", mesh.active.len())],
        GpuTarget::Grid(g) => vec![
            ("grid cells", g.cell_start.len().saturating_sub(1)),
            ("grid triangles", g.cell_tris.len()),
        ],
        GpuTarget::Kd(k) => vec![
            ("kd-tree nodes", k.nodes.len()),
            ("kd-tree triangles", k.leaf_tris.len()),
        ],
        // One texel per inner node and per leaf triangle (Figure 4-13).
        GpuTarget::Bvh(b) => vec![(
            "bvh",
            b.nodes
                .iter()
                .map(|n| if n.is_leaf() { n.count as usize } else { 1 })
                .sum(),
        )],
        GpuTarget::Raster => Vec::new(),
    }
}

/// Uploaded textures of one structure.
pub enum StructTex {
    Naive {
        tris: [GlTexture; 3],
        count: i32,
    },
    Grid {
        cells: GlTexture,
        tris: [GlTexture; 3],
        min: [f32; 3],
        max: [f32; 3],
        voxel: [f32; 3],
        res: [i32; 3],
    },
    Kd {
        nodes: GlTexture,
        tris: [GlTexture; 3],
        min: [f32; 3],
        max: [f32; 3],
    },
    Bvh {
        tex: [GlTexture; 3],
        count: i32,
    },
    /// The octant-threaded layout of the nearer-child-first walk
    /// (src/gpu/layout/bvh_ordered.rs).
    BvhOrdered {
        tex: [GlTexture; 3],
        count: i32,
    },
}

/// Uploads the packed textures of one structure, `layout.width` wide, checked against the
/// GL limit `max_size`.
pub struct Uploader<'a> {
    pub gl: &'a glow::Context,
    pub layout: TexLayout,
    pub max_size: u32,
}

impl Uploader<'_> {
    pub fn upload(&self, t: &Texels, what: &str) -> Result<GlTexture> {
        GlTexture::upload(self.gl, t, self.layout, self.max_size, what)
    }

    fn upload3(&self, t: &[Texels; 3], what: &str) -> Result<[GlTexture; 3]> {
        Ok([
            self.upload(&t[0], what)?,
            self.upload(&t[1], what)?,
            self.upload(&t[2], what)?,
        ])
    }

    fn upload_tris(&self, t: &TriTexels, what: &str) -> Result<[GlTexture; 3]> {
        self.upload3(&t.v, what)
    }

    /// Pack `target` over `mesh` (the ordered BVH layout with `bvh_ordered`, every index as
    /// bits with `index_bits`) and upload it; the textures and the index coding they use.
    pub fn structure(
        &self,
        mesh: &Mesh,
        target: &GpuTarget<'_>,
        (bvh_ordered, index_bits): (bool, bool),
    ) -> Result<(StructTex, IndexCoding)> {
        let bits = index_bits;
        Ok(match target {
            GpuTarget::Naive => {
                let p = naive::pack_with(mesh, bits)?;
                let t = StructTex::Naive {
                    count: p.tris.len() as i32,
                    tris: self.upload_tris(&p.tris, "naive triangles")?,
                };
                (t, p.tris.coding)
            }
            GpuTarget::Grid(g) => {
                let p = grid::pack_with(g, &mesh.tris, bits)?;
                let t = StructTex::Grid {
                    cells: self.upload(&p.cells, "grid cells")?,
                    tris: self.upload_tris(&p.tris, "grid triangles")?,
                    min: p.min.to_array(),
                    max: p.max.to_array(),
                    voxel: p.voxel.to_array(),
                    res: p.res.map(|r| r as i32),
                };
                (t, p.tris.coding)
            }
            GpuTarget::Kd(k) => {
                let p = kd::pack_with(k, &mesh.tris, bits)?;
                let t = StructTex::Kd {
                    nodes: self.upload(&p.nodes, "kd-tree nodes")?,
                    tris: self.upload_tris(&p.tris, "kd-tree triangles")?,
                    min: p.min.to_array(),
                    max: p.max.to_array(),
                };
                (t, p.tris.coding)
            }
            GpuTarget::Bvh(b) if bvh_ordered => {
                let p = bvh_ordered::pack_with(b, &mesh.tris, bits)?;
                let t = StructTex::BvhOrdered {
                    count: p.count as i32,
                    tex: self.upload3(&p.tex, "bvh threads")?,
                };
                (t, p.coding)
            }
            GpuTarget::Bvh(b) => {
                let p = bvh::pack_with(b, &mesh.tris, bits)?;
                let t = StructTex::Bvh {
                    count: p.count() as i32,
                    tex: self.upload3(&p.tex, "bvh")?,
                };
                (t, p.coding)
            }
            GpuTarget::Raster => unreachable!("the raster baseline uploads no structure"),
        })
    }
}

/// The triangle textures bound to their samplers.
fn tri_textures(
    tris: &[GlTexture; 3],
) -> impl Iterator<Item = (super::program::Uniform, &GlTexture)> {
    U_TRI.into_iter().zip(tris)
}

impl StructTex {
    /// What the traversal pass of this structure binds (the Kd-tree's with `kd`), its
    /// integers stored as `coding`.
    pub fn trace_data(&self, kd: KdTraversal, coding: IndexCoding) -> TraceData<'_> {
        match self {
            StructTex::Naive { tris, count } => TraceData {
                pass: &programs::TRACE_NAIVE,
                coding,
                textures: tri_textures(tris).collect(),
                values: vec![(naive::U_TRI_COUNT, Value::I32(*count))],
            },
            StructTex::Grid {
                cells,
                tris,
                min,
                max,
                voxel,
                res,
            } => TraceData {
                pass: &programs::TRACE_GRID,
                coding,
                textures: std::iter::once((grid::U_GRID_CELLS, cells))
                    .chain(tri_textures(tris))
                    .collect(),
                values: vec![
                    (grid::U_GRID_MIN, Value::Vec3(*min)),
                    (grid::U_GRID_MAX, Value::Vec3(*max)),
                    (grid::U_GRID_VOXEL, Value::Vec3(*voxel)),
                    (grid::U_GRID_RES, Value::IVec3(*res)),
                ],
            },
            StructTex::Kd {
                nodes,
                tris,
                min,
                max,
            } => TraceData {
                // The same node texels under either state machine.
                pass: match kd {
                    KdTraversal::Restart => &programs::TRACE_KD,
                    KdTraversal::ShortStack => &programs::TRACE_KD_SHORTSTACK,
                },
                coding,
                textures: std::iter::once((kd::U_KD_NODES, nodes))
                    .chain(tri_textures(tris))
                    .collect(),
                values: vec![
                    (kd::U_KD_MIN, Value::Vec3(*min)),
                    (kd::U_KD_MAX, Value::Vec3(*max)),
                ],
            },
            // The ordered BVH has the escape-index layout, once per octant.
            StructTex::Bvh { tex, count } | StructTex::BvhOrdered { tex, count } => TraceData {
                pass: if matches!(self, StructTex::Bvh { .. }) {
                    &programs::TRACE_BVH
                } else {
                    &programs::TRACE_BVH_ORDERED
                },
                coding,
                textures: bvh::U_BVH.into_iter().zip(tex).collect(),
                values: vec![(bvh::U_BVH_COUNT, Value::I32(*count))],
            },
        }
    }

    /// Every texture, for deleting them.
    pub fn textures(&self) -> Vec<&GlTexture> {
        match self {
            StructTex::Naive { tris, .. } => tris.iter().collect(),
            StructTex::Grid { cells, tris, .. } => {
                std::iter::once(cells).chain(tris.iter()).collect()
            }
            StructTex::Kd { nodes, tris, .. } => {
                std::iter::once(nodes).chain(tris.iter()).collect()
            }
            StructTex::Bvh { tex, .. } | StructTex::BvhOrdered { tex, .. } => tex.iter().collect(),
        }
    }
}
