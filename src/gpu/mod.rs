//! The GPU unit: an OpenGL context through EGL (headless) and the thesis' multipass
//! fragment-shader ray caster (sections 2.3, 3.3, 4.x.3), plus the OpenGL raster baseline.

use crate::accel::{bvh::Bvh, grid::Grid, kdtree::KdTree};
use crate::camera::RayGen;
use crate::error::{Error, Result};
use crate::output::Frame;
use crate::scene::Mesh;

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
    pub frame: Frame,
    pub passes: u32,
    pub unfinished: u64,
    pub gpu_ms: Option<f64>,
    pub wall_ms: f64,
}

/// A GL context and the data uploaded for the scenes it has seen.
pub struct GpuSession {
    _private: (),
}

impl GpuSession {
    /// Open a headless context (EGL device platform, surfaceless).
    pub fn open() -> Result<GpuSession> {
        Err(Error::unavailable("the GPU unit is not built yet"))
    }

    /// "OpenGL 4.5 (Core Profile) Mesa ..., llvmpipe ...": the renderer every report names.
    pub fn renderer(&self) -> String {
        String::new()
    }

    pub fn render(
        &mut self,
        _mesh: &Mesh,
        _target: GpuTarget<'_>,
        _cam: &RayGen,
        _opts: &GpuOptions,
    ) -> Result<GpuFrame> {
        Err(Error::unavailable("the GPU unit is not built yet"))
    }
}
