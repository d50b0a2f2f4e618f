//! SIMD lanes for the tile traversal (`bvh/tile.rs`): one trait, [`Simd`], with three
//! implementations chosen at run time: [`Avx512`] (16 lanes), [`Avx2`] (8 lanes) and
//! [`Plain`] (8 lanes of portable Rust, the fallback on any CPU).
//!
//! Every method is `#[inline(always)]` and compiled inside the `#[target_feature]` function
//! that instantiates the traversal for its instruction set, so the intrinsics inline there.
//! Each operation is one IEEE float32 operation per lane (no fused multiply-add), so a lane
//! computes exactly what the scalar code computes. The comparisons are named after the
//! scalar Rust expression they stand for: `le` is `a <= b` (false for a NaN), `nlt` is
//! `!(a < b)` (true for a NaN).

use std::cmp::Ordering;

/// A vector of `W` float32 lanes (`F`), `W` u32 lanes (`I`) and a lane mask (`M`).
///
/// # Safety
/// The methods may only be called on a CPU with the implementation's instruction set.
pub(crate) trait Simd: Copy {
    /// Lanes per vector.
    const W: usize;
    type F: Copy;
    type I: Copy;
    type M: Copy;
    unsafe fn splat(x: f32) -> Self::F;
    unsafe fn load(p: *const f32) -> Self::F;
    unsafe fn store(p: *mut f32, v: Self::F);
    unsafe fn loadi(p: *const u32) -> Self::I;
    unsafe fn storei(p: *mut u32, v: Self::I);
    unsafe fn splati(x: u32) -> Self::I;
    unsafe fn add(a: Self::F, b: Self::F) -> Self::F;
    unsafe fn sub(a: Self::F, b: Self::F) -> Self::F;
    unsafe fn mul(a: Self::F, b: Self::F) -> Self::F;
    unsafe fn div(a: Self::F, b: Self::F) -> Self::F;
    /// `a.min(b)` for numbers that are not NaN.
    unsafe fn min(a: Self::F, b: Self::F) -> Self::F;
    /// `a.max(b)` for numbers that are not NaN.
    unsafe fn max(a: Self::F, b: Self::F) -> Self::F;
    /// `a <= b`.
    unsafe fn le(a: Self::F, b: Self::F) -> Self::M;
    /// `a < b`.
    unsafe fn lt(a: Self::F, b: Self::F) -> Self::M;
    /// `a > b`.
    unsafe fn gt(a: Self::F, b: Self::F) -> Self::M;
    /// `a >= b`.
    unsafe fn ge(a: Self::F, b: Self::F) -> Self::M;
    /// `a == b`.
    unsafe fn eq(a: Self::F, b: Self::F) -> Self::M;
    /// `a != b` (true for a NaN).
    unsafe fn ne(a: Self::F, b: Self::F) -> Self::M;
    /// `!(a < b)`.
    unsafe fn nlt(a: Self::F, b: Self::F) -> Self::M;
    /// `!(a > b)`.
    unsafe fn ngt(a: Self::F, b: Self::F) -> Self::M;
    /// Unsigned `a < b`.
    unsafe fn lti(a: Self::I, b: Self::I) -> Self::M;
    unsafe fn and(a: Self::M, b: Self::M) -> Self::M;
    unsafe fn or(a: Self::M, b: Self::M) -> Self::M;
    /// The mask's lanes as bits, lane 0 the lowest.
    unsafe fn bits(m: Self::M) -> u32;
    unsafe fn from_bits(b: u32) -> Self::M;
    /// Per lane: `b` where `m`, else `a`.
    unsafe fn blend(a: Self::F, b: Self::F, m: Self::M) -> Self::F;
    unsafe fn blendi(a: Self::I, b: Self::I, m: Self::M) -> Self::I;
    /// `a + n` in the lanes of `m`, `a` elsewhere.
    unsafe fn addi(a: Self::I, m: Self::M, n: u32) -> Self::I;
    /// The least and the greatest lane.
    unsafe fn reduce_min(a: Self::F) -> f32;
    unsafe fn reduce_max(a: Self::F) -> f32;
}

/// Eight lanes of portable Rust: the fallback where neither AVX-512 nor AVX2 runs.
#[derive(Clone, Copy)]
pub(crate) struct Plain;

macro_rules! lanewise {
    ($a:ident, $b:ident, $e:expr) => {{
        let mut o = $a;
        for k in 0..8 {
            let ($a, $b) = ($a[k], $b[k]);
            o[k] = $e;
        }
        o
    }};
}

