//! GLSL programs (fragment, vertex and compute): the sources of `glsl/` (built into the binary with `include_str!`), a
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

/// `(name, text)` of each file of `glsl/` named, the text built into the binary.
macro_rules! glsl_files {
    ($($name:literal),* $(,)?) => {
        &[$(($name, include_str!(concat!("../../glsl/", $name)))),*]
    };
}

/// Every GLSL file, by name.
pub const SOURCES: &[(&str, &str)] = glsl_files![
    "common.glsl",
    "texfetch.glsl",
    "intersect.glsl",
    "tritex.glsl",
    "quad.vert",
    "raygen.frag",
    "trace_naive.frag",
    "trace_grid.frag",
    "trace_kd.frag",
    "trace_bvh.frag",
    "mark.frag",
    "fill.frag",
    "shade.frag",
    "raster.vert",
    "raster.frag",
    "raster_count.frag",
    "raster_count_bits.frag",
    "trace_kd_shortstack.frag",
    "trace_bvh_ordered.frag",
    "probe_mediump.frag",
    "probe_exact.frag",
    "hit.glsl",
    "rays.glsl",
    "camera.glsl",
    "shade.glsl",
    "bvhtex.glsl",
    "kdtex.glsl",
    "traverse_naive.glsl",
    "traverse_grid.glsl",
    "traverse_kd.glsl",
    "traverse_kd_shortstack.glsl",
    "traverse_bvh.glsl",
    "traverse_bvh_ordered.glsl",
    "cast.glsl",
    "compute_naive.comp",
    "compute_grid.comp",
    "compute_kd.comp",
    "compute_kd_shortstack.comp",
    "compute_bvh.comp",
    "compute_bvh_ordered.comp",
    "compute_bvh_ordered_buf.comp",
    "compute_shade.comp",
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
    let mut s = match info.es {
        true => es_version(info),
        false => core_version(info),
    };
    if !info.precise {
        s.push_str("#define precise\n");
    }
    if info.fp64_rays() {
        s.push_str("#define HAVE_FP64 1\n");
    }
    if info.early_fragment_tests {
        s.push_str("#define EARLY_TESTS layout(early_fragment_tests) in;\n");
    } else {
        s.push_str("#define EARLY_TESTS\n");
    }
    s.push_str(float_ops(info.perturbed));
    s
}

/// `DIV(a, b)`, `RCP(x)` and `NORMALIZE(v)`: every float32 division, reciprocal and
/// `normalize` of the passes goes through these. Plain, they are the operators (correctly
/// rounded where the GPU is IEEE, as llvmpipe is). Perturbed (`WATTCAST_GPU_PERTURB=1`),
/// each finite non-zero result has its last mantissa bit flipped: one ulp up or down,
/// decided by the value itself, so deterministic, as a GPU whose division is approximate
/// (NVIDIA's GLSL `/` is within 2.5 ulp) rounds. Float64 operations stay IEEE, as on the
/// GPUs that have float64.
fn float_ops(perturbed: bool) -> &'static str {
    match perturbed {
        false => "#define DIV(a, b) ((a) / (b))\n#define RCP(x) (1.0 / (x))\n#define NORMALIZE(v) normalize(v)\n",
        true => concat!(
            "float wc_ulp(float x) { return (isinf(x) || isnan(x) || x == 0.0) ? x : uintBitsToFloat(floatBitsToUint(x) ^ 1u); }\n",
            "vec3 wc_ulp(vec3 v) { return vec3(wc_ulp(v.x), wc_ulp(v.y), wc_ulp(v.z)); }\n",
            "#define DIV(a, b) wc_ulp((a) / (b))\n#define RCP(x) wc_ulp(1.0 / (x))\n#define NORMALIZE(v) wc_ulp(normalize(v))\n",
        ),
    }
}

