//! The thesis' five test scenes (section 5.1, Figures 5-1 to 5-5), built into the binary.
//!
//! - `triangle`: the Single Triangle scene.
//! - `toys`: a stand-in for Wald et al.'s Toy Scene: a floor slab and five wind-up toys,
//!   11,141 triangles, generated here from spheres, cylinders, cones, tori and boxes.
//! - `dragon`, `bunny`: the Stanford models, embedded as PLY and parsed by the PLY loader.
//! - `complex`: the "teapot in a stadium" Complex Scene, 98,867 triangles: the full bunny at
//!   1/15 of its volume in the centre, and procedural stand-ins of the thesis' car, urn,
//!   torus knot and spider with their exact triangle counts.
//!
//! Everything is deterministic: no randomness, and the same triangles in the same order on
//! every load. Geometry is computed in float64 and rounded to float32 once. Every procedural
//! part is a closed mesh wound counter-clockwise seen from outside (checked by the tests
//! through its signed volume). y is up in every model.

use super::{load, Mesh};
use crate::base::error::Result;
use crate::base::geom::{Triangle, Vec3};
use glam::{DAffine3, DQuat, DVec3};
use std::f64::consts::{FRAC_PI_2, PI, TAU};

/// The built-in scene names, in the thesis' order of Figures 5-1 to 5-5.
pub const NAMES: [&str; 5] = ["triangle", "toys", "dragon", "bunny", "complex"];

static BUNNY_PLY: &[u8] = include_bytes!(concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/scenes/bun_zipper.ply"
));
static DRAGON_PLY: &[u8] = include_bytes!(concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/scenes/dragon_vrip_res3.ply"
));

/// Triangle counts the thesis gives (section 5.1).
pub const TOYS_TRIANGLES: usize = 11_141;
pub const DRAGON_TRIANGLES: usize = 47_794;
pub const BUNNY_TRIANGLES: usize = 69_451;
pub const COMPLEX_TRIANGLES: usize = 98_867;
/// The Complex Scene's parts, in mesh order after the bunny.
pub const CAR_TRIANGLES: usize = 16_646;
pub const URN_TRIANGLES: usize = 604;
pub const KNOT_TRIANGLES: usize = 2_880;
pub const SPIDER_TRIANGLES: usize = 9_286;

/// The toy scene is modelled with y up and then tilted this many degrees about the x axis,
/// far edge up, so that the default camera (on +z, looking down -z) sees the floor from
/// above as in the thesis' Figure 5-2 instead of edge-on. 0 leaves the floor horizontal.
pub const TOYS_TILT_DEGREES: f64 = 30.0;

/// One line saying what a built-in scene is and where it comes from.
pub fn describe(name: &str) -> &'static str {
    match name {
        "triangle" => "Single Triangle scene (thesis Figure 5-1): one triangle facing the default camera",
        "toys" => {
            "Toy Scene stand-in (thesis Figure 5-2, after Wald et al. 2006): a floor slab and five procedural wind-up toys, 11,141 triangles, generated in src/scene/builtin.rs"
        }
        "dragon" => {
            "Small Dragon (thesis Figure 5-3): dragon_vrip_res3.ply, 47,794 triangles, from The Stanford 3D Scanning Repository (Curless and Levoy 1996; please credit it and do not use it commercially)"
        }
        "bunny" => {
            "Stanford Bunny (thesis Figure 5-4): bun_zipper.ply, 69,451 triangles, from The Stanford 3D Scanning Repository (Turk and Levoy 1994; please credit it and do not use it commercially)"
        }
        "complex" => {
            "Complex Scene stand-in (thesis Figure 5-5): the Stanford Bunny (Stanford 3D Scanning Repository) at 1/15 volume in the centre with procedural car, urn, torus knot and spider, 98,867 triangles"
        }
        _ => "not a built-in scene",
    }
}

/// The built-in scene `name`, or `None` when `name` is not one of [`NAMES`].
pub fn load(name: &str) -> Result<Option<Mesh>> {
    let tris = match name {
        "triangle" => to_f32(&triangle()),
        "toys" => to_f32(&toys()),
        "dragon" => load::ply_triangles(
            DRAGON_PLY,
            "built-in scene dragon (scenes/dragon_vrip_res3.ply)",
        )?,
        "bunny" => bunny()?,
        "complex" => complex()?,
        _ => return Ok(None),
    };
    Mesh::new(name, describe(name), tris).map(Some)
}

fn bunny() -> Result<Vec<Triangle>> {
    load::ply_triangles(BUNNY_PLY, "built-in scene bunny (scenes/bun_zipper.ply)")
}

// ---------------------------------------------------------------------------------------
// Procedural parts: closed meshes in float64, counter-clockwise seen from outside
// ---------------------------------------------------------------------------------------

type Tri = [DVec3; 3];

fn to_f32(tris: &[Tri]) -> Vec<Triangle> {
    tris.iter()
        .map(|t| Triangle::new(t[0].as_vec3(), t[1].as_vec3(), t[2].as_vec3()))
        .collect()
}

/// `part` moved by `xf` (which must not mirror).
fn xf(part: Vec<Tri>, xf: DAffine3) -> Vec<Tri> {
    part.into_iter()
        .map(|t| {
            [
                xf.transform_point3(t[0]),
                xf.transform_point3(t[1]),
                xf.transform_point3(t[2]),
            ]
        })
        .collect()
}

fn at(t: DVec3) -> DAffine3 {
    DAffine3::from_translation(t)
}

fn scaled(s: DVec3, t: DVec3) -> DAffine3 {
    DAffine3::from_scale_rotation_translation(s, DQuat::IDENTITY, t)
}

/// Maps the unit segment y in [0, 1] of a part onto the segment `a` -> `b` (y scaled to the
/// segment's length, x and z kept).
fn along(a: DVec3, b: DVec3) -> DAffine3 {
    let d = b - a;
    let len = d.length();
    let rot = DQuat::from_rotation_arc(DVec3::Y, d / len);
    DAffine3::from_scale_rotation_translation(DVec3::new(1.0, len, 1.0), rot, a)
}

