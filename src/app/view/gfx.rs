//! The viewer's GL resources, apart from its event loop: the glutin context and window
//! surface, the quad program (`glsl/view_quad.vert`, `glsl/view_quad.frag`), the texture
//! of the last ray-cast frame and the text overlays, and the tilt of Figure 2-2.

use crate::base::error::{Error, Result};
use glow::HasContext;
use glutin::config::{Config as GlConfigT, ConfigTemplateBuilder};
use glutin::context::{
    ContextApi, ContextAttributesBuilder, GlProfile, PossiblyCurrentContext, Version,
};
use glutin::display::{Display, DisplayApiPreference};
use glutin::prelude::*;
use glutin::surface::{Surface, SwapInterval, WindowSurface};
use glutin_winit::GlWindow;
use std::num::NonZeroU32;
use winit::dpi::PhysicalSize;
use winit::event_loop::ActiveEventLoop;
use winit::raw_window_handle::{HasDisplayHandle, HasWindowHandle};
use winit::window::Window;

pub(super) fn no_display(why: impl std::fmt::Display) -> Error {
    Error::unavailable(format!(
        "no display to open a window on ({why}); use `wattcast render` to write the image to a file instead"
    ))
}

const VERT: &str = include_str!("../../../glsl/view_quad.vert");
const FRAG: &str = include_str!("../../../glsl/view_quad.frag");

pub(super) struct Tex {
    pub(super) tex: glow::Texture,
    pub(super) w: u32,
    pub(super) h: u32,
}

impl Tex {
    /// A texture drawn with `min` filtering when smaller than its image (nearest when
    /// larger, so that the ray-cast pixels stay visible).
    unsafe fn new(gl: &glow::Context, min: u32) -> Result<Tex> {
        let tex = gl
            .create_texture()
            .map_err(|e| Error::other(format!("viewer: cannot create a texture: {e}")))?;
        gl.bind_texture(glow::TEXTURE_2D, Some(tex));
        for (p, v) in [
            (glow::TEXTURE_MIN_FILTER, min),
            (glow::TEXTURE_MAG_FILTER, glow::NEAREST),
            (glow::TEXTURE_WRAP_S, glow::CLAMP_TO_EDGE),
            (glow::TEXTURE_WRAP_T, glow::CLAMP_TO_EDGE),
        ] {
            gl.tex_parameter_i32(glow::TEXTURE_2D, p, v as i32);
        }
        Ok(Tex { tex, w: 0, h: 0 })
    }

    pub(super) unsafe fn upload(&mut self, gl: &glow::Context, w: u32, h: u32, rgba: &[u8]) {
        gl.bind_texture(glow::TEXTURE_2D, Some(self.tex));
        gl.pixel_store_i32(glow::UNPACK_ALIGNMENT, 1);
        let data = glow::PixelUnpackData::Slice(Some(rgba));
        if (w, h) == (self.w, self.h) {
            gl.tex_sub_image_2d(
                glow::TEXTURE_2D,
                0,
                0,
                0,
                w as i32,
                h as i32,
                glow::RGBA,
                glow::UNSIGNED_BYTE,
                data,
            );
        } else {
            gl.tex_image_2d(
                glow::TEXTURE_2D,
                0,
                glow::RGBA8 as i32,
                w as i32,
                h as i32,
                0,
                glow::RGBA,
                glow::UNSIGNED_BYTE,
                data,
            );
            self.w = w;
            self.h = h;
        }
    }
}

/// The window and its GL objects (dropped before the context, in [`Drop`]).
pub(super) struct Gfx {
    pub(super) gl: glow::Context,
    pub(super) program: glow::Program,
    pub(super) vao: glow::VertexArray,
    pub(super) u_rect: Option<glow::UniformLocation>,
    pub(super) u_tilt: Option<glow::UniformLocation>,
    pub(super) u_tex: Option<glow::UniformLocation>,
    pub(super) image: Tex,
    pub(super) status: Tex,
    pub(super) help: Tex,
    pub(super) title: String,
    pub(super) surface: Surface<WindowSurface>,
    pub(super) context: PossiblyCurrentContext,
    pub(super) window: Window,
}

impl Drop for Gfx {
    fn drop(&mut self) {
        // SAFETY: objects of this context, which is current on this thread.
        unsafe {
            self.gl.delete_program(self.program);
            self.gl.delete_vertex_array(self.vao);
            for t in [&self.image, &self.status, &self.help] {
                self.gl.delete_texture(t.tex);
            }
        }
    }
}

fn gl_err(what: &str, e: impl std::fmt::Display) -> Error {
    Error::unavailable(format!("viewer: {what}: {e}"))
}

