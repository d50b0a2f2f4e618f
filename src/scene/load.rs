//! Mesh files (thesis section 5.1 scenes come as PLY; OBJ for anything else): Wavefront OBJ
//! and PLY in ASCII, binary little endian and binary big endian.
//!
//! Triangles come out in file order, which makes a triangle's index its primitive id:
//! faces are taken in the order they appear in the file (across every OBJ object and group)
//! and a polygon `v0 v1 .. vn` is fanned into `(v0, vk, vk+1)` for k = 1 .. n-2.
//!
//! Every bad input is an [`Error::Input`] with one line that names the file and where the
//! fault is, then what is wrong:
//!
//! ```text
//! <file>: cannot read the file: <OS reason>
//! <file>: line <n>: <what>                      OBJ, lines counted from 1
//! <file>: line <n>: malformed PLY header: <what>
//! <file>: <element> <i> (line <n>): <what>      ASCII PLY, elements counted from 0
//! <file>: <element> <i> (byte <offset>): <what> binary PLY
//! ```
//!
//! OBJ files are checked line by line by our own scan (so that every complaint names its
//! line), and the scan hands tobj a normalised copy holding only the vertices and faces; the
//! triangles come from tobj's answer. PLY headers and binary elements are read by ply-rs-bw,
//! ASCII PLY elements by a small tokenizer here. Nothing is preallocated from a count the
//! file declares beyond what the file's size allows, and no input makes the loader panic.

use super::Mesh;
use crate::base::error::{Error, Result};
use crate::base::geom::{Triangle, Vec3};
use crate::base::system;
use ply_rs_bw::parser::{Parser, Reader};
use ply_rs_bw::ply::{
    ElementDef, Encoding, Header, PropertyAccess, PropertyAccessResult, PropertyType, ScalarType,
};
use std::fmt::Display;
use std::path::Path;

/// Load a `.obj` or `.ply` file (chosen by the extension, case-insensitive; a file with
/// another extension is read as PLY when it starts with `ply`, else refused). The mesh's
/// name is the file stem and its source the path as given.
///
/// Only a regular file is read (a FIFO or a device would block or never end), and only when
/// it fits the machine's memory (a mesh takes several times its file's size once loaded).
pub fn load_file(path: &Path) -> Result<Mesh> {
    let file = path.display().to_string();
    let len = system::regular_file(path)?;
    if let Some(budget) = system::memory_budget(None) {
        if len > budget / 2 {
            return Err(bad(
                &file,
                format!("{} bytes", len),
                format!(
                    "larger than half the machine's memory ({}): it cannot be loaded",
                    system::bytes_text(budget)
                ),
            ));
        }
    }
    let bytes = std::fs::read(path).map_err(|e| bad(&file, "cannot read the file", e))?;
    load_bytes(&file, &bytes)
}

/// [`load_file`] on a file already in memory: `name` is its path or any name ending in
/// `.obj` or `.ply` (it picks the format as [`load_file`]'s extension does, names the file in
/// every message and becomes the mesh's source; its stem becomes the mesh's name).
pub fn load_bytes(name: &str, bytes: &[u8]) -> Result<Mesh> {
    let ext = Path::new(name)
        .extension()
        .and_then(|e| e.to_str())
        .map(|e| e.to_ascii_lowercase());
    match ext.as_deref() {
        Some("obj") => load_obj_bytes(name, bytes),
        Some("ply") => load_ply_bytes(name, bytes),
        _ if bytes.starts_with(b"ply") => load_ply_bytes(name, bytes),
        _ => Err(bad(
            name,
            "unsupported file type",
            "wattcast reads .obj and .ply files",
        )),
    }
}

/// A Wavefront OBJ file held in memory (`name` as in [`load_bytes`], whatever its extension).
pub fn load_obj_bytes(name: &str, bytes: &[u8]) -> Result<Mesh> {
    let tris = obj_triangles(bytes, name)?;
    Mesh::new(stem(name), name, tris)
}

/// A PLY file held in memory (`name` as in [`load_bytes`], whatever its extension).
pub fn load_ply_bytes(name: &str, bytes: &[u8]) -> Result<Mesh> {
    let tris = ply_triangles(bytes, name)?;
    Mesh::new(stem(name), name, tris)
}

/// The file stem of `name`, or `name` itself when it has none.
fn stem(name: &str) -> String {
    Path::new(name)
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| name.to_string())
}

// ---------------------------------------------------------------------------------------
// Messages
// ---------------------------------------------------------------------------------------

/// `<file>: <at>: <what>` as one line (control characters, newlines included, become spaces).
fn bad(file: &str, at: impl Display, what: impl Display) -> Error {
    let msg = format!("{file}: {at}: {what}");
    Error::input(one_line(&msg))
}

fn one_line(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    let mut last_space = false;
    for c in s.chars() {
        if c.is_control() || c == '\u{2028}' || c == '\u{2029}' {
            if !last_space {
                out.push(' ');
            }
            last_space = true;
        } else {
            out.push(c);
            last_space = c == ' ';
        }
    }
    out.trim_end().to_string()
}

