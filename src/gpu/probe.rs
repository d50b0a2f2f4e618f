//! The bit-exactness probe (`glsl/probe_exact.frag`): whether a context's float32 division,
//! reciprocal, `sqrt` and `normalize`, and float64 division and `sqrt`, give the CPU's bits
//! on a fixed set of hard cases. `GlInfo::bit_exact` (src/gpu/context.rs) is its answer
//! (with float64 rays): a measurement, not a renderer's name.
//!
//! Each check has [`CASES`] cases: [`SEARCHED`] found by a fixed-seed search as the
//! candidates whose exact result lies nearest a rounding tie (the midpoint between two
//! adjacent floats, where an approximate division or square root first goes wrong), and
//! the rest written out: `1 / 3`, quotients of the floats next to 1 and 2, results just
//! above the smallest normal float, operands near the largest, square roots of the floats
//! just above and below a square, vectors whose components differ by up to 2^40 in
//! magnitude. No case has a subnormal operand or result: the traversal passes never meet
//! one, and a renderer that flushes them (with `DAZ`/`FTZ`) still computes the frames
//! exactly.
//!
//! The answer a case must give is computed here by the CPU with IEEE float32 and float64
//! arithmetic (correctly rounded, round to nearest even), compared bit for bit. For
//! `normalize` it is `v * (1 / sqrt(v . v))` with every operation correctly rounded on its
//! own and none fused ([`normalize32`]), as glam's `Vec3::normalize` computes it, the dot
//! product summed in any of its three orders: GLSL fixes none (`precise` forbids fusing,
//! not reordering). The CPU sums `(x x + y y) + z z`; llvmpipe (Mesa 22.3) sums
//! `x x + (y y + z z)` (measured: every case of the probe). No frame that is compared bit
//! for bit uses a float32 `normalize` (float64 rays normalise in float64), so the order
//! cannot change one.

use std::fmt;

/// Cases per check.
pub const CASES: usize = 24;
/// Of them, those found by the near-tie search (the rest are written out).
pub const SEARCHED: usize = 16;
/// Candidates the search scores per check.
const CANDIDATES: usize = 4096;

/// One operation the probe checks (one row of the probe's textures, in this order).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Op {
    F32Div,
    F32Rcp,
    F32Sqrt,
    F32Normalize,
    F64Div,
    F64Sqrt,
}

impl Op {
    pub const ALL: [Op; 6] = [
        Op::F32Div,
        Op::F32Rcp,
        Op::F32Sqrt,
        Op::F32Normalize,
        Op::F64Div,
        Op::F64Sqrt,
    ];

    /// "f32 div", as `info` prints it.
    pub fn name(self) -> &'static str {
        match self {
            Op::F32Div => "f32 div",
            Op::F32Rcp => "f32 rcp",
            Op::F32Sqrt => "f32 sqrt",
            Op::F32Normalize => "f32 normalize",
            Op::F64Div => "f64 div",
            Op::F64Sqrt => "f64 sqrt",
        }
    }

    /// The GLSL name of its row number (`glsl/probe_exact.frag`).
    pub(crate) fn define(self) -> &'static str {
        match self {
            Op::F32Div => "PROBE_F32_DIV",
            Op::F32Rcp => "PROBE_F32_RCP",
            Op::F32Sqrt => "PROBE_F32_SQRT",
            Op::F32Normalize => "PROBE_F32_NORMALIZE",
            Op::F64Div => "PROBE_F64_DIV",
            Op::F64Sqrt => "PROBE_F64_SQRT",
        }
    }

    pub(crate) fn row(self) -> usize {
        Op::ALL.iter().position(|&o| o == self).expect("listed")
    }

    /// A float64 operation (checked only where the context has float64).
    pub fn fp64(self) -> bool {
        matches!(self, Op::F64Div | Op::F64Sqrt)
    }

    /// How many of the output texel's words hold the result.
    fn words(self) -> usize {
        match self {
            Op::F32Div | Op::F32Rcp | Op::F32Sqrt => 1,
            Op::F32Normalize => 3,
            Op::F64Div | Op::F64Sqrt => 2,
        }
    }
}