impl Gfx {
    pub(super) fn open(el: &ActiveEventLoop, size: PhysicalSize<u32>) -> Result<Gfx> {
        let attrs = Window::default_attributes()
            .with_title("wattcast view")
            .with_inner_size(size);
        let handle = el
            .display_handle()
            .map_err(|e| no_display(format!("no display handle: {e}")))?
            .as_raw();
        #[cfg(all(unix, not(target_os = "macos")))]
        let pref = DisplayApiPreference::EglThenGlx(Box::new(
            winit::platform::x11::register_xlib_error_hook,
        ));
        #[cfg(not(all(unix, not(target_os = "macos"))))]
        let pref = DisplayApiPreference::Egl;
        // SAFETY: the display handle is the live event loop's.
        let display = unsafe { Display::new(handle, pref) }
            .map_err(|e| gl_err("no OpenGL display on this window system", e))?;
        let template = ConfigTemplateBuilder::new().with_alpha_size(8).build();
        // SAFETY: the template names no native window.
        let configs: Vec<GlConfigT> = unsafe { display.find_configs(template) }
            .map_err(|e| gl_err("no OpenGL configuration", e))?
            .collect();
        let config = configs
            .iter()
            .min_by_key(|c| (c.num_samples(), c.srgb_capable()))
            .cloned()
            .ok_or_else(|| gl_err("no OpenGL configuration", "the display offers none"))?;
        let window = glutin_winit::finalize_window(el, attrs, &config)
            .map_err(|e| gl_err("cannot open a window", e))?;
        let raw = window
            .window_handle()
            .map_err(|e| gl_err("no window handle", e))?
            .as_raw();
        let tries = [
            ContextAttributesBuilder::new()
                .with_context_api(ContextApi::OpenGl(Some(Version::new(3, 3))))
                .with_profile(GlProfile::Core)
                .build(Some(raw)),
            ContextAttributesBuilder::new()
                .with_context_api(ContextApi::Gles(Some(Version::new(3, 0))))
                .build(Some(raw)),
        ];
        let mut made = None;
        let mut why = String::new();
        for a in &tries {
            // SAFETY: the window handle outlives the context (both in this struct).
            match unsafe { display.create_context(&config, a) } {
                Ok(c) => {
                    made = Some(c);
                    break;
                }
                Err(e) => why = e.to_string(),
            }
        }
        let not_current =
            made.ok_or_else(|| gl_err("no OpenGL 3.3 or OpenGL ES 3.0 context", why))?;
        let sattrs = window
            .build_surface_attributes(Default::default())
            .map_err(|e| gl_err("no window surface", e))?;
        // SAFETY: as above.
        let surface = unsafe { display.create_window_surface(&config, &sattrs) }
            .map_err(|e| gl_err("no window surface", e))?;
        let context = not_current
            .make_current(&surface)
            .map_err(|e| gl_err("cannot make the context current", e))?;
        // Vsync where offered; a server without it (Xvfb) just swaps.
        let _ = surface.set_swap_interval(&context, SwapInterval::Wait(NonZeroU32::MIN));
        // SAFETY: the context is current and its functions are loaded from its display.
        let gl = unsafe {
            glow::Context::from_loader_function_cstr(|s| display.get_proc_address(s).cast())
        };
        // SAFETY: the context is current on this thread.
        unsafe {
            let header = if gl.version().is_embedded {
                "#version 300 es\nprecision mediump float;\n"
            } else {
                "#version 330 core\n"
            };
            let program = link(&gl, header)?;
            let vao = gl
                .create_vertex_array()
                .map_err(|e| gl_err("cannot create a vertex array", e))?;
            Ok(Gfx {
                u_rect: gl.get_uniform_location(program, "u_rect"),
                u_tilt: gl.get_uniform_location(program, "u_tilt"),
                u_tex: gl.get_uniform_location(program, "u_tex"),
                image: Tex::new(&gl, glow::LINEAR)?,
                status: Tex::new(&gl, glow::NEAREST)?,
                help: Tex::new(&gl, glow::NEAREST)?,
                program,
                vao,
                gl,
                title: String::new(),
                surface,
                context,
                window,
            })
        }
    }

    pub(super) fn size(&self) -> (u32, u32) {
        let s = self.window.inner_size();
        (s.width, s.height)
    }

    pub(super) fn set_title(&mut self, t: &str) {
        if self.title != t {
            self.window.set_title(t);
            self.title = t.to_string();
        }
    }

    /// Draw `tex` into the pixel rectangle (x, y from the top-left, w, h) of a (ww, wh) window.
    unsafe fn quad(&self, tex: &Tex, px: [f32; 4], win: (u32, u32), tilt: &[f32; 16]) {
        let (ww, wh) = (win.0 as f32, win.1 as f32);
        let [x, y, w, h] = px;
        let gl = &self.gl;
        gl.uniform_4_f32(
            self.u_rect.as_ref(),
            2.0 * x / ww - 1.0,
            1.0 - 2.0 * (y + h) / wh,
            2.0 * (x + w) / ww - 1.0,
            1.0 - 2.0 * y / wh,
        );
        gl.uniform_matrix_4_f32_slice(self.u_tilt.as_ref(), false, tilt);
        gl.active_texture(glow::TEXTURE0);
        gl.bind_texture(glow::TEXTURE_2D, Some(tex.tex));
        gl.uniform_1_i32(self.u_tex.as_ref(), 0);
        gl.draw_arrays(glow::TRIANGLE_STRIP, 0, 4);
    }

