//! OpenGL textures: formats, creation with nearest filtering, uploads of RGBA32F data
//! (the layouts of [`super::layout`] hold no GL; they are uploaded here).

use super::layout::texels::{as_bytes, check_fits, TexLayout, Texels};
use crate::base::error::{Error, Result};
use glow::HasContext;

/// An uploaded RGBA32F texture (nearest filtering, read with `texelFetch`).
pub struct GlTexture {
    pub tex: glow::Texture,
    pub width: u32,
    pub height: u32,
}

impl GlTexture {
    /// Upload `texels` as a `layout.width`-wide RGBA32F texture, checking the size against
    /// `max_size` (`GL_MAX_TEXTURE_SIZE`).
    pub fn upload(
        gl: &glow::Context,
        texels: &Texels,
        layout: TexLayout,
        max_size: u32,
        what: &str,
    ) -> Result<GlTexture> {
        let rows = layout.rows(texels.len());
        check_fits(texels.len(), layout, max_size, what)?;
        let width = layout.width as usize;
        // The full rows straight from `texels`, the last one padded with zeros (no copy of
        // the whole texture: at millions of texels that would double the peak memory).
        let full = texels.len() / width;
        let mut last: Vec<f32> = texels.data[full * width..].as_flattened().to_vec();
        last.resize(width * 4, 0.0);
        // SAFETY: `full` rows of `width` texels, then one row of `width` texels, within the
        // `width` x `rows` texture created here.
        unsafe {
            let tex = new_texture(gl, layout.width, rows, RGBA32F, None)
                .map_err(|e| Error::other(format!("{what}: cannot create a texture: {e}")))?;
            if full > 0 {
                let head = texels.data[..full * width].as_flattened();
                write_rows(gl, tex, (layout.width, 0, full as u32), head);
            }
            if (full as u32) < rows {
                write_rows(gl, tex, (layout.width, full as u32, 1), &last);
            }
            let err = gl.get_error();
            if err != glow::NO_ERROR {
                gl.delete_texture(tex);
                let texture = format!("a {} x {rows} RGBA32F texture", layout.width);
                if err == glow::OUT_OF_MEMORY {
                    let gib = (rows as usize * width * 16) as f64 / (1u64 << 30) as f64;
                    return Err(Error::unavailable(format!(
                        "{what}: the GL driver cannot hold {texture} ({gib:.2} GiB; GL_OUT_OF_MEMORY: more than the driver holds in one texture)"
                    )));
                }
                return Err(Error::other(format!(
                    "{what}: uploading {texture} failed (GL error 0x{err:04x})"
                )));
            }
            Ok(GlTexture {
                tex,
                width: layout.width,
                height: rows,
            })
        }
    }

    /// # Safety
    /// The texture must belong to `gl` and not be used afterwards.
    pub unsafe fn delete(&self, gl: &glow::Context) {
        unsafe { gl.delete_texture(self.tex) };
    }
}

/// Overwrite the whole of the `w` x `h` RGBA32F texture `tex` with `data` (rows from the
/// bottom, as GL stores them).
///
/// # Safety
/// `tex` must be a `w` x `h` RGBA32F texture of the current context.
pub unsafe fn write_rgba32f(gl: &glow::Context, tex: glow::Texture, w: u32, h: u32, data: &[f32]) {
    unsafe { write_rows(gl, tex, (w, 0, h), data) }
}

/// Overwrite rows `y0 .. y0 + h` of the `w`-wide RGBA32F texture `tex` with `data`.
///
/// # Safety
/// `tex` must be an RGBA32F texture of the current context `w` wide with at least `y0 + h`
/// rows; `data` holds `w` x `h` texels.
pub unsafe fn write_rows(
    gl: &glow::Context,
    tex: glow::Texture,
    (w, y0, h): (u32, u32, u32),
    data: &[f32],
) {
    debug_assert_eq!(data.len(), w as usize * h as usize * 4);
    unsafe {
        gl.bind_texture(glow::TEXTURE_2D, Some(tex));
        gl.pixel_store_i32(glow::UNPACK_ALIGNMENT, 4);
        gl.tex_sub_image_2d(
            glow::TEXTURE_2D,
            0,
            0,
            y0 as i32,
            w as i32,
            h as i32,
            glow::RGBA,
            glow::FLOAT,
            glow::PixelUnpackData::Slice(Some(as_bytes(data))),
        );
        gl.bind_texture(glow::TEXTURE_2D, None);
    }
}

/// A texture format: internal format, pixel format and component type.
#[derive(Clone, Copy, Debug)]
pub struct TexFormat {
    pub internal: u32,
    pub format: u32,
    pub ty: u32,
}

/// Four float32 channels: the data textures and the passes' float render targets.
pub const RGBA32F: TexFormat = TexFormat {
    internal: glow::RGBA32F,
    format: glow::RGBA,
    ty: glow::FLOAT,
};

/// Create a `w` x `h` 2D texture of `f` with nearest filtering ([`set_nearest`]), holding
/// `data` (rows from the bottom) or undefined texels; the error is the driver's.
///
/// # Safety
/// `data`, when given, must hold `w` x `h` texels of `f`; the current context's.
pub unsafe fn new_texture(
    gl: &glow::Context,
    w: u32,
    h: u32,
    f: TexFormat,
    data: Option<&[u8]>,
) -> std::result::Result<glow::Texture, String> {
    unsafe {
        let tex = gl.create_texture()?;
        gl.bind_texture(glow::TEXTURE_2D, Some(tex));
        set_nearest(gl);
        gl.pixel_store_i32(glow::UNPACK_ALIGNMENT, 4);
        gl.tex_image_2d(
            glow::TEXTURE_2D,
            0,
            f.internal as i32,
            w as i32,
            h as i32,
            0,
            f.format,
            f.ty,
            glow::PixelUnpackData::Slice(data),
        );
        gl.bind_texture(glow::TEXTURE_2D, None);
        Ok(tex)
    }
}

/// Nearest filtering and edge clamping on the bound 2D texture (texelFetch ignores both, but
/// a texture must be complete to be read at all).
///
/// # Safety
/// A 2D texture must be bound on the current context.
pub unsafe fn set_nearest(gl: &glow::Context) {
    unsafe {
        gl.tex_parameter_i32(
            glow::TEXTURE_2D,
            glow::TEXTURE_MIN_FILTER,
            glow::NEAREST as i32,
        );
        gl.tex_parameter_i32(
            glow::TEXTURE_2D,
            glow::TEXTURE_MAG_FILTER,
            glow::NEAREST as i32,
        );
        gl.tex_parameter_i32(
            glow::TEXTURE_2D,
            glow::TEXTURE_WRAP_S,
            glow::CLAMP_TO_EDGE as i32,
        );
        gl.tex_parameter_i32(
            glow::TEXTURE_2D,
            glow::TEXTURE_WRAP_T,
            glow::CLAMP_TO_EDGE as i32,
        );
        gl.tex_parameter_i32(glow::TEXTURE_2D, glow::TEXTURE_MAX_LEVEL, 0);
    }
}