/// One case: its input texel and the output texels accepted (layouts in
/// `glsl/probe_exact.frag`): one, but for `normalize`, one per summation order of its dot
/// product that gives other bits, the CPU's first.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Case {
    pub op: Op,
    pub input: [u32; 4],
    pub want: Vec<[u32; 4]>,
}

impl Case {
    fn f32s(op: Op, x: [f32; 3]) -> Case {
        let input = [x[0].to_bits(), x[1].to_bits(), x[2].to_bits(), 0];
        let one = |r: f32| vec![[r.to_bits(), 0, 0, 0]];
        let want = match op {
            Op::F32Div => one(x[0] / x[1]),
            Op::F32Rcp => one(1.0 / x[0]),
            Op::F32Sqrt => one(x[0].sqrt()),
            _ => {
                let mut w: Vec<[u32; 4]> = Vec::new();
                for n in SUM_ORDERS.map(|o| normalize32(x, o)) {
                    let b = [n[0].to_bits(), n[1].to_bits(), n[2].to_bits(), 0];
                    if !w.contains(&b) {
                        w.push(b);
                    }
                }
                w
            }
        };
        Case { op, input, want }
    }

    fn f64s(op: Op, a: f64, b: f64) -> Case {
        let r = match op {
            Op::F64Div => a / b,
            _ => a.sqrt(),
        };
        let (a, b, r) = (words(a), words(b), words(r));
        let input = match op {
            Op::F64Div => [a[0], a[1], b[0], b[1]],
            _ => [a[0], a[1], 0, 0],
        };
        Case {
            op,
            input,
            want: vec![[r[0], r[1], 0, 0]],
        }
    }

    /// The case's operation on its operands, as hex bit patterns: "0x3f800000 / 0x40400000".
    pub(crate) fn operands(&self) -> String {
        let f64_at = |k: usize| {
            format!(
                "0x{:016x}",
                self.input[k] as u64 | (self.input[k + 1] as u64) << 32
            )
        };
        let f = |k: usize| format!("0x{:08x}", self.input[k]);
        match self.op {
            Op::F32Div => format!("{} / {}", f(0), f(1)),
            Op::F32Rcp => format!("1 / {}", f(0)),
            Op::F32Sqrt => format!("sqrt({})", f(0)),
            Op::F32Normalize => format!("normalize({}, {}, {})", f(0), f(1), f(2)),
            Op::F64Div => format!("{} / {}", f64_at(0), f64_at(2)),
            Op::F64Sqrt => format!("sqrt({})", f64_at(0)),
        }
    }

    /// The result words `got` as the CPU's would be written.
    pub(crate) fn result(&self, got: &[u32; 4]) -> String {
        match self.op {
            Op::F64Div | Op::F64Sqrt => {
                format!("0x{:016x}", got[0] as u64 | (got[1] as u64) << 32)
            }
            op => got[..op.words()]
                .iter()
                .map(|w| format!("0x{w:08x}"))
                .collect::<Vec<_>>()
                .join(", "),
        }
    }

    pub(crate) fn matches(&self, got: &[u32; 4]) -> bool {
        let n = self.op.words();
        self.want.iter().any(|w| got[..n] == w[..n])
    }
}

/// The orders in which `normalize`'s dot product may sum its squares (the indices of the
/// first two added, then the third; the first addition's order does not change its result):
/// `(x x + y y) + z z` (the CPU's), `(x x + z z) + y y`, `(y y + z z) + x x`.
pub const SUM_ORDERS: [[usize; 3]; 3] = [[0, 1, 2], [0, 2, 1], [1, 2, 0]];

/// `normalize(v)` as `v * (1 / sqrt(v . v))`, each operation correctly rounded on its own,
/// the squares summed in `order` (one of [`SUM_ORDERS`]); with `[0, 1, 2]` it is glam's
/// `Vec3::normalize`, the CPU casters'.
pub fn normalize32(v: [f32; 3], order: [usize; 3]) -> [f32; 3] {
    let sq = v.map(|x| x * x);
    let dot = (sq[order[0]] + sq[order[1]]) + sq[order[2]];
    let rl = 1.0 / dot.sqrt();
    v.map(|x| x * rl)
}

