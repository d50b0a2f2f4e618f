//! The OpenGL raster baseline (the thesis' "OpenGL" row, its seventh configuration): the
//! mesh's active triangles drawn as ordinary triangles with a depth buffer, through a
//! perspective projection whose frustum is exactly the ray caster's: pixel (i, j)'s centre
//! projects to the ray through it (src/base/camera.rs), so the two differ only where
//! rasterisation rules and the depth buffer's resolution decide differently from the ray
//! caster, at triangle edges and near-coincident surfaces.
//!
//! Each vertex carries its triangle's primitive id (a `uint` attribute, exact at any size)
//! and unit normal (flat), so the fragment shader writes the same hit record as the ray
//! caster's result (distance from the eye to the interpolated point, primitive id in the
//! index coding of [`crate::gpu::layout::texels`]: the thesis' float below 2^24 triangles,
//! bits from there on) and the same head-light grey.
//! The cost map is the depth complexity: every fragment rasterised, counted in a second,
//! untimed draw with additive blending: into R32F where float targets blend
//! ([`GlInfo::float_blend`]), else through the stencil buffer into RGBA8 (see
//! `depth_complexity`), the same counts up to 65,279 fragments a pixel.

use super::context::{FrameClock, GlInfo};
use super::gl::{gl_check, quad};
use super::layout::texels::IndexCoding;
use super::program::Value;
use super::programs::{
    Programs, ATTR_NORMAL, ATTR_POS, ATTR_PRIM, RASTER, RASTER_COUNT, RASTER_COUNT_BITS, U_EYE,
    U_MVP,
};
use super::readback::{assemble, read_f32, read_rgba8, timed_read_back};
use super::record::{miss_record, RASTER_COLOR, RASTER_HIT};
use super::targets::Targets;
use super::GpuFrame;
use crate::base::camera::RayGen;
use crate::base::error::{Error, Result};
use crate::base::output::Frame;
use crate::scene::Mesh;
use glam::{DMat4, DVec3, DVec4};
use glow::HasContext;

/// Bytes per vertex: position (3 x f32), primitive id (u32), normal (3 x f32).
const STRIDE: i32 = 28;

/// The mesh's triangles in a vertex buffer.
pub struct RasterMesh {
    pub vao: glow::VertexArray,
    pub vbo: glow::Buffer,
    pub vertices: i32,
}

impl RasterMesh {
    pub fn upload(gl: &glow::Context, mesh: &Mesh) -> Result<RasterMesh> {
        // Vertices are counted by a GLint.
        if mesh.active.len() > i32::MAX as usize / 3 {
            return Err(Error::unavailable(format!(
                "raster: {} triangles are more vertices than one draw call takes ({} triangles at most)",
                mesh.active.len(),
                i32::MAX / 3
            )));
        }
        let mut bytes: Vec<u8> = Vec::with_capacity(mesh.active.len() * 3 * STRIDE as usize);
        // Descending primitive ids with GL_LEQUAL: of two fragments at exactly the same
        // depth (duplicated triangles) the smaller id, drawn later, wins, as the ray
        // casters break ties.
        for &id in mesh.active.iter().rev() {
            let t = &mesh.tris[id as usize];
            let n = t.normal().normalize();
            for v in &t.v {
                for c in v.to_array() {
                    bytes.extend_from_slice(&c.to_ne_bytes());
                }
                bytes.extend_from_slice(&id.to_ne_bytes());
                for c in n.to_array() {
                    bytes.extend_from_slice(&c.to_ne_bytes());
                }
            }
        }
        // SAFETY: buffer set-up on the current context; the layout matches raster.vert.
        unsafe {
            let vao = gl
                .create_vertex_array()
                .map_err(|e| Error::other(format!("cannot create a vertex array: {e}")))?;
            let vbo = gl
                .create_buffer()
                .map_err(|e| Error::other(format!("cannot create a vertex buffer: {e}")))?;
            gl.bind_vertex_array(Some(vao));
            gl.bind_buffer(glow::ARRAY_BUFFER, Some(vbo));
            gl.buffer_data_u8_slice(glow::ARRAY_BUFFER, &bytes, glow::STATIC_DRAW);
            gl.enable_vertex_attrib_array(ATTR_POS);
            gl.vertex_attrib_pointer_f32(ATTR_POS, 3, glow::FLOAT, false, STRIDE, 0);
            gl.enable_vertex_attrib_array(ATTR_PRIM);
            gl.vertex_attrib_pointer_i32(ATTR_PRIM, 1, glow::UNSIGNED_INT, STRIDE, 12);
            gl.enable_vertex_attrib_array(ATTR_NORMAL);
            gl.vertex_attrib_pointer_f32(ATTR_NORMAL, 3, glow::FLOAT, false, STRIDE, 16);
            gl.bind_vertex_array(None);
            gl.bind_buffer(glow::ARRAY_BUFFER, None);
            Ok(RasterMesh {
                vao,
                vbo,
                vertices: (mesh.active.len() * 3) as i32,
            })
        }
    }

