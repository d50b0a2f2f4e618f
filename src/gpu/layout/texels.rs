//! Data in textures (thesis section 3.3, Figure 3-6): every array the shaders read is laid
//! out as RGBA32F texels, four floats to a texel, and addressed in two dimensions with a
//! fixed maximum width as in Equation 3-1:
//!
//! ```text
//! x = index mod W,  y = floor(index / W)        (W = --max-tex-width, default 4096)
//! ```
//!
//! Every data texture is exactly `W` texels wide (the last row padded with zeros), so one
//! uniform `u_tex_width` serves them all; the GLSL side is `tex_addr()` and `fetch()` in
//! `glsl/texfetch.glsl`.
//!
//! ## Integers in float texels ([`IndexCoding`])
//!
//! Integers (triangle and node indices, counts, primitive ids, the resume states' indices and
//! the hit record's primitive id) are stored in one of two ways, chosen per structure when it
//! is packed and compiled into every program of the frame as the GLSL macros `IDX(x)` (texel
//! float to `int`) and `IDXF(i)` (`int` to texel float):
//!
//! | coding  | texel float of integer `i`                        | exact for                     | `IDX(x)` |
//! |---------|---------------------------------------------------|-------------------------------|----------|
//! | `Float` | the value `i` (the thesis')                       | \|i\| < 2^24 ([`INDEX_LIMIT`]) | `int(x)` |
//! | `Bits`  | the float whose bit pattern is `i + 2^24` ([`BITS_BIAS`]) | -2^23 <= i < 2^31 - 3 2^23 ([`BITS_LIMIT`]) | `int(floatBitsToUint(x) - IDX_BIAS)` |
//!
//! A layout uses `Float` whenever every integer it can store (including the states' and the
//! hit record's) is below 2^24, so the thesis' packing and every output stay as they were;
//! only a structure with some index at 2^24 or above is packed with `Bits` (or any, with
//! `GpuOptions::index_bits`, for tests). Why a bias and float texels, not raw bits or
//! integer textures: raw bits of small integers are subnormal floats, which a GPU may flush
//! to zero on the way through a register, and bit patterns from 0x7F800001 on are NaNs,
//! which it may canonicalise; `i + 2^24` lies between 0x00800000 (the smallest normal
//! float, `i` = -2^23) and 0x7F7FFFFF (the largest finite one), so every coded value is a
//! positive, normal, finite float that any IEEE float path (texel fetch, register, RGBA32F
//! render target) carries bit for bit, and the small negative sentinels (-1 for "none", the
//! Kd-tree's axis types -2 to -4) code like any other integer. Integer textures would
//! do as well, but would split every node texel that mixes floats (boxes, split
//! positions, vertices) and integers into two textures, change every sampler and render
//! target type, and leave the thesis' layout in only one of two code paths. Flags and
//! statuses that are not indices (`BVH_FLAG`, `GRID_STATUS`) and distances stay plain
//! floats in both codings. Packing checks the largest integer against the coding's limit
//! and fails with [`Error::Unavailable`] rather than round an index.
//!
//! ## The triangle vertex textures (section 3.3)
//!
//! Three textures hold the three vertices of triangle texel `k` at the same texel `k`, so
//! one index and one use of Equation 3-1 reach the whole triangle:
//!
//! | texture  | r   | g   | b   | a                         |
//! |----------|-----|-----|-----|---------------------------|
//! | `TRI_V0` | v0x | v0y | v0z | primitive id (`TRI_PRIM`) |
//! | `TRI_V1` | v1x | v1y | v1z | unused (0)                |
//! | `TRI_V2` | v2x | v2y | v2z | unused (0)                |
//!
//! Each structure packs its own triangle list into them: the naive caster the active
//! triangles once each, the grid its voxel lists and the Kd-tree its leaf lists (triangles
//! repeated, section 4.1.3), so that a voxel or leaf names its first triangle texel and a
//! count. The BVH stores its triangles inline with its nodes instead (Figure 4-13).
//!
//! ## The normal texture
//!
//! Only the shading pass reads it: texel `prim` (the primitive id, not a triangle texel)
//! holds the unit geometric normal `normalize((v1 - v0) x (v2 - v0))` computed on the CPU in
//! float32, exactly the vector the CPU renderer shades with.