/// Float64 `x` as the (low, high) words `packDouble2x32` takes.
fn words(x: f64) -> [u32; 2] {
    let b = x.to_bits();
    [b as u32, (b >> 32) as u32]
}

/// How far a value whose binary significand (leading bit first) is `q` lies from a
/// rounding tie when it is rounded to `p` bits: `|rest - 1/2|` in units of the last kept
/// bit, 0 at a tie, 1/2 on a representable value.
fn tie_distance(q: u128, p: u32) -> f64 {
    let n = 128 - q.leading_zeros();
    let drop = n.saturating_sub(p).max(1);
    let low = q & ((1u128 << drop) - 1);
    let half = 1u128 << (drop - 1);
    low.abs_diff(half) as f64 / (1u128 << drop) as f64
}

/// The 53-bit significand of a normal float64, with its leading bit.
fn sig64(x: f64) -> u64 {
    (x.to_bits() & ((1 << 52) - 1)) | 1 << 52
}

/// [`tie_distance`] of a float32 result whose exact value `x` is known to float64's
/// precision (29 bits below float32's last).
fn tie32(x: f64) -> f64 {
    tie_distance(sig64(x) as u128, 24)
}

/// [`tie_distance`] of the float64 quotient `a / b`, from 74 bits of the exact quotient.
fn tie64_div(a: f64, b: f64) -> f64 {
    tie_distance(((sig64(a) as u128) << 74) / sig64(b) as u128, 53)
}

/// [`tie_distance`] of the float64 square root of `x`, from its integer square root.
fn tie64_sqrt(x: f64) -> f64 {
    let e = ((x.to_bits() >> 52) & 0x7ff) as i64 - 1075;
    let m = sig64(x) as u128;
    let m = if e.rem_euclid(2) == 1 { m << 1 } else { m };
    let shift = (m.leading_zeros() - 2) & !1;
    tie_distance((m << shift).isqrt(), 53)
}

/// xorshift64*: the search's fixed-seed generator.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_f491_4f6c_dd1d)
    }

    /// A float32 with a random significand and sign, exponent in `-e ..= e`.
    fn f32(&mut self, e: i32) -> f32 {
        let r = self.next();
        let exp = (127 + ((r >> 32) % (2 * e + 1) as u64) as i32 - e) as u32;
        f32::from_bits((r as u32 & 0x807f_ffff) | exp << 23)
    }

    /// A positive float64 with a random significand, exponent in `-e ..= e`.
    fn f64(&mut self, e: i64) -> f64 {
        let m = self.next() & ((1 << 52) - 1);
        let exp = (1023 + (self.next() % (2 * e + 1) as u64) as i64 - e) as u64;
        f64::from_bits(m | exp << 52)
    }
}

/// The [`SEARCHED`] candidates of `gen` with the smallest `score` (nearest a tie).
fn nearest_ties<T>(seed: u64, gen: impl Fn(&mut Rng) -> T, score: impl Fn(&T) -> f64) -> Vec<T> {
    let mut rng = Rng(seed);
    let mut c: Vec<(f64, T)> = (0..CANDIDATES)
        .map(|_| {
            let x = gen(&mut rng);
            (score(&x), x)
        })
        .collect();
    c.sort_by(|a, b| a.0.total_cmp(&b.0));
    c.into_iter().take(SEARCHED).map(|(_, x)| x).collect()
}

/// The smallest tie distance of the roundings `normalize32(v)` makes.
fn normalize_score(v: &[f32; 3]) -> f64 {
    let sq = v.map(|x| x * x);
    let d1 = sq[0] + sq[1];
    let dot = d1 + sq[2];
    let len = dot.sqrt();
    let rl = 1.0 / len;
    let mut s: Vec<f64> = v.iter().map(|&x| tie32(x as f64 * x as f64)).collect();
    s.push(tie32(sq[0] as f64 + sq[1] as f64));
    s.push(tie32(d1 as f64 + sq[2] as f64));
    s.push(tie32((dot as f64).sqrt()));
    s.push(tie32(1.0 / len as f64));
    s.extend(
        v.iter()
            .filter(|x| **x != 0.0)
            .map(|&x| tie32(x as f64 * rl as f64)),
    );
    s.into_iter().fold(f64::INFINITY, f64::min)
}

