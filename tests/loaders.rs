//! OBJ and PLY loaders: file order, fan triangulation, the three PLY encodings, and every
//! kind of bad input (each must be `Error::Input` with a one-line message naming
//! the file and the line or element at fault).

use std::path::{Path, PathBuf};
use wattcast::base::error::Error;
use wattcast::base::geom::{Triangle, Vec3};
use wattcast::scene::{builtin, load::load_file};

fn write(dir: &Path, name: &str, bytes: &[u8]) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, bytes).unwrap();
    p
}

fn tris(path: &Path) -> Vec<Triangle> {
    match load_file(path) {
        Ok(m) => m.tris.to_vec(),
        Err(e) => panic!("{} should load: {e}", path.display()),
    }
}

/// The message of the input error that loading `path` must give; checks that it is one
/// line, names the file and contains every piece of `wanted`.
fn input_error(path: &Path, wanted: &[&str]) -> String {
    let msg = match load_file(path) {
        Ok(m) => panic!(
            "{} should not load ({} triangles)",
            path.display(),
            m.tris.len()
        ),
        Err(Error::Input(msg)) => msg,
        Err(e) => panic!("{}: not an input error: {e:?}", path.display()),
    };
    assert!(
        !msg.contains('\n') && !msg.contains('\r'),
        "not one line: {msg:?}"
    );
    let name = path.file_name().unwrap().to_str().unwrap();
    assert!(msg.contains(name), "{msg:?} does not name {name}");
    for w in wanted {
        assert!(msg.contains(w), "{msg:?} does not contain {w:?}");
    }
    msg
}

fn v(x: f32, y: f32, z: f32) -> Vec3 {
    Vec3::new(x, y, z)
}

/// The triangles of `points` that `corners` name, in order.
fn by_index(points: &[Vec3], corners: &[[usize; 3]]) -> Vec<Triangle> {
    corners
        .iter()
        .map(|&[a, b, c]| Triangle::new(points[a], points[b], points[c]))
        .collect()
}

// ---------------------------------------------------------------------------------------
// OBJ
// ---------------------------------------------------------------------------------------

#[test]
fn obj_quads_and_pentagons_fan_in_file_order() {
    let dir = tempfile::tempdir().unwrap();
    let p = write(
        dir.path(),
        "polys.obj",
        b"# a triangle, a quad and a pentagon\n\
          v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 0.5 2 0\n\
          f 1 2 3\n\
          f 1 2 3 4\n\
          f 1 2 3 5 4\n",
    );
    let t = tris(&p);
    let p = [
        v(0., 0., 0.),
        v(1., 0., 0.),
        v(1., 1., 0.),
        v(0., 1., 0.),
        v(0.5, 2., 0.),
    ];
    // The triangle; the quad 1 2 3 4 as (v0, v1, v2), (v0, v2, v3); the pentagon
    // 1 2 3 5 4 as (v0, vk, vk+1).
    let fans = [
        [0, 1, 2],
        [0, 1, 2],
        [0, 2, 3],
        [0, 1, 2],
        [0, 2, 4],
        [0, 4, 3],
    ];
    assert_eq!(t, by_index(&p, &fans));
    let m = load_file(dir.path().join("polys.obj").as_path()).unwrap();
    assert_eq!(m.name, "polys");
    assert_eq!(m.source, dir.path().join("polys.obj").display().to_string());
}

#[test]
fn obj_negative_indices_count_back_from_the_last_vertex() {
    let dir = tempfile::tempdir().unwrap();
    let rel = write(
        dir.path(),
        "rel.obj",
        b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf -3 -2 -1\nv 0 0 1\nf -4 -3 -1\nf 2/1 -1//1 -2/1/1\n",
    );
    let abs = write(
        dir.path(),
        "abs.obj",
        b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\nv 0 0 1\nf 1 2 4\nf 2 4 3\n",
    );
    assert_eq!(tris(&rel), tris(&abs));
    assert_eq!(tris(&rel).len(), 3);
}

#[test]
fn obj_objects_and_groups_keep_file_order() {
    let dir = tempfile::tempdir().unwrap();
    let p = write(
        dir.path(),
        "groups.obj",
        b"mtllib missing.mtl\n\
          o first\nv 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nvn 0 0 1\n\
          f 1/1/1 2/1/1 3/1/1\n\
          g second\nv 0 0 1\n\
          usemtl red\nf 1 2 4\n\
          l 1 2 3\n\
          usemtl blue\nf 2 3 4\r\n\
          o third\nv 5 5 5\n  f 5 1 2 # trailing comment\n\
          g second\nf 4 3 1\n\
          s off\np 1\n",
    );
    let t = tris(&p);
    let q = [
        v(0., 0., 0.),
        v(1., 0., 0.),
        v(0., 1., 0.),
        v(0., 0., 1.),
        v(5., 5., 5.),
    ];
    let faces = [[0, 1, 2], [0, 1, 3], [1, 2, 3], [4, 0, 1], [3, 2, 0]];
    assert_eq!(t, by_index(&q, &faces));
}