use crate::base::error::{Error, Result};
use crate::base::geom::{Hit, Triangle, Vec3};
use crate::gpu::program::Uniform;

/// Integers stored in float32 texels are exact below this.
pub const INDEX_LIMIT: usize = 1 << 24;

/// Channel names in GLSL swizzle order.
pub const CHANNELS: [&str; 4] = ["r", "g", "b", "a"];

/// Triangle vertex textures: the channel of `TRI_V0` holding the primitive id.
pub const TRI_PRIM: usize = 3;

/// The triangle vertex textures' samplers: `u_tri0` holds v0 (and the primitive id),
/// `u_tri1` v1, `u_tri2` v2 (glsl/tritex.glsl).
pub const U_TRI: [Uniform; 3] = [
    Uniform::sampler("u_tri0"),
    Uniform::sampler("u_tri1"),
    Uniform::sampler("u_tri2"),
];

/// The ray textures, in the order of [`ray_texels`]'s result, of the ray generation pass's
/// outputs (`layout(location = RAY_O)` etc. in glsl/raygen.frag) and of the passes' ray
/// targets.
pub const RAY_O: usize = 0;
pub const RAY_D: usize = 1;
pub const RAY_INV: usize = 2;

/// The bit of axis `a` in the ray textures' parallel and sign masks (and in an octant
/// number, src/gpu/layout/bvh_ordered.rs): x 1, y 2, z 4.
pub const fn axis_bit(a: usize) -> u32 {
    1 << a
}

/// 2^-128: the largest direction component whose float32 reciprocal overflows, so that the
/// ray generation pass flags an axis parallel exactly when the CPU's `Ray::new` does (its
/// reciprocal is not finite).
pub const PARALLEL_LIMIT: f64 = 2.938_735_877_055_719e-39;

/// The GLSL constants of this module's layouts (prepended to every program).
pub fn glsl_defines() -> String {
    let bits = [0, 1, 2].map(axis_bit);
    format!(
        "#define TRI_PRIM {}\n#define RAY_O {RAY_O}\n#define RAY_D {RAY_D}\n#define RAY_INV {RAY_INV}\n#define AXIS_BITS ivec3({}, {}, {})\n#define PARALLEL_LIMIT {PARALLEL_LIMIT:e}\n#define PARALLEL_LIMIT64 {PARALLEL_LIMIT:e}lf\n",
        CHANNELS[TRI_PRIM], bits[0], bits[1], bits[2]
    )
}

/// Equation 3-1: a linear texel index to 2D texel coordinates for textures `width` wide.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct TexLayout {
    pub width: u32,
}

impl TexLayout {
    pub fn new(width: u32) -> Result<TexLayout> {
        if width == 0 {
            return Err(Error::input("--max-tex-width: must be at least 1"));
        }
        Ok(TexLayout { width })
    }

    /// `(index mod W, floor(index / W))`.
    #[inline]
    pub fn addr(&self, index: u32) -> (u32, u32) {
        (index % self.width, index / self.width)
    }

    /// Rows needed for `n` texels (at least one).
    pub fn rows(&self, n: usize) -> u32 {
        n.div_ceil(self.width as usize).max(1) as u32
    }
}

/// How every CPU decoder of a traversal pass answers a ray: `pass(state, best)` runs one
/// pass of the shader's state machine (resuming from `state`) and returns its loop
/// iterations, repeated, as the GPU re-runs the pass, until `done(state)`. The closest hit
/// and the iterations over all passes.
pub fn in_passes<S: Default>(
    mut pass: impl FnMut(&mut S, &mut Option<Hit>) -> u32,
    done: impl Fn(&S) -> bool,
) -> (Option<Hit>, u64) {
    let mut st = S::default();
    let mut best = None;
    let mut cost = 0u64;
    loop {
        cost += pass(&mut st, &mut best) as u64;
        if done(&st) {
            return (best, cost);
        }
    }
}