/// The next float above a positive finite float (`f32::next_up`, newer than the crate's
/// minimum Rust).
fn up<F: Step>(x: F) -> F {
    x.step(1)
}

/// The next float below a positive normal float.
fn down<F: Step>(x: F) -> F {
    x.step(-1)
}

/// A float moved by whole steps of its bit pattern (positive floats only).
trait Step {
    fn step(self, by: i64) -> Self;
}

impl Step for f32 {
    fn step(self, by: i64) -> f32 {
        f32::from_bits((self.to_bits() as i64 + by) as u32)
    }
}

impl Step for f64 {
    fn step(self, by: i64) -> f64 {
        f64::from_bits((self.to_bits() as i64 + by) as u64)
    }
}

/// The written-out float32 cases of `op` (see the module comment).
fn fixed32(op: Op) -> Vec<[f32; 3]> {
    let one_up = up(1f32);
    let one_down = down(1f32);
    let min = f32::MIN_POSITIVE;
    let k2 = 4095f32 * 4095.0;
    let t = |a: f32, b: f32| [a, b, 0.0];
    match op {
        Op::F32Div => vec![
            t(1.0, 3.0),
            t(one_up, one_down),
            t(down(2f32), one_up),
            t(min * 3.0, down(3f32)),
            t(min * 8388608.0, down(8388608f32)),
            t(f32::MAX, one_up),
            t(1e30, 3e-7),
            t(-7.0, 0.1),
        ],
        Op::F32Rcp => [
            3.0,
            7.0,
            -10.0,
            one_up,
            down(2f32),
            0.1,
            2f32.powi(125) * down(2f32),
            1e-30,
        ]
        .map(|x| t(x, 0.0))
        .to_vec(),
        Op::F32Sqrt => [
            2.0,
            3.0,
            one_up,
            one_down,
            up(k2),
            down(k2),
            min * 3.0,
            f32::MAX,
        ]
        .map(|x| t(x, 0.0))
        .to_vec(),
        _ => vec![
            [1.0, 2f32.powi(-13), 2f32.powi(-40)],
            [3.0, 4.0, 12.0],
            [1e-10, 1.0, 1e-10],
            [1e15, 1e-15, 1.0],
            [1.0, 1.0, 1.0],
            [-2.0, 1e-5, 3e4],
            [0.1, 0.2, 0.3],
            [1e-18, 3e-18, -2e-18],
        ],
    }
}

/// The written-out float64 cases of `op`: `(a, b)` for `a / b`, `(x, _)` for `sqrt(x)`.
fn fixed64(op: Op) -> Vec<(f64, f64)> {
    let one_up = up(1f64);
    let one_down = down(1f64);
    let min = f64::MIN_POSITIVE;
    // Just below 2^26: its square's neighbours have square roots a hair from a tie.
    let k2 = 67108863f64 * 67108863.0;
    match op {
        Op::F64Div => vec![
            (1.0, 3.0),
            (one_up, one_down),
            (down(2f64), one_up),
            (min * 3.0, down(3f64)),
            (min * 2f64.powi(52), down(2f64.powi(52))),
            (f64::MAX, one_up),
            (1e300, 3e-7),
            (-7.0, 0.1),
        ],
        _ => [
            2.0,
            3.0,
            one_up,
            one_down,
            up(k2),
            down(k2),
            min * 3.0,
            f64::MAX,
        ]
        .map(|x| (x, 0.0))
        .to_vec(),
    }
}

