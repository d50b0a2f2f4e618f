//! GLSL programs: the sources of `glsl/` (built into the binary with `include_str!`), a
//! tiny `#include "file"` resolver, a generated prelude (the `#version` line, capability
//! switches, and the layout constants of every packing module as `#define`s, so that no
//! offset or flag is written twice), and compile errors that name the original file and line.
//!
//! Each file gets a number (its position in [`SOURCES`] plus one; 0 is the generated
//! prelude), used as the GLSL source-string number of the `#line` directives around every
//! include and also encoded in the line numbers themselves (`number * 100000 + line`, since
//! Mesa 22 reports source string 0 whatever `#line` said), so a driver's `0:12(5): error`
//! (Mesa), `0(12) : error` (NVIDIA) or `ERROR: 0:12:` (AMD) is rewritten to
//! `glsl/trace_kd.frag:12: error`.

use crate::base::error::{Error, Result};
use crate::gpu::context::GlInfo;
use glow::HasContext;
use std::collections::HashMap;

/// Every GLSL file, by name.
pub const SOURCES: &[(&str, &str)] = &[
    ("common.glsl", include_str!("../../glsl/common.glsl")),
    ("texfetch.glsl", include_str!("../../glsl/texfetch.glsl")),
    ("intersect.glsl", include_str!("../../glsl/intersect.glsl")),
    ("tritex.glsl", include_str!("../../glsl/tritex.glsl")),
    ("quad.vert", include_str!("../../glsl/quad.vert")),
    ("raygen.frag", include_str!("../../glsl/raygen.frag")),
    (
        "trace_naive.frag",
        include_str!("../../glsl/trace_naive.frag"),
    ),
    (
        "trace_grid.frag",
        include_str!("../../glsl/trace_grid.frag"),
    ),
    ("trace_kd.frag", include_str!("../../glsl/trace_kd.frag")),
    ("trace_bvh.frag", include_str!("../../glsl/trace_bvh.frag")),
    ("mark.frag", include_str!("../../glsl/mark.frag")),
    ("fill.frag", include_str!("../../glsl/fill.frag")),
    ("shade.frag", include_str!("../../glsl/shade.frag")),
    ("raster.vert", include_str!("../../glsl/raster.vert")),
    ("raster.frag", include_str!("../../glsl/raster.frag")),
    (
        "raster_count.frag",
        include_str!("../../glsl/raster_count.frag"),
    ),
    (
        "trace_kd_shortstack.frag",
        include_str!("../../glsl/trace_kd_shortstack.frag"),
    ),
    (
        "trace_bvh_ordered.frag",
        include_str!("../../glsl/trace_bvh_ordered.frag"),
    ),
];

fn source_number(name: &str) -> Option<usize> {
    SOURCES.iter().position(|(n, _)| *n == name).map(|k| k + 1)
}

fn source_name(number: usize) -> String {
    match number {
        0 => "<generated prelude>".to_string(),
        k => SOURCES
            .get(k - 1)
            .map_or_else(|| format!("<source {k}>"), |(n, _)| format!("glsl/{n}")),
    }
}

/// The `#version` line and capability switches for this context.
pub fn version_header(info: &GlInfo) -> String {
    let mut s = String::new();
    let (v, ext) = if info.gl >= (4, 2) {
        ("420 core", Vec::new())
    } else if info.gl >= (4, 0) {
        (
            "400 core",
            if info.early_fragment_tests {
                vec!["GL_ARB_shader_image_load_store"]
            } else {
                vec![]
            },
        )
    } else {
        let mut e = Vec::new();
        if info.precise {
            e.push("GL_ARB_gpu_shader5");
        }
        if info.fp64 {
            e.push("GL_ARB_gpu_shader_fp64");
        }
        if info.early_fragment_tests {
            e.push("GL_ARB_shader_image_load_store");
        }
        ("330 core", e)
    };
    s.push_str(&format!("#version {v}\n"));
    for e in ext {
        s.push_str(&format!("#extension {e} : require\n"));
    }
    if !info.precise {
        s.push_str("#define precise\n");
    }
    // WATTCAST_GPU_FP32_RAYS=1 makes the ray generation pass use float32 even where float64
    // exists (to measure what exact rays are worth).
    if info.fp64 && std::env::var_os("WATTCAST_GPU_FP32_RAYS").is_none() {
        s.push_str("#define HAVE_FP64 1\n");
    }
    if info.early_fragment_tests {
        s.push_str("#define EARLY_TESTS layout(early_fragment_tests) in;\n");
    } else {
        s.push_str("#define EARLY_TESTS\n");
    }
    s
}

