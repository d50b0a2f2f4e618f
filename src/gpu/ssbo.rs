//! Shader storage buffer copies of data textures, for the compute pipeline's buffer casts
//! (`CastFetch::Buffers` in `compute.rs`).
//!
//! Layout: a texture `W` texels wide and `H` high becomes a buffer of `W * H` RGBA32F
//! texels (`vec4` in GLSL's std430, 16 bytes each), texel `(x, y)` at element `y * W + x`:
//! by Equation 3-1's addressing ([`super::layout::texels`]) element `i` is the texture's
//! texel index `i`, so a buffer cast reads `buf[i]` where a texture cast reads
//! `texelFetch(tex, tex_addr(i), 0)`, the same 16 bytes. The copy runs on the GPU
//! (`glReadPixels` into a pixel pack buffer), once per texture.

use super::targets::new_fbo;
use super::texture::GlTexture;
use crate::base::error::{Error, Result};
use glow::HasContext;

/// The buffer copies made so far, by texture. A texture's name may be reused once it is
/// deleted, so the owner of the textures calls [`Buffers::forget`] whenever it deletes one.
#[derive(Default)]
pub struct Buffers {
    copies: Vec<(glow::Texture, glow::Buffer)>,
}

impl Buffers {
    /// The buffer copy of `tex`, made on first use.
    pub fn of(&mut self, gl: &glow::Context, tex: &GlTexture) -> Result<glow::Buffer> {
        if let Some(&(_, b)) = self.copies.iter().find(|(t, _)| *t == tex.tex) {
            return Ok(b);
        }
        // SAFETY: objects of the current context; the buffer is sized for the whole texture.
        let b = unsafe { copy(gl, tex)? };
        self.copies.push((tex.tex, b));
        Ok(b)
    }

    /// Delete every copy (a texture they copy is being deleted).
    ///
    /// # Safety
    /// The buffers must belong to `gl`.
    pub unsafe fn forget(&mut self, gl: &glow::Context) {
        for (_, b) in self.copies.drain(..) {
            unsafe { gl.delete_buffer(b) };
        }
    }
}

/// # Safety
/// `tex` belongs to the current context `gl`.
unsafe fn copy(gl: &glow::Context, tex: &GlTexture) -> Result<glow::Buffer> {
    let bytes = tex.width as usize * tex.height as usize * 16;
    let size = i32::try_from(bytes).map_err(|_| {
        Error::unavailable(format!(
            "a {} x {} data texture is too large for one shader storage buffer",
            tex.width, tex.height
        ))
    })?;
    unsafe {
        let fbo = new_fbo(gl, &[tex.tex], None, "a data texture's buffer copy")?;
        let buf = gl
            .create_buffer()
            .map_err(|e| Error::other(format!("cannot create a storage buffer: {e}")))?;
        gl.bind_buffer(glow::PIXEL_PACK_BUFFER, Some(buf));
        gl.buffer_data_size(glow::PIXEL_PACK_BUFFER, size, glow::STATIC_COPY);
        gl.bind_framebuffer(glow::READ_FRAMEBUFFER, Some(fbo));
        gl.read_buffer(glow::COLOR_ATTACHMENT0);
        gl.pixel_store_i32(glow::PACK_ALIGNMENT, 4);
        let (w, h) = (tex.width as i32, tex.height as i32);
        let at = glow::PixelPackData::BufferOffset(0);
        gl.read_pixels(0, 0, w, h, glow::RGBA, glow::FLOAT, at);
        gl.bind_framebuffer(glow::READ_FRAMEBUFFER, None);
        gl.bind_buffer(glow::PIXEL_PACK_BUFFER, None);
        gl.delete_framebuffer(fbo);
        let err = gl.get_error();
        if err != glow::NO_ERROR {
            gl.delete_buffer(buf);
            return Err(Error::other(format!(
                "copying a {w} x {h} data texture into a storage buffer failed (GL error 0x{err:04x})"
            )));
        }
        Ok(buf)
    }
}
