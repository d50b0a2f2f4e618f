//! The GPU unit: an OpenGL context through EGL (headless) and the thesis' multipass
//! fragment-shader ray caster (sections 2.3, 3.3, 4.x.3), plus the OpenGL raster baseline.
//!
//! - [`context`]: the EGL device, surfaceless context and what `wattcast info` prints.
//! - [`program`]: the GLSL sources of `glsl/`, includes, generated layout constants.
//! - [`textures`]: Equation 3-1 addressing and the triangle vertex textures; the
//!   structures' own layouts are in `src/accel/{grid,kdtree,bvh}/gpu.rs` and [`naive`].
//! - [`passes`]: ray generation, traversal passes with resume, masking and shading.
//! - [`raster`]: the raster baseline.
//!
//! [`GpuSession`] keeps what it uploads: the triangles, normals and vertex buffer of each
//! mesh (keyed by the mesh's triangle array, which the session holds on to) and the packed
//! textures of each structure (keyed by a hash of the structure's arrays), so repeated
//! frames and image sizes reuse them. Upload happens before a frame's clock starts.

pub mod context;
pub mod naive;
pub mod passes;
pub mod program;
pub mod raster;
pub mod textures;

use crate::accel::{bvh::Bvh, grid::Grid, kdtree::KdTree};
use crate::camera::RayGen;
use crate::error::{Error, Result};
use crate::geom::Triangle;
use crate::output::Frame;
use crate::scene::Mesh;
use context::GlContext;
pub use context::GlInfo;
use passes::{Programs, Targets, TraceData};
use raster::RasterMesh;
use std::sync::Arc;
use textures::{GlTexture, TexLayout, Texels, TriTexels};