/// The [`CASES`] cases of `op`: the near-tie search's, then the written-out ones.
pub fn cases(op: Op) -> Vec<Case> {
    let seed = 0x9e37_79b9_7f4a_7c15 ^ op.row() as u64;
    let mut c: Vec<Case> = match op {
        Op::F32Div => nearest_ties(
            seed,
            |r| [r.f32(8), r.f32(8), 0.0],
            |x| tie32(x[0] as f64 / x[1] as f64),
        )
        .into_iter()
        .chain(fixed32(op))
        .map(|x| Case::f32s(op, x))
        .collect(),
        Op::F32Rcp => nearest_ties(
            seed,
            |r| [r.f32(30), 0.0, 0.0],
            |x| tie32(1.0 / x[0] as f64),
        )
        .into_iter()
        .chain(fixed32(op))
        .map(|x| Case::f32s(op, x))
        .collect(),
        Op::F32Sqrt => nearest_ties(
            seed,
            |r| [r.f32(30).abs(), 0.0, 0.0],
            |x| tie32((x[0] as f64).sqrt()),
        )
        .into_iter()
        .chain(fixed32(op))
        .map(|x| Case::f32s(op, x))
        .collect(),
        Op::F32Normalize => {
            nearest_ties(seed, |r| [r.f32(20), r.f32(20), r.f32(20)], normalize_score)
                .into_iter()
                .chain(fixed32(op))
                .map(|x| Case::f32s(op, x))
                .collect()
        }
        Op::F64Div => nearest_ties(seed, |r| (r.f64(8), r.f64(8)), |&(a, b)| tie64_div(a, b))
            .into_iter()
            .chain(fixed64(op))
            .map(|(a, b)| Case::f64s(op, a, b))
            .collect(),
        Op::F64Sqrt => nearest_ties(seed, |r| (r.f64(30), 0.0), |&(x, _)| tie64_sqrt(x))
            .into_iter()
            .chain(fixed64(op))
            .map(|(a, b)| Case::f64s(op, a, b))
            .collect(),
    };
    c.truncate(CASES);
    c
}

/// What the probe found for one operation.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Check {
    pub op: Op,
    pub cases: usize,
    /// Cases whose bits differ from the CPU's.
    pub wrong: usize,
    /// The first such case: "0x... / 0x... gave 0x..., the CPU 0x...".
    pub example: Option<String>,
}

/// The probe's answer for a context.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub enum Exactness {
    /// Not probed: a context whose session has not run the probe.
    #[default]
    NotProbed,
    /// The probe ran: each operation's result (float64's only where `float64`).
    Measured { checks: Vec<Check>, float64: bool },
    /// The probe could not run (its program, a GL error): why.
    Failed(String),
}

impl Exactness {
    /// Every case of every operation checked gave the CPU's bits.
    pub fn exact(&self) -> bool {
        matches!(self, Exactness::Measured { checks, .. } if checks.iter().all(|c| c.wrong == 0))
    }

    /// The first wrong case of each operation that has one, one line each.
    pub fn examples(&self) -> Vec<String> {
        match self {
            Exactness::Measured { checks, .. } => checks
                .iter()
                .filter_map(|c| c.example.as_ref().map(|e| format!("{}: {e}", c.op.name())))
                .collect(),
            _ => Vec::new(),
        }
    }
}

/// "f32 div, rcp; f64 sqrt": operation names grouped by their type.
fn grouped(ops: &[Op]) -> String {
    let group = |prefix: &str| {
        ops.iter()
            .filter_map(|o| o.name().strip_prefix(prefix))
            .collect::<Vec<_>>()
    };
    [("f32 ", group("f32 ")), ("f64 ", group("f64 "))]
        .into_iter()
        .filter(|(_, g)| !g.is_empty())
        .map(|(p, g)| format!("{p}{}", g.join(", ")))
        .collect::<Vec<_>>()
        .join("; ")
}

