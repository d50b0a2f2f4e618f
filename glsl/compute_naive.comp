// The compute pipeline's cast of the naive caster: each invocation traverses its pixel's
// ray to the end with the loop of traverse_naive.glsl (see cast.glsl).

#include "cast.glsl"
#include "texfetch.glsl"
#include "intersect.glsl"
#include "tritex.glsl"
#include "traverse_naive.glsl"

#define NAIVE_STEP it += naive_traverse(r, b, s, false, 1);

void main() {
    ivec2 px;
    Ray r;
    if (!cast_ray(px, r)) {
        return;
    }
    Best b = no_hit();
    NaiveState s;
    int it = naive_traverse(r, b, s, true, 0);
    // Eight one-iteration calls per loop iteration (each one's own loop unrolled away by
    // the compiler: its trip count is at most 1): llvmpipe ends every invocation's loops
    // after 65,535 iterations in all, fewer than a naive ray tests triangles in the bunny.
    while (!naive_done(s)) {
        NAIVE_STEP NAIVE_STEP NAIVE_STEP NAIVE_STEP
        NAIVE_STEP NAIVE_STEP NAIVE_STEP NAIVE_STEP
    }
    cast_store(px, b, it, naive_done(s));
}