macro_rules! maskwise {
    ($a:ident, $b:ident, $e:expr) => {{
        let mut m = 0u32;
        for k in 0..8 {
            let ($a, $b) = ($a[k], $b[k]);
            m |= (($e) as u32) << k;
        }
        m
    }};
}

impl Simd for Plain {
    const W: usize = 8;
    type F = [f32; 8];
    type I = [u32; 8];
    type M = u32;
    #[inline(always)]
    unsafe fn splat(x: f32) -> [f32; 8] {
        [x; 8]
    }
    #[inline(always)]
    unsafe fn load(p: *const f32) -> [f32; 8] {
        *(p as *const [f32; 8])
    }
    #[inline(always)]
    unsafe fn store(p: *mut f32, v: [f32; 8]) {
        *(p as *mut [f32; 8]) = v
    }
    #[inline(always)]
    unsafe fn loadi(p: *const u32) -> [u32; 8] {
        *(p as *const [u32; 8])
    }
    #[inline(always)]
    unsafe fn storei(p: *mut u32, v: [u32; 8]) {
        *(p as *mut [u32; 8]) = v
    }
    #[inline(always)]
    unsafe fn splati(x: u32) -> [u32; 8] {
        [x; 8]
    }
    #[inline(always)]
    unsafe fn add(a: [f32; 8], b: [f32; 8]) -> [f32; 8] {
        lanewise!(a, b, a + b)
    }
    #[inline(always)]
    unsafe fn sub(a: [f32; 8], b: [f32; 8]) -> [f32; 8] {
        lanewise!(a, b, a - b)
    }
    #[inline(always)]
    unsafe fn mul(a: [f32; 8], b: [f32; 8]) -> [f32; 8] {
        lanewise!(a, b, a * b)
    }
    #[inline(always)]
    unsafe fn div(a: [f32; 8], b: [f32; 8]) -> [f32; 8] {
        lanewise!(a, b, a / b)
    }
    #[inline(always)]
    unsafe fn min(a: [f32; 8], b: [f32; 8]) -> [f32; 8] {
        lanewise!(a, b, if a < b { a } else { b })
    }
    #[inline(always)]
    unsafe fn max(a: [f32; 8], b: [f32; 8]) -> [f32; 8] {
        lanewise!(a, b, if a > b { a } else { b })
    }
    #[inline(always)]
    unsafe fn le(a: [f32; 8], b: [f32; 8]) -> u32 {
        maskwise!(a, b, a <= b)
    }
    #[inline(always)]
    unsafe fn lt(a: [f32; 8], b: [f32; 8]) -> u32 {
        maskwise!(a, b, a < b)
    }
    #[inline(always)]
    unsafe fn gt(a: [f32; 8], b: [f32; 8]) -> u32 {
        maskwise!(a, b, a > b)
    }
    #[inline(always)]
    unsafe fn ge(a: [f32; 8], b: [f32; 8]) -> u32 {
        maskwise!(a, b, a >= b)
    }
    #[inline(always)]
    unsafe fn eq(a: [f32; 8], b: [f32; 8]) -> u32 {
        maskwise!(a, b, a == b)
    }
    #[inline(always)]
    unsafe fn ne(a: [f32; 8], b: [f32; 8]) -> u32 {
        maskwise!(a, b, a != b)
    }
    #[inline(always)]
    unsafe fn nlt(a: [f32; 8], b: [f32; 8]) -> u32 {
        maskwise!(a, b, a.partial_cmp(&b) != Some(Ordering::Less))
    }
    #[inline(always)]
    unsafe fn ngt(a: [f32; 8], b: [f32; 8]) -> u32 {
        maskwise!(a, b, a.partial_cmp(&b) != Some(Ordering::Greater))
    }
    #[inline(always)]
    unsafe fn lti(a: [u32; 8], b: [u32; 8]) -> u32 {
        maskwise!(a, b, a < b)
    }
    #[inline(always)]
    unsafe fn and(a: u32, b: u32) -> u32 {
        a & b
    }
    #[inline(always)]
    unsafe fn or(a: u32, b: u32) -> u32 {
        a | b
    }
    #[inline(always)]
    unsafe fn bits(m: u32) -> u32 {
        m
    }
    #[inline(always)]
    unsafe fn from_bits(b: u32) -> u32 {
        b & 0xFF
    }
    #[inline(always)]
    unsafe fn blend(a: [f32; 8], b: [f32; 8], m: u32) -> [f32; 8] {
        let mut o = a;
        for k in 0..8 {
            if m & (1 << k) != 0 {
                o[k] = b[k];
            }
        }
        o
    }
    #[inline(always)]
    unsafe fn blendi(a: [u32; 8], b: [u32; 8], m: u32) -> [u32; 8] {
        let mut o = a;
        for k in 0..8 {
            if m & (1 << k) != 0 {
                o[k] = b[k];
            }
        }
        o
    }
    #[inline(always)]
    unsafe fn addi(a: [u32; 8], m: u32, n: u32) -> [u32; 8] {
        let mut o = a;
        for (k, v) in o.iter_mut().enumerate() {
            *v = v.wrapping_add(n * ((m >> k) & 1));
        }
        o
    }
    #[inline(always)]
    unsafe fn reduce_min(a: [f32; 8]) -> f32 {
        a.iter()
            .fold(f32::INFINITY, |m, &x| if x < m { x } else { m })
    }
    #[inline(always)]
    unsafe fn reduce_max(a: [f32; 8]) -> f32 {
        a.iter()
            .fold(f32::NEG_INFINITY, |m, &x| if x > m { x } else { m })
    }
}