/// Signed volume (positive for a closed mesh wound counter-clockwise seen from outside).
fn signed_volume(tris: &[Tri]) -> f64 {
    tris.iter().map(|t| t[0].dot(t[1].cross(t[2]))).sum::<f64>() / 6.0
}

/// Surface of revolution about the y axis: `profile` is (radius, y) from bottom to top;
/// a point with radius 0 on the axis closes the surface with a fan. `n` segments around.
/// Triangles: 2n per band between two off-axis points, n per band touching the axis.
fn lathe(profile: &[(f64, f64)], n: usize) -> Vec<Tri> {
    let ring: Vec<(f64, f64)> = (0..n)
        .map(|j| (TAU * j as f64 / n as f64).sin_cos())
        .collect();
    let p = |(r, y): (f64, f64), j: usize| {
        if r == 0.0 {
            return DVec3::new(0.0, y, 0.0);
        }
        let (s, c) = ring[j % n];
        DVec3::new(r * c, y, -r * s)
    };
    let mut out = Vec::new();
    for w in profile.windows(2) {
        let (lo, hi) = (w[0], w[1]);
        for j in 0..n {
            let (a, b, c, d) = (p(lo, j), p(lo, j + 1), p(hi, j + 1), p(hi, j));
            match (lo.0 == 0.0, hi.0 == 0.0) {
                (true, true) => {}
                (true, false) => out.push([a, c, d]),
                (false, true) => out.push([a, b, c]),
                (false, false) => {
                    out.push([a, b, c]);
                    out.push([a, c, d]);
                }
            }
        }
    }
    out
}

/// UV sphere of radius `r` about the origin: 2 n (stacks - 1) triangles.
fn sphere(r: f64, n: usize, stacks: usize) -> Vec<Tri> {
    let profile: Vec<(f64, f64)> = (0..=stacks)
        .map(|i| {
            if i == 0 {
                (0.0, -r)
            } else if i == stacks {
                (0.0, r)
            } else {
                let (s, c) = (-FRAC_PI_2 + PI * i as f64 / stacks as f64).sin_cos();
                (r * c, r * s)
            }
        })
        .collect();
    lathe(&profile, n)
}

/// Capped cylinder of radius `r` from y = 0 to y = `h`, `bands` bands along its length:
/// 2 n (bands + 1) triangles.
fn cylinder(r: f64, h: f64, n: usize, bands: usize) -> Vec<Tri> {
    let mut profile = vec![(0.0, 0.0)];
    profile.extend((0..=bands).map(|i| (r, h * i as f64 / bands as f64)));
    profile.push((0.0, h));
    lathe(&profile, n)
}

/// Capped cone of base radius `r` at y = 0 and apex at y = `h`: 2 n triangles.
fn cone(r: f64, h: f64, n: usize) -> Vec<Tri> {
    lathe(&[(0.0, 0.0), (r, 0.0), (0.0, h)], n)
}

/// Torus about the y axis (ring in the xz plane): 2 m k triangles.
fn torus(big: f64, small: f64, m: usize, k: usize) -> Vec<Tri> {
    let p = |i: usize, j: usize| {
        let (su, cu) = (TAU * (i % m) as f64 / m as f64).sin_cos();
        let (sv, cv) = (TAU * (j % k) as f64 / k as f64).sin_cos();
        let rr = big + small * cv;
        DVec3::new(rr * cu, small * sv, -rr * su)
    };
    let mut out = Vec::with_capacity(2 * m * k);
    for i in 0..m {
        for j in 0..k {
            let (a, b, c, d) = (p(i, j), p(i + 1, j), p(i + 1, j + 1), p(i, j + 1));
            out.push([a, b, c]);
            out.push([a, c, d]);
        }
    }
    out
}

/// Orient a triangle of a convex part so that it faces away from `inside`.
fn facing_out(t: Tri, inside: DVec3) -> Tri {
    let n = (t[1] - t[0]).cross(t[2] - t[0]);
    let c = (t[0] + t[1] + t[2]) / 3.0;
    if n.dot(c - inside) < 0.0 {
        [t[0], t[2], t[1]]
    } else {
        t
    }
}

/// Axis-aligned box: 12 triangles.
fn cuboid(min: DVec3, max: DVec3) -> Vec<Tri> {
    let corner = |i: usize| {
        DVec3::new(
            if i & 1 == 0 { min.x } else { max.x },
            if i & 2 == 0 { min.y } else { max.y },
            if i & 4 == 0 { min.z } else { max.z },
        )
    };
    const FACES: [[usize; 4]; 6] = [
        [0, 1, 3, 2],
        [4, 5, 7, 6],
        [0, 1, 5, 4],
        [2, 3, 7, 6],
        [0, 2, 6, 4],
        [1, 3, 7, 5],
    ];
    let inside = (min + max) * 0.5;
    let mut out = Vec::with_capacity(12);
    for f in FACES {
        let [a, b, c, d] = f.map(corner);
        out.push(facing_out([a, b, c], inside));
        out.push(facing_out([a, c, d], inside));
    }
    out
}

/// A tube of radius `r` and `k` sides through `rings` (centre, normal, binormal). Closed
/// tubes join the last ring to the first (2 m k triangles for m rings); open ones are capped
/// with fans (2 (m - 1) k + 2 k triangles).
fn tube(rings: &[(DVec3, DVec3, DVec3)], r: f64, k: usize, closed: bool) -> Vec<Tri> {
    let m = rings.len();
    let point = |i: usize, j: usize| {
        let (c, n, b) = rings[i % m];
        let (s, co) = (TAU * (j % k) as f64 / k as f64).sin_cos();
        c + (n * co + b * s) * r
    };
    let mut out = Vec::new();
    let segments = if closed { m } else { m - 1 };
    for i in 0..segments {
        for j in 0..k {
            let (a, b, c, d) = (
                point(i, j),
                point(i + 1, j),
                point(i + 1, j + 1),
                point(i, j + 1),
            );
            out.push([a, b, c]);
            out.push([a, c, d]);
        }
    }
    if !closed {
        for j in 0..k {
            out.push([rings[0].0, point(0, j + 1), point(0, j)]);
            out.push([rings[m - 1].0, point(m - 1, j), point(m - 1, j + 1)]);
        }
    }
    if signed_volume(&out) < 0.0 {
        for t in &mut out {
            t.swap(1, 2);
        }
    }
    out
}