/// Below this, integers stored as bit patterns ([`IndexCoding::Bits`]) are exact: `i +`
/// [`BITS_BIAS`] stays at or below 0x7F7FFFFF, the largest finite float32 (and every GLSL
/// `int` sum of an index and a count stays below 2^31).
pub const BITS_LIMIT: usize = (1 << 31) - 3 * (1 << 23);

/// The bias added to an integer before its bits are stored ([`IndexCoding::Bits`]): 2^24,
/// so that -2^23 .. [`BITS_LIMIT`] code to normal floats (see the module comment).
pub const BITS_BIAS: u32 = 1 << 24;

/// The smallest integer [`IndexCoding::Bits`] stores (its bits are 0x00800000, the smallest
/// normal float32).
pub const BITS_MIN: i64 = -(1 << 23);

/// How a layout stores its integers in float texels (see the module comment).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum IndexCoding {
    /// The integer's value as a float (the thesis'), exact below [`INDEX_LIMIT`].
    #[default]
    Float,
    /// The float whose bits are the integer plus [`BITS_BIAS`], exact from [`BITS_MIN`] to
    /// below [`BITS_LIMIT`].
    Bits,
}

impl IndexCoding {
    pub const ALL: [IndexCoding; 2] = [IndexCoding::Float, IndexCoding::Bits];

    /// The coding of a layout whose largest stored integer is `max`: `Float` when `max` is
    /// below [`INDEX_LIMIT`] and `force_bits` is off, else `Bits`; an error naming `what`
    /// when `max` is not below [`BITS_LIMIT`].
    pub fn for_max(max: usize, force_bits: bool, what: &str) -> Result<IndexCoding> {
        if max >= BITS_LIMIT {
            return Err(Error::unavailable(format!(
                "{what}: an index of {max} is more than the GPU layouts store exactly (limit 2^31 - 3 x 2^23 = {BITS_LIMIT})"
            )));
        }
        Ok(if max < INDEX_LIMIT && !force_bits {
            IndexCoding::Float
        } else {
            IndexCoding::Bits
        })
    }

    /// Whether `i` is stored exactly.
    pub fn fits(self, i: i64) -> bool {
        match self {
            IndexCoding::Float => i.unsigned_abs() < INDEX_LIMIT as u64,
            IndexCoding::Bits => (BITS_MIN..BITS_LIMIT as i64).contains(&i),
        }
    }

    /// The texel float of `i`, or an error naming `what` when it is not stored exactly.
    pub fn put(self, i: i64, what: &str) -> Result<f32> {
        if !self.fits(i) {
            let limit = match self {
                IndexCoding::Float => format!("a float32 texel (limit 2^24 = {INDEX_LIMIT})"),
                IndexCoding::Bits => format!("the bit coding (limit {BITS_LIMIT})"),
            };
            return Err(Error::unavailable(format!(
                "{what}: index {i} does not fit {limit} exactly"
            )));
        }
        Ok(self.code(i))
    }

    /// The texel float of `i`, which must fit (what the shaders' `IDXF(i)` writes).
    #[inline]
    pub fn code(self, i: i64) -> f32 {
        debug_assert!(self.fits(i), "{i} does not fit {self:?}");
        match self {
            IndexCoding::Float => i as f32,
            IndexCoding::Bits => f32::from_bits((i + BITS_BIAS as i64) as u32),
        }
    }

    /// The integer texel float `x` stands for (what the shaders' `IDX(x)` reads).
    #[inline]
    pub fn get(self, x: f32) -> i64 {
        match self {
            IndexCoding::Float => x as i64,
            IndexCoding::Bits => x.to_bits() as i64 - BITS_BIAS as i64,
        }
    }