    /// # Safety
    /// The objects must belong to `gl`.
    pub unsafe fn delete(&self, gl: &glow::Context) {
        unsafe {
            gl.delete_vertex_array(self.vao);
            gl.delete_buffer(self.vbo);
        }
    }
}

/// The view-projection matrix of the camera convention, and the near and far planes chosen
/// to enclose `mesh`'s box.
pub fn view_projection(cam: &RayGen, mesh: &Mesh) -> DMat4 {
    let (r, u, f, e) = (cam.right, cam.up2, cam.forward, cam.eye64);
    // Camera space: x along right, y along up2, looking down -z (z = -forward).
    let view = DMat4::from_cols(
        DVec4::new(r.x, u.x, -f.x, 0.0),
        DVec4::new(r.y, u.y, -f.y, 0.0),
        DVec4::new(r.z, u.z, -f.z, 0.0),
        DVec4::new(-r.dot(e), -u.dot(e), f.dot(e), 1.0),
    );
    let b = mesh.bounds;
    let (lo, hi) = (b.min.as_dvec3(), b.max.as_dvec3());
    let mut zmin = f64::INFINITY;
    let mut zmax = f64::NEG_INFINITY;
    for k in 0..8 {
        let c = DVec3::new(
            if k & 1 == 0 { lo.x } else { hi.x },
            if k & 2 == 0 { lo.y } else { hi.y },
            if k & 4 == 0 { lo.z } else { hi.z },
        );
        let z = f.dot(c - e);
        zmin = zmin.min(z);
        zmax = zmax.max(z);
    }
    let far = (zmax * 1.01).max(1e-6);
    let near = if zmin > 0.0 {
        (zmin * 0.99).max(far * 1e-6)
    } else {
        far * 1e-4
    };
    let aspect = cam.width as f64 / cam.height as f64;
    let fy = 1.0 / cam.tan_half;
    let proj = DMat4::from_cols(
        DVec4::new(fy / aspect, 0.0, 0.0, 0.0),
        DVec4::new(0.0, fy, 0.0, 0.0),
        DVec4::new(0.0, 0.0, (far + near) / (near - far), -1.0),
        DVec4::new(0.0, 0.0, 2.0 * far * near / (near - far), 0.0),
    );
    proj * view
}