impl fmt::Display for Exactness {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let (checks, float64) = match self {
            Exactness::NotProbed => return write!(f, "not probed"),
            Exactness::Failed(e) => return write!(f, "unknown: the probe failed: {e}"),
            Exactness::Measured { checks, float64 } => (checks, *float64),
        };
        let no64 = if float64 { "" } else { "; no float64" };
        let exact: Vec<Op> = checks
            .iter()
            .filter(|c| c.wrong == 0)
            .map(|c| c.op)
            .collect();
        if self.exact() {
            return write!(f, "exact ({}{no64})", grouped(&exact));
        }
        let off: Vec<String> = checks
            .iter()
            .filter(|c| c.wrong > 0)
            .map(|c| format!("{} off on {} of {} cases", c.op.name(), c.wrong, c.cases))
            .collect();
        write!(f, "not exact: {}", off.join(", "))?;
        match exact.is_empty() {
            true => write!(f, "{no64}"),
            false => write!(f, " (exact: {}{no64})", grouped(&exact)),
        }
    }
}
#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_check_has_its_cases_and_the_cpus_answers() {
        for op in Op::ALL {
            let c = cases(op);
            assert_eq!(c.len(), CASES, "{op:?}");
            // A fixed set: the search is seeded.
            assert_eq!(c, cases(op), "{op:?}");
            for k in &c {
                assert!(k.want.iter().all(|w| k.matches(w)));
                // No subnormal operand or result, no infinity, no NaN.
                let normal32 = |b: u32| f32::from_bits(b).is_normal();
                let normal64 =
                    |lo: u32, hi: u32| f64::from_bits(lo as u64 | (hi as u64) << 32).is_normal();
                match op {
                    Op::F32Div => assert!(normal32(k.input[0]) && normal32(k.input[1])),
                    Op::F64Div => assert!(
                        normal64(k.input[0], k.input[1]) && normal64(k.input[2], k.input[3])
                    ),
                    Op::F64Sqrt => assert!(normal64(k.input[0], k.input[1])),
                    _ => assert!(normal32(k.input[0])),
                }
                for w in &k.want {
                    match op {
                        Op::F64Div | Op::F64Sqrt => assert!(normal64(w[0], w[1]), "{k:?}"),
                        _ => assert!(w[..op.words()].iter().all(|&b| normal32(b)), "{k:?}"),
                    }
                }
            }
        }
    }

    #[test]
    fn the_searched_cases_lie_near_ties() {
        // Within 2^-7 of an ulp of a tie (a random operand is, one time in 64): where an
        // approximate operation goes wrong first.
        let d32 = cases(Op::F32Div);
        for c in &d32[..SEARCHED] {
            let (a, b) = (f32::from_bits(c.input[0]), f32::from_bits(c.input[1]));
            assert!(tie32(a as f64 / b as f64) < 2f64.powi(-7), "{c:?}");
        }
        for c in &cases(Op::F64Div)[..SEARCHED] {
            let a = f64::from_bits(c.input[0] as u64 | (c.input[1] as u64) << 32);
            let b = f64::from_bits(c.input[2] as u64 | (c.input[3] as u64) << 32);
            assert!(tie64_div(a, b) < 2f64.powi(-7), "{c:?}");
        }
        for c in &cases(Op::F64Sqrt)[..SEARCHED] {
            let x = f64::from_bits(c.input[0] as u64 | (c.input[1] as u64) << 32);
            assert!(tie64_sqrt(x) < 2f64.powi(-7), "{c:?}");
        }
    }

    #[test]
    fn tie_distances_are_measured_right() {
        // 1 + 2^-24 is the tie between 1 and 1 + 2^-23 in float32; 1 is representable.
        assert_eq!(tie32(1.0 + 2f64.powi(-24)), 0.0);
        assert_eq!(tie32(1.0), 0.5);
        // sqrt(1 + 2^-23) = 1 + 2^-24 - 2^-49 ...: a hair below the tie.
        assert!(tie32((1f64 + 2f64.powi(-23)).sqrt()) < 2f64.powi(-24));
        // 1/3 in float64: 0x3fd5555555555555, the rest 0101...: a quarter ulp from a tie.
        assert!((tie64_div(1.0, 3.0) - 1.0 / 6.0).abs() < 1e-6);
        // sqrt(4) is exact; sqrt(2)'s bits after the 53rd are not near a tie.
        assert_eq!(tie64_sqrt(4.0), 0.5);
        assert!(tie64_sqrt(2.0) > 0.01);
    }

    #[test]
    fn the_expected_normalize_is_the_cpus() {
        for c in cases(Op::F32Normalize) {
            let v = glam::Vec3::new(
                f32::from_bits(c.input[0]),
                f32::from_bits(c.input[1]),
                f32::from_bits(c.input[2]),
            )
            .normalize();
            assert_eq!([v.x.to_bits(), v.y.to_bits(), v.z.to_bits(), 0], c.want[0]);
        }
    }

    /// How many of `op`'s cases `f` (operands to result words) gets wrong.
    fn misses(op: Op, f: impl Fn(&[u32; 4]) -> [u32; 4]) -> usize {
        cases(op)
            .iter()
            .filter(|c| !c.matches(&f(&c.input)))
            .count()
    }

    #[test]
    fn the_cases_catch_the_usual_shortcuts() {
        let f = |b: u32| f32::from_bits(b);
        let d = |lo: u32, hi: u32| f64::from_bits(lo as u64 | (hi as u64) << 32);
        let w64 = |x: f64| [x.to_bits() as u32, (x.to_bits() >> 32) as u32, 0, 0];
        // a * (1 / b) for a / b; x * (1 / sqrt(x)) for sqrt(x).
        let div = misses(Op::F32Div, |c| {
            [(f(c[0]) * (1.0 / f(c[1]))).to_bits(), 0, 0, 0]
        });
        let sqrt = misses(Op::F32Sqrt, |c| {
            [(f(c[0]) * (1.0 / f(c[0]).sqrt())).to_bits(), 0, 0, 0]
        });
        let div64 = misses(Op::F64Div, |c| w64(d(c[0], c[1]) * (1.0 / d(c[2], c[3]))));
        let sqrt64 = misses(Op::F64Sqrt, |c| {
            w64(d(c[0], c[1]) * (1.0 / d(c[0], c[1]).sqrt()))
        });
        // normalize with a fused dot product, or dividing by the length.
        let fused = misses(Op::F32Normalize, |c| {
            let v = [f(c[0]), f(c[1]), f(c[2])];
            let rl = 1.0 / v[2].mul_add(v[2], v[1].mul_add(v[1], v[0] * v[0])).sqrt();
            [
                (v[0] * rl).to_bits(),
                (v[1] * rl).to_bits(),
                (v[2] * rl).to_bits(),
                0,
            ]
        });
        let by_length = misses(Op::F32Normalize, |c| {
            let v = [f(c[0]), f(c[1]), f(c[2])];
            let len = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
            [
                (v[0] / len).to_bits(),
                (v[1] / len).to_bits(),
                (v[2] / len).to_bits(),
                0,
            ]
        });
        eprintln!("missed: div {div}, sqrt {sqrt}, f64 div {div64}, f64 sqrt {sqrt64}, fused dot {fused}, by length {by_length}");
        for (what, n) in [
            ("f32 div", div),
            ("f32 sqrt", sqrt),
            ("f64 div", div64),
            ("f64 sqrt", sqrt64),
            ("fused normalize", fused),
            ("normalize by length", by_length),
        ] {
            assert!(
                n > 0,
                "{what}: no case tells the shortcut from the operation"
            );
        }
        // Some case's summation orders give different bits (so accepting each matters).
        assert!(cases(Op::F32Normalize).iter().any(|c| c.want.len() > 1));
    }

    #[test]
    fn the_answer_names_what_failed() {
        let check = |op, wrong| Check {
            op,
            cases: CASES,
            wrong,
            example: (wrong > 0).then(|| "x".to_string()),
        };
        let all = |w: usize| Exactness::Measured {
            checks: Op::ALL
                .map(|o| check(o, if o == Op::F32Div { w } else { 0 }))
                .to_vec(),
            float64: true,
        };
        assert!(all(0).exact());
        assert_eq!(
            all(0).to_string(),
            "exact (f32 div, rcp, sqrt, normalize; f64 div, sqrt)"
        );
        assert_eq!(
            all(3).to_string(),
            "not exact: f32 div off on 3 of 24 cases (exact: f32 rcp, sqrt, normalize; f64 div, sqrt)"
        );
        assert_eq!(all(3).examples(), vec!["f32 div: x".to_string()]);
        let es = Exactness::Measured {
            checks: Op::ALL[..4].iter().map(|&o| check(o, 0)).collect(),
            float64: false,
        };
        assert_eq!(
            es.to_string(),
            "exact (f32 div, rcp, sqrt, normalize; no float64)"
        );
        assert!(!Exactness::NotProbed.exact());
        assert!(!Exactness::Failed("no".into()).exact());
    }
}
