// The compute pipeline's cast over the Kd-tree (Kd-restart): each invocation traverses its pixel's
// ray to the end with the loop of traverse_kd.glsl (see cast.glsl).

#include "cast.glsl"
#include "texfetch.glsl"
#include "intersect.glsl"
#include "tritex.glsl"
#include "kdtex.glsl"
#include "traverse_kd.glsl"

void main() {
    ivec2 px;
    Ray r;
    if (!cast_ray(px, r)) {
        return;
    }
    Best b = no_hit();
    KdState s;
    int it = kd_traverse(r, b, s, true, NO_BUDGET);
    cast_store(px, b, it, kd_done(s));
}