/// Lines of file `number` are numbered from `number * LINE_TAG` on: some drivers (Mesa 22)
/// report the source-string number of `#line` as 0, so the file is also encoded in the line.
const LINE_TAG: usize = 100_000;

fn line_tag(number: usize, line: usize) -> usize {
    number * LINE_TAG + line
}

/// `name` with its includes expanded (each file at most once) and `#line` directives.
pub fn expand(name: &str) -> Result<String> {
    expand_text(name, None)
}

/// As [`expand`], with `text` standing in for the file `name` (for checking edited GLSL).
pub fn expand_text(name: &str, text: Option<&str>) -> Result<String> {
    let mut out = String::new();
    let mut seen = Vec::new();
    expand_into(name, text, &mut out, &mut seen, 0)?;
    Ok(out)
}

fn expand_into(
    name: &str,
    text: Option<&str>,
    out: &mut String,
    seen: &mut Vec<String>,
    depth: usize,
) -> Result<()> {
    let number = source_number(name)
        .ok_or_else(|| Error::other(format!("glsl/{name}: no such shader source")))?;
    if depth > 16 {
        return Err(Error::other(format!(
            "glsl/{name}: includes nested too deeply"
        )));
    }
    seen.push(name.to_string());
    let src = text.unwrap_or(SOURCES[number - 1].1);
    out.push_str(&format!("#line {} {number}\n", line_tag(number, 1)));
    for (k, line) in src.lines().enumerate() {
        let t = line.trim_start();
        if let Some(rest) = t.strip_prefix("#include") {
            let inc = rest.trim().trim_matches('"');
            if rest.trim().len() < 2 || !rest.trim().starts_with('"') || !rest.trim().ends_with('"')
            {
                return Err(Error::other(format!(
                    "glsl/{name}:{}: #include needs a quoted file name",
                    k + 1
                )));
            }
            if !seen.iter().any(|s| s == inc) {
                expand_into(inc, None, out, seen, depth + 1).map_err(|e| {
                    Error::other(format!("glsl/{name}:{}: in #include \"{inc}\": {e}", k + 1))
                })?;
            }
            out.push_str(&format!("#line {} {number}\n", line_tag(number, k + 2)));
        } else {
            out.push_str(line);
            out.push('\n');
        }
    }
    Ok(())
}

/// Rewrite a driver's info log so that source-string numbers become file names.
pub fn map_log(log: &str) -> String {
    let mut lines = Vec::new();
    for line in log.lines() {
        let line = line.trim_end();
        if line.is_empty() {
            continue;
        }
        lines.push(map_line(line));
    }
    lines.join("; ")
}

fn map_line(line: &str) -> String {
    // Find "<digits>:<digits>" or "<digits>(<digits>)" near the start.
    let b = line.as_bytes();
    let skip = if let Some(r) = line.strip_prefix("ERROR: ") {
        line.len() - r.len()
    } else if let Some(r) = line.strip_prefix("WARNING: ") {
        line.len() - r.len()
    } else {
        0
    };
    let mut i = skip;
    let s0 = i;
    while i < b.len() && b[i].is_ascii_digit() {
        i += 1;
    }
    if i == s0 || i >= b.len() || (b[i] != b':' && b[i] != b'(') {
        return line.to_string();
    }
    let file: usize = line[s0..i].parse().unwrap_or(usize::MAX);
    let open = b[i];
    i += 1;
    let l0 = i;
    while i < b.len() && b[i].is_ascii_digit() {
        i += 1;
    }
    if i == l0 {
        return line.to_string();
    }
    let lineno = &line[l0..i];
    if open == b'(' {
        if i < b.len() && b[i] == b')' {
            i += 1;
        } else {
            return line.to_string();
        }
    }
    // Mesa appends "(column)".
    if i < b.len() && b[i] == b'(' {
        if let Some(close) = line[i..].find(')') {
            i += close + 1;
        }
    }
    let rest = line[i..].trim_start_matches([' ', ':']);
    let (file, lineno) = match lineno.parse::<usize>() {
        Ok(l) if l >= LINE_TAG => (l / LINE_TAG, l % LINE_TAG),
        Ok(l) => (file, l),
        Err(_) => (file, 0),
    };
    format!("{}:{}: {}", source_name(file), lineno, rest)
}