/// Rings along an open polyline with parallel-transported frames.
fn transported_frames(points: &[DVec3]) -> Vec<(DVec3, DVec3, DVec3)> {
    let m = points.len();
    let tangent = |i: usize| {
        let a = points[i.saturating_sub(1)];
        let b = points[(i + 1).min(m - 1)];
        (b - a).normalize()
    };
    let t0 = tangent(0);
    let mut n = t0.any_orthonormal_vector();
    let mut out = Vec::with_capacity(m);
    let mut t_prev = t0;
    for (i, &p) in points.iter().enumerate() {
        let t = tangent(i);
        n = DQuat::from_rotation_arc(t_prev, t) * n;
        n = (n - t * n.dot(t)).normalize();
        out.push((p, n, t.cross(n)));
        t_prev = t;
    }
    out
}

/// Wind-up key standing on y = 0 along +y: a shaft and a bow of two rings (4 n + 4 m k
/// triangles).
fn key(scale: f64, n: usize, m: usize, k: usize) -> Vec<Tri> {
    let mut out = cylinder(0.06 * scale, 0.45 * scale, n, 1);
    for side in [-1.0, 1.0] {
        let c = DVec3::new(side * 0.17 * scale, 0.55 * scale, 0.0);
        let rot = DAffine3::from_rotation_translation(DQuat::from_rotation_x(FRAC_PI_2), c);
        out.extend(xf(torus(0.15 * scale, 0.04 * scale, m, k), rot));
    }
    out
}

// ---------------------------------------------------------------------------------------
// Scene 1: Single Triangle
// ---------------------------------------------------------------------------------------

/// One triangle in the z = 0 plane. The default camera frames the bounding sphere of its
/// bounding box (half-diagonal sqrt 2) from +z, so the triangle spans 65% of the image's
/// height and, in a square image, 65% of its width (21% of its pixels: no triangle can
/// cover more than half of its own bounding box).
fn triangle() -> Vec<Tri> {
    vec![[
        DVec3::new(-1.0, -1.0, 0.0),
        DVec3::new(1.0, -1.0, 0.0),
        DVec3::new(0.0, 1.0, 0.0),
    ]]
}

// ---------------------------------------------------------------------------------------
// Scene 2: Toy Scene stand-in
// ---------------------------------------------------------------------------------------

/// Floor slab: x in [-10, 10], z in [-7, 7], top at y = 0, 0.4 thick; the top is a grid of
/// `nx` x `nz` cells, the solid bottom 3 triangles (a fan from the middle of the front edge:
/// this is what makes the scene's count odd), the four sides 2 each.
fn floor(nx: usize, nz: usize) -> Vec<Tri> {
    let (x0, x1, z0, z1, y0) = (-10.0, 10.0, -7.0, 7.0, -0.4);
    let inside = DVec3::new(0.0, y0 * 0.5, 0.0);
    let g = |i: usize, j: usize| {
        DVec3::new(
            x0 + (x1 - x0) * i as f64 / nx as f64,
            0.0,
            z0 + (z1 - z0) * j as f64 / nz as f64,
        )
    };
    let mut out = Vec::new();
    for j in 0..nz {
        for i in 0..nx {
            let (a, b, c, d) = (g(i, j), g(i + 1, j), g(i + 1, j + 1), g(i, j + 1));
            out.push(facing_out([a, b, c], inside));
            out.push(facing_out([a, c, d], inside));
        }
    }
    let p = |x: f64, y: f64, z: f64| DVec3::new(x, y, z);
    let m = p(0.0, y0, z1);
    for (a, b) in [
        (p(x0, y0, z1), p(x0, y0, z0)),
        (p(x0, y0, z0), p(x1, y0, z0)),
        (p(x1, y0, z0), p(x1, y0, z1)),
    ] {
        out.push(facing_out([m, a, b], inside));
    }
    let sides = [
        [p(x0, y0, z0), p(x1, y0, z0), p(x1, 0.0, z0), p(x0, 0.0, z0)],
        [p(x0, y0, z1), p(x1, y0, z1), p(x1, 0.0, z1), p(x0, 0.0, z1)],
        [p(x0, y0, z0), p(x0, y0, z1), p(x0, 0.0, z1), p(x0, 0.0, z0)],
        [p(x1, y0, z0), p(x1, y0, z1), p(x1, 0.0, z1), p(x1, 0.0, z0)],
    ];
    for [a, b, c, d] in sides {
        out.push(facing_out([a, b, c], inside));
        out.push(facing_out([a, c, d], inside));
    }
    out
}

/// The back of a toy faces -z; a key sticks out of it horizontally at `at`.
fn key_at(pos: DVec3, scale: f64) -> Vec<Tri> {
    xf(
        key(scale, 10, 12, 6),
        DAffine3::from_rotation_translation(DQuat::from_rotation_x(-FRAC_PI_2), pos),
    )
}