#[test]
fn obj_vertex_weights_and_colours() {
    let dir = tempfile::tempdir().unwrap();
    let p = write(
        dir.path(),
        "w.obj",
        b"v 2 0 0 2\nv 0 1 0 0.5 0.5 0.5\nv 0 0 4 4\nf 1 2 3\n",
    );
    assert_eq!(
        tris(&p),
        vec![Triangle::new(v(1., 0., 0.), v(0., 1., 0.), v(0., 0., 1.))]
    );
}

// ---------------------------------------------------------------------------------------
// PLY
// ---------------------------------------------------------------------------------------

/// A unit cube: 8 vertices, 6 quads (12 triangles), with extra properties and elements the
/// loader must step over.
const CUBE_V: [[f32; 3]; 8] = [
    [0.0, 0.0, 0.0],
    [1.0, 0.0, 0.0],
    [1.0, 1.0, 0.0],
    [0.0, 1.0, 0.0],
    [0.0, 0.0, 1.0],
    [1.0, 0.0, 1.0],
    [1.0, 1.0, 1.0],
    [0.0, 1.0, 1.0],
];
const CUBE_F: [[i32; 4]; 6] = [
    [0, 3, 2, 1],
    [4, 5, 6, 7],
    [0, 1, 5, 4],
    [2, 3, 7, 6],
    [1, 2, 6, 5],
    [0, 4, 7, 3],
];

fn cube_header(format: &str) -> String {
    format!(
        "ply\nformat {format} 1.0\ncomment made by the wattcast tests\n\
         element vertex 8\nproperty float x\nproperty float y\nproperty float z\n\
         property uchar red\nproperty float confidence\n\
         element face 6\nproperty list uchar int vertex_indices\nproperty int flags\n\
         element edge 1\nproperty int vertex1\nproperty int vertex2\n\
         end_header\n"
    )
}

fn cube_ascii() -> Vec<u8> {
    let mut s = cube_header("ascii");
    for (i, p) in CUBE_V.iter().enumerate() {
        s += &format!("{} {} {} {} 0.5 \n", p[0], p[1], p[2], i * 10);
    }
    for f in CUBE_F {
        s += &format!("4 {} {} {} {} 7\n", f[0], f[1], f[2], f[3]);
    }
    s += "0 1\n";
    s.into_bytes()
}

fn cube_binary(big: bool) -> Vec<u8> {
    let mut b = cube_header(if big {
        "binary_big_endian"
    } else {
        "binary_little_endian"
    })
    .into_bytes();
    let f32b = |x: f32| {
        if big {
            x.to_be_bytes()
        } else {
            x.to_le_bytes()
        }
    };
    let i32b = |x: i32| {
        if big {
            x.to_be_bytes()
        } else {
            x.to_le_bytes()
        }
    };
    for (i, p) in CUBE_V.iter().enumerate() {
        for c in p {
            b.extend(f32b(*c));
        }
        b.push(i as u8 * 10);
        b.extend(f32b(0.5));
    }
    for f in CUBE_F {
        b.push(4);
        for i in f {
            b.extend(i32b(i));
        }
        b.extend(i32b(7));
    }
    b.extend(i32b(0));
    b.extend(i32b(1));
    b
}

fn cube_triangles() -> Vec<Triangle> {
    let p = |i: i32| {
        let c = CUBE_V[i as usize];
        v(c[0], c[1], c[2])
    };
    let mut out = Vec::new();
    for f in CUBE_F {
        out.push(Triangle::new(p(f[0]), p(f[1]), p(f[2])));
        out.push(Triangle::new(p(f[0]), p(f[2]), p(f[3])));
    }
    out
}

#[test]
fn ply_ascii_and_both_binary_encodings_give_the_same_mesh() {
    let dir = tempfile::tempdir().unwrap();
    let a = tris(&write(dir.path(), "cube_ascii.ply", &cube_ascii()));
    let le = tris(&write(dir.path(), "cube_le.ply", &cube_binary(false)));
    let be = tris(&write(dir.path(), "cube_be.ply", &cube_binary(true)));
    assert_eq!(a, cube_triangles());
    assert_eq!(le, a);
    assert_eq!(be, a);
    let m = load_file(&dir.path().join("cube_be.ply")).unwrap();
    assert_eq!(m.name, "cube_be");
    assert_eq!(m.active.len(), 12);
}