#[cfg(target_arch = "x86_64")]
pub(crate) use x86::{Avx2, Avx512};

#[cfg(target_arch = "x86_64")]
mod x86 {
    use super::Simd;
    use std::arch::x86_64::*;

    /// Eight lanes of AVX2.
    #[derive(Clone, Copy)]
    pub(crate) struct Avx2;

    /// Sixteen lanes of AVX-512 (the foundation instructions, `avx512f`).
    #[derive(Clone, Copy)]
    pub(crate) struct Avx512;

    impl Simd for Avx2 {
        const W: usize = 8;
        type F = __m256;
        type I = __m256i;
        type M = __m256;
        #[inline(always)]
        unsafe fn splat(x: f32) -> __m256 {
            _mm256_set1_ps(x)
        }
        #[inline(always)]
        unsafe fn load(p: *const f32) -> __m256 {
            _mm256_loadu_ps(p)
        }
        #[inline(always)]
        unsafe fn store(p: *mut f32, v: __m256) {
            _mm256_storeu_ps(p, v)
        }
        #[inline(always)]
        unsafe fn loadi(p: *const u32) -> __m256i {
            _mm256_loadu_si256(p as *const __m256i)
        }
        #[inline(always)]
        unsafe fn storei(p: *mut u32, v: __m256i) {
            _mm256_storeu_si256(p as *mut __m256i, v)
        }
        #[inline(always)]
        unsafe fn splati(x: u32) -> __m256i {
            _mm256_set1_epi32(x as i32)
        }
        #[inline(always)]
        unsafe fn add(a: __m256, b: __m256) -> __m256 {
            _mm256_add_ps(a, b)
        }
        #[inline(always)]
        unsafe fn sub(a: __m256, b: __m256) -> __m256 {
            _mm256_sub_ps(a, b)
        }
        #[inline(always)]
        unsafe fn mul(a: __m256, b: __m256) -> __m256 {
            _mm256_mul_ps(a, b)
        }
        #[inline(always)]
        unsafe fn div(a: __m256, b: __m256) -> __m256 {
            _mm256_div_ps(a, b)
        }
        #[inline(always)]
        unsafe fn min(a: __m256, b: __m256) -> __m256 {
            _mm256_min_ps(a, b)
        }
        #[inline(always)]
        unsafe fn max(a: __m256, b: __m256) -> __m256 {
            _mm256_max_ps(a, b)
        }
        #[inline(always)]
        unsafe fn le(a: __m256, b: __m256) -> __m256 {
            _mm256_cmp_ps::<_CMP_LE_OQ>(a, b)
        }
        #[inline(always)]
        unsafe fn lt(a: __m256, b: __m256) -> __m256 {
            _mm256_cmp_ps::<_CMP_LT_OQ>(a, b)
        }
        #[inline(always)]
        unsafe fn gt(a: __m256, b: __m256) -> __m256 {
            _mm256_cmp_ps::<_CMP_GT_OQ>(a, b)
        }
        #[inline(always)]
        unsafe fn ge(a: __m256, b: __m256) -> __m256 {
            _mm256_cmp_ps::<_CMP_GE_OQ>(a, b)
        }
        #[inline(always)]
        unsafe fn eq(a: __m256, b: __m256) -> __m256 {
            _mm256_cmp_ps::<_CMP_EQ_OQ>(a, b)
        }
        #[inline(always)]
        unsafe fn ne(a: __m256, b: __m256) -> __m256 {
            _mm256_cmp_ps::<_CMP_NEQ_UQ>(a, b)
        }
        #[inline(always)]
        unsafe fn nlt(a: __m256, b: __m256) -> __m256 {
            _mm256_cmp_ps::<_CMP_NLT_UQ>(a, b)
        }
        #[inline(always)]
        unsafe fn ngt(a: __m256, b: __m256) -> __m256 {
            _mm256_cmp_ps::<_CMP_NGT_UQ>(a, b)
        }
        #[inline(always)]
        unsafe fn lti(a: __m256i, b: __m256i) -> __m256 {
            let sign = _mm256_set1_epi32(i32::MIN);
            _mm256_castsi256_ps(_mm256_cmpgt_epi32(
                _mm256_xor_si256(b, sign),
                _mm256_xor_si256(a, sign),
            ))
        }
        #[inline(always)]
        unsafe fn and(a: __m256, b: __m256) -> __m256 {
            _mm256_and_ps(a, b)
        }
        #[inline(always)]
        unsafe fn or(a: __m256, b: __m256) -> __m256 {
            _mm256_or_ps(a, b)
        }
        #[inline(always)]
        unsafe fn bits(m: __m256) -> u32 {
            _mm256_movemask_ps(m) as u32
        }
        #[inline(always)]
        unsafe fn from_bits(b: u32) -> __m256 {
            let lane = _mm256_setr_epi32(1, 2, 4, 8, 16, 32, 64, 128);
            _mm256_castsi256_ps(_mm256_cmpeq_epi32(
                _mm256_and_si256(_mm256_set1_epi32(b as i32), lane),
                lane,
            ))
        }
        #[inline(always)]
        unsafe fn blend(a: __m256, b: __m256, m: __m256) -> __m256 {
            _mm256_blendv_ps(a, b, m)
        }
        #[inline(always)]
        unsafe fn blendi(a: __m256i, b: __m256i, m: __m256) -> __m256i {
            _mm256_castps_si256(_mm256_blendv_ps(
                _mm256_castsi256_ps(a),
                _mm256_castsi256_ps(b),
                m,
            ))
        }
        #[inline(always)]
        unsafe fn addi(a: __m256i, m: __m256, n: u32) -> __m256i {
            let add = _mm256_and_si256(_mm256_castps_si256(m), _mm256_set1_epi32(n as i32));
            _mm256_add_epi32(a, add)
        }
        #[inline(always)]
        unsafe fn reduce_min(a: __m256) -> f32 {
            let v = _mm_min_ps(_mm256_castps256_ps128(a), _mm256_extractf128_ps::<1>(a));
            let v = _mm_min_ps(v, _mm_movehl_ps(v, v));
            _mm_cvtss_f32(_mm_min_ss(v, _mm_shuffle_ps::<1>(v, v)))
        }
        #[inline(always)]
        unsafe fn reduce_max(a: __m256) -> f32 {
            let v = _mm_max_ps(_mm256_castps256_ps128(a), _mm256_extractf128_ps::<1>(a));
            let v = _mm_max_ps(v, _mm_movehl_ps(v, v));
            _mm_cvtss_f32(_mm_max_ss(v, _mm_shuffle_ps::<1>(v, v)))
        }
    }