/// Tin robot, about 2.6 tall: box torso and head, round eyes, antenna, arms, legs.
fn robot() -> Vec<Tri> {
    let v = DVec3::new;
    let mut o = Vec::new();
    o.extend(cuboid(v(-0.6, 1.0, -0.4), v(0.6, 2.0, 0.4))); // torso
    o.extend(cuboid(v(-0.4, 2.05, -0.35), v(0.4, 2.6, 0.35))); // head
    o.extend(cuboid(v(-0.25, 1.3, 0.4), v(0.25, 1.6, 0.48))); // chest plate
    for s in [-1.0, 1.0] {
        let eye = DAffine3::from_rotation_translation(
            DQuat::from_rotation_x(FRAC_PI_2),
            v(s * 0.17, 2.38, 0.33),
        );
        o.extend(xf(cylinder(0.09, 0.08, 16, 1), eye));
        o.extend(xf(sphere(0.13, 12, 8), at(v(s * 0.72, 1.85, 0.0)))); // shoulder
        o.extend(xf(
            cylinder(0.09, 1.0, 12, 2),
            along(v(s * 0.75, 1.85, 0.0), v(s * 0.9, 1.0, 0.25)),
        )); // arm
        o.extend(xf(sphere(0.14, 12, 8), at(v(s * 0.9, 0.95, 0.27)))); // hand
        o.extend(cuboid(
            v(s * 0.35 - 0.15, 0.2, -0.15),
            v(s * 0.35 + 0.15, 1.0, 0.15),
        )); // leg
        o.extend(cuboid(
            v(s * 0.35 - 0.2, 0.0, -0.2),
            v(s * 0.35 + 0.2, 0.2, 0.35),
        )); // foot
    }
    o.extend(xf(cylinder(0.03, 0.35, 8, 1), at(v(0.0, 2.6, 0.0)))); // antenna
    o.extend(xf(sphere(0.08, 12, 8), at(v(0.0, 3.0, 0.0))));
    o.extend(key_at(v(0.0, 1.5, -0.4), 1.0));
    o
}

/// Wind-up mouse, about 2.4 long: ellipsoid body on four wheels, ears, snout, curled tail.
fn mouse() -> Vec<Tri> {
    let v = DVec3::new;
    let mut o = Vec::new();
    o.extend(xf(
        sphere(1.0, 26, 17),
        scaled(v(0.7, 0.6, 1.2), v(0.0, 0.75, 0.0)),
    )); // body
    o.extend(xf(
        cone(0.3, 0.6, 20),
        DAffine3::from_rotation_translation(DQuat::from_rotation_x(FRAC_PI_2), v(0.0, 0.8, 1.0)),
    )); // snout
    o.extend(xf(sphere(0.09, 10, 6), at(v(0.0, 0.8, 1.62)))); // nose
    for s in [-1.0, 1.0] {
        let ear = DAffine3::from_scale_rotation_translation(
            v(1.0, 1.0, 1.0),
            DQuat::from_rotation_x(FRAC_PI_2) * DQuat::from_rotation_z(0.0),
            v(s * 0.35, 1.35, 0.55),
        );
        o.extend(xf(cylinder(0.25, 0.05, 20, 1), ear));
        o.extend(xf(sphere(0.07, 8, 6), at(v(s * 0.22, 1.0, 1.05)))); // eye
        for z in [-0.6, 0.6] {
            let wheel = DAffine3::from_rotation_translation(
                DQuat::from_rotation_z(s * FRAC_PI_2),
                v(s * 0.55, 0.2, z),
            );
            o.extend(xf(cylinder(0.2, 0.12, 14, 1), wheel));
        }
    }
    // Tail: a curl from the back of the body.
    let tail: Vec<DVec3> = (0..=20)
        .map(|i| {
            let t = i as f64 / 20.0;
            let a = t * 1.5 * PI;
            v(
                0.35 * (1.0 - a.cos()) * 0.8,
                0.7 + 0.3 * a.sin(),
                -1.1 - 0.9 * t,
            )
        })
        .collect();
    o.extend(tube(&transported_frames(&tail), 0.05, 6, false));
    o.extend(key_at(v(0.0, 1.2, -0.8), 0.9));
    o
}

/// Wind-up chick, about 2.3 tall: round body and head, beak, wings, legs with three toes.
fn chick() -> Vec<Tri> {
    let v = DVec3::new;
    let mut o = Vec::new();
    o.extend(xf(
        sphere(0.8, 24, 16),
        scaled(v(1.0, 0.9, 1.1), v(0.0, 1.05, 0.0)),
    )); // body
    o.extend(xf(sphere(0.5, 20, 12), at(v(0.0, 2.0, 0.35)))); // head
    o.extend(xf(
        cone(0.15, 0.35, 12),
        DAffine3::from_rotation_translation(DQuat::from_rotation_x(FRAC_PI_2), v(0.0, 2.0, 0.8)),
    )); // beak
    for s in [-1.0, 1.0] {
        o.extend(xf(sphere(0.07, 8, 6), at(v(s * 0.22, 2.15, 0.75)))); // eye
        let wing = DAffine3::from_scale_rotation_translation(
            v(0.15, 0.45, 0.6),
            DQuat::from_rotation_z(s * 0.3),
            v(s * 0.8, 1.1, -0.05),
        );
        o.extend(xf(sphere(1.0, 12, 8), wing));
        o.extend(xf(
            cylinder(0.05, 1.0, 8, 1),
            along(v(s * 0.3, 0.35, 0.0), v(s * 0.3, 0.05, 0.0)),
        )); // leg
        for a in [-0.5f64, 0.0, 0.5] {
            let toe = v(s * 0.3 + a.sin() * 0.3, 0.04, a.cos() * 0.3);
            o.extend(xf(
                cylinder(0.04, 1.0, 8, 1),
                along(v(s * 0.3, 0.04, 0.0), toe),
            ));
        }
    }
    o.extend(key_at(v(0.0, 1.2, -0.85), 1.0));
    o
}