#[test]
fn ply_double_coordinates_and_other_index_types() {
    let dir = tempfile::tempdir().unwrap();
    let header = "ply\nformat binary_little_endian 1.0\nelement vertex 3\n\
                  property double x\nproperty double y\nproperty double z\n\
                  element face 1\nproperty list ushort uint vertex_index\nend_header\n";
    let mut b = header.as_bytes().to_vec();
    for c in [0.0f64, 0.0, 0.0, 1.0, 0.0, 0.0, 0.25, 1.5, -2.0] {
        b.extend(c.to_le_bytes());
    }
    b.extend(3u16.to_le_bytes());
    for i in [0u32, 1, 2] {
        b.extend(i.to_le_bytes());
    }
    let t = tris(&write(dir.path(), "double.ply", &b));
    assert_eq!(
        t,
        vec![Triangle::new(
            v(0., 0., 0.),
            v(1., 0., 0.),
            v(0.25, 1.5, -2.0)
        )]
    );

    let ascii = "ply\r\nformat ascii 1.0\r\nelement vertex 3\r\nproperty double x\r\nproperty double y\r\n\
                 property double z\r\nelement face 1\r\nproperty list uint8 int32 vertex_index\r\nend_header\r\n\
                 0 0 0\r\n1 0 0\r\n\r\n0.25 1.5 -2\r\n3 0 1 2\r\n";
    assert_eq!(
        tris(&write(dir.path(), "double_crlf.ply", ascii.as_bytes())),
        t
    );
}

#[test]
fn stanford_files_load_as_files_and_built_ins() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes");
    let bunny = builtin::load("bunny").unwrap().unwrap();
    assert_eq!(bunny.tris.len(), 69_451);
    assert_eq!(bunny.name, "bunny");
    let dragon = builtin::load("dragon").unwrap().unwrap();
    assert_eq!(dragon.tris.len(), 47_794);
    let file = load_file(&root.join("bun_zipper.ply")).unwrap();
    assert_eq!(file.tris[..], bunny.tris[..]);
    assert_eq!(file.name, "bun_zipper");
    let small = load_file(&root.join("bun_zipper_res4.ply")).unwrap();
    assert_eq!(small.tris.len(), 948);
}

// ---------------------------------------------------------------------------------------
// Bad input: every fault is named with where it is
// ---------------------------------------------------------------------------------------

#[test]
fn missing_file() {
    let dir = tempfile::tempdir().unwrap();
    input_error(&dir.path().join("nowhere.obj"), &["cannot read"]);
    input_error(&dir.path().join("nowhere.ply"), &["cannot read"]);
}

#[test]
fn unreadable_file_a_directory() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path().join("folder.ply");
    std::fs::create_dir(&d).unwrap();
    input_error(&d, &["not a regular file (a directory)"]);
}

#[test]
fn malformed_obj_lines() {
    let dir = tempfile::tempdir().unwrap();
    let cases: [(&str, &[u8], &str); 6] = [
        (
            "coord.obj",
            b"v 0 0 0\nv 1 x 0\nv 0 1 0\nf 1 2 3\n",
            "line 2",
        ),
        ("short.obj", b"v 0 0 0\nv 1 0\n", "line 2"),
        (
            "face.obj",
            b"v 0 0 0\nv 1 0 0\nv 0 1 0\n\nf 1 2 three\n",
            "line 5",
        ),
        (
            "slashes.obj",
            b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1/1/1/1 2 3\n",
            "line 4",
        ),
        ("weight.obj", b"v 0 0 0\nv 1 0 0 0\n", "line 2"),
        ("utf8.obj", b"v 0 0 0\n# \xff\xfe\n", "line 2"),
    ];
    for (name, bytes, line) in cases {
        input_error(&write(dir.path(), name, bytes), &[line]);
    }
}

