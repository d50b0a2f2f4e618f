//! The render targets of one image size and their framebuffers: the ray textures, the two
//! ping-pong sets and the result record of the fragment pipeline, the shade target, the
//! depth-stencil buffer, and the raster baseline's depth buffer and cost map.

use super::context::GlInfo;
use super::record::{OUT_HIT, OUT_RESULT, OUT_STATE0, OUT_STATE1, RASTER_COLOR, RASTER_HIT};
use super::texture::{new_texture, TexFormat, RGBA32F};
use crate::base::error::{Error, Result};
use glow::HasContext;

/// The render targets for one image size.
pub struct Targets {
    pub width: u32,
    pub height: u32,
    /// Indexed by `RAY_O`, `RAY_D`, `RAY_INV`.
    pub rays: [glow::Texture; 3],
    pub ray_fbo: glow::Framebuffer,
    /// Ping-pong sets: hit record, state 0, state 1.
    pub sets: [[glow::Texture; 3]; 2],
    pub result: glow::Texture,
    pub depth_stencil: glow::Renderbuffer,
    /// `trace_fbo[k]` writes result + set k (+ the stencil buffer), attachments `OUT_*`.
    pub trace_fbo: [glow::Framebuffer; 2],
    pub mark_fbo: glow::Framebuffer,
    pub shade: glow::Texture,
    pub shade_fbo: glow::Framebuffer,
    /// The raster baseline's depth buffer and framebuffers (result + shade as colour).
    pub raster_depth: glow::Renderbuffer,
    pub raster_fbo: glow::Framebuffer,
    /// The raster cost map: R32F (a count per pixel) where [`GlInfo::float_blend`], else
    /// RGBA8 (count / 256 in red, count mod 256 in green, each / 255), its framebuffer then
    /// with the stencil buffer too (`raster::depth_complexity`).
    pub count: glow::Texture,
    pub count_fbo: glow::Framebuffer,
}

pub const RGBA8: TexFormat = TexFormat {
    internal: glow::RGBA8,
    format: glow::RGBA,
    ty: glow::UNSIGNED_BYTE,
};
pub const R32F: TexFormat = TexFormat {
    internal: glow::R32F,
    format: glow::RED,
    ty: glow::FLOAT,
};

/// # Safety
/// Object creation on the current context.
pub(crate) unsafe fn new_target(
    gl: &glow::Context,
    w: u32,
    h: u32,
    f: TexFormat,
) -> Result<glow::Texture> {
    unsafe { new_texture(gl, w, h, f, None) }
        .map_err(|e| Error::other(format!("cannot create a render target: {e}")))
}

/// # Safety
/// Object creation on the current context; `colors` and `depth` of one size.
pub(crate) unsafe fn new_fbo(
    gl: &glow::Context,
    colors: &[glow::Texture],
    depth: Option<(u32, glow::Renderbuffer)>,
    what: &str,
) -> Result<glow::Framebuffer> {
    unsafe {
        let f = gl
            .create_framebuffer()
            .map_err(|e| Error::other(format!("cannot create a framebuffer: {e}")))?;
        gl.bind_framebuffer(glow::FRAMEBUFFER, Some(f));
        for (k, &t) in colors.iter().enumerate() {
            gl.framebuffer_texture_2d(
                glow::FRAMEBUFFER,
                glow::COLOR_ATTACHMENT0 + k as u32,
                glow::TEXTURE_2D,
                Some(t),
                0,
            );
        }
        if let Some((attachment, rb)) = depth {
            gl.framebuffer_renderbuffer(
                glow::FRAMEBUFFER,
                attachment,
                glow::RENDERBUFFER,
                Some(rb),
            );
        }
        if colors.is_empty() {
            // glDrawBuffers, not glDrawBuffer: OpenGL ES has only the former.
            gl.draw_buffers(&[glow::NONE]);
            gl.read_buffer(glow::NONE);
        } else {
            gl.draw_buffers(&color_attachments(colors.len()));
        }
        let status = gl.check_framebuffer_status(glow::FRAMEBUFFER);
        gl.bind_framebuffer(glow::FRAMEBUFFER, None);
        if status != glow::FRAMEBUFFER_COMPLETE {
            gl.delete_framebuffer(f);
            return Err(Error::unavailable(format!(
                "the {what} framebuffer is incomplete on this GPU (status 0x{status:04x}): float (RGBA32F) render targets are needed"
            )));
        }
        Ok(f)
    }
}