/// Wind-up frog, about 1.4 tall: flat body, bulging eyes, four bent legs.
fn frog() -> Vec<Tri> {
    let v = DVec3::new;
    let mut o = Vec::new();
    o.extend(xf(
        sphere(1.0, 28, 14),
        scaled(v(0.9, 0.5, 1.1), v(0.0, 0.7, 0.0)),
    )); // body
    for s in [-1.0, 1.0] {
        o.extend(xf(sphere(0.25, 12, 8), at(v(s * 0.45, 1.15, 0.55)))); // eye
        o.extend(xf(sphere(0.1, 8, 6), at(v(s * 0.5, 1.2, 0.77)))); // pupil
        for (z, back) in [(0.6, 0.0), (-0.6, 1.0)] {
            let hip = v(s * 0.75, 0.55, z);
            let knee = v(s * (1.15 + 0.2 * back), 0.75, z + 0.25 * (1.0 - 2.0 * back));
            let ankle = v(s * (1.1 + 0.3 * back), 0.1, z + 0.45 * (1.0 - 2.0 * back));
            o.extend(xf(sphere(0.2, 8, 5), at(hip)));
            o.extend(xf(cylinder(0.11, 1.0, 10, 2), along(hip, knee)));
            o.extend(xf(sphere(0.12, 8, 5), at(knee)));
            o.extend(xf(cylinder(0.08, 1.0, 10, 2), along(knee, ankle)));
            o.extend(cuboid(
                ankle - v(0.18, 0.1, 0.12),
                ankle + v(0.18, 0.0, 0.22),
            )); // foot
        }
    }
    o.extend(key_at(v(0.0, 0.85, -1.05), 0.9));
    o
}

/// Wind-up beetle car, about 3 long: domed body on a base, four wheels with tyres.
fn beetle() -> Vec<Tri> {
    let v = DVec3::new;
    let mut o = Vec::new();
    o.extend(xf(
        sphere(1.0, 28, 16),
        scaled(v(0.9, 0.7, 1.4), v(0.0, 0.75, 0.0)),
    )); // dome
    o.extend(cuboid(v(-0.85, 0.3, -1.45), v(0.85, 0.6, 1.45))); // base
    for s in [-1.0, 1.0] {
        o.extend(xf(sphere(0.12, 10, 6), at(v(s * 0.45, 0.65, 1.45)))); // headlamp
        for z in [-0.9, 0.9] {
            let c = v(s * 0.95, 0.35, z);
            let rot = DQuat::from_rotation_z(FRAC_PI_2);
            o.extend(xf(
                torus(0.27, 0.08, 20, 6),
                DAffine3::from_rotation_translation(rot, c),
            )); // tyre
            o.extend(xf(
                cylinder(0.2, 1.0, 12, 1),
                along(c, c + v(s * 0.16, 0.0, 0.0)),
            )); // hub
        }
    }
    o.extend(key_at(v(0.0, 1.1, -1.2), 1.0));
    o
}

type Toy = fn() -> Vec<Tri>;

/// Toy Scene stand-in: the floor first, then the five toys (in model units scaled by 1.4),
/// each placed on the floor and turned about y; then the whole scene is tilted by
/// [`TOYS_TILT_DEGREES`].
fn toys() -> Vec<Tri> {
    let mut out = floor(9, 5);
    // (toy, x, z, turn about y in radians)
    let placed: [(Toy, f64, f64, f64); 5] = [
        (robot, -6.5, -2.0, 0.4),
        (mouse, -2.5, 3.0, -0.5),
        (chick, 1.0, -3.5, 0.2),
        (frog, 4.0, 3.0, 0.6),
        (beetle, 7.0, -2.5, -0.8),
    ];
    for (toy, x, z, turn) in placed {
        let t = DAffine3::from_scale_rotation_translation(
            DVec3::splat(1.4),
            DQuat::from_rotation_y(turn),
            DVec3::new(x, 0.0, z),
        );
        out.extend(xf(toy(), t));
    }
    xf(
        out,
        DAffine3::from_rotation_x(TOYS_TILT_DEGREES.to_radians()),
    )
}

// ---------------------------------------------------------------------------------------
// Scene 5: Complex Scene stand-in
// ---------------------------------------------------------------------------------------

fn bounds(tris: &[Tri]) -> (DVec3, DVec3) {
    let mut lo = DVec3::splat(f64::INFINITY);
    let mut hi = DVec3::splat(f64::NEG_INFINITY);
    for t in tris {
        for p in t {
            lo = lo.min(*p);
            hi = hi.max(*p);
        }
    }
    (lo, hi)
}

/// `part` uniformly scaled so that its largest extent is `size`, its box centred on `centre`.
fn fit(part: Vec<Tri>, size: f64, centre: DVec3) -> Vec<Tri> {
    let (lo, hi) = bounds(&part);
    let s = size / (hi - lo).max_element();
    let c = (lo + hi) * 0.5;
    xf(
        part,
        DAffine3::from_translation(centre)
            * DAffine3::from_scale(DVec3::splat(s))
            * DAffine3::from_translation(-c),
    )
}

/// Spoked wheel with its axle along z, centred on the origin, radius about 0.55.
fn wheel(spokes: usize) -> Vec<Tri> {
    let v = DVec3::new;
    let to_z = DAffine3::from_rotation_x(FRAC_PI_2);
    let mut o = Vec::new();
    o.extend(xf(torus(0.47, 0.08, 64, 12), to_z)); // tyre
    o.extend(xf(torus(0.37, 0.025, 64, 6), to_z)); // rim
    let hub = [
        (0.0, -0.1),
        (0.07, -0.1),
        (0.1, -0.05),
        (0.1, 0.05),
        (0.07, 0.1),
        (0.0, 0.1),
    ];
    o.extend(xf(lathe(&hub, 16), to_z));
    // Wire spokes laced from alternate sides of the hub to the rim.
    for i in 0..spokes {
        let (s, c) = (TAU * i as f64 / spokes as f64).sin_cos();
        let side = if i % 2 == 0 { 0.07 } else { -0.07 };
        let (s2, c2) = (TAU * (i as f64 + 0.5) / spokes as f64).sin_cos();
        let a = v(0.08 * c, 0.08 * s, side);
        let b = v(0.36 * c2, 0.36 * s2, 0.0);
        o.extend(xf(cylinder(0.008, 1.0, 6, 1), along(a, b)));
    }
    o
}