/// A token from the file, quoted, escaped and cut to a readable length.
fn quote(tok: &str) -> String {
    const MAX: usize = 40;
    let mut s: String = tok
        .chars()
        .take(MAX)
        .collect::<String>()
        .escape_debug()
        .collect();
    if tok.chars().count() > MAX {
        s.push_str("...");
    }
    format!("'{s}'")
}

fn quote_bytes(tok: &[u8]) -> String {
    quote(&String::from_utf8_lossy(tok))
}

const AXES: [&str; 3] = ["x", "y", "z"];

/// Why a coordinate parsed as `raw` (a float32 `val` once stored) is not usable, if it is not.
fn coordinate_fault(raw: f64, val: f32) -> Option<String> {
    if raw.is_nan() {
        Some("is NaN".to_string())
    } else if raw.is_infinite() {
        Some("is infinite".to_string())
    } else if !val.is_finite() {
        Some(format!("= {raw} is outside the float32 range"))
    } else {
        None
    }
}

// ---------------------------------------------------------------------------------------
// Wavefront OBJ
// ---------------------------------------------------------------------------------------

/// What the scan learnt: a normalised copy for tobj and the number of triangles to expect.
struct ObjScan {
    normalised: String,
    triangles: usize,
}

/// Check every line of an OBJ file the way tobj reads it (lines split at `\n`, words split
/// at white space), naming the line of the first fault, and write a normalised copy that
/// keeps each vertex (`v x y z`, already divided by `w`) and each face (`f` with absolute
/// 1-based vertex indices) on its own line number and leaves every other line empty.
fn scan_obj(bytes: &[u8], file: &str) -> Result<ObjScan> {
    use std::fmt::Write as _;
    let mut out = String::with_capacity(bytes.len().min(1 << 30));
    let mut nv: usize = 0;
    let mut triangles: usize = 0;
    let mut poly: Vec<usize> = Vec::new();
    for (k, raw) in bytes.split(|&b| b == b'\n').enumerate() {
        let at = ObjLine { file, n: k + 1 };
        let raw = raw.strip_suffix(b"\r").unwrap_or(raw);
        let line = std::str::from_utf8(raw).map_err(|_| at.bad("not valid UTF-8 text"))?;
        // A '#' starts a comment anywhere on the line (tobj only knows whole-line ones).
        let data = line.split('#').next().unwrap_or("");
        let mut words = data.split_whitespace();
        match words.next() {
            Some("v") => {
                let c = obj_vertex(&mut words, &at)?;
                nv += 1;
                // `{}` prints the shortest text that parses back to the same float32.
                let _ = write!(out, "v {} {} {}", c[0], c[1], c[2]);
            }
            Some("f") => {
                poly.clear();
                for t in words {
                    poly.push(obj_face_vertex(t, nv, &at)?);
                }
                if poly.len() < 3 {
                    return Err(at.bad(format!(
                        "face has {} vertices (a face needs at least 3)",
                        poly.len()
                    )));
                }
                triangles += poly.len() - 2;
                out.push('f');
                for &i in &poly {
                    let _ = write!(out, " {}", i + 1);
                }
            }
            // Everything else (comments, normals, texture coordinates, groups, materials,
            // lines, points, smoothing groups) does not change the triangles.
            _ => {}
        }
        out.push('\n');
    }
    Ok(ObjScan {
        normalised: out,
        triangles,
    })
}

/// Line `n` of OBJ file `file`, for its messages.
struct ObjLine<'f> {
    file: &'f str,
    n: usize,
}

impl ObjLine<'_> {
    fn bad(&self, what: impl Display) -> Error {
        bad(self.file, format!("line {}", self.n), what)
    }
}

/// The coordinates of a vertex line's words after `v`: `x y z`, `x y z w` (divided by `w`)
/// or `x y z r g b` (the colour is not used).
fn obj_vertex<'a>(words: &mut impl Iterator<Item = &'a str>, at: &ObjLine) -> Result<[f32; 3]> {
    let mut c = [0f32; 3];
    for (j, slot) in c.iter_mut().enumerate() {
        let Some(t) = words.next() else {
            return Err(at.bad(format!(
                "malformed vertex: expected 3 coordinates, found {j}"
            )));
        };
        let not_a_number = || {
            at.bad(format!(
                "vertex coordinate {} {} is not a number",
                AXES[j],
                quote(t)
            ))
        };
        *slot = t.parse::<f32>().map_err(|_| not_a_number())?;
        let raw = t.parse::<f64>().map_err(|_| not_a_number())?;
        if let Some(f) = coordinate_fault(raw, *slot) {
            return Err(at.bad(format!("vertex coordinate {} {f}", AXES[j])));
        }
    }
    let rest: Vec<&str> = words.take(4).collect();
    match rest.len() {
        0 | 3 => Ok(c),
        1 => divide_by_w(c, rest[0], at),
        n => Err(at.bad(format!(
            "malformed vertex: {} numbers (expected 3, 4 or 6)",
            3 + n
        ))),
    }
}