    /// One window frame: the image fitted to the window (tilted if asked), the status block
    /// at the bottom left, the key list in the middle if open.
    pub(super) fn draw(&mut self, tilt: bool, help: bool) {
        let (ww, wh) = self.size();
        if ww == 0 || wh == 0 {
            return; // minimised
        }
        let ident = glam::Mat4::IDENTITY.to_cols_array();
        // SAFETY: the context is current on this thread; all objects are its own.
        unsafe {
            let gl = &self.gl;
            gl.viewport(0, 0, ww as i32, wh as i32);
            gl.clear_color(0.12, 0.12, 0.14, 1.0);
            gl.clear(glow::COLOR_BUFFER_BIT);
            gl.use_program(Some(self.program));
            gl.bind_vertex_array(Some(self.vao));
            gl.disable(glow::BLEND);
            if self.image.w > 0 {
                let (iw, ih) = (self.image.w as f32, self.image.h as f32);
                let s = (ww as f32 / iw).min(wh as f32 / ih);
                let (dw, dh) = (iw * s, ih * s);
                let rect = [(ww as f32 - dw) * 0.5, (wh as f32 - dh) * 0.5, dw, dh];
                let m = if tilt {
                    tilt_matrix(ww as f32 / wh as f32)
                } else {
                    ident
                };
                self.quad(&self.image, rect, (ww, wh), &m);
            }
            gl.enable(glow::BLEND);
            gl.blend_func(glow::SRC_ALPHA, glow::ONE_MINUS_SRC_ALPHA);
            let scale = |t: &Tex| -> f32 {
                if t.w * 2 <= ww && t.h * 2 <= wh {
                    2.0
                } else {
                    1.0
                }
            };
            if self.status.w > 0 {
                let s = 1.0;
                let (w, h) = (self.status.w as f32 * s, self.status.h as f32 * s);
                self.quad(&self.status, [0.0, wh as f32 - h, w, h], (ww, wh), &ident);
            }
            if help && self.help.w > 0 {
                let s = scale(&self.help);
                let (w, h) = (self.help.w as f32 * s, self.help.h as f32 * s);
                let x = ((ww as f32 - w) * 0.5).max(0.0).floor();
                let y = ((wh as f32 - h) * 0.5).max(0.0).floor();
                self.quad(&self.help, [x, y, w, h], (ww, wh), &ident);
            }
        }
        if let Err(e) = self.surface.swap_buffers(&self.context) {
            log::warn!("viewer: swap failed: {e}");
        }
    }
}

/// The thesis' Figure 2-2: the ray-cast texture on a quad turned away from the screen.
fn tilt_matrix(aspect: f32) -> [f32; 16] {
    use glam::{Mat4, Vec3};
    let d = 3.0f32;
    let p = Mat4::perspective_rh_gl(2.0 * (1.0 / d).atan(), aspect, 0.1, 10.0);
    let m = p
        * Mat4::from_translation(Vec3::new(0.0, 0.0, -d))
        * Mat4::from_rotation_x(-12f32.to_radians())
        * Mat4::from_rotation_y(32f32.to_radians())
        * Mat4::from_scale(Vec3::new(0.72 * aspect, 0.72, 1.0));
    m.to_cols_array()
}

unsafe fn link(gl: &glow::Context, header: &str) -> Result<glow::Program> {
    let program = gl
        .create_program()
        .map_err(|e| gl_err("cannot create a program", e))?;
    let mut shaders = vec![];
    for (kind, src, name) in [
        (glow::VERTEX_SHADER, VERT, "glsl/view_quad.vert"),
        (glow::FRAGMENT_SHADER, FRAG, "glsl/view_quad.frag"),
    ] {
        let s = gl
            .create_shader(kind)
            .map_err(|e| gl_err("cannot create a shader", e))?;
        gl.shader_source(s, &format!("{header}{src}"));
        gl.compile_shader(s);
        if !gl.get_shader_compile_status(s) {
            return Err(Error::other(format!(
                "{name}: {}",
                gl.get_shader_info_log(s).trim()
            )));
        }
        gl.attach_shader(program, s);
        shaders.push(s);
    }
    gl.link_program(program);
    for s in shaders {
        gl.detach_shader(program, s);
        gl.delete_shader(s);
    }
    if !gl.get_program_link_status(program) {
        return Err(Error::other(format!(
            "view_quad: link: {}",
            gl.get_program_info_log(program).trim()
        )));
    }
    Ok(program)
}
