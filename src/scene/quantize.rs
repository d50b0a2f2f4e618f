//! Reduced-precision vertex storage (`--vertices`): the mesh a caster sees when its
//! vertices are stored in 16 bits instead of float32, for measuring what that costs in
//! accuracy (`wattcast tradeoff`).
//!
//! - [`VertexFormat::Unorm16`]: each coordinate as a 16-bit unsigned integer on a lattice
//!   of 65,536 steps across the scene's bounding box, per axis, decoded in float32 as a
//!   CPU or shader would: `min + q * step`, `step = extent / 65535`.
//! - [`VertexFormat::F16`]: each coordinate as an IEEE half float (what an RGBA16F texture
//!   holds), rounded to nearest, even on ties ([`half::f16::from_f32`]).
//!
//! Both keep every triangle's id. A triangle that collapses to zero area is left out of
//! the structures as any degenerate triangle is (the pixels it covered then err). The
//! decoded vertices are float32 again, so a structure built over this mesh costs what one
//! over float32 vertices does: these formats save memory (18 bytes a triangle instead of
//! 36), and measure here only the error that saving would bring.

use super::Mesh;
use crate::base::error::{Error, Result};
use crate::base::geom::{Triangle, Vec3};

/// How vertices are stored (`--vertices`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, clap::ValueEnum)]
pub enum VertexFormat {
    /// Float32, as loaded (exact).
    #[default]
    F32,
    /// 16-bit integers on a lattice across the scene's box.
    Unorm16,
    /// IEEE half floats.
    F16,
}

impl VertexFormat {
    pub fn name(self) -> &'static str {
        match self {
            VertexFormat::F32 => "f32",
            VertexFormat::Unorm16 => "unorm16",
            VertexFormat::F16 => "f16",
        }
    }
}

/// The largest finite half float.
const F16_MAX: f32 = 65504.0;

/// `mesh` with its vertices stored as `format` and read back. Fails, naming the triangle,
/// where a coordinate lies beyond half floats' range.
pub fn quantized(mesh: &Mesh, format: VertexFormat) -> Result<Mesh> {
    let tris: Vec<Triangle> = match format {
        VertexFormat::F32 => return Ok(mesh.clone()),
        VertexFormat::Unorm16 => {
            let lattice = Lattice::new(mesh);
            mesh.tris.iter().map(|t| lattice.snap(t)).collect()
        }
        VertexFormat::F16 => mesh
            .tris
            .iter()
            .enumerate()
            .map(|(k, t)| half_triangle(mesh, k, t))
            .collect::<Result<_>>()?,
    };
    let mut q = Mesh::new(
        mesh.name.clone(),
        format!("{} with {} vertices", mesh.source, format.name()),
        tris,
    )?;
    // The snapped coordinates lie where the originals did, so no rescaling happened: the
    // user's units stay the original mesh's.
    q.scale = mesh.scale;
    Ok(q)
}

/// The 16-bit lattice across the scene's box.
struct Lattice {
    min: Vec3,
    step: Vec3,
}

impl Lattice {
    const STEPS: f32 = 65535.0;

    fn new(mesh: &Mesh) -> Lattice {
        let b = mesh.bounds;
        Lattice {
            min: b.min,
            step: (b.max - b.min) / Self::STEPS,
        }
    }

    /// The code of `v` on one axis: the nearest lattice step, clamped to 16 bits.
    fn code(v: f32, min: f32, step: f32) -> u16 {
        if step <= 0.0 {
            return 0;
        }
        ((v - min) / step).round().clamp(0.0, Self::STEPS) as u16
    }

    fn decode(q: u16, min: f32, step: f32) -> f32 {
        min + q as f32 * step
    }

    fn snap(&self, t: &Triangle) -> Triangle {
        let p = |v: Vec3| {
            let axis = |a: usize| {
                let (m, s) = (self.min[a], self.step[a]);
                Self::decode(Self::code(v[a], m, s), m, s)
            };
            Vec3::new(axis(0), axis(1), axis(2))
        };
        Triangle::new(p(t.v[0]), p(t.v[1]), p(t.v[2]))
    }
}

fn half_triangle(mesh: &Mesh, k: usize, t: &Triangle) -> Result<Triangle> {
    let mut v = t.v;
    for p in &mut v {
        if p.abs().max_element() > F16_MAX {
            return Err(Error::input(format!(
                "{}: --vertices f16: triangle {k} has a coordinate beyond half floats' range (|x| <= {F16_MAX}): {p}",
                mesh.source
            )));
        }
        *p = p.map(|x| half::f16::from_f32(x).to_f32());
    }
    Ok(Triangle::new(v[0], v[1], v[2]))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn f32_is_the_mesh_itself() {
        let m = crate::scene::builtin::load("toys").unwrap().unwrap();
        let q = quantized(&m, VertexFormat::F32).unwrap();
        assert_eq!(&q.tris[..], &m.tris[..]);
    }

    /// Every coordinate moves by at most half a lattice step (plus the float32 rounding of
    /// the decode), lattice points stay put, and the box's corners are codes 0 and 65535.
    #[test]
    fn unorm16_moves_each_coordinate_by_at_most_half_a_step() {
        let m = crate::scene::builtin::load("bunny").unwrap().unwrap();
        let q = quantized(&m, VertexFormat::Unorm16).unwrap();
        let step = (m.bounds.max - m.bounds.min) / 65535.0;
        // The decode rounds once or twice in float32, near coordinates of this size.
        let size = m.bounds.min.abs().max(m.bounds.max.abs()).max_element();
        let rounding = Vec3::splat(4.0 * f32::EPSILON * size);
        let mut moved = 0;
        for (a, b) in m.tris.iter().zip(q.tris.iter()) {
            for (p, r) in a.v.iter().zip(b.v.iter()) {
                let d = (*p - *r).abs();
                assert!(d.cmple(step * 0.5 + rounding).all(), "{p} -> {r}");
                moved += (d.max_element() > 0.0) as usize;
            }
        }
        assert!(moved > 0, "nothing was quantized");
        assert_eq!(q.tris.len(), m.tris.len());
        let c = |v: f32, a: usize| Lattice::code(v, m.bounds.min[a], step[a]);
        assert_eq!(c(m.bounds.min.x, 0), 0);
        assert_eq!(c(m.bounds.max.y, 1), 65535);
    }

    /// Half floats keep 11 significant bits: a relative error of at most 2^-11.
    #[test]
    fn f16_rounds_to_eleven_significant_bits_and_refuses_what_it_cannot_hold() {
        let m = crate::scene::builtin::load("bunny").unwrap().unwrap();
        let q = quantized(&m, VertexFormat::F16).unwrap();
        for (a, b) in m.tris.iter().zip(q.tris.iter()) {
            for (p, r) in a.v.iter().zip(b.v.iter()) {
                for ax in 0..3 {
                    let (x, y) = (p[ax], r[ax]);
                    assert!((x - y).abs() <= x.abs() * 2f32.powi(-11) + 2f32.powi(-25));
                }
            }
        }
        let v = |x: f32| Vec3::new(x, 0.0, 0.0);
        let big = Mesh::new(
            "big",
            "big.obj",
            vec![Triangle::new(v(0.0), v(7e4), Vec3::new(0.0, 1.0, 0.0))],
        )
        .unwrap();
        let e = quantized(&big, VertexFormat::F16).unwrap_err().to_string();
        assert!(e.contains("big.obj") && e.contains("triangle 0"), "{e}");
    }
}
