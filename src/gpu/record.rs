//! The hit record (thesis section 3.3): what every traversal pass, the raster baseline and
//! the read-back agree a pixel's answer looks like, the colour attachments that hold it,
//! and the GLSL constants of both; the miss record and the watertight test's constants.
//!
//! Hit record channels (`HIT_*`, in the ping-pong sets and the result texture):
//! `HIT_T` r = distance, `HIT_PRIM` g = primitive id or -1, `HIT_COST` b = loop iterations
//! summed over passes, `HIT_DONE` a = `HIT_FINISHED` (1) when the ray has finished, else
//! `HIT_ACTIVE` (0); a miss has `HIT_PRIM` = `HIT_NONE` (-1). `HIT_PRIM` is an integer in
//! the structure's index coding ([`IndexCoding`]: the thesis' float unless the layout
//! stores an index of 2^24 or more), which every program of the frame is built with
//! (`IDX`/`IDXF` in the generated prelude) and the read-back decodes; the other channels
//! are floats.

use super::layout::texels::{IndexCoding, CHANNELS};
use crate::base::error::{Error, Result};

/// Hit record channels.
pub const HIT_T: usize = 0;
pub const HIT_PRIM: usize = 1;
pub const HIT_COST: usize = 2;
pub const HIT_DONE: usize = 3;
/// `HIT_PRIM` of a miss.
pub const HIT_NONE: i32 = -1;
/// `HIT_DONE` of a finished ray, and of one still active.
pub const HIT_FINISHED: f32 = 1.0;
pub const HIT_ACTIVE: f32 = 0.0;

/// The colour attachments a traversal pass writes (`layout(location = ...)` of
/// glsl/common.glsl and of the grid's and short stack's `o_state1`): the result record,
/// then the ping-pong set's hit record and state textures.
pub const OUT_RESULT: usize = 0;
pub const OUT_HIT: usize = 1;
pub const OUT_STATE0: usize = 2;
pub const OUT_STATE1: usize = 3;

/// The raster pass's colour attachments (glsl/raster.frag): the hit record, as the ray
/// caster's result record, and the grey level, as its shade target.
pub const RASTER_HIT: usize = 0;
pub const RASTER_COLOR: usize = 1;

/// The hit record's and the attachments' GLSL constants.
pub fn glsl_defines() -> String {
    format!(
        "#define INF uintBitsToFloat(0x{:08x}u)\n#define HIT_T {}\n#define HIT_PRIM {}\n#define HIT_COST {}\n#define HIT_DONE {}\n#define HIT_NONE {HIT_NONE}\n#define HIT_FINISHED {HIT_FINISHED:.1}\n#define HIT_ACTIVE {HIT_ACTIVE:.1}\n#define OUT_RESULT {OUT_RESULT}\n#define OUT_HIT {OUT_HIT}\n#define OUT_STATE0 {OUT_STATE0}\n#define OUT_STATE1 {OUT_STATE1}\n#define RASTER_HIT {RASTER_HIT}\n#define RASTER_COLOR {RASTER_COLOR}\n",
        f32::INFINITY.to_bits(),
        CHANNELS[HIT_T],
        CHANNELS[HIT_PRIM],
        CHANNELS[HIT_COST],
        CHANNELS[HIT_DONE]
    )
}

/// The hit record of a finished miss (what a pixel no pass drew reads as), its primitive
/// id in `coding`.
pub fn miss_record(coding: IndexCoding) -> [f32; 4] {
    let mut miss = [0.0f32; 4];
    miss[HIT_T] = f32::INFINITY;
    miss[HIT_PRIM] = coding.code(HIT_NONE as i64);
    miss[HIT_COST] = 0.0;
    miss[HIT_DONE] = HIT_FINISHED;
    miss
}

/// The float32 constants of the watertight variant as exact bit patterns: `GAMMA2`,
/// `GAMMA3`, `GAMMA5` (`gamma32(n)`) and `WT_WIDEN` ([`crate::base::intersect::T_WIDEN`],
/// `1 + 2 gamma32(3)`, pbrt-v4's widening of a far distance): the CPU's own constants.
pub fn watertight_defines() -> String {
    use crate::base::intersect::gamma32;
    let bits = |x: f32| format!("uintBitsToFloat(0x{:08x}u)", x.to_bits());
    format!(
        "#define GAMMA2 {}\n#define GAMMA3 {}\n#define GAMMA5 {}\n#define WT_WIDEN {}\n",
        bits(gamma32(2)),
        bits(gamma32(3)),
        bits(gamma32(5)),
        bits(crate::base::intersect::T_WIDEN)
    )
}

/// `Ok` when the traversal loop `traverse` (a `glsl/traverse_*.glsl` include, which both
/// pipelines run) has a watertight variant: it tests triangles through `hit_triangle` (or
/// `test_tri`), never by calling `moller_trumbore` itself.
pub fn watertight_available(traverse: &str) -> Result<()> {
    let src = super::program::SOURCES
        .iter()
        .find(|(n, _)| *n == traverse)
        .map_or("", |(_, s)| s);
    if src.contains("moller_trumbore(") {
        return Err(Error::input(format!(
            "--intersect watertight: glsl/{traverse} calls moller_trumbore itself, so this traversal has no watertight variant (use the thesis' traversal)"
        )));
    }
    Ok(())
}
