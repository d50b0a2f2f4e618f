// What every cast of the compute pipeline shares (src/gpu/compute.rs): one invocation per
// pixel (work groups of CAST_GROUP_X x CAST_GROUP_Y pixels, CastShape), over the dispatch's rectangle
// starting at u_origin (the scene's screen rectangle with scissoring, else the image). Each
// invocation makes its ray exactly as the fragment pipeline's ray generation pass does
// (camera.glsl; with GIVEN_RAYS it reads it from the ray textures instead, rays.glsl),
// traverses it to the end with the structure's loop (traverse_<structure>.glsl, the fragment
// pipeline's, with no iteration budget and its state local), and writes the hit record of
// common.glsl, (t, primitive id or HIT_NONE, loop iterations, HIT_FINISHED: see
// cast_store), into the RGBA32F result image at the pixel (GL rows, bottom-up, as the
// fragment pipeline's result texture).

#include "hit.glsl"
#include "rays.glsl"
#include "camera.glsl"

// With CAST_BLOCKS the group is one row of CAST_GROUP_N (= CAST_GROUP_X * CAST_GROUP_Y)
// invocations, each 8 consecutive ones a 4 x 2
// block of pixels (the blocks in rows across the group), so that an 8-wide SIMD vector
// (llvmpipe runs invocations in index order) casts a compact block, not an 8 x 1 row.
#ifdef CAST_BLOCKS
layout(local_size_x = CAST_GROUP_N) in;
#else
layout(local_size_x = CAST_GROUP_X, local_size_y = CAST_GROUP_Y) in;
#endif

layout(rgba32f, binding = IMG_RESULT) writeonly uniform highp image2D u_result_img;

// The pixel of invocation (0, 0): the dispatch covers u_origin .. u_origin + u_extent.
uniform ivec2 u_origin;
uniform ivec2 u_extent;

// An iteration budget no ray reaches: the loop ends when the traversal does.
#define NO_BUDGET 0x7fffffff

// The pixel of this invocation relative to u_origin.
ivec2 cast_offset() {
#ifdef CAST_BLOCKS
    int l = int(gl_LocalInvocationIndex);
    int b = l >> 3;
    const int per_row = CAST_GROUP_X / 4;
    ivec2 in_group = ivec2((b % per_row) * 4 + (l & 3), (b / per_row) * 2 + ((l >> 2) & 1));
    return ivec2(gl_WorkGroupID.xy) * ivec2(CAST_GROUP_X, CAST_GROUP_Y) + in_group;
#else
    return ivec2(gl_GlobalInvocationID.xy);
#endif
}

// The pixel of this invocation and its ray; false for an invocation past the rectangle (the
// last work groups overhang it).
bool cast_ray(out ivec2 px, out Ray r) {
    ivec2 g = cast_offset();
    px = u_origin + g;
    if (g.x >= u_extent.x || g.y >= u_extent.y) {
        return false;
    }
#ifdef GIVEN_RAYS
    r = load_ray(px);
#else
    vec3 d;
    vec3 inv;
    int mask;
    int pos;
    camera_ray(px.x, u_size.y - 1 - px.y, d, inv, mask, pos);
    r.o = u_eye;
    r.d = d;
    r.inv = inv;
    r.par = notEqual(ivec3(mask) & AXIS_BITS, ivec3(0));
    r.pos = notEqual(ivec3(pos) & AXIS_BITS, ivec3(0));
#endif
    return true;
}

// No hit yet.
Best no_hit() {
    Best b;
    b.t = INF;
    b.prim = int(HIT_NONE);
    b.cost = 0.0;
    return b;
}

// The ray's hit record after `iters` loop iterations, `done` when its traversal ended
// (always, but where the driver cut its loops short: llvmpipe ends an invocation's loops
// after 65,535 iterations in all; such a ray is reported unfinished, not finished wrong).
void cast_store(ivec2 px, Best b, int iters, bool done) {
    vec4 h;
    h.HIT_T = b.t;
    h.HIT_PRIM = IDXF(b.prim);
    h.HIT_COST = b.cost + float(iters);
    h.HIT_DONE = done ? HIT_FINISHED : HIT_ACTIVE;
    imageStore(u_result_img, px, h);
}