    /// The GLSL macros `IDX(x)` and `IDXF(i)` of this coding (and `INDEX_BITS` for `Bits`).
    pub fn glsl_defines(self) -> String {
        match self {
            IndexCoding::Float => "#define IDX(x) int(x)\n#define IDXF(i) float(i)\n".into(),
            IndexCoding::Bits => format!(
                "#define INDEX_BITS 1\n#define IDX_BIAS {BITS_BIAS}u\n#define IDX(x) int(floatBitsToUint(x) - IDX_BIAS)\n#define IDXF(i) uintBitsToFloat(uint(i) + IDX_BIAS)\n"
            ),
        }
    }
}

/// One RGBA32F data texture on the CPU side: `data[k]` is texel `k` (before padding).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Texels {
    pub data: Vec<[f32; 4]>,
}

impl Texels {
    pub fn with_capacity(n: usize) -> Texels {
        Texels {
            data: Vec::with_capacity(n),
        }
    }

    pub fn len(&self) -> usize {
        self.data.len()
    }

    pub fn is_empty(&self) -> bool {
        self.data.is_empty()
    }

    pub fn push(&mut self, t: [f32; 4]) {
        self.data.push(t);
    }

    /// Texel `index` read as the shader reads it: Equation 3-1 to (x, y), then row y,
    /// column x of the padded `layout.width`-wide image. Out of range reads give zeros, as
    /// the padding does.
    pub fn fetch(&self, layout: TexLayout, index: u32) -> [f32; 4] {
        let (x, y) = layout.addr(index);
        let k = y as usize * layout.width as usize + x as usize;
        self.data.get(k).copied().unwrap_or([0.0; 4])
    }

    /// Bytes of the padded image.
    pub fn bytes(&self, layout: TexLayout) -> usize {
        layout.rows(self.len()) as usize * layout.width as usize * 16
    }
}

/// The three triangle vertex textures of one structure's triangle list (section 3.3).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TriTexels {
    pub v: [Texels; 3],
    /// How `TRI_PRIM` holds the primitive id.
    pub coding: IndexCoding,
}

/// The three texels of triangle `t` with primitive id `id` (`TRI_V0`, `TRI_V1`, `TRI_V2`).
pub fn tri_texels(t: &Triangle, id: u32, coding: IndexCoding, what: &str) -> Result<[[f32; 4]; 3]> {
    let mut a = [t.v[0].x, t.v[0].y, t.v[0].z, 0.0];
    a[TRI_PRIM] = coding.put(id as i64, what)?;
    Ok([
        a,
        [t.v[1].x, t.v[1].y, t.v[1].z, 0.0],
        [t.v[2].x, t.v[2].y, t.v[2].z, 0.0],
    ])
}

/// The triangle and primitive id of the three texels `t` of [`tri_texels`], decoded as the
/// shader does (`glsl/tritex.glsl`).
pub fn tri_of(t: [[f32; 4]; 3], coding: IndexCoding) -> (Triangle, u32) {
    let v = t.map(|x| Vec3::new(x[0], x[1], x[2]));
    (
        Triangle::new(v[0], v[1], v[2]),
        coding.get(t[0][TRI_PRIM]) as u32,
    )
}

impl TriTexels {
    /// Texel `k` holds triangle `ids[k]`, its id coded with `coding`.
    pub fn pack(
        tris: &[Triangle],
        ids: &[u32],
        coding: IndexCoding,
        what: &str,
    ) -> Result<TriTexels> {
        if !coding.fits(ids.len() as i64) {
            return Err(Error::unavailable(format!(
                "{what}: {} triangle texels are more than the {coding:?} index coding addresses exactly",
                ids.len()
            )));
        }
        let mut v = [
            Texels::with_capacity(ids.len()),
            Texels::with_capacity(ids.len()),
            Texels::with_capacity(ids.len()),
        ];
        for &id in ids {
            let t = tri_texels(&tris[id as usize], id, coding, what)?;
            for (x, texel) in v.iter_mut().zip(t) {
                x.push(texel);
            }
        }
        Ok(TriTexels { v, coding })
    }

    pub fn len(&self) -> usize {
        self.v[0].len()
    }

    pub fn is_empty(&self) -> bool {
        self.v[0].is_empty()
    }