/// Antique car stand-in, 16,646 triangles: very detailed wheels and a simple body. About 4
/// long along x, wheels facing the default camera.
fn car() -> Vec<Tri> {
    let v = DVec3::new;
    let mut o = Vec::new();
    for x in [-1.3, 1.4] {
        for z in [-0.75, 0.75] {
            o.extend(xf(wheel(48), at(v(x, 0.55, z))));
        }
    }
    o.extend(cuboid(v(-1.9, 0.55, -0.55), v(1.9, 0.75, 0.55))); // chassis
    o.extend(cuboid(v(0.6, 0.75, -0.45), v(1.9, 1.35, 0.45))); // bonnet
    o.extend(cuboid(v(1.9, 0.7, -0.45), v(2.0, 1.45, 0.45))); // radiator
    o.extend(cuboid(v(-1.7, 0.75, -0.6), v(0.6, 1.3, 0.6))); // tub
    o.extend(cuboid(v(-1.3, 1.3, -0.55), v(-0.5, 1.9, -0.45))); // seat back
    o.extend(cuboid(v(-1.5, 2.3, -0.65), v(0.4, 2.38, 0.65))); // roof
    for x in [-1.45, 0.35] {
        for z in [-0.6, 0.6] {
            o.extend(cuboid(
                v(x - 0.03, 1.3, z - 0.03),
                v(x + 0.03, 2.3, z + 0.03),
            )); // posts
        }
    }
    for z in [-0.72, 0.72] {
        o.extend(cuboid(v(-0.9, 0.5, z - 0.12), v(0.9, 0.55, z + 0.12))); // running board
        o.extend(xf(sphere(0.14, 16, 8), at(v(2.05, 1.4, z * 0.7)))); // headlamp
        o.extend(xf(sphere(0.08, 12, 6), at(v(-1.75, 1.1, z * 0.8)))); // tail lamp
    }
    for (x, z) in [(-1.3, -0.75), (-1.3, 0.75), (1.4, -0.75), (1.4, 0.75)] {
        // Fenders: flattened cylinders over the wheels.
        let f = DAffine3::from_scale_rotation_translation(
            v(1.0, 1.0, 1.0),
            DQuat::from_rotation_x(FRAC_PI_2),
            v(x, 1.0, z - 0.13),
        );
        o.extend(xf(
            cylinder(0.6, 0.26, 24, 1),
            f * DAffine3::from_scale(v(1.0, 1.0, 0.35)),
        ));
    }
    for x in [-1.3, 1.4] {
        o.extend(xf(
            cylinder(0.04, 1.0, 12, 1),
            along(v(x, 0.55, -0.8), v(x, 0.55, 0.8)),
        )); // axle
    }
    for x in [-2.05, 2.12] {
        o.extend(xf(
            cylinder(0.06, 1.0, 12, 1),
            along(v(x, 0.65, -0.7), v(x, 0.65, 0.7)),
        )); // bumper
    }
    o.extend(xf(
        torus(0.22, 0.03, 24, 6),
        DAffine3::from_rotation_translation(DQuat::from_rotation_z(-0.9), v(0.3, 1.75, 0.3)),
    )); // steering wheel
    o.extend(xf(
        cylinder(0.025, 1.0, 8, 1),
        along(v(0.3, 1.75, 0.3), v(0.75, 1.1, 0.3)),
    )); // column
    o.extend(xf(
        torus(0.4, 0.09, 32, 8),
        DAffine3::from_rotation_translation(DQuat::from_rotation_z(FRAC_PI_2), v(-2.0, 1.1, 0.0)),
    )); // spare
    o.extend(xf(sphere(0.06, 7, 6), at(v(1.95, 1.48, 0.0)))); // radiator cap
    o
}

/// Urn stand-in, 604 triangles: a lidded vase turned on a lathe and two ring handles.
fn urn() -> Vec<Tri> {
    let profile = [
        (0.0, 0.0),
        (0.22, 0.0),
        (0.2, 0.07),
        (0.14, 0.14),
        (0.3, 0.35),
        (0.33, 0.55),
        (0.22, 0.76),
        (0.15, 0.86),
        (0.2, 0.95),
        (0.0, 0.99),
    ];
    let mut o = lathe(&profile, 24);
    for s in [-1.0, 1.0] {
        let h = DAffine3::from_rotation_translation(
            DQuat::from_rotation_x(FRAC_PI_2),
            DVec3::new(s * 0.36, 0.62, 0.0),
        );
        o.extend(xf(torus(0.12, 0.03, 11, 5), h));
    }
    o
}

/// (2, 3) torus knot tube, 144 segments x 10 sides x 2 = 2,880 triangles, in the xy plane.
fn torus_knot() -> Vec<Tri> {
    let (p, q, big, small) = (2.0, 3.0, 1.0, 0.42);
    let m = 144;
    let rings: Vec<(DVec3, DVec3, DVec3)> = (0..m)
        .map(|i| {
            let t = TAU * i as f64 / m as f64;
            let point = |t: f64| {
                let r = big + small * (q * t).cos();
                DVec3::new(r * (p * t).cos(), r * (p * t).sin(), small * (q * t).sin())
            };
            let c = point(t);
            let tangent = (point(t + 1e-4) - point(t - 1e-4)).normalize();
            let core = DVec3::new(big * (p * t).cos(), big * (p * t).sin(), 0.0);
            let n0 = c - core;
            let n = (n0 - tangent * n0.dot(tangent)).normalize();
            (c, n, tangent.cross(n))
        })
        .collect();
    tube(&rings, 0.16, 10, true)
}