#[test]
fn malformed_ply_header() {
    let dir = tempfile::tempdir().unwrap();
    let cases: [(&str, &str, &str); 6] = [
        ("typo.ply", "ply\nformat ascii 1.0\nelemnt vertex 3\nend_header\n", "line 3"),
        ("magic.ply", "plx\nformat ascii 1.0\nend_header\n", "line 1"),
        ("noend.ply", "ply\nformat ascii 1.0\nelement vertex 0\nproperty float x\n", "header"),
        (
            "noz.ply",
            "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nend_header\n0 0\n",
            "line 3",
        ),
        (
            "twice.ply",
            "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float x\nproperty float y\nproperty float z\nend_header\n0 0 0 0\n",
            "line 3",
        ),
        (
            "floatidx.ply",
            "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n\
             element face 1\nproperty list uchar float vertex_indices\nend_header\n",
            "line 7",
        ),
    ];
    for (name, text, at) in cases {
        input_error(&write(dir.path(), name, text.as_bytes()), &[at, "header"]);
    }
}

#[test]
fn malformed_ply_payload() {
    let dir = tempfile::tempdir().unwrap();
    let mut text = String::from_utf8(cube_ascii()).unwrap();
    text = text.replace("1 1 0 20", "1 one 0 20");
    let msg = input_error(
        &write(dir.path(), "word.ply", text.as_bytes()),
        &["vertex 2", "line 19"],
    );
    assert!(msg.contains("'one'"), "{msg}");
    let extra = String::from_utf8(cube_ascii())
        .unwrap()
        .replace("4 4 5 6 7 7", "4 4 5 6 7 7 9");
    input_error(
        &write(dir.path(), "extra.ply", extra.as_bytes()),
        &["face 1", "line 26"],
    );
}

#[test]
fn truncated_binary_ply() {
    let dir = tempfile::tempdir().unwrap();
    let full = cube_binary(false);
    let header_len = cube_header("binary_little_endian").len();
    // Vertices are 17 bytes: cut in the middle of vertex 2.
    let cut = &full[..header_len + 2 * 17 + 5];
    input_error(
        &write(dir.path(), "cut_vertex.ply", cut),
        &["vertex 2", "truncated"],
    );
    // Cut inside the last face.
    let cut = &full[..header_len + 8 * 17 + 5 * 21 + 9];
    input_error(
        &write(dir.path(), "cut_face.ply", cut),
        &["face 5", "truncated"],
    );
    // An ASCII file that stops early.
    let text = String::from_utf8(cube_ascii()).unwrap();
    let cut = &text[..text.find("4 0 3 2 1").unwrap()];
    input_error(
        &write(dir.path(), "cut_ascii.ply", cut.as_bytes()),
        &["face 0", "truncated"],
    );
    // A huge declared count must neither allocate it nor hang.
    let huge =
        "ply\nformat binary_big_endian 1.0\nelement vertex 4000000000000\nproperty float x\n\
                property float y\nproperty float z\nend_header\n\x00\x00\x00\x00";
    input_error(
        &write(dir.path(), "huge.ply", huge.as_bytes()),
        &["vertex 0", "truncated"],
    );
}

/// OBJ files that must be refused: (file, content, what the message must say).
const BAD_OBJ: [(&str, &[u8], &[&str]); 8] = [
    // A face index out of range, counted from the start or back from the end.
    (
        "range.obj",
        b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\nf 1 2 4\n",
        &["line 5", "4"],
    ),
    (
        "range_rel.obj",
        b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf -4 1 2\n",
        &["line 4", "-4"],
    ),
    // Index 0.
    (
        "zero.obj",
        b"v 0 0 0\nv 1 0 0\nv 0 1 0\n# fine so far\nf 0 1 2\n",
        &["line 5", "0"],
    ),
    // NaN, infinite and out-of-range coordinates.
    (
        "nan.obj",
        b"v 0 0 0\nv nan 0 0\nv 0 1 0\nf 1 2 3\n",
        &["line 2", "NaN"],
    ),
    (
        "inf.obj",
        b"v 0 0 0\nv 0 0 0\nv 0 -inf 0\nf 1 2 3\n",
        &["line 3", "infinite"],
    ),
    (
        "big.obj",
        b"v 0 0 1e39\nv 1 0 0\nv 0 1 0\nf 1 2 3\n",
        &["line 1", "float32 range"],
    ),
    // No triangles: only vertices, or only triangles of zero area.
    (
        "points.obj",
        b"v 0 0 0\nv 1 0 0\nv 0 1 0\n",
        &["no triangles"],
    ),
    (
        "flat.obj",
        b"v 0 0 0\nv 1 1 1\nv 2 2 2\nf 1 2 3\nf 1 1 2\n",
        &["no triangles", "2 of zero area"],
    ),
];