    /// Triangle texel `k` decoded as the shader does: the triangle and its primitive id.
    pub fn fetch(&self, layout: TexLayout, k: u32) -> (Triangle, u32) {
        tri_of(self.v.each_ref().map(|x| x.fetch(layout, k)), self.coding)
    }
}

/// The normal texture: texel `prim` is the unit normal of triangle `prim` (zero when
/// degenerate).
pub fn pack_normals(tris: &[Triangle]) -> Result<Texels> {
    // The shading pass addresses texel `prim` with a GLSL int.
    IndexCoding::for_max(tris.len(), false, "normals")?;
    let mut t = Texels::with_capacity(tris.len());
    for tri in tris {
        let n = if tri.is_degenerate() {
            Vec3::ZERO
        } else {
            tri.normal().normalize()
        };
        t.push([n.x, n.y, n.z, 0.0]);
    }
    Ok(t)
}

/// `Ok` when `n` texels laid out `layout.width` wide (Equation 3-1) fit a texture of at most
/// `max_size` (`GL_MAX_TEXTURE_SIZE`) texels per side; else a one-line error naming the
/// limit and the texture size needed.
pub fn check_fits(n: usize, layout: TexLayout, max_size: u32, what: &str) -> Result<()> {
    let rows = layout.rows(n);
    if layout.width <= max_size && rows <= max_size {
        return Ok(());
    }
    let max = max_size as usize;
    let hint = if n <= max * max {
        format!("try --max-tex-width {max_size}")
    } else {
        format!("more than the {max} x {max} texels any texture can hold")
    };
    Err(Error::unavailable(format!(
        "{what}: {n} texels need a {} x {rows} texture, beyond this GPU's GL_MAX_TEXTURE_SIZE of {max_size} ({hint})",
        layout.width
    )))
}

/// The three ray textures of given rays (`GpuSession::trace_rays`), in the layout the ray
/// generation pass writes (`glsl/common.glsl`, `glsl/raygen.frag`), one texel per ray, ray
/// `k` at texel (k mod w, floor(k / w)), the rows past the last ray filled with copies of
/// it:
///
/// | texture     | r, g, b                                  | a                                      |
/// |-------------|------------------------------------------|----------------------------------------|
/// | `u_ray_o`   | origin                                   | parallel mask: bit a set when axis a is parallel |
/// | `u_ray_d`   | direction                                | sign mask: bit a set when `d[a] > 0`   |
/// | `u_ray_inv` | `Ray::inv_d`, 0 on a parallel axis       | 0                                      |
///
/// An axis is parallel exactly when the CPU's [`Ray::parallel`](crate::base::geom::Ray) says so
/// (its float32 reciprocal is not finite): the GPU gets the CPU's rays bit for bit and
/// never a reciprocal of zero. The sign mask is the CPU's `d[a] > 0` for every axis, so
/// that a GPU that flushes a subnormal direction component to zero still steps and picks
/// children the CPU's way (the watertight variant reads it).
pub fn ray_texels(rays: &[crate::base::geom::Ray], w: usize, h: usize) -> [Vec<f32>; 3] {
    let n = w * h;
    let mut out = [
        Vec::with_capacity(n * 4),
        Vec::with_capacity(n * 4),
        Vec::with_capacity(n * 4),
    ];
    for k in 0..n {
        let r = &rays[k.min(rays.len() - 1)];
        let mut mask = 0u32;
        let mut pos = 0u32;
        let mut inv = [0.0f32; 3];
        for (a, x) in inv.iter_mut().enumerate() {
            if r.parallel[a] {
                mask |= axis_bit(a);
            } else {
                *x = r.inv_d[a];
            }
            if r.d[a] > 0.0 {
                pos |= axis_bit(a);
            }
        }
        out[RAY_O].extend_from_slice(&[r.o.x, r.o.y, r.o.z, mask as f32]);
        out[RAY_D].extend_from_slice(&[r.d.x, r.d.y, r.d.z, pos as f32]);
        out[RAY_INV].extend_from_slice(&[inv[0], inv[1], inv[2], 0.0]);
    }
    out
}