/// A linked program and its uniforms by name.
pub struct Program {
    pub prog: glow::Program,
    name: String,
    locations: HashMap<String, Option<glow::UniformLocation>>,
}

impl Program {
    /// Compile `vert` and `frag` (names in [`SOURCES`]) with `defines` after the header.
    pub fn build(
        gl: &glow::Context,
        info: &GlInfo,
        defines: &str,
        vert: &str,
        frag: &str,
    ) -> Result<Program> {
        Self::build_text(gl, info, defines, vert, frag, None)
    }

    /// As [`Program::build`], with `frag_text` standing in for the file `frag`.
    pub fn build_text(
        gl: &glow::Context,
        info: &GlInfo,
        defines: &str,
        vert: &str,
        frag: &str,
        frag_text: Option<&str>,
    ) -> Result<Program> {
        let header = version_header(info);
        // SAFETY: standard shader compilation on the current context.
        unsafe {
            let prog = gl
                .create_program()
                .map_err(|e| Error::other(format!("cannot create a GL program: {e}")))?;
            let mut shaders = Vec::new();
            for (kind, name) in [(glow::VERTEX_SHADER, vert), (glow::FRAGMENT_SHADER, frag)] {
                let body = expand_text(
                    name,
                    if kind == glow::FRAGMENT_SHADER {
                        frag_text
                    } else {
                        None
                    },
                )?;
                let src = format!("{header}#line 1 0\n{defines}{body}");
                let sh = gl
                    .create_shader(kind)
                    .map_err(|e| Error::other(format!("cannot create a GL shader: {e}")))?;
                gl.shader_source(sh, &src);
                gl.compile_shader(sh);
                if !gl.get_shader_compile_status(sh) {
                    let log = map_log(&gl.get_shader_info_log(sh));
                    gl.delete_shader(sh);
                    for s in shaders {
                        gl.delete_shader(s);
                    }
                    gl.delete_program(prog);
                    return Err(Error::other(format!(
                        "glsl/{name}: does not compile: {log}"
                    )));
                }
                gl.attach_shader(prog, sh);
                shaders.push(sh);
            }
            gl.link_program(prog);
            let ok = gl.get_program_link_status(prog);
            let log = map_log(&gl.get_program_info_log(prog));
            for s in shaders {
                gl.detach_shader(prog, s);
                gl.delete_shader(s);
            }
            if !ok {
                gl.delete_program(prog);
                return Err(Error::other(format!(
                    "glsl/{vert} + glsl/{frag}: do not link: {log}"
                )));
            }
            Ok(Program {
                prog,
                name: frag.to_string(),
                locations: HashMap::new(),
            })
        }
    }

    pub fn name(&self) -> &str {
        &self.name
    }

    /// The location of uniform `name` (`None` when the compiler removed it as unused).
    pub fn loc(&mut self, gl: &glow::Context, name: &str) -> Option<glow::UniformLocation> {
        if let Some(&l) = self.locations.get(name) {
            return l;
        }
        // SAFETY: a query on a linked program.
        let l = unsafe { gl.get_uniform_location(self.prog, name) };
        self.locations.insert(name.to_string(), l);
        l
    }

    /// Bind and set the program current.
    pub fn use_(&self, gl: &glow::Context) {
        // SAFETY: a linked program of this context.
        unsafe { gl.use_program(Some(self.prog)) };
    }

    pub fn set_i32(&mut self, gl: &glow::Context, name: &str, v: i32) {
        let l = self.loc(gl, name);
        // SAFETY: the program is current (callers use `use_` first).
        unsafe { gl.uniform_1_i32(l.as_ref(), v) };
    }