/// Spider stand-in, 9,286 triangles: abdomen, cephalothorax, eight eyes, fangs, palps and
/// eight jointed legs. About 3 across, standing on y = 0, facing +z.
fn spider() -> Vec<Tri> {
    let v = DVec3::new;
    let mut o = Vec::new();
    o.extend(xf(
        sphere(1.0, 46, 24),
        scaled(v(0.5, 0.42, 0.62), v(0.0, 0.6, -0.75)),
    )); // abdomen
    for (x, y) in [(-0.06, 0.55), (0.06, 0.55), (0.0, 0.64)] {
        o.extend(xf(
            cone(0.04, 1.0, 15),
            along(v(x, y, -1.3), v(x * 1.5, y - 0.03, -1.45)),
        )); // spinneret
    }
    o.extend(xf(
        sphere(1.0, 32, 16),
        scaled(v(0.35, 0.25, 0.4), v(0.0, 0.5, 0.1)),
    )); // cephalothorax
    for (i, (x, y)) in [
        (-0.12, 0.7),
        (-0.04, 0.72),
        (0.04, 0.72),
        (0.12, 0.7),
        (-0.18, 0.64),
        (-0.07, 0.66),
        (0.07, 0.66),
        (0.18, 0.64),
    ]
    .into_iter()
    .enumerate()
    {
        let r = if i < 4 { 0.04 } else { 0.03 };
        o.extend(xf(sphere(r, 8, 6), at(v(x, y, 0.45)))); // eyes
    }
    for s in [-1.0, 1.0] {
        o.extend(xf(
            cone(0.04, 1.0, 10),
            along(v(s * 0.07, 0.42, 0.45), v(s * 0.05, 0.25, 0.55)),
        )); // fang
        let palp = [
            v(s * 0.12, 0.45, 0.45),
            v(s * 0.22, 0.55, 0.7),
            v(s * 0.25, 0.3, 0.85),
        ];
        o.extend(xf(cylinder(0.03, 1.0, 10, 1), along(palp[0], palp[1])));
        o.extend(xf(sphere(0.035, 10, 6), at(palp[1])));
        o.extend(xf(cone(0.03, 1.0, 10), along(palp[1], palp[2])));
    }
    // Legs: four a side, fanned from front to back, each hip-knee-ankle-foot.
    for s in [-1.0, 1.0] {
        for (k, a) in [0.7f64, 0.25, -0.25, -0.7].into_iter().enumerate() {
            let d = v(s * a.cos(), 0.0, a.sin());
            let reach = 1.3 + 0.1 * (k as f64 - 1.5).abs();
            let hip = v(0.0, 0.5, 0.1) + d * 0.3;
            let knee = hip + d * (0.35 * reach) + v(0.0, 0.45, 0.0);
            let ankle = hip + d * (0.85 * reach) + v(0.0, 0.1, 0.0);
            let tarsus = hip + d * (1.05 * reach) - v(0.0, 0.3, 0.0);
            let foot = hip + d * (1.2 * reach) - v(0.0, 0.5, 0.0);
            for (a, b) in [(hip, knee), (knee, ankle), (ankle, tarsus)] {
                o.extend(xf(cylinder(0.04, 1.0, 12, 2), along(a, b)));
            }
            o.extend(xf(cone(0.035, 1.0, 12), along(tarsus, foot)));
            for j in [hip, knee, ankle, tarsus] {
                o.extend(xf(sphere(0.05, 10, 6), at(j)));
            }
        }
    }
    o
}

