// The compute pipeline's cast over the octant-ordered BVH reading its nodes from shader
// storage buffer copies of u_bvh0..2 (src/gpu/ssbo.rs: element i is texel i) instead of the
// textures: the loop of traverse_bvh_ordered.glsl with BVH_LOAD a plain load; otherwise
// compute_bvh_ordered.comp (see cast.glsl).

#include "cast.glsl"
#include "texfetch.glsl"
#include "intersect.glsl"
#include "bvhtex.glsl"

layout(std430, binding = BUF_BVH0) readonly buffer BvhBuf0 { vec4 b_bvh0[]; };
layout(std430, binding = BUF_BVH1) readonly buffer BvhBuf1 { vec4 b_bvh1[]; };
layout(std430, binding = BUF_BVH2) readonly buffer BvhBuf2 { vec4 b_bvh2[]; };

#define BVH_LOAD(tex, buf, index) buf[index]

#include "traverse_bvh_ordered.glsl"

void main() {
    ivec2 px;
    Ray r;
    if (!cast_ray(px, r)) {
        return;
    }
    Best b = no_hit();
    BvhOrderedState s;
    int it = bvh_ordered_traverse(r, b, s, true, NO_BUDGET);
    cast_store(px, b, it, bvh_ordered_done(s));
}