    // The AVX-512 intrinsics are stable since Rust 1.89 (the crate's `rust-version` says
    // 1.85; building this module needs 1.89).
    #[allow(clippy::incompatible_msrv)]
    impl Simd for Avx512 {
        const W: usize = 16;
        type F = __m512;
        type I = __m512i;
        type M = __mmask16;
        #[inline(always)]
        unsafe fn splat(x: f32) -> __m512 {
            _mm512_set1_ps(x)
        }
        #[inline(always)]
        unsafe fn load(p: *const f32) -> __m512 {
            _mm512_loadu_ps(p)
        }
        #[inline(always)]
        unsafe fn store(p: *mut f32, v: __m512) {
            _mm512_storeu_ps(p, v)
        }
        #[inline(always)]
        unsafe fn loadi(p: *const u32) -> __m512i {
            _mm512_loadu_si512(p as *const __m512i)
        }
        #[inline(always)]
        unsafe fn storei(p: *mut u32, v: __m512i) {
            _mm512_storeu_si512(p as *mut __m512i, v)
        }
        #[inline(always)]
        unsafe fn splati(x: u32) -> __m512i {
            _mm512_set1_epi32(x as i32)
        }
        #[inline(always)]
        unsafe fn add(a: __m512, b: __m512) -> __m512 {
            _mm512_add_ps(a, b)
        }
        #[inline(always)]
        unsafe fn sub(a: __m512, b: __m512) -> __m512 {
            _mm512_sub_ps(a, b)
        }
        #[inline(always)]
        unsafe fn mul(a: __m512, b: __m512) -> __m512 {
            _mm512_mul_ps(a, b)
        }
        #[inline(always)]
        unsafe fn div(a: __m512, b: __m512) -> __m512 {
            _mm512_div_ps(a, b)
        }
        #[inline(always)]
        unsafe fn min(a: __m512, b: __m512) -> __m512 {
            _mm512_min_ps(a, b)
        }
        #[inline(always)]
        unsafe fn max(a: __m512, b: __m512) -> __m512 {
            _mm512_max_ps(a, b)
        }
        #[inline(always)]
        unsafe fn le(a: __m512, b: __m512) -> __mmask16 {
            _mm512_cmp_ps_mask::<_CMP_LE_OQ>(a, b)
        }
        #[inline(always)]
        unsafe fn lt(a: __m512, b: __m512) -> __mmask16 {
            _mm512_cmp_ps_mask::<_CMP_LT_OQ>(a, b)
        }
        #[inline(always)]
        unsafe fn gt(a: __m512, b: __m512) -> __mmask16 {
            _mm512_cmp_ps_mask::<_CMP_GT_OQ>(a, b)
        }
        #[inline(always)]
        unsafe fn ge(a: __m512, b: __m512) -> __mmask16 {
            _mm512_cmp_ps_mask::<_CMP_GE_OQ>(a, b)
        }
        #[inline(always)]
        unsafe fn eq(a: __m512, b: __m512) -> __mmask16 {
            _mm512_cmp_ps_mask::<_CMP_EQ_OQ>(a, b)
        }
        #[inline(always)]
        unsafe fn ne(a: __m512, b: __m512) -> __mmask16 {
            _mm512_cmp_ps_mask::<_CMP_NEQ_UQ>(a, b)
        }
        #[inline(always)]
        unsafe fn nlt(a: __m512, b: __m512) -> __mmask16 {
            _mm512_cmp_ps_mask::<_CMP_NLT_UQ>(a, b)
        }
        #[inline(always)]
        unsafe fn ngt(a: __m512, b: __m512) -> __mmask16 {
            _mm512_cmp_ps_mask::<_CMP_NGT_UQ>(a, b)
        }
        #[inline(always)]
        unsafe fn lti(a: __m512i, b: __m512i) -> __mmask16 {
            _mm512_cmplt_epu32_mask(a, b)
        }
        #[inline(always)]
        unsafe fn and(a: __mmask16, b: __mmask16) -> __mmask16 {
            a & b
        }
        #[inline(always)]
        unsafe fn or(a: __mmask16, b: __mmask16) -> __mmask16 {
            a | b
        }
        #[inline(always)]
        unsafe fn bits(m: __mmask16) -> u32 {
            m as u32
        }
        #[inline(always)]
        unsafe fn from_bits(b: u32) -> __mmask16 {
            b as __mmask16
        }
        #[inline(always)]
        unsafe fn blend(a: __m512, b: __m512, m: __mmask16) -> __m512 {
            _mm512_mask_blend_ps(m, a, b)
        }
        #[inline(always)]
        unsafe fn blendi(a: __m512i, b: __m512i, m: __mmask16) -> __m512i {
            _mm512_mask_blend_epi32(m, a, b)
        }
        #[inline(always)]
        unsafe fn addi(a: __m512i, m: __mmask16, n: u32) -> __m512i {
            _mm512_mask_add_epi32(a, m, a, _mm512_set1_epi32(n as i32))
        }
        #[inline(always)]
        unsafe fn reduce_min(a: __m512) -> f32 {
            _mm512_reduce_min_ps(a)
        }
        #[inline(always)]
        unsafe fn reduce_max(a: __m512) -> f32 {
            _mm512_reduce_max_ps(a)
        }
    }
}