/// `c / w`, for a vertex whose weight is the word `w`.
fn divide_by_w(mut c: [f32; 3], w: &str, at: &ObjLine) -> Result<[f32; 3]> {
    let w = w
        .parse::<f32>()
        .map_err(|_| at.bad(format!("vertex weight w {} is not a number", quote(w))))?;
    if w == 0.0 {
        return Err(at.bad("vertex weight w is zero"));
    }
    if !w.is_finite() {
        return Err(at.bad("vertex weight w is NaN or infinite"));
    }
    for (j, v) in c.iter_mut().enumerate() {
        *v /= w;
        if !v.is_finite() {
            return Err(at.bad(format!(
                "vertex coordinate {} divided by w is outside the float32 range",
                AXES[j]
            )));
        }
    }
    Ok(c)
}

/// The 0-based vertex a face's word `t` (`v`, `v/vt`, `v//vn` or `v/vt/vn`) names, with
/// `nv` vertices defined so far; the texture and normal indices need only be integers.
fn obj_face_vertex(t: &str, nv: usize, at: &ObjLine) -> Result<usize> {
    let mut parts = t.split('/');
    let vpart = parts.next().unwrap_or("");
    let rel: isize = vpart.parse().map_err(|_| {
        at.bad(format!(
            "malformed face: vertex reference {} is not an integer",
            quote(t)
        ))
    })?;
    for (j, p) in parts.by_ref().take(2).enumerate() {
        if !p.is_empty() && p.parse::<isize>().is_err() {
            let what = if j == 0 {
                "texture coordinate"
            } else {
                "normal"
            };
            return Err(at.bad(format!(
                "malformed face: {what} index in {} is not an integer",
                quote(t)
            )));
        }
    }
    if parts.next().is_some() {
        return Err(at.bad(format!(
            "malformed face: {} has more than three '/'-separated parts",
            quote(t)
        )));
    }
    if rel > 0 {
        let i = rel.unsigned_abs() - 1;
        if i >= nv {
            return Err(at.bad(format!(
                "face vertex index {rel} is out of range ({nv} vertices defined so far)"
            )));
        }
        Ok(i)
    } else if rel < 0 {
        let back = rel.unsigned_abs();
        if back > nv {
            return Err(at.bad(format!(
                "face vertex index {rel} is out of range (it counts back past the first of {nv} vertices defined so far)"
            )));
        }
        Ok(nv - back)
    } else {
        Err(at.bad(
            "face vertex index 0 is not valid (OBJ indices start at 1; negative ones count back from the last vertex)",
        ))
    }
}

fn obj_triangles(bytes: &[u8], file: &str) -> Result<Vec<Triangle>> {
    let scan = scan_obj(bytes, file)?;
    let opts = tobj::LoadOptions {
        triangulate: false,
        single_index: false,
        ..Default::default()
    };
    let mut reader = std::io::Cursor::new(scan.normalised.as_bytes());
    let (models, _materials) = tobj::load_obj_buf(&mut reader, &opts, |_| Ok(Default::default()))
        .map_err(|e| bad(file, "malformed OBJ", e))?;
    let mut tris = Vec::with_capacity(scan.triangles);
    for model in &models {
        let m = &model.mesh;
        let vertex = |i: u32| -> Option<Vec3> {
            let i = i as usize * 3;
            Some(Vec3::new(
                *m.positions.get(i)?,
                *m.positions.get(i + 1)?,
                *m.positions.get(i + 2)?,
            ))
        };
        let mut fan = |face: &[u32]| -> Result<()> {
            let corners: Option<Vec<Vec3>> = face.iter().map(|&i| vertex(i)).collect();
            let corners = corners.ok_or_else(|| {
                bad(
                    file,
                    "malformed OBJ",
                    "tobj returned an index past its vertices",
                )
            })?;
            for k in 1..corners.len().saturating_sub(1) {
                tris.push(Triangle::new(corners[0], corners[k], corners[k + 1]));
            }
            Ok(())
        };
        if m.face_arities.is_empty() {
            for face in m.indices.chunks(3) {
                fan(face)?;
            }
        } else {
            let mut start = 0usize;
            for &n in &m.face_arities {
                let end = start + n as usize;
                let face = m.indices.get(start..end).ok_or_else(|| {
                    bad(
                        file,
                        "malformed OBJ",
                        "tobj returned fewer indices than its face sizes",
                    )
                })?;
                fan(face)?;
                start = end;
            }
        }
    }
    if tris.len() != scan.triangles {
        return Err(bad(
            file,
            "malformed OBJ",
            format!(
                "read {} triangles where the file holds {}",
                tris.len(),
                scan.triangles
            ),
        ));
    }
    Ok(tris)
}

// ---------------------------------------------------------------------------------------
// PLY
// ---------------------------------------------------------------------------------------