/// Desktop GLSL: the newest version the passes use, extensions for what older ones lack.
fn core_version(info: &GlInfo) -> String {
    let (v, ext) = if info.gl >= (4, 2) {
        ("420 core", Vec::new())
    } else if info.gl >= (4, 0) {
        let e = match info.early_fragment_tests {
            true => vec!["GL_ARB_shader_image_load_store"],
            false => vec![],
        };
        ("400 core", e)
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
    let mut s = format!("#version {v}\n");
    for e in ext {
        s.push_str(&format!("#extension {e} : require\n"));
    }
    s
}

/// GLSL ES: 3.20 (`precise`), 3.10 (early fragment tests) or 3.00, with every float, integer
/// and sampler in high precision (the passes' data are float32 and 32-bit integers), and
/// `GLSL_ES` defined for the few lines that differ.
fn es_version(info: &GlInfo) -> String {
    let v = match info.gl {
        v if v >= (3, 2) => "320",
        (3, 1) => "310",
        _ => "300",
    };
    format!(
        "#version {v} es\n#define GLSL_ES 1\nprecision highp float;\nprecision highp int;\nprecision highp sampler2D;\n"
    )
}

/// The `#version` line and switches of a compute shader on this context: GLSL 4.30 core, or
/// GLSL ES 3.20 (`precise`) or 3.10, with the switches of [`version_header`]. The context
/// must have compute shaders ([`compute_available`]).
pub fn compute_version_header(info: &GlInfo) -> String {
    let v = match (info.es, info.gl >= (3, 2)) {
        (false, _) => "#version 430 core\n",
        (true, true) => "#version 320 es\n",
        (true, false) => "#version 310 es\n",
    };
    // The fragment header's first line is its `#version`; a context with compute shaders
    // (GL 4.3) gets no `#extension` lines from it (those are for GL below 4.2).
    let header = version_header(info);
    let rest = header.split_once('\n').map_or("", |(_, r)| r);
    format!("{v}{rest}")
}

/// `Ok` where the context runs compute shaders (desktop OpenGL 4.3, OpenGL ES 3.1), else
/// [`Error::unavailable`] naming what is missing and what the context is.
pub fn compute_available(info: &GlInfo) -> Result<()> {
    let (api, need) = match info.es {
        true => ("OpenGL ES", (3, 1)),
        false => ("OpenGL", (4, 3)),
    };
    if info.gl >= need {
        return Ok(());
    }
    Err(Error::unavailable(format!(
        "--gpu-pipeline compute: needs OpenGL 4.3 or OpenGL ES 3.1 compute shaders; this context is {api} {}.{} ({})",
        info.gl.0, info.gl.1, info.renderer
    )))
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

/// One uniform of a program's declared list ([`ProgramSpec::uniforms`]), looked up once when
/// the program is linked. Each GLSL name is written once in Rust, as one of these constants
/// beside the layout or pass it belongs to.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Uniform {
    pub name: &'static str,
    /// A `sampler2D`: given the texture unit of its place in the program's list at link time.
    pub sampler: bool,
    /// Legitimately unused in some variant of a program that declares it (GLSL compilers
    /// drop an unused uniform): a missing location is then no error and setting it does
    /// nothing. Every use of `Uniform::optional()` says which variant and why.
    pub optional: bool,
}

impl Uniform {
    pub const fn value(name: &'static str) -> Uniform {
        Uniform {
            name,
            sampler: false,
            optional: false,
        }
    }

    pub const fn sampler(name: &'static str) -> Uniform {
        Uniform {
            sampler: true,
            ..Uniform::value(name)
        }
    }

    /// The same uniform, allowed to be missing (see the `optional` field).
    pub const fn optional(self) -> Uniform {
        Uniform {
            optional: true,
            ..self
        }
    }
}

/// A program: its two shaders (names in [`SOURCES`]) and every uniform it reads, in groups
/// (e.g. what every traversal pass reads, then the triangle textures, then the structure's
/// own). Samplers get texture units 0, 1, ... in the order of the list.
#[derive(Debug)]
pub struct ProgramSpec {
    pub vert: &'static str,
    pub frag: &'static str,
    pub uniforms: &'static [&'static [Uniform]],
}

impl ProgramSpec {
    fn declared(&self) -> impl Iterator<Item = &'static Uniform> + '_ {
        self.uniforms.iter().flat_map(|g| g.iter())
    }
}

/// A compute program: its shader (a name in [`SOURCES`]) and the uniforms it reads, in
/// groups as [`ProgramSpec::uniforms`] (samplers get texture units in the order of the list;
/// images are bound to the units their `layout(binding = ...)` names).
#[derive(Debug)]
pub struct ComputeSpec {
    pub comp: &'static str,
    pub uniforms: &'static [&'static [Uniform]],
}