/// The bytes of a float slice.
pub fn as_bytes(v: &[f32]) -> &[u8] {
    // SAFETY: f32 has no padding and any byte pattern is a valid u8.
    unsafe { std::slice::from_raw_parts(v.as_ptr() as *const u8, std::mem::size_of_val(v)) }
}

/// The bytes of a float slice, mutably (for read-backs).
pub fn as_bytes_mut(v: &mut [f32]) -> &mut [u8] {
    // SAFETY: as above; every byte pattern is a valid f32.
    unsafe { std::slice::from_raw_parts_mut(v.as_mut_ptr() as *mut u8, std::mem::size_of_val(v)) }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn equation_3_1_addresses() {
        let l = TexLayout::new(4096).unwrap();
        assert_eq!(l.addr(0), (0, 0));
        assert_eq!(l.addr(4095), (4095, 0));
        assert_eq!(l.addr(4096), (0, 1));
        assert_eq!(l.addr(10_000), (10_000 - 8192, 2));
        assert_eq!(l.rows(0), 1);
        assert_eq!(l.rows(4096), 1);
        assert_eq!(l.rows(4097), 2);
        let l = TexLayout::new(7).unwrap();
        let mut t = Texels::default();
        for k in 0..20 {
            t.push([k as f32, 0.0, 0.0, 0.0]);
        }
        for k in 0..20 {
            assert_eq!(t.fetch(l, k)[0], k as f32);
        }
        assert_eq!(t.fetch(l, 25), [0.0; 4]);
    }

    #[test]
    fn float_coding_is_the_thesis_and_refuses_2_24() {
        let f = IndexCoding::Float;
        assert_eq!(f.put(INDEX_LIMIT as i64 - 1, "x").unwrap(), 16_777_215.0);
        assert_eq!(f.put(-1, "x").unwrap(), -1.0);
        let e = f.put(16_786_356, "kd-tree triangle texel").unwrap_err();
        assert!(matches!(e, Error::Unavailable(_)));
        assert!(e.to_string().contains("index 16786356 does not fit"), "{e}");
        assert!(TexLayout::new(0).is_err());
        // The thesis' packing wherever every index is below 2^24.
        assert_eq!(
            IndexCoding::for_max(INDEX_LIMIT - 1, false, "x").unwrap(),
            f
        );
        assert_eq!(
            IndexCoding::for_max(INDEX_LIMIT, false, "x").unwrap(),
            IndexCoding::Bits
        );
        assert_eq!(
            IndexCoding::for_max(3, true, "x").unwrap(),
            IndexCoding::Bits
        );
        let e = IndexCoding::for_max(BITS_LIMIT, false, "bvh").unwrap_err();
        assert!(matches!(e, Error::Unavailable(_)), "{e}");
        assert!(
            e.to_string().starts_with("bvh: an index of 2122317824"),
            "{e}"
        );
    }

    /// Every integer from -2^23 to 2^31 - 3 x 2^23 - 1 (sampled, and every end of the range)
    /// codes to a positive, normal, finite float and back; the GLSL macros use the same bias.
    #[test]
    fn bit_coding_round_trips_to_2_31_through_normal_floats() {
        let b = IndexCoding::Bits;
        let mut samples: Vec<i64> = (-5..=5).collect();
        samples.extend([BITS_MIN, BITS_MIN + 1, BITS_LIMIT as i64 - 1, 1 << 30]);
        for k in 0..=31 {
            for d in [-1i64, 0, 1] {
                samples.push((1i64 << k) + d);
            }
        }
        let mut rng = crate::scene::soup::Pcg::new(3);
        samples.extend((0..100_000).map(|_| (rng.next_u32() as i64) % BITS_LIMIT as i64));
        for i in samples.into_iter().filter(|&i| b.fits(i)) {
            let x = b.put(i, "x").unwrap();
            assert!(x.is_normal() && x > 0.0, "{i}: {x:e}");
            assert_eq!(b.get(x), i);
        }
        assert!(b.fits(BITS_LIMIT as i64 - 1) && !b.fits(BITS_LIMIT as i64));
        assert!(b.fits(BITS_MIN) && !b.fits(BITS_MIN - 1));
        assert_eq!(b.code(BITS_MIN).to_bits(), 0x0080_0000);
        assert_eq!(b.code(BITS_LIMIT as i64 - 1).to_bits(), 0x7F7F_FFFF);
        assert!(b.put(BITS_LIMIT as i64, "x").is_err());
        assert!(b
            .glsl_defines()
            .contains(&format!("#define IDX_BIAS {BITS_BIAS}u")));
        assert!(!IndexCoding::Float.glsl_defines().contains("INDEX_BITS"));
    }

    /// A triangle texel with a primitive id beyond 2^24 (no 16M-triangle mesh needed: the
    /// texel is coded and decoded alone) round-trips in the bit coding.
    #[test]
    fn triangle_texels_hold_ids_beyond_2_24() {
        let t = Triangle::new(Vec3::ZERO, Vec3::X, Vec3::Y);
        for id in [
            INDEX_LIMIT as u32 + 1,
            16_786_356,
            (1 << 30) + 7,
            BITS_LIMIT as u32 - 1,
        ] {
            let x = tri_texels(&t, id, IndexCoding::Bits, "x").unwrap();
            assert_eq!(tri_of(x, IndexCoding::Bits), (t, id));
            assert!(tri_texels(&t, id, IndexCoding::Float, "x").is_err());
        }
    }

    #[test]
    fn sizes_beyond_the_texture_limit_name_the_limit_and_the_size() {
        let l = TexLayout::new(4).unwrap();
        check_fits(16, l, 4, "x").unwrap();
        let e = check_fits(17, l, 4, "grid cells").unwrap_err().to_string();
        assert!(matches!(
            check_fits(17, l, 4, "grid cells"),
            Err(Error::Unavailable(_))
        ));
        assert!(
            e.contains("grid cells: 17 texels need a 4 x 5 texture")
                && e.contains("GL_MAX_TEXTURE_SIZE of 4")
                && e.contains("more than the 4 x 4 texels"),
            "{e}"
        );
        let e = check_fits(9, TexLayout::new(2).unwrap(), 4, "bvh")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("2 x 5") && e.contains("try --max-tex-width 4"),
            "{e}"
        );
        assert!(check_fits(1, TexLayout::new(5).unwrap(), 4, "x").is_err());
    }

    #[test]
    fn the_parallel_limit_is_where_the_cpu_reciprocal_overflows() {
        assert_eq!(PARALLEL_LIMIT, 2f64.powi(-128));
        let at = PARALLEL_LIMIT as f32;
        let above = f32::from_bits(at.to_bits() + 1);
        let ray = |x: f32| crate::base::geom::Ray::new(Vec3::ZERO, Vec3::new(x, 1.0, 1.0));
        assert!(ray(at).parallel[0] && !ray(above).parallel[0]);
        // The generated literals read back as the same value.
        let d = glsl_defines();
        let lit = d.split("#define PARALLEL_LIMIT ").nth(1).unwrap();
        assert_eq!(
            lit.lines().next().unwrap().parse::<f64>(),
            Ok(PARALLEL_LIMIT)
        );
    }

    #[test]
    fn triangle_texels_round_trip() {
        let tris = vec![
            Triangle::new(Vec3::ZERO, Vec3::X, Vec3::Y),
            Triangle::new(Vec3::Z, Vec3::X, Vec3::ONE),
        ];
        let l = TexLayout::new(1).unwrap();
        for coding in IndexCoding::ALL {
            let t = TriTexels::pack(&tris, &[1, 0, 1], coding, "test").unwrap();
            assert_eq!(t.len(), 3);
            assert_eq!(t.fetch(l, 0), (tris[1], 1));
            assert_eq!(t.fetch(l, 1), (tris[0], 0));
            assert_eq!(t.fetch(l, 2), (tris[1], 1));
        }
        // The thesis' coding is the primitive id's float value.
        let t = TriTexels::pack(&tris, &[1], IndexCoding::Float, "test").unwrap();
        assert_eq!(t.v[0].data[0][TRI_PRIM], 1.0);
    }
}