/// Triangles of a PLY file held in memory (a file, or a built-in scene embedded in the
/// binary); `file` names it in messages.
pub(crate) fn ply_triangles(bytes: &[u8], file: &str) -> Result<Vec<Triangle>> {
    // ply-rs-bw's complaint about a missing magic line quotes its own parse of the line.
    let first = bytes.split(|&b| b == b'\n').next().unwrap_or(b"");
    let first = first.strip_suffix(b"\r").unwrap_or(first);
    if first.trim_ascii() != b"ply" {
        return Err(bad(
            file,
            "line 1",
            format!(
                "malformed PLY header: the file must start with the line 'ply' (the line reads {})",
                quote_bytes(first)
            ),
        ));
    }
    let parser = Parser::<Row>::new();
    let mut reader = Reader::new(bytes);
    let header = match parser.read_header(&mut reader) {
        Ok(h) => h,
        Err(e) => {
            let utf8 =
                e.kind() == std::io::ErrorKind::InvalidData && e.to_string().contains("UTF-8");
            // Reading a line that is not UTF-8 fails before ply-rs-bw can name the line.
            let line = e.line().or(if utf8 {
                Some(reader.line().max(1))
            } else {
                None
            });
            let text = e.to_string();
            let text = match line {
                Some(l) => text.strip_prefix(&format!("Line {l}: ")).unwrap_or(&text),
                None => &text,
            };
            let reason = if utf8 {
                "not valid UTF-8 text".to_string()
            } else {
                text.lines()
                    .next()
                    .unwrap_or("")
                    .trim()
                    .trim_end_matches('.')
                    .to_string()
            };
            let Some(line) = line else {
                return Err(bad(
                    file,
                    "PLY header",
                    format!("malformed PLY header: {reason}"),
                ));
            };
            let shown = bytes
                .split(|&b| b == b'\n')
                .nth(line - 1)
                .filter(|l| !utf8 && !l.is_empty())
                .map(|l| {
                    format!(
                        " (the line reads {})",
                        quote_bytes(l.strip_suffix(b"\r").unwrap_or(l))
                    )
                })
                .unwrap_or_default();
            return Err(bad(
                file,
                format!("line {line}"),
                format!("malformed PLY header: {reason}{shown}"),
            ));
        }
    };
    let data = reader.into_inner();
    let data_start = bytes.len() - data.len();
    let plan = Plan::new(&header, bytes, data_start, file)?;

    let mut rows = Rows::default();
    match header.encoding {
        Encoding::Ascii => {
            let first_line = bytes[..data_start].iter().filter(|&&b| b == b'\n').count() + 1;
            read_ascii(&plan, data, first_line, file, &mut rows)?;
        }
        Encoding::BinaryLittleEndian | Encoding::BinaryBigEndian => {
            read_binary(&parser, &plan, &header, data, data_start, file, &mut rows)?
        }
    }
    rows.into_triangles(&plan, file)
}

/// Where the needed values sit in the elements the header declares.
struct Plan<'h> {
    elements: Vec<ElementPlan<'h>>,
    /// Number of vertices the header declares (0 without a vertex element).
    vertex_count: usize,
}

struct ElementPlan<'h> {
    def: &'h ElementDef,
    role: Role,
    /// For each property in order: which coordinate it is (vertex) or whether it is the
    /// index list (face).
    props: Vec<(PropertyType, Slot)>,
    /// The fewest bytes (binary) or characters (ASCII, with separators) one element takes.
    min_binary: usize,
}

#[derive(Clone, Copy, PartialEq, Eq)]
enum Role {
    Vertex,
    Face,
    Other,
}

#[derive(Clone, Copy, PartialEq, Eq)]
enum Slot {
    Coord(usize),
    Indices,
    Ignored,
}

fn scalar_size(t: &ScalarType) -> usize {
    match t {
        ScalarType::Char | ScalarType::UChar => 1,
        ScalarType::Short | ScalarType::UShort => 2,
        ScalarType::Int | ScalarType::UInt | ScalarType::Float => 4,
        ScalarType::Double => 8,
    }
}

fn is_integer(t: &ScalarType) -> bool {
    !matches!(t, ScalarType::Float | ScalarType::Double)
}

impl<'h> Plan<'h> {
    fn new(header: &'h Header, bytes: &[u8], data_start: usize, file: &str) -> Result<Plan<'h>> {
        let text = HeaderText {
            text: &bytes[..data_start],
            file,
        };
        text.check_declarations(header)?;
        let elements = header
            .elements
            .values()
            .map(|def| ElementPlan::new(def, &text))
            .collect::<Result<Vec<_>>>()?;
        let vertex = elements.iter().rev().find(|e| e.role == Role::Vertex);
        let faces = elements
            .iter()
            .any(|e| e.role == Role::Face && e.def.count > 0);
        if faces && vertex.is_none() {
            return Err(text.bad("face", "faces but no 'vertex' element"));
        }
        Ok(Plan {
            vertex_count: vertex.map_or(0, |e| e.def.count),
            elements,
        })
    }
}

/// A PLY file's header lines, for the faults found in them.
struct HeaderText<'b> {
    text: &'b [u8],
    file: &'b str,
}