/// Draw one raster frame, its primitive ids written in `coding`; read it back (and make
/// its cost map) where `read_back` says.
#[allow(clippy::too_many_arguments)]
pub fn draw(
    gl: &glow::Context,
    info: &GlInfo,
    progs: &mut Programs,
    t: &Targets,
    (rm, mesh): (&RasterMesh, &Mesh),
    cam: &RayGen,
    coding: IndexCoding,
    read_back: bool,
) -> Result<GpuFrame> {
    let (w, h) = (t.width, t.height);
    let mvp = view_projection(cam, mesh);
    let m: Vec<f32> = mvp.to_cols_array().iter().map(|&x| x as f32).collect();
    let m: [f32; 16] = m.try_into().expect("16 entries");
    progs.set_coding(coding);
    progs.get(gl, info, &RASTER)?;
    progs.get(gl, info, &RASTER_COUNT)?;
    // SAFETY: objects of this context; the programs were built above.
    unsafe {
        let clock = FrameClock::start(gl, info);
        gl.viewport(0, 0, w as i32, h as i32);
        gl.bind_framebuffer(glow::DRAW_FRAMEBUFFER, Some(t.raster_fbo));
        gl.draw_buffers(&[glow::COLOR_ATTACHMENT0, glow::COLOR_ATTACHMENT1]);
        gl.disable(glow::STENCIL_TEST);
        gl.disable(glow::BLEND);
        gl.disable(glow::CULL_FACE);
        gl.color_mask(true, true, true, true);
        gl.depth_mask(true);
        gl.clear_buffer_f32_slice(glow::COLOR, RASTER_HIT as u32, &miss_record(coding));
        gl.clear_buffer_f32_slice(glow::COLOR, RASTER_COLOR as u32, &[0.0, 0.0, 0.0, 1.0]);
        gl.clear_buffer_f32_slice(glow::DEPTH, 0, &[1.0]);
        gl.enable(glow::DEPTH_TEST);
        gl.depth_func(glow::LEQUAL);
        let p = progs.get(gl, info, &RASTER)?;
        p.use_(gl);
        p.set(gl, U_MVP, Value::Mat4(&m))?;
        p.set(gl, U_EYE, Value::Vec3(cam.eye.to_array()))?;
        gl.bind_vertex_array(Some(rm.vao));
        gl.draw_arrays(glow::TRIANGLES, 0, rm.vertices);
        gl.disable(glow::DEPTH_TEST);
        let (wall_ms, gpu_ms) = clock.stop(gl);
        gl_check(gl, "the raster baseline")?;
        let (frame, readback_ms) = match read_back {
            true => timed_read_back(|| read_frame(gl, info, progs, t, (rm, &m), coding))?,
            false => (Frame::unread(w, h), 0.0),
        };
        gl.bind_vertex_array(None);
        gl.bind_framebuffer(glow::DRAW_FRAMEBUFFER, None);
        Ok(GpuFrame {
            frame,
            read_back,
            passes: 1,
            idle_passes: 0,
            pass_splits: 0,
            unfinished: 0,
            unfinished_px: Vec::new(),
            gpu_ms,
            wall_ms,
            readback_ms,
            pass_times: None,
        })
    }
}

/// The raster frame read back for the checks: its hit records and grey levels, and its
/// cost map from [`depth_complexity`], assembled.
///
/// # Safety
/// Called by [`draw`] after its timed draw, with its GL state, the vertex array of `rm`
/// bound.
unsafe fn read_frame(
    gl: &glow::Context,
    info: &GlInfo,
    progs: &mut Programs,
    t: &Targets,
    (rm, m): (&RasterMesh, &[f32; 16]),
    coding: IndexCoding,
) -> Result<Frame> {
    let (w, h) = (t.width, t.height);
    unsafe {
        let count = depth_complexity(gl, info, progs, t, rm, m)?;
        let hit = glow::COLOR_ATTACHMENT0 + RASTER_HIT as u32;
        let color = glow::COLOR_ATTACHMENT0 + RASTER_COLOR as u32;
        let result = read_f32(gl, t.raster_fbo, hit, w, h, 4);
        let shade = read_rgba8(gl, t.raster_fbo, color, w, h);
        gl_check(gl, "reading back the raster baseline")?;
        Ok(assemble((w, h), &result, &shade, Some(&count), coding))
    }
}

/// Untimed, for the cost map: every fragment rasterised with the view-projection `m`,
/// counted per pixel by additive blending (read back, GL rows bottom-up): into the R32F
/// count target where float targets blend, else [`count_without_float_blend`].
///
/// # Safety
/// Called by [`draw`] with its GL state, the vertex array of `rm` bound.
unsafe fn depth_complexity(
    gl: &glow::Context,
    info: &GlInfo,
    progs: &mut Programs,
    t: &Targets,
    rm: &RasterMesh,
    m: &[f32; 16],
) -> Result<Vec<f32>> {
    unsafe {
        gl.bind_framebuffer(glow::DRAW_FRAMEBUFFER, Some(t.count_fbo));
        gl.clear_buffer_f32_slice(glow::COLOR, 0, &[0.0; 4]);
        gl.enable(glow::BLEND);
        let p = progs.get(gl, info, &RASTER_COUNT)?;
        p.use_(gl);
        p.set(gl, U_MVP, Value::Mat4(m))?;
        if !info.float_blend {
            return count_without_float_blend(gl, info, progs, t, rm);
        }
        gl.blend_func(glow::ONE, glow::ONE);
        gl.draw_arrays(glow::TRIANGLES, 0, rm.vertices);
        gl.disable(glow::BLEND);
        gl.bind_vertex_array(None);
        gl.bind_framebuffer(glow::DRAW_FRAMEBUFFER, None);
        Ok(read_f32(
            gl,
            t.count_fbo,
            glow::COLOR_ATTACHMENT0,
            t.width,
            t.height,
            1,
        ))
    }
}