/// The ASCII cube with one line changed that must be refused: (file, text replaced, its
/// replacement, what the message must say).
const BAD_CUBE: [(&str, &str, &str, &[&str]); 3] = [
    // A face index out of range.
    (
        "range.ply",
        "4 4 5 6 7 7",
        "4 4 5 6 8 7",
        &["face 1", "line 26", "8"],
    ),
    // A NaN coordinate.
    (
        "nan.ply",
        "1 1 0 20",
        "1 NaN 0 20",
        &["vertex 2", "line 19", "NaN"],
    ),
    // A face with two vertices.
    (
        "two.ply",
        "4 2 3 7 6 7",
        "2 2 3 7",
        &["face 3", "line 28", "2 vertices"],
    ),
];

#[test]
fn bad_values_name_their_line_or_element() {
    let dir = tempfile::tempdir().unwrap();
    for (name, bytes, wanted) in BAD_OBJ {
        input_error(&write(dir.path(), name, bytes), wanted);
    }
    for (name, from, to, wanted) in BAD_CUBE {
        let ply = String::from_utf8(cube_ascii()).unwrap().replace(from, to);
        input_error(&write(dir.path(), name, ply.as_bytes()), wanted);
    }
    let two = b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\nf 1 2\n";
    input_error(
        &write(dir.path(), "two.obj", two),
        &["line 5", "2 vertices"],
    );
    // Binary files: a face index of -1 (big endian, face 3, its second index) and an
    // infinite coordinate (little endian, vertex 5, z).
    let mut bin = cube_binary(true);
    let at = cube_header("binary_big_endian").len() + 8 * 17 + 3 * 21 + 1 + 4;
    bin[at..at + 4].copy_from_slice(&(-1i32).to_be_bytes());
    input_error(&write(dir.path(), "range_be.ply", &bin), &["face 3", "-1"]);
    let mut bin = cube_binary(false);
    let at = cube_header("binary_little_endian").len() + 5 * 17 + 8;
    bin[at..at + 4].copy_from_slice(&f32::INFINITY.to_le_bytes());
    input_error(
        &write(dir.path(), "inf_le.ply", &bin),
        &["vertex 5", "infinite"],
    );
    let ply = "ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\n\
               property float z\nend_header\n0 0 0\n1 1 1\n";
    input_error(
        &write(dir.path(), "points.ply", ply.as_bytes()),
        &["no triangles"],
    );
}

#[test]
fn one_good_triangle_among_degenerate_ones_loads_keeping_every_id() {
    let dir = tempfile::tempdir().unwrap();
    let obj = b"v 0 0 0\nv 1 1 1\nv 2 2 2\nv 1 0 0\nf 1 2 3\nf 1 4 2\nf 3 3 3\n";
    let m = load_file(&write(dir.path(), "mixed.obj", obj)).unwrap();
    assert_eq!(m.tris.len(), 3);
    assert_eq!(m.active, vec![1]);
}

// ---------------------------------------------------------------------------------------
// In-memory entry points (what the fuzz targets call)
// ---------------------------------------------------------------------------------------

#[test]
fn byte_loaders_match_the_file_loader() {
    use wattcast::scene::load::{load_bytes, load_obj_bytes, load_ply_bytes};
    let dir = tempfile::tempdir().unwrap();
    let obj: &[u8] = b"v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 3 4\n";
    let p = write(dir.path(), "quad.obj", obj);
    let want = load_file(&p).unwrap();
    let name = p.to_str().unwrap();
    for got in [load_obj_bytes(name, obj), load_bytes(name, obj)] {
        let got = got.unwrap();
        assert_eq!(got.tris.to_vec(), want.tris.to_vec());
        assert_eq!((got.name.as_str(), got.source.as_str()), ("quad", name));
    }
    let ply = cube_ascii();
    let p = write(dir.path(), "cube.PLY", &ply);
    let want = load_file(&p).unwrap();
    let name = p.to_str().unwrap();
    for got in [load_ply_bytes(name, &ply), load_bytes(name, &ply)] {
        assert_eq!(got.unwrap().tris.to_vec(), want.tris.to_vec());
    }
    // By content when the name has no known extension; refused otherwise.
    assert_eq!(
        load_bytes("cube.txt", &ply).unwrap().tris.len(),
        want.tris.len()
    );
    match load_bytes("quad.txt", obj) {
        Err(Error::Input(m)) => assert!(m.starts_with("quad.txt: unsupported file type"), "{m}"),
        other => panic!("{:?}", other.map(|m| m.tris.len())),
    }
    // Errors name the given name, as they name a path.
    match load_obj_bytes("mem.obj", b"v 0 0\n") {
        Err(Error::Input(m)) => assert!(m.starts_with("mem.obj: line 1: "), "{m}"),
        other => panic!("{:?}", other.map(|m| m.tris.len())),
    }
}