/// Complex Scene stand-in: bunny, car, urn, torus knot, spider, in that order.
///
/// The bunny (scaled to 1/15 of its volume, 0.063 across) sits at the origin; the car (1.45
/// times the bunny's size, 0.09 long) just left of it, centred on x = -0.13; the urn (0.6
/// across with its handles) centred on x = -1.6, the left-most object; the torus knot (0.6
/// across, facing the camera) as far right as the urn is left; the spider (0.5 across)
/// behind them, centred on x = 0.7, z = -1. Every part's box is centred on y = 0 and the
/// scene's box on x = 0, y = 0, so the default camera looks straight at the bunny.
fn complex() -> Result<Vec<Triangle>> {
    // The bunny: scaled about its box centre, moved to the origin, kept as parsed.
    let bunny = bunny()?;
    let mut lo = Vec3::splat(f32::INFINITY);
    let mut hi = Vec3::splat(f32::NEG_INFINITY);
    for t in &bunny {
        for p in t.v {
            lo = lo.min(p);
            hi = hi.max(p);
        }
    }
    let c = ((lo + hi) * 0.5).as_dvec3();
    let s = (1.0f64 / 15.0).cbrt();
    let mut out: Vec<Triangle> = bunny
        .iter()
        .map(|t| {
            let m = |p: Vec3| ((p.as_dvec3() - c) * s).as_vec3();
            Triangle::new(m(t.v[0]), m(t.v[1]), m(t.v[2]))
        })
        .collect();
    let bunny_width = ((hi - lo).as_dvec3() * s).max_element();

    let car = fit(car(), 1.45 * bunny_width, DVec3::new(-0.13, 0.0, 0.0));
    let urn = fit(urn(), 0.6, DVec3::new(-1.6, 0.0, 0.0));
    let (ulo, uhi) = bounds(&urn);
    let knot = fit(torus_knot(), 0.6, DVec3::ZERO);
    let (klo, khi) = bounds(&knot);
    // The knot's right edge mirrors the urn's left edge.
    let knot_x = -ulo.x - (khi.x - klo.x) * 0.5;
    let knot = xf(knot, at(DVec3::new(knot_x, 0.0, 0.0)));
    let _ = uhi;
    let spider = fit(spider(), 0.5, DVec3::new(0.7, 0.0, -1.0));
    for part in [car, urn, knot, spider] {
        out.extend(to_f32(&part));
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn mesh(name: &str) -> Mesh {
        load(name).unwrap().unwrap()
    }

    #[test]
    fn names_resolve_and_others_do_not() {
        for n in NAMES {
            assert!(!describe(n).is_empty());
            assert!(!describe(n).contains('\n'));
        }
        assert!(load("teapot").unwrap().is_none());
        assert!(load("scenes/bun_zipper.ply").unwrap().is_none());
    }

    #[test]
    fn exact_triangle_counts() {
        assert_eq!(mesh("triangle").tris.len(), 1);
        assert_eq!(mesh("toys").tris.len(), TOYS_TRIANGLES);
        assert_eq!(mesh("dragon").tris.len(), DRAGON_TRIANGLES);
        assert_eq!(mesh("bunny").tris.len(), BUNNY_TRIANGLES);
        assert_eq!(mesh("complex").tris.len(), COMPLEX_TRIANGLES);
        assert_eq!(car().len(), CAR_TRIANGLES);
        assert_eq!(urn().len(), URN_TRIANGLES);
        assert_eq!(torus_knot().len(), KNOT_TRIANGLES);
        assert_eq!(spider().len(), SPIDER_TRIANGLES);
        assert_eq!(
            BUNNY_TRIANGLES + CAR_TRIANGLES + URN_TRIANGLES + KNOT_TRIANGLES + SPIDER_TRIANGLES,
            COMPLEX_TRIANGLES
        );
    }

    #[test]
    fn loads_are_deterministic() {
        for n in NAMES {
            let (a, b) = (mesh(n), mesh(n));
            assert_eq!(a.name, b.name);
            assert_eq!(a.source, b.source);
            assert_eq!(a.tris[..], b.tris[..], "{n}");
            assert_eq!(a.active, b.active, "{n}");
            assert_eq!(a.bounds, b.bounds, "{n}");
        }
    }

    #[test]
    fn procedural_scenes_have_no_zero_area_triangles() {
        for n in ["triangle", "toys"] {
            assert_eq!(mesh(n).degenerate(), 0, "{n}");
        }
        let complex = mesh("complex");
        let bunny = mesh("bunny");
        assert_eq!(complex.degenerate(), bunny.degenerate());
    }

    #[test]
    fn primitives_are_closed_and_face_outwards() {
        let parts: Vec<(&str, Vec<Tri>)> = vec![
            ("sphere", sphere(1.0, 12, 8)),
            ("cylinder", cylinder(1.0, 2.0, 10, 3)),
            ("cone", cone(1.0, 2.0, 10)),
            ("torus", torus(1.0, 0.3, 12, 6)),
            ("cuboid", cuboid(DVec3::ZERO, DVec3::new(1.0, 2.0, 3.0))),
            ("floor", floor(9, 5)),
            ("knot", torus_knot()),
            ("urn", urn()),
            ("key", key(1.0, 8, 8, 4)),
        ];
        for (name, p) in parts {
            assert!(signed_volume(&p) > 0.0, "{name}");
            // Closed: every edge is used once in each direction.
            let mut edges = std::collections::HashMap::<[[u64; 3]; 2], i32>::new();
            let key = |p: DVec3| [p.x.to_bits(), p.y.to_bits(), p.z.to_bits()];
            if name == "floor" {
                continue; // T-junctions where the grid meets the sides: watertight, not manifold
            }
            for t in &p {
                for e in 0..3 {
                    let (a, b) = (key(t[e]), key(t[(e + 1) % 3]));
                    *edges.entry([a, b]).or_default() += 1;
                    *edges.entry([b, a]).or_default() -= 1;
                }
            }
            assert!(edges.values().all(|&n| n == 0), "{name} is not closed");
        }
        let s = sphere(1.0, 12, 8);
        assert_eq!(s.len(), 2 * 12 * 7);
        assert_eq!(cylinder(1.0, 1.0, 10, 3).len(), 2 * 10 * 4);
        assert_eq!(cone(1.0, 1.0, 10).len(), 20);
        assert_eq!(torus(1.0, 0.2, 5, 4).len(), 40);
    }

    #[test]
    fn toys_and_triangle_fit_the_default_view() {
        let t = mesh("triangle");
        assert_eq!(t.bounds.center(), Vec3::ZERO);
        let toys = mesh("toys");
        assert!(toys.bounds.extent().min_element() > 1.0);
    }

    #[test]
    fn complex_layout_follows_the_thesis() {
        let m = mesh("complex");
        let b = m.bounds;
        // The bunny comes first and sits at the centre of the scene's box.
        let mut lo = Vec3::splat(f32::INFINITY);
        let mut hi = Vec3::splat(f32::NEG_INFINITY);
        for t in &m.tris[..BUNNY_TRIANGLES] {
            for p in t.v {
                lo = lo.min(p);
                hi = hi.max(p);
            }
        }
        let bunny_centre = (lo + hi) * 0.5;
        assert!(bunny_centre.length() < 1e-6);
        assert!(
            b.center().x.abs() < 1e-3 && b.center().y.abs() < 1e-3,
            "{:?}",
            b.center()
        );
        // The bunny is small in the view: under 3% of the scene's width.
        assert!((hi - lo).x < 0.03 * b.extent().x);
        // 1/15 of the volume: the linear scale is (1/15)^(1/3).
        let full = mesh("bunny").bounds.extent();
        let ratio = (hi - lo) / full;
        assert!(
            (ratio - Vec3::splat((1.0f32 / 15.0).cbrt()))
                .abs()
                .max_element()
                < 1e-4
        );
        // Left to right: urn, car, bunny, knot.
        let centre_x = |r: std::ops::Range<usize>| {
            let mut lo = f32::INFINITY;
            let mut hi = f32::NEG_INFINITY;
            for t in &m.tris[r] {
                for p in t.v {
                    lo = lo.min(p.x);
                    hi = hi.max(p.x);
                }
            }
            ((lo + hi) * 0.5, hi - lo)
        };
        let car0 = BUNNY_TRIANGLES;
        let urn0 = car0 + CAR_TRIANGLES;
        let knot0 = urn0 + URN_TRIANGLES;
        let spider0 = knot0 + KNOT_TRIANGLES;
        let (car_x, car_w) = centre_x(car0..urn0);
        let (urn_x, _) = centre_x(urn0..knot0);
        let (knot_x, _) = centre_x(knot0..spider0);
        assert!(urn_x < car_x && car_x < 0.0 && knot_x > 0.0);
        assert!(car_w > (hi - lo).x && car_w < 2.0 * (hi - lo).x);
        assert_eq!(spider0 + SPIDER_TRIANGLES, m.tris.len());
    }
}