/// The count where float targets do not blend (OpenGL ES without `GL_EXT_float_blend`),
/// exact below 65,280 fragments a pixel with what OpenGL ES 3.0 always has (RGBA8 blending,
/// an 8-bit stencil buffer). The RGBA8 count target's layout: red = count / 256 and green
/// = count mod 256, each as a byte (v / 255); blue and alpha 0.
///
/// 1. Every fragment increments the stencil value, wrapping (`GL_INCR_WRAP`), and the one
///    that finds it at 255 (the wrap) also adds 1/255 to red: red counts the wraps.
/// 2. Eight screen-aligned quads copy the stencil value's bits into green: quad b passes
///    the stencil test where bit b is set and adds 2^b/255 (`glsl/raster_count_bits.frag`).
///
/// A pixel with red at 255 has 65,280 or more fragments; its count is capped there, with a
/// warning.
///
/// # Safety
/// Called by [`depth_complexity`] with the count framebuffer bound, blending on and the
/// count program in use on the vertex array of `rm`.
unsafe fn count_without_float_blend(
    gl: &glow::Context,
    info: &GlInfo,
    progs: &mut Programs,
    t: &Targets,
    rm: &RasterMesh,
) -> Result<Vec<f32>> {
    unsafe {
        gl.stencil_mask(0xFF);
        gl.clear_buffer_i32_slice(glow::STENCIL, 0, &[0]);
        gl.enable(glow::STENCIL_TEST);
        gl.blend_func(glow::CONSTANT_COLOR, glow::ONE);
        // 1. The wraps into red.
        gl.stencil_func(glow::EQUAL, 255, 0xFF);
        gl.stencil_op(glow::INCR_WRAP, glow::INCR_WRAP, glow::INCR_WRAP);
        gl.color_mask(true, false, false, false);
        gl.blend_color(1.0 / 255.0, 0.0, 0.0, 0.0);
        gl.draw_arrays(glow::TRIANGLES, 0, rm.vertices);
        // 2. The stencil value's bits into green.
        gl.stencil_op(glow::KEEP, glow::KEEP, glow::KEEP);
        gl.stencil_mask(0x00);
        gl.color_mask(false, true, false, false);
        let p = progs.get(gl, info, &RASTER_COUNT_BITS)?;
        p.use_(gl);
        for b in 0..8 {
            gl.stencil_func(glow::EQUAL, 1 << b, 1 << b);
            gl.blend_color(0.0, (1 << b) as f32 / 255.0, 0.0, 0.0);
            quad(gl, progs.vao);
        }
        gl.color_mask(true, true, true, true);
        gl.stencil_mask(0xFF);
        gl.disable(glow::STENCIL_TEST);
        gl.disable(glow::BLEND);
        gl.bind_vertex_array(None);
        gl.bind_framebuffer(glow::DRAW_FRAMEBUFFER, None);
        let bytes = read_rgba8(gl, t.count_fbo, glow::COLOR_ATTACHMENT0, t.width, t.height);
        Ok(counts_from_rgba8(&bytes))
    }
}

/// The counts of an RGBA8 count target (red = count / 256, green = count mod 256).
fn counts_from_rgba8(bytes: &[u8]) -> Vec<f32> {
    let capped = bytes.chunks(4).filter(|px| px[0] == 255).count();
    if capped > 0 {
        log::warn!(
            "raster cost map: {capped} pixels have 65,280 or more fragments, counted as that many (no float blending here)"
        );
    }
    bytes
        .chunks(4)
        .map(|px| (px[0] as u32 * 256 + px[1] as u32) as f32)
        .collect()
}

#[cfg(test)]
mod tests {
    use super::counts_from_rgba8;

    #[test]
    fn rgba8_counts_are_wraps_times_256_plus_the_low_byte() {
        let px = [0, 0, 0, 0, 0, 7, 0, 0, 1, 0, 0, 0, 3, 255, 0, 0];
        assert_eq!(counts_from_rgba8(&px), vec![0.0, 7.0, 256.0, 1023.0]);
    }
}