/// A uniform's value.
#[derive(Clone, Copy, Debug)]
pub enum Value<'a> {
    I32(i32),
    IVec2([i32; 2]),
    IVec3([i32; 3]),
    F32(f32),
    Vec3([f32; 3]),
    /// A `uvec2` array, the pairs flattened.
    UVec2s(&'a [u32]),
    /// Column-major.
    Mat4(&'a [f32; 16]),
}

/// A declared uniform of a linked program: its location (`None`: optional and dropped) and,
/// for a sampler, its texture unit.
struct Located {
    uniform: Uniform,
    loc: Option<glow::UniformLocation>,
    unit: u32,
}

/// A linked program and the locations of its declared uniforms.
pub struct Program {
    pub prog: glow::Program,
    name: String,
    uniforms: Vec<Located>,
}

/// Compile one shader of `name` from the full `src`; a compile error names the file and line.
///
/// # Safety
/// Shader creation on the current context.
unsafe fn compile(gl: &glow::Context, kind: u32, name: &str, src: &str) -> Result<glow::Shader> {
    unsafe {
        let sh = gl
            .create_shader(kind)
            .map_err(|e| Error::other(format!("cannot create a GL shader: {e}")))?;
        gl.shader_source(sh, src);
        gl.compile_shader(sh);
        if !gl.get_shader_compile_status(sh) {
            let log = map_log(&gl.get_shader_info_log(sh));
            gl.delete_shader(sh);
            return Err(Error::other(format!(
                "glsl/{name}: does not compile: {log}"
            )));
        }
        Ok(sh)
    }
}

/// Link `shaders` into `prog` (the shaders are detached and deleted either way).
///
/// # Safety
/// Objects of the current context.
unsafe fn link(gl: &glow::Context, prog: glow::Program, shaders: &[glow::Shader]) -> Result<()> {
    unsafe {
        for &s in shaders {
            gl.attach_shader(prog, s);
        }
        gl.link_program(prog);
        let ok = gl.get_program_link_status(prog);
        let log = map_log(&gl.get_program_info_log(prog));
        for &s in shaders {
            gl.detach_shader(prog, s);
            gl.delete_shader(s);
        }
        if ok {
            Ok(())
        } else {
            Err(Error::other(format!("do not link: {log}")))
        }
    }
}

impl Program {
    /// Compile and link `spec` with `defines` after the header (`frag_text` standing in for
    /// the file `spec.frag` when given), then look up every declared uniform: a required one
    /// the program lacks (misspelt, or unused by the shader) is an error naming the file and
    /// the uniform. Samplers are pointed at their texture units here, once.
    pub fn build(
        gl: &glow::Context,
        info: &GlInfo,
        defines: &str,
        spec: &ProgramSpec,
        frag_text: Option<&str>,
    ) -> Result<Program> {
        let header = version_header(info);
        let source = |name: &str, text: Option<&str>| -> Result<String> {
            Ok(format!(
                "{header}#line 1 0\n{defines}{}",
                expand_text(name, text)?
            ))
        };
        let vert = source(spec.vert, None)?;
        let frag = source(spec.frag, frag_text)?;
        // SAFETY: standard shader compilation on the current context.
        unsafe {
            let prog = gl
                .create_program()
                .map_err(|e| Error::other(format!("cannot create a GL program: {e}")))?;
            let linked = compile(gl, glow::VERTEX_SHADER, spec.vert, &vert).and_then(|v| {
                match compile(gl, glow::FRAGMENT_SHADER, spec.frag, &frag) {
                    Ok(f) => link(gl, prog, &[v, f]).map_err(|e| {
                        Error::other(format!("glsl/{} + glsl/{}: {e}", spec.vert, spec.frag))
                    }),
                    Err(e) => {
                        gl.delete_shader(v);
                        Err(e)
                    }
                }
            });
            let located = linked.and_then(|()| Self::locate(gl, prog, spec.frag, spec.declared()));
            match located {
                Ok(uniforms) => Ok(Program {
                    prog,
                    name: spec.frag.to_string(),
                    uniforms,
                }),
                Err(e) => {
                    gl.delete_program(prog);
                    Err(e)
                }
            }
        }
    }

    /// Compile and link the compute shader `spec.comp` with `defines` after the compute
    /// header ([`compute_version_header`]), then look up its uniforms as [`Program::build`]
    /// does: `inputs` first, then `spec.uniforms`. Errors name the file and line.
    pub fn build_compute(
        gl: &glow::Context,
        info: &GlInfo,
        defines: &str,
        spec: &ComputeSpec,
        inputs: &[Uniform],
    ) -> Result<Program> {
        compute_available(info)?;
        let header = compute_version_header(info);
        let src = format!("{header}#line 1 0\n{defines}{}", expand(spec.comp)?);
        let declared = || {
            inputs
                .iter()
                .chain(spec.uniforms.iter().flat_map(|g| g.iter()))
        };
        // SAFETY: standard shader compilation on the current context.
        unsafe {
            let prog = gl
                .create_program()
                .map_err(|e| Error::other(format!("cannot create a GL program: {e}")))?;
            let linked = compile(gl, glow::COMPUTE_SHADER, spec.comp, &src).and_then(|c| {
                link(gl, prog, &[c]).map_err(|e| Error::other(format!("glsl/{}: {e}", spec.comp)))
            });
            match linked.and_then(|()| Self::locate(gl, prog, spec.comp, declared())) {
                Ok(uniforms) => Ok(Program {
                    prog,
                    name: spec.comp.to_string(),
                    uniforms,
                }),
                Err(e) => {
                    gl.delete_program(prog);
                    Err(e)
                }
            }
        }
    }

    /// The locations of `spec`'s uniforms in the linked `prog`, samplers set to their units.
    ///
    /// # Safety
    /// `prog` is a linked program of the current context (it is made current).
    unsafe fn locate<'a>(
        gl: &glow::Context,
        prog: glow::Program,
        name: &str,
        declared: impl Iterator<Item = &'a Uniform>,
    ) -> Result<Vec<Located>> {
        let mut out = Vec::new();
        let mut missing = Vec::new();
        let mut unit = 0;
        unsafe {
            gl.use_program(Some(prog));
            for &u in declared {
                let loc = gl.get_uniform_location(prog, u.name);
                if loc.is_none() && !u.optional {
                    missing.push(u.name);
                }
                if u.sampler {
                    gl.uniform_1_i32(loc.as_ref(), unit as i32);
                }
                out.push(Located {
                    uniform: u,
                    loc,
                    unit,
                });
                unit += u.sampler as u32;
            }
        }
        if !missing.is_empty() {
            return Err(Error::other(format!(
                "glsl/{name}: no active uniform {} (misspelt, or never read: a variant that legitimately leaves it unused must declare it optional)",
                missing.join(", ")
            )));
        }
        Ok(out)
    }

    pub fn name(&self) -> &str {
        &self.name
    }

    /// The declared uniform `u`; an undeclared one is an error naming the program.
    fn find(&self, u: Uniform) -> Result<&Located> {
        self.uniforms
            .iter()
            .find(|l| l.uniform.name == u.name && l.uniform.sampler == u.sampler)
            .ok_or_else(|| {
                Error::other(format!(
                    "glsl/{}: uniform {} is not in the program's declared list",
                    self.name, u.name
                ))
            })
    }

    /// Bind and set the program current.
    pub fn use_(&self, gl: &glow::Context) {
        // SAFETY: a linked program of this context.
        unsafe { gl.use_program(Some(self.prog)) };
    }

    /// Set uniform `u` of this program, which must be current (see [`Program::use_`]); an
    /// optional uniform the compiler dropped is left alone.
    pub fn set(&self, gl: &glow::Context, u: Uniform, v: Value<'_>) -> Result<()> {
        let Some(l) = self.find(u)?.loc.as_ref() else {
            return Ok(());
        };
        // SAFETY: a location of this program, which is current.
        unsafe {
            match v {
                Value::I32(x) => gl.uniform_1_i32(Some(l), x),
                Value::IVec2([x, y]) => gl.uniform_2_i32(Some(l), x, y),
                Value::IVec3([x, y, z]) => gl.uniform_3_i32(Some(l), x, y, z),
                Value::F32(x) => gl.uniform_1_f32(Some(l), x),
                Value::Vec3([x, y, z]) => gl.uniform_3_f32(Some(l), x, y, z),
                Value::UVec2s(v) => gl.uniform_2_u32_slice(Some(l), v),
                Value::Mat4(m) => gl.uniform_matrix_4_f32_slice(Some(l), false, m),
            }
        }
        Ok(())
    }

    /// Bind `tex` to the texture unit of sampler `u` (set at link time).
    pub fn bind(&self, gl: &glow::Context, u: Uniform, tex: glow::Texture) -> Result<()> {
        let unit = self.find(u)?.unit;
        // SAFETY: a texture of this context.
        unsafe {
            gl.active_texture(glow::TEXTURE0 + unit);
            gl.bind_texture(glow::TEXTURE_2D, Some(tex));
        }
        Ok(())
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