impl HeaderText<'_> {
    /// `malformed PLY header: <what>` at the header line that declares `element`.
    fn bad(&self, element: &str, what: impl Display) -> Error {
        bad(
            self.file,
            self.element_line(element),
            format!("malformed PLY header: {what}"),
        )
    }

    /// `line <n>` of the declaration of `element`, or `PLY header` when none is found.
    fn element_line(&self, name: &str) -> String {
        let want = format!("element {name} ");
        for (k, l) in self.text.split(|&b| b == b'\n').enumerate() {
            let l = String::from_utf8_lossy(l);
            let l = l.split_whitespace().collect::<Vec<_>>().join(" ") + " ";
            if l.starts_with(&want) {
                return format!("line {}", k + 1);
            }
        }
        "PLY header".to_string()
    }

    /// ply-rs-bw keeps one entry per name: a name declared twice would shift every value
    /// after it, so count the declarations ourselves.
    fn check_declarations(&self, header: &Header) -> Result<()> {
        let mut declared: Vec<(String, usize)> = Vec::new();
        for l in self.text.split(|&b| b == b'\n') {
            let l = String::from_utf8_lossy(l);
            let mut w = l.split_whitespace();
            match w.next() {
                Some("element") => declared.push((w.next().unwrap_or("").to_string(), 0)),
                Some("property") => {
                    if let Some(last) = declared.last_mut() {
                        last.1 += 1;
                    }
                }
                _ => {}
            }
        }
        if declared.len() != header.elements.len() {
            let mut seen = std::collections::HashSet::new();
            let twice = declared
                .iter()
                .find(|(n, _)| !seen.insert(n.clone()))
                .map(|(n, _)| n.as_str())
                .unwrap_or("?");
            return Err(self.bad(twice, format!("element '{twice}' is declared twice")));
        }
        for ((_, n), def) in declared.iter().zip(header.elements.values()) {
            if *n != def.properties.len() {
                return Err(self.bad(
                    &def.name,
                    format!("element '{}' declares a property name twice", def.name),
                ));
            }
        }
        Ok(())
    }
}

impl<'h> ElementPlan<'h> {
    /// Where the values the loader needs sit in element `def`, checking that a vertex has
    /// `x`, `y` and `z` and a face its index list.
    fn new(def: &'h ElementDef, text: &HeaderText) -> Result<ElementPlan<'h>> {
        let role = match def.name.as_str() {
            "vertex" => Role::Vertex,
            "face" => Role::Face,
            _ => Role::Other,
        };
        if def.count > 0 && def.properties.is_empty() {
            return Err(text.bad(
                &def.name,
                format!("element '{}' has no properties", def.name),
            ));
        }
        let mut props = Vec::with_capacity(def.properties.len());
        let mut min_binary = 0;
        for p in def.properties.values() {
            let indices = props.iter().any(|(_, s)| *s == Slot::Indices);
            let slot = Self::slot(role, &p.name, &p.data_type, indices)
                .map_err(|what| text.bad(&def.name, what))?;
            min_binary += match &p.data_type {
                PropertyType::Scalar(t) => scalar_size(t),
                PropertyType::List(c, _) => scalar_size(c),
            };
            props.push((p.data_type.clone(), slot));
        }
        let has = |s: Slot| props.iter().any(|(_, p)| *p == s);
        match role {
            Role::Vertex => {
                if let Some(j) = (0..3).find(|&j| !has(Slot::Coord(j))) {
                    return Err(text.bad(
                        &def.name,
                        format!("element 'vertex' has no property '{}'", AXES[j]),
                    ));
                }
            }
            Role::Face if !has(Slot::Indices) => {
                return Err(text.bad(
                    &def.name,
                    "element 'face' has no 'vertex_indices' (or 'vertex_index') list",
                ));
            }
            _ => {}
        }
        Ok(ElementPlan {
            def,
            role,
            props,
            min_binary,
        })
    }

    /// What property `name` of type `ty` is in an element of `role` (`indices`: the element
    /// already has its index list), or why it cannot be read.
    fn slot(
        role: Role,
        name: &str,
        ty: &PropertyType,
        indices: bool,
    ) -> std::result::Result<Slot, String> {
        match (role, name, ty) {
            (Role::Vertex, n @ ("x" | "y" | "z"), PropertyType::Scalar(_)) => {
                Ok(Slot::Coord(AXES.iter().position(|a| *a == n).unwrap_or(0)))
            }
            (Role::Vertex, n @ ("x" | "y" | "z"), PropertyType::List(..)) => {
                Err(format!("vertex property '{n}' is a list, not a number"))
            }
            (Role::Face, n @ ("vertex_indices" | "vertex_index"), t) if !indices => match t {
                PropertyType::List(_, item) if is_integer(item) => Ok(Slot::Indices),
                _ => Err(format!("face property '{n}' must be a list of integers")),
            },
            _ => Ok(Slot::Ignored),
        }
    }
}

/// What was read: vertices, and faces as index lists (checked as they are read).
#[derive(Default)]
struct Rows {
    vertices: Vec<Vec3>,
    /// Every face's indices, one after the other; `face_ends[i]` is where face i stops.
    indices: Vec<u32>,
    face_ends: Vec<usize>,
}

impl Rows {
    fn reserve(&mut self, e: &ElementPlan, remaining_bytes: usize, min_size: usize) {
        let fit = remaining_bytes / min_size.max(1);
        let n = e.def.count.min(fit);
        match e.role {
            Role::Vertex => self.vertices.reserve(n),
            Role::Face => {
                self.face_ends.reserve(n);
                self.indices
                    .reserve(n.saturating_mul(3).min(remaining_bytes));
            }
            Role::Other => {}
        }
    }

