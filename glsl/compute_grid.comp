// The compute pipeline's cast over the uniform grid: each invocation traverses its pixel's
// ray to the end with the loop of traverse_grid.glsl (see cast.glsl).

#include "cast.glsl"
#include "texfetch.glsl"
#include "intersect.glsl"
#include "tritex.glsl"
#include "traverse_grid.glsl"

void main() {
    ivec2 px;
    Ray r;
    if (!cast_ray(px, r)) {
        return;
    }
    Best b = no_hit();
    GridState s;
    int it = grid_traverse(r, b, s, true, NO_BUDGET);
    cast_store(px, b, it, grid_done(s));
}
