// The compute pipeline's cast over the octant-ordered BVH: each invocation traverses its pixel's
// ray to the end with the loop of traverse_bvh_ordered.glsl (see cast.glsl).

#include "cast.glsl"
#include "texfetch.glsl"
#include "intersect.glsl"
#include "bvhtex.glsl"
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