    fn vertex(
        &mut self,
        raw: [f64; 3],
        val: [f32; 3],
        at: &dyn Fn() -> String,
        file: &str,
    ) -> Result<()> {
        for j in 0..3 {
            if let Some(f) = coordinate_fault(raw[j], val[j]) {
                return Err(bad(file, at(), format!("coordinate {} {f}", AXES[j])));
            }
        }
        self.vertices.push(Vec3::from_array(val));
        Ok(())
    }

    fn face(
        &mut self,
        idx: &[i64],
        vertex_count: usize,
        at: &dyn Fn() -> String,
        file: &str,
    ) -> Result<()> {
        if idx.len() < 3 {
            return Err(bad(
                file,
                at(),
                format!("it has {} vertices (a face needs at least 3)", idx.len()),
            ));
        }
        for &i in idx {
            if i < 0 || i as u64 >= vertex_count as u64 {
                return Err(bad(
                    file,
                    at(),
                    format!(
                        "vertex index {i} is out of range (the file has {vertex_count} vertices)"
                    ),
                ));
            }
            self.indices.push(i as u32);
        }
        self.face_ends.push(self.indices.len());
        Ok(())
    }

    fn into_triangles(self, plan: &Plan, file: &str) -> Result<Vec<Triangle>> {
        if self.vertices.len() != plan.vertex_count {
            return Err(bad(
                file,
                "vertex",
                format!(
                    "read {} vertices where the header declares {}",
                    self.vertices.len(),
                    plan.vertex_count
                ),
            ));
        }
        let count: usize = {
            let mut start = 0;
            let mut n = 0;
            for &end in &self.face_ends {
                n += end - start - 2;
                start = end;
            }
            n
        };
        let mut tris = Vec::with_capacity(count);
        let mut start = 0;
        for &end in &self.face_ends {
            let f = &self.indices[start..end];
            let v0 = self.vertices[f[0] as usize];
            for k in 1..f.len() - 1 {
                tris.push(Triangle::new(
                    v0,
                    self.vertices[f[k] as usize],
                    self.vertices[f[k + 1] as usize],
                ));
            }
            start = end;
        }
        Ok(tris)
    }
}

/// One element as ply-rs-bw hands it over: the coordinates and the index list, whatever
/// their declared types.
#[derive(Default)]
struct Row {
    raw: [f64; 3],
    val: [f32; 3],
    idx: Vec<i64>,
    /// Only the first index list in header order is used (the one the plan picked).
    has_idx: bool,
}

impl Row {
    fn coord(&mut self, name: &str, raw: f64, val: f32) -> PropertyAccessResult {
        match AXES.iter().position(|a| *a == name) {
            Some(j) => {
                self.raw[j] = raw;
                self.val[j] = val;
                PropertyAccessResult::Set
            }
            None => PropertyAccessResult::Ignored,
        }
    }