/// What the GPU casts with.
pub enum GpuTarget<'a> {
    Naive,
    Grid(&'a Grid),
    Kd(&'a KdTree),
    Bvh(&'a Bvh),
    /// The OpenGL raster baseline: the mesh drawn as triangles with a depth buffer.
    Raster,
}

#[derive(Clone, Debug)]
pub struct GpuOptions {
    /// Maximum texture width for the data textures (Equation 3-1); default 4096.
    pub max_tex_width: u32,
    /// Loop iterations per traversal pass; default 2560 (the thesis' 256 x 10).
    pub iters_per_pass: u32,
    /// Upper bound on traversal passes per frame.
    pub max_passes: u32,
    /// `false` for `--no-resume`: one traversal pass only, as the thesis measured.
    pub resume: bool,
}

impl Default for GpuOptions {
    fn default() -> Self {
        GpuOptions {
            max_tex_width: 4096,
            iters_per_pass: 2560,
            max_passes: 10_000,
            resume: true,
        }
    }
}

/// One GPU frame and what it cost.
pub struct GpuFrame {
    /// Primitive ids, distances, the shaded image, and per-pixel loop iterations summed over
    /// passes (raster: fragments rasterised per pixel).
    pub frame: Frame,
    /// Traversal passes run (1 for the raster baseline).
    pub passes: u32,
    /// Rays still active after the last pass (cut off by `--no-resume` or `--max-passes`):
    /// their pixels hold the closest hit found so far, or a miss.
    pub unfinished: u64,
    /// GPU time of the frame's passes from a `GL_TIME_ELAPSED` query, where supported.
    pub gpu_ms: Option<f64>,
    /// Wall time from the first pass to a `glFinish` after the last (upload and read-back
    /// excluded).
    pub wall_ms: f64,
}

/// A cheap fingerprint of a structure's arrays (FNV-1a over 32-bit words).
struct Fingerprint(u64);

impl Fingerprint {
    fn new(tag: u32) -> Self {
        let mut f = Fingerprint(0xcbf2_9ce4_8422_2325);
        f.word(tag);
        f
    }
    fn word(&mut self, w: u32) {
        self.0 = (self.0 ^ w as u64).wrapping_mul(0x0000_0100_0000_01b3);
    }
    fn words(&mut self, ws: impl IntoIterator<Item = u32>) {
        let mut n = 0u32;
        for w in ws {
            self.word(w);
            n = n.wrapping_add(1);
        }
        self.word(n);
    }
    fn f32s(&mut self, v: &[f32]) {
        self.words(v.iter().map(|x| x.to_bits()));
    }
}

/// Uploaded textures of one structure.
enum StructTex {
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
}

impl StructTex {
    fn trace_data(&self) -> TraceData<'_> {
        let mut d = TraceData {
            program: "",
            textures: Vec::new(),
            ints: Vec::new(),
            ivec3s: Vec::new(),
            vec3s: Vec::new(),
            states: 1,
        };
        match self {
            StructTex::Naive { tris, count } => {
                d.program = "trace_naive.frag";
                d.textures = vec![
                    ("u_tri0", &tris[0]),
                    ("u_tri1", &tris[1]),
                    ("u_tri2", &tris[2]),
                ];
                d.ints.push(("u_tri_count", *count));
            }
            StructTex::Grid {
                cells,
                tris,
                min,
                max,
                voxel,
                res,
            } => {
                d.program = "trace_grid.frag";
                d.textures = vec![
                    ("u_grid_cells", cells),
                    ("u_tri0", &tris[0]),
                    ("u_tri1", &tris[1]),
                    ("u_tri2", &tris[2]),
                ];
                d.vec3s = vec![
                    ("u_grid_min", *min),
                    ("u_grid_max", *max),
                    ("u_grid_voxel", *voxel),
                ];
                d.ivec3s.push(("u_grid_res", *res));
                d.states = 2;
            }
            StructTex::Kd {
                nodes,
                tris,
                min,
                max,
            } => {
                d.program = "trace_kd.frag";
                d.textures = vec![
                    ("u_kd_nodes", nodes),
                    ("u_tri0", &tris[0]),
                    ("u_tri1", &tris[1]),
                    ("u_tri2", &tris[2]),
                ];
                d.vec3s = vec![("u_kd_min", *min), ("u_kd_max", *max)];
            }
            StructTex::Bvh { tex, count } => {
                d.program = "trace_bvh.frag";
                d.textures = vec![
                    ("u_bvh0", &tex[0]),
                    ("u_bvh1", &tex[1]),
                    ("u_bvh2", &tex[2]),
                ];
                d.ints.push(("u_bvh_count", *count));
            }
        }
        d
    }

    fn textures(&self) -> Vec<&GlTexture> {
        match self {
            StructTex::Naive { tris, .. } => tris.iter().collect(),
            StructTex::Grid { cells, tris, .. } => {
                std::iter::once(cells).chain(tris.iter()).collect()
            }
            StructTex::Kd { nodes, tris, .. } => {
                std::iter::once(nodes).chain(tris.iter()).collect()
            }
            StructTex::Bvh { tex, .. } => tex.iter().collect(),
        }
    }
}

/// A mesh's uploads, kept while the session holds its triangle array.
struct MeshEntry {
    tris: Arc<[Triangle]>,
    normals: GlTexture,
    raster: Option<RasterMesh>,
    layout: TexLayout,
    last_use: u64,
}

struct StructEntry {
    /// The mesh's triangles: held, so the array cannot be freed and its address reused.
    tris: Arc<[Triangle]>,
    key: (u64, u32),
    tex: StructTex,
    last_use: u64,
}

const MAX_MESHES: usize = 4;
const MAX_STRUCTS: usize = 8;

/// A GL context and the data uploaded for the scenes it has seen.
pub struct GpuSession {
    // Field order is drop order: GL objects are released in `Drop` before the context goes.
    progs: Programs,
    targets: Option<Targets>,
    meshes: Vec<MeshEntry>,
    structs: Vec<StructEntry>,
    clock: u64,
    ctx: GlContext,
}

impl GpuSession {
    /// Open a headless context (EGL device platform, surfaceless).
    pub fn open() -> Result<GpuSession> {
        let ctx = GlContext::open()?;
        let progs = Programs::new(&ctx.gl)?;
        Ok(GpuSession {
            progs,
            targets: None,
            meshes: Vec::new(),
            structs: Vec::new(),
            clock: 0,
            ctx,
        })
    }

    /// "OpenGL 4.5 (Core Profile) Mesa ..., llvmpipe ...": the renderer every report names.
    pub fn renderer(&self) -> String {
        let i = &self.ctx.info;
        format!("OpenGL {}, {}", i.gl_version, i.renderer)
    }

    /// Everything `wattcast info` prints (its `Display` is one line per item).
    pub fn info(&self) -> &GlInfo {
        &self.ctx.info
    }

    /// Compile every program of the GPU unit (a check; rendering compiles on first use).
    pub fn compile_all(&mut self) -> Result<()> {
        for (v, f) in passes::ALL_PROGRAMS {
            self.progs.get(&self.ctx.gl, &self.ctx.info, v, f)?;
        }
        Ok(())
    }

    /// Compile `text` in place of the GLSL file `frag` (e.g. "trace_kd.frag", includes and
    /// generated constants as usual): `Ok` or the driver's complaint with file names and
    /// lines. For shader development and the tests.
    pub fn check_glsl(&self, frag: &str, text: &str) -> Result<()> {
        self.progs.check(&self.ctx.gl, &self.ctx.info, frag, text)
    }

    /// The packed textures this session would upload for `target` (for the round-trip tests
    /// and for sizing reports); `None` for the raster baseline.
    pub fn texture_bytes(
        mesh: &Mesh,
        target: &GpuTarget<'_>,
        max_tex_width: u32,
    ) -> Result<Option<usize>> {
        let layout = TexLayout::new(max_tex_width)?;
        let tri = |t: &TriTexels| t.v.iter().map(|x| x.bytes(layout)).sum::<usize>();
        Ok(match target {
            GpuTarget::Naive => Some(tri(&naive::pack(mesh)?.tris)),
            GpuTarget::Grid(g) => {
                let p = crate::accel::grid::gpu::pack(g, &mesh.tris)?;
                Some(p.cells.bytes(layout) + tri(&p.tris))
            }
            GpuTarget::Kd(k) => {
                let p = crate::accel::kdtree::gpu::pack(k, &mesh.tris)?;
                Some(p.nodes.bytes(layout) + tri(&p.tris))
            }
            GpuTarget::Bvh(b) => {
                let p = crate::accel::bvh::gpu::pack(b, &mesh.tris)?;
                Some(p.tex.iter().map(|t| t.bytes(layout)).sum())
            }
            GpuTarget::Raster => None,
        })
    }

    /// Render one frame of `mesh` with `target` from `cam`.
    pub fn render(
        &mut self,
        mesh: &Mesh,
        target: GpuTarget<'_>,
        cam: &RayGen,
        opts: &GpuOptions,
    ) -> Result<GpuFrame> {
        if opts.iters_per_pass == 0 {
            return Err(Error::input("--iters-per-pass: must be at least 1"));
        }
        if opts.max_passes == 0 {
            return Err(Error::input("--max-passes: must be at least 1"));
        }
        let layout = TexLayout::new(opts.max_tex_width)?;
        let max = self.ctx.info.max_texture_size;
        if layout.width > max {
            return Err(Error::unavailable(format!(
                "--max-tex-width {}: this GPU's GL_MAX_TEXTURE_SIZE is {max}",
                layout.width
            )));
        }
        self.clock += 1;
        let raster = matches!(target, GpuTarget::Raster);
        let mi = self.mesh_entry(mesh, layout, raster)?;
        self.ensure_targets(cam.width, cam.height)?;
        let gl = &self.ctx.gl;
        let info = &self.ctx.info;
        let t = self.targets.as_ref().expect("targets were just made");
        if raster {
            let rm = self.meshes[mi]
                .raster
                .as_ref()
                .expect("raster mesh uploaded");
            return raster::draw(gl, info, &mut self.progs, t, rm, mesh, cam);
        }
        let si = self.struct_entry(mesh, &target, layout)?;
        let gl = &self.ctx.gl;
        let info = &self.ctx.info;
        let t = self.targets.as_ref().expect("targets were just made");
        let data = self.structs[si].tex.trace_data();
        passes::cast(
            gl,
            info,
            &mut self.progs,
            t,
            &data,
            &self.meshes[mi].normals,
            layout.width,
            cam,
            opts,
        )
    }

    fn ensure_targets(&mut self, w: u32, h: u32) -> Result<()> {
        if let Some(t) = &self.targets {
            if t.width == w && t.height == h {
                return Ok(());
            }
            // SAFETY: the targets belong to this context and are not used again.
            unsafe { t.delete(&self.ctx.gl) };
            self.targets = None;
        }
        self.targets = Some(Targets::new(&self.ctx.gl, &self.ctx.info, w, h)?);
        Ok(())
    }

    fn upload(&self, t: &Texels, layout: TexLayout, what: &str) -> Result<GlTexture> {
        GlTexture::upload(
            &self.ctx.gl,
            t,
            layout,
            self.ctx.info.max_texture_size,
            what,
        )
    }

    fn upload_tris(&self, t: &TriTexels, layout: TexLayout, what: &str) -> Result<[GlTexture; 3]> {
        Ok([
            self.upload(&t.v[0], layout, what)?,
            self.upload(&t.v[1], layout, what)?,
            self.upload(&t.v[2], layout, what)?,
        ])
    }

    fn mesh_entry(&mut self, mesh: &Mesh, layout: TexLayout, raster: bool) -> Result<usize> {
        let clock = self.clock;
        let pos = self
            .meshes
            .iter()
            .position(|m| Arc::ptr_eq(&m.tris, &mesh.tris) && m.layout == layout);
        let k = match pos {
            Some(k) => k,
            None => {
                if self.meshes.len() >= MAX_MESHES {
                    let old = (0..self.meshes.len())
                        .min_by_key(|&k| self.meshes[k].last_use)
                        .expect("not empty");
                    let m = self.meshes.swap_remove(old);
                    // SAFETY: objects of this context, dropped from the cache.
                    unsafe {
                        m.normals.delete(&self.ctx.gl);
                        if let Some(r) = &m.raster {
                            r.delete(&self.ctx.gl);
                        }
                    }
                }
                let normals =
                    self.upload(&textures::pack_normals(&mesh.tris)?, layout, "normals")?;
                self.meshes.push(MeshEntry {
                    tris: mesh.tris.clone(),
                    normals,
                    raster: None,
                    layout,
                    last_use: clock,
                });
                self.meshes.len() - 1
            }
        };
        self.meshes[k].last_use = clock;
        if raster && self.meshes[k].raster.is_none() {
            let rm = RasterMesh::upload(&self.ctx.gl, mesh)?;
            self.meshes[k].raster = Some(rm);
        }
        Ok(k)
    }

    fn struct_entry(
        &mut self,
        mesh: &Mesh,
        target: &GpuTarget<'_>,
        layout: TexLayout,
    ) -> Result<usize> {
        // The key: what the structure is and its arrays (and, compared apart, the mesh's
        // triangle array).
        let mut f = Fingerprint::new(match target {
            GpuTarget::Naive => 1,
            GpuTarget::Grid(_) => 2,
            GpuTarget::Kd(_) => 3,
            GpuTarget::Bvh(_) => 4,
            GpuTarget::Raster => 5,
        });
        f.word(mesh.tris.len() as u32);
        match target {
            GpuTarget::Naive => f.words(mesh.active.iter().copied()),
            GpuTarget::Grid(g) => {
                f.words(g.res);
                f.f32s(&[g.voxel.x, g.voxel.y, g.voxel.z]);
                f.f32s(&[
                    g.bounds.min.x,
                    g.bounds.min.y,
                    g.bounds.min.z,
                    g.bounds.max.x,
                    g.bounds.max.y,
                    g.bounds.max.z,
                ]);
                f.words(g.cell_start.iter().copied());
                f.words(g.cell_tris.iter().copied());
            }
            GpuTarget::Kd(k) => {
                f.words(
                    k.nodes
                        .iter()
                        .flat_map(|n| [n.split.to_bits(), n.axis, n.index, n.count]),
                );
                f.words(k.leaf_tris.iter().copied());
            }
            GpuTarget::Bvh(b) => {
                f.words(b.nodes.iter().flat_map(|n| {
                    [
                        n.bounds.min.x.to_bits(),
                        n.bounds.min.y.to_bits(),
                        n.bounds.min.z.to_bits(),
                        n.bounds.max.x.to_bits(),
                        n.bounds.max.y.to_bits(),
                        n.bounds.max.z.to_bits(),
                        n.index,
                        n.count,
                    ]
                }));
                f.words(b.prims.iter().copied());
            }
            GpuTarget::Raster => {}
        }
        let key = (f.0, layout.width);
        let clock = self.clock;
        if let Some(k) = self
            .structs
            .iter()
            .position(|s| s.key == key && Arc::ptr_eq(&s.tris, &mesh.tris))
        {
            self.structs[k].last_use = clock;
            return Ok(k);
        }
        let tex = match target {
            GpuTarget::Naive => {
                let p = naive::pack(mesh)?;
                StructTex::Naive {
                    count: p.tris.len() as i32,
                    tris: self.upload_tris(&p.tris, layout, "naive triangles")?,
                }
            }
            GpuTarget::Grid(g) => {
                let p = crate::accel::grid::gpu::pack(g, &mesh.tris)?;
                StructTex::Grid {
                    cells: self.upload(&p.cells, layout, "grid cells")?,
                    tris: self.upload_tris(&p.tris, layout, "grid triangles")?,
                    min: p.min.to_array(),
                    max: p.max.to_array(),
                    voxel: p.voxel.to_array(),
                    res: [p.res[0] as i32, p.res[1] as i32, p.res[2] as i32],
                }
            }
            GpuTarget::Kd(k) => {
                let p = crate::accel::kdtree::gpu::pack(k, &mesh.tris)?;
                StructTex::Kd {
                    nodes: self.upload(&p.nodes, layout, "kd-tree nodes")?,
                    tris: self.upload_tris(&p.tris, layout, "kd-tree triangles")?,
                    min: p.min.to_array(),
                    max: p.max.to_array(),
                }
            }
            GpuTarget::Bvh(b) => {
                let p = crate::accel::bvh::gpu::pack(b, &mesh.tris)?;
                StructTex::Bvh {
                    count: p.count() as i32,
                    tex: [
                        self.upload(&p.tex[0], layout, "bvh")?,
                        self.upload(&p.tex[1], layout, "bvh")?,
                        self.upload(&p.tex[2], layout, "bvh")?,
                    ],
                }
            }
            GpuTarget::Raster => unreachable!("the raster baseline uploads no structure"),
        };
        if self.structs.len() >= MAX_STRUCTS {
            let old = (0..self.structs.len())
                .min_by_key(|&k| self.structs[k].last_use)
                .expect("not empty");
            let s = self.structs.swap_remove(old);
            for t in s.tex.textures() {
                // SAFETY: objects of this context, dropped from the cache.
                unsafe { t.delete(&self.ctx.gl) };
            }
        }
        self.structs.push(StructEntry {
            tris: mesh.tris.clone(),
            key,
            tex,
            last_use: clock,
        });
        Ok(self.structs.len() - 1)
    }
}

impl Drop for GpuSession {
    fn drop(&mut self) {
        let gl = &self.ctx.gl;
        // SAFETY: every object belongs to this context, which is still current.
        unsafe {
            if let Some(t) = &self.targets {
                t.delete(gl);
            }
            for m in &self.meshes {
                m.normals.delete(gl);
                if let Some(r) = &m.raster {
                    r.delete(gl);
                }
            }
            for s in &self.structs {
                for t in s.tex.textures() {
                    t.delete(gl);
                }
            }
            self.progs.delete(gl);
        }
    }
}

/// Shared by the packing round-trip tests: meshes, rays, and the agreement rule.
#[cfg(test)]
pub(crate) mod testkit {
    use crate::camera::Camera;
    use crate::geom::{Hit, Ray};
    use crate::intersect::moller_trumbore;
    use crate::scene::Mesh;

    /// The coarse Stanford bunny shipped in `scenes/` and a few random soups.
    pub fn meshes() -> Vec<Mesh> {
        let path =
            std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/bun_zipper_res4.ply");
        let mut v =
            vec![crate::scene::load::load_file(&path).expect("scenes/bun_zipper_res4.ply loads")];
        for (seed, n, size) in [
            (11, 1, 0.5),
            (12, 2, 0.5),
            (13, 40, 0.3),
            (14, 600, 0.1),
            (15, 3000, 0.4),
        ] {
            v.push(crate::soup::soup(seed, n, size));
        }
        v
    }

    /// The primary rays of a 40 x 40 image from the default view and two turned views, and
    /// random rays through the unit cube.
    pub fn rays(mesh: &Mesh) -> Vec<Ray> {
        let mut rays = crate::soup::rays(7, 1500);
        for deg in [0.0, 33.0, 90.0] {
            let g = Camera::default_for(&mesh.bounds)
                .rotated(deg)
                .raygen(40, 40)
                .unwrap();
            for j in 0..40 {
                for i in 0..40 {
                    rays.push(g.ray(i, j));
                }
            }
        }
        rays
    }

    /// `want` and `got` agree: the same hit, or hits at exactly the same distance on two
    /// primitives that both really are hit there (a tie visited in another order).
    pub fn agree(mesh: &Mesh, ray: &Ray, want: Option<Hit>, got: Option<Hit>) -> bool {
        match (want, got) {
            (None, None) => true,
            (Some(w), Some(g)) if w == g => true,
            (Some(w), Some(g)) => {
                w.t == g.t && moller_trumbore(ray, &mesh.tris[g.prim as usize]) == Some(g.t)
            }
            _ => false,
        }
    }
}