/// Colour attachments 0 .. n.
pub(crate) fn color_attachments(n: usize) -> Vec<u32> {
    (0..n as u32).map(|k| glow::COLOR_ATTACHMENT0 + k).collect()
}

/// # Safety
/// Object creation on the current context.
unsafe fn new_rb(gl: &glow::Context, format: u32, w: u32, h: u32) -> Result<glow::Renderbuffer> {
    unsafe {
        let rb = gl
            .create_renderbuffer()
            .map_err(|e| Error::other(format!("cannot create a renderbuffer: {e}")))?;
        gl.bind_renderbuffer(glow::RENDERBUFFER, Some(rb));
        gl.renderbuffer_storage(glow::RENDERBUFFER, format, w as i32, h as i32);
        gl.bind_renderbuffer(glow::RENDERBUFFER, None);
        Ok(rb)
    }
}

/// The colour attachments of a traversal framebuffer, in `OUT_*` order.
fn trace_outputs(result: glow::Texture, set: [glow::Texture; 3]) -> [glow::Texture; 4] {
    let mut out = [result; 4];
    out[OUT_RESULT] = result;
    out[OUT_HIT] = set[0];
    out[OUT_STATE0] = set[1];
    out[OUT_STATE1] = set[2];
    out
}

impl Targets {
    pub fn new(gl: &glow::Context, info: &GlInfo, w: u32, h: u32) -> Result<Targets> {
        info.check_image(w, h)?;
        // SAFETY: object creation on the current context; sizes checked above.
        unsafe {
            let f32tex = |gl: &glow::Context| new_target(gl, w, h, RGBA32F);
            let three = |gl: &glow::Context| -> Result<[glow::Texture; 3]> {
                Ok([f32tex(gl)?, f32tex(gl)?, f32tex(gl)?])
            };
            let rays = three(gl)?;
            let sets = [three(gl)?, three(gl)?];
            let result = f32tex(gl)?;
            let shade = new_target(gl, w, h, RGBA8)?;
            // The raster cost map: R32F where float targets blend, else RGBA8 with the
            // stencil buffer (the layout in src/gpu/raster.rs, `depth_complexity`).
            let count = new_target(gl, w, h, if info.float_blend { R32F } else { RGBA8 })?;
            let depth_stencil = new_rb(gl, glow::DEPTH24_STENCIL8, w, h)?;
            let raster_depth = new_rb(gl, glow::DEPTH_COMPONENT32F, w, h)?;
            let ds = Some((glow::DEPTH_STENCIL_ATTACHMENT, depth_stencil));
            let trace = |k: usize| new_fbo(gl, &trace_outputs(result, sets[k]), ds, "traversal");
            Ok(Targets {
                width: w,
                height: h,
                rays,
                ray_fbo: new_fbo(gl, &rays, None, "ray generation")?,
                sets,
                result,
                depth_stencil,
                trace_fbo: [trace(0)?, trace(1)?],
                mark_fbo: new_fbo(gl, &[], ds, "stencil")?,
                shade,
                shade_fbo: new_fbo(gl, &[shade], None, "shading")?,
                raster_depth,
                raster_fbo: new_fbo(
                    gl,
                    &raster_outputs(result, shade),
                    Some((glow::DEPTH_ATTACHMENT, raster_depth)),
                    "raster",
                )?,
                count,
                count_fbo: new_fbo(
                    gl,
                    &[count],
                    if info.float_blend { None } else { ds },
                    "raster cost",
                )?,
            })
        }
    }

    /// # Safety
    /// The objects must belong to `gl`.
    pub unsafe fn delete(&self, gl: &glow::Context) {
        unsafe {
            for f in [
                self.ray_fbo,
                self.trace_fbo[0],
                self.trace_fbo[1],
                self.mark_fbo,
                self.shade_fbo,
                self.raster_fbo,
                self.count_fbo,
            ] {
                gl.delete_framebuffer(f);
            }
            for t in self.rays.iter().chain(self.sets.iter().flatten()) {
                gl.delete_texture(*t);
            }
            for t in [self.result, self.shade, self.count] {
                gl.delete_texture(t);
            }
            gl.delete_renderbuffer(self.depth_stencil);
            gl.delete_renderbuffer(self.raster_depth);
        }
    }
}

/// The colour attachments of the raster framebuffer, in `RASTER_*` order.
fn raster_outputs(result: glow::Texture, shade: glow::Texture) -> [glow::Texture; 2] {
    let mut out = [result; 2];
    out[RASTER_HIT] = result;
    out[RASTER_COLOR] = shade;
    out
}