    fn list<T: Into<i64>>(&mut self, name: &str, v: Vec<T>) -> PropertyAccessResult {
        if (name == "vertex_indices" || name == "vertex_index") && !self.has_idx {
            self.has_idx = true;
            self.idx = v.into_iter().map(Into::into).collect();
            PropertyAccessResult::Set
        } else {
            PropertyAccessResult::Ignored
        }
    }
}

/// ply-rs-bw's setters, one per declared type: every scalar is a candidate coordinate
/// (kept as float64 and as the float32 a binary file would hold), every list a candidate
/// index list.
macro_rules! setters {
    ($($scalar:ident: $s:ty),* ; $($list:ident: $l:ty),*) => {
        $(fn $scalar(&mut self, n: &str, v: $s) -> PropertyAccessResult {
            self.coord(n, v as f64, v as f32)
        })*
        $(fn $list(&mut self, n: &str, v: Vec<$l>) -> PropertyAccessResult {
            self.list(n, v)
        })*
    };
}

impl PropertyAccess for Row {
    fn new() -> Self {
        Row::default()
    }
    setters!(
        set_char: i8, set_uchar: u8, set_short: i16, set_ushort: u16,
        set_int: i32, set_uint: u32, set_float: f32, set_double: f64;
        set_list_char: i8, set_list_uchar: u8, set_list_short: i16,
        set_list_ushort: u16, set_list_int: i32, set_list_uint: u32
    );
}

fn read_binary(
    parser: &Parser<Row>,
    plan: &Plan,
    header: &Header,
    mut data: &[u8],
    data_start: usize,
    file: &str,
    rows: &mut Rows,
) -> Result<()> {
    let total = data_start + data.len();
    for e in &plan.elements {
        rows.reserve(e, data.len(), e.min_binary);
        let name = &e.def.name;
        for i in 0..e.def.count {
            let offset = total - data.len();
            let at = || format!("{name} {i} (byte {offset})");
            let row = match header.encoding {
                Encoding::BinaryBigEndian => parser.read_big_endian_element(&mut data, e.def),
                _ => parser.read_little_endian_element(&mut data, e.def),
            };
            let row = row.map_err(|err| {
                if err.kind() == std::io::ErrorKind::UnexpectedEof {
                    bad(
                        file,
                        at(),
                        format!(
                            "the file ends inside this element (truncated: the header declares {} '{name}' elements)",
                            e.def.count
                        ),
                    )
                } else {
                    let text = err.to_string();
                    let reason = text.lines().next().unwrap_or("").trim().trim_end_matches('.').to_string();
                    bad(file, at(), format!("malformed binary PLY element: {reason}"))
                }
            })?;
            match e.role {
                Role::Vertex => rows.vertex(row.raw, row.val, &at, file)?,
                Role::Face => rows.face(&row.idx, plan.vertex_count, &at, file)?,
                Role::Other => {}
            }
        }
    }
    Ok(())
}

fn read_ascii(
    plan: &Plan,
    data: &[u8],
    first_line: usize,
    file: &str,
    rows: &mut Rows,
) -> Result<()> {
    let mut lines = data.split(|&b| b == b'\n').enumerate();
    let mut idx: Vec<i64> = Vec::new();
    let mut consumed = 0usize;
    for e in &plan.elements {
        let name = &e.def.name;
        // Each value takes at least one character and one separator.
        rows.reserve(e, data.len() - consumed.min(data.len()), 2 * e.props.len());
        for i in 0..e.def.count {
            // The next line with something on it.
            let (k, line) = loop {
                match lines.next() {
                    Some((k, l)) => {
                        consumed += l.len() + 1;
                        if l.iter().any(|b| !b.is_ascii_whitespace()) {
                            break (k, l);
                        }
                    }
                    None => {
                        return Err(bad(
                            file,
                            format!("{name} {i}"),
                            format!(
                                "the file ends early (truncated: the header declares {} '{name}' elements)",
                                e.def.count
                            ),
                        ))
                    }
                }
            };
            let lineno = first_line + k;
            let at = || format!("{name} {i} (line {lineno})");
            let mut toks = line
                .split(|b| b.is_ascii_whitespace())
                .filter(|t| !t.is_empty());
            let mut raw = [0f64; 3];
            let mut val = [0f32; 3];
            idx.clear();
            let mut seen = 0usize;
            let mut next = |what: &dyn Fn() -> String| -> Result<&[u8]> {
                let t = toks.next().ok_or_else(|| {
                    bad(
                        file,
                        at(),
                        format!("expected {}, found only {seen} values on the line", what()),
                    )
                })?;
                seen += 1;
                Ok(t)
            };
            for (ty, slot) in &e.props {
                match (ty, slot) {
                    (PropertyType::Scalar(t), Slot::Coord(j)) => {
                        let tok = next(&|| format!("coordinate {}", AXES[*j]))?;
                        let (r, v) = parse_coord(tok, t).ok_or_else(|| {
                            bad(
                                file,
                                at(),
                                format!(
                                    "coordinate {} {} is not a number",
                                    AXES[*j],
                                    quote_bytes(tok)
                                ),
                            )
                        })?;
                        raw[*j] = r;
                        val[*j] = v;
                    }
                    (PropertyType::Scalar(_), _) => {
                        let tok = next(&|| "a value".to_string())?;
                        if parse_str::<f64>(tok).is_none() {
                            return Err(bad(
                                file,
                                at(),
                                format!("value {} is not a number", quote_bytes(tok)),
                            ));
                        }
                    }
                    (PropertyType::List(..), slot) => {
                        let tok = next(&|| "a list length".to_string())?;
                        let n = parse_str::<usize>(tok).ok_or_else(|| {
                            bad(
                                file,
                                at(),
                                format!(
                                    "list length {} is not a non-negative integer",
                                    quote_bytes(tok)
                                ),
                            )
                        })?;
                        for k in 0..n {
                            let tok = next(&|| format!("value {} of a {n}-value list", k + 1))?;
                            if *slot == Slot::Indices {
                                let v = parse_str::<i64>(tok).ok_or_else(|| {
                                    bad(
                                        file,
                                        at(),
                                        format!(
                                            "vertex index {} is not an integer",
                                            quote_bytes(tok)
                                        ),
                                    )
                                })?;
                                idx.push(v);
                            } else if parse_str::<f64>(tok).is_none() {
                                return Err(bad(
                                    file,
                                    at(),
                                    format!("value {} is not a number", quote_bytes(tok)),
                                ));
                            }
                        }
                    }
                }
            }
            let extra = toks.count();
            if extra > 0 {
                return Err(bad(
                    file,
                    at(),
                    format!("{extra} more value(s) on the line than the header declares"),
                ));
            }
            match e.role {
                Role::Vertex => rows.vertex(raw, val, &at, file)?,
                Role::Face => rows.face(&idx, plan.vertex_count, &at, file)?,
                Role::Other => {}
            }
        }
    }
    Ok(())
}

fn parse_str<T: std::str::FromStr>(tok: &[u8]) -> Option<T> {
    std::str::from_utf8(tok).ok()?.parse().ok()
}

/// A coordinate as its declared type: float32 is parsed as float32 (the value a binary
/// file would hold), everything else as float64 and then rounded.
fn parse_coord(tok: &[u8], t: &ScalarType) -> Option<(f64, f32)> {
    match t {
        ScalarType::Float => parse_str::<f32>(tok).map(|v| (v as f64, v)),
        ScalarType::Double => parse_str::<f64>(tok).map(|v| (v, v as f32)),
        _ => parse_str::<i64>(tok).map(|v| (v as f64, v as f32)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_line_flattens_control_characters() {
        assert_eq!(one_line("a\n\tb\r\nc"), "a b c");
        assert_eq!(quote("x\ny"), "'x\\ny'");
    }

    #[test]
    fn ply_ascii_square() {
        let ply = b"ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\nproperty float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n4 0 1 2 3\n";
        let t = ply_triangles(ply, "sq.ply").unwrap();
        assert_eq!(t.len(), 2);
        assert_eq!(t[1].v[1], Vec3::new(1.0, 1.0, 0.0));
    }

    /// Found by fuzzing: messages that quoted ply-rs-bw's debug output, or counted the
    /// wrong values.
    #[test]
    fn fuzzed_messages_read_well() {
        let msg = |b: &[u8]| match ply_triangles(b, "f.ply") {
            Err(Error::Input(m)) => m,
            other => panic!("{:?}", other.map(|t| t.len())),
        };
        let m = msg(b"element ce 1\nply\nend_header\n");
        assert_eq!(
            m,
            "f.ply: line 1: malformed PLY header: the file must start with the line 'ply' (the line reads 'element ce 1')"
        );
        assert!(msg(b"").contains("the line reads ''"));
        let ply = b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1\n";
        assert_eq!(
            msg(ply),
            "f.ply: face 0 (line 13): expected value 3 of a 3-value list, found only 3 values on the line"
        );
    }

    #[test]
    fn garbage_never_panics() {
        // A few hostile inputs: the loaders must answer with an error, never panic.
        let cases: [&[u8]; 8] = [
            b"",
            b"ply",
            b"ply\nformat binary_little_endian 1.0\nelement vertex 99999999999\nproperty float x\nproperty float y\nproperty float z\nend_header\n\x00\x00",
            b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nproperty float z\nelement face 1\nproperty list uint int vertex_indices\nend_header\n0 0 0\n4294967295 0 0 0\n",
            b"ply\nformat binary_big_endian 1.0\nelement face 3\nproperty list uint int vertex_indices\nelement vertex 0\nproperty float x\nproperty float y\nproperty float z\nend_header\n\xff\xff\xff\xff",
            b"ply\nformat ascii 1.0\nelement junk 18446744073709551615\nend_header\n",
            b"ply\nformat ascii 1.0\n\xff\xfe\nend_header\n",
            b"ply\nformat binary_little_endian 1.0\nelement face 1\nproperty list int int vertex_indices\nend_header\n\xff\xff\xff\xff",
        ];
        for c in cases {
            assert!(ply_triangles(c, "x.ply").is_err());
        }
        let objs: [&[u8]; 7] = [
            b"f 1 2 3\n",
            b"v 1 2 3\nf -9223372036854775808 1 1\n",
            b"v 1 2 3\nf 1/9223372036854775808/2 1 1\n",
            b"v 1 2 3\nf 1/2/3/4 1 1\n",
            b"v 1 2\n",
            b"v \xff 1 2\n",
            b"v 1 2 3 0\n",
        ];
        for c in objs {
            assert!(
                obj_triangles(c, "x.obj").is_err(),
                "{}",
                String::from_utf8_lossy(c)
            );
        }
        // Odd but valid: texture and normal indices are not looked up.
        let odd = b"v 1 2 3\nv 0 0 0\nv 0 1 0\nf 1/99999999999999999/-7 2//1 3\n";
        assert_eq!(obj_triangles(odd, "x.obj").unwrap().len(), 1);
    }
}