    pub fn set_ivec2(&mut self, gl: &glow::Context, name: &str, v: [i32; 2]) {
        let l = self.loc(gl, name);
        // SAFETY: as above.
        unsafe { gl.uniform_2_i32(l.as_ref(), v[0], v[1]) };
    }

    pub fn set_ivec3(&mut self, gl: &glow::Context, name: &str, v: [i32; 3]) {
        let l = self.loc(gl, name);
        // SAFETY: as above.
        unsafe { gl.uniform_3_i32(l.as_ref(), v[0], v[1], v[2]) };
    }

    pub fn set_f32(&mut self, gl: &glow::Context, name: &str, v: f32) {
        let l = self.loc(gl, name);
        // SAFETY: as above.
        unsafe { gl.uniform_1_f32(l.as_ref(), v) };
    }

    pub fn set_vec3(&mut self, gl: &glow::Context, name: &str, v: [f32; 3]) {
        let l = self.loc(gl, name);
        // SAFETY: as above.
        unsafe { gl.uniform_3_f32(l.as_ref(), v[0], v[1], v[2]) };
    }

    pub fn set_uvec2_array(&mut self, gl: &glow::Context, name: &str, v: &[u32]) {
        let l = self.loc(gl, name);
        // SAFETY: as above; `v` holds pairs.
        unsafe { gl.uniform_2_u32_slice(l.as_ref(), v) };
    }

    pub fn set_mat4(&mut self, gl: &glow::Context, name: &str, m: &[f32; 16]) {
        let l = self.loc(gl, name);
        // SAFETY: as above; column-major.
        unsafe { gl.uniform_matrix_4_f32_slice(l.as_ref(), false, m) };
    }

    /// Bind `tex` to texture unit `unit` and point sampler `name` at it.
    pub fn set_texture(&mut self, gl: &glow::Context, name: &str, unit: u32, tex: glow::Texture) {
        let l = self.loc(gl, name);
        // SAFETY: as above.
        unsafe {
            gl.active_texture(glow::TEXTURE0 + unit);
            gl.bind_texture(glow::TEXTURE_2D, Some(tex));
            gl.uniform_1_i32(l.as_ref(), unit as i32);
        }
    }

    /// # Safety
    /// The program must belong to `gl` and not be used afterwards.
    pub unsafe fn delete(&self, gl: &glow::Context) {
        unsafe { gl.delete_program(self.prog) };
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn includes_expand_once_with_line_directives() {
        let s = expand("trace_kd.frag").unwrap();
        assert_eq!(s.matches("vec4 fetch(sampler2D s").count(), 1);
        assert_eq!(s.matches("float moller_trumbore(").count(), 1);
        assert!(!s.contains("#include"));
        let kd = source_number("trace_kd.frag").unwrap();
        assert!(s.starts_with(&format!("#line {} {kd}\n", line_tag(kd, 1))));
        let common = source_number("common.glsl").unwrap();
        assert!(s.contains(&format!("#line {} {common}\n", line_tag(common, 1))));
    }

    #[test]
    fn logs_name_files_and_lines() {
        let kd = source_number("trace_kd.frag").unwrap();
        let mesa = format!("{kd}:12(5): error: `foo' undeclared");
        assert_eq!(
            map_log(&mesa),
            "glsl/trace_kd.frag:12: error: `foo' undeclared"
        );
        let nv = format!("{kd}(40) : error C1008: undefined variable \"foo\"");
        assert_eq!(
            map_log(&nv),
            "glsl/trace_kd.frag:40: error C1008: undefined variable \"foo\""
        );
        let amd = format!("ERROR: {kd}:7: 'foo' : undeclared identifier");
        assert_eq!(
            map_log(&amd),
            "glsl/trace_kd.frag:7: 'foo' : undeclared identifier"
        );
        assert_eq!(
            map_log("0:3(1): error: x"),
            "<generated prelude>:3: error: x"
        );
        assert_eq!(map_log("plain message"), "plain message");
        // The file encoded in the line number wins over a source number of 0.
        let tagged = format!("0:{}(3): error: y", line_tag(kd, 17));
        assert_eq!(map_log(&tagged), "glsl/trace_kd.frag:17: error: y");
    }

    #[test]
    fn every_source_resolves() {
        for (name, _) in SOURCES {
            expand(name).unwrap();
        }
    }
}
