// Uniform grid traversal + intersection pass (section 4.1.3): the loop of
// traverse_grid.glsl, resuming from the two state textures of Figure 4-5 (layouts in
// src/gpu/layout/grid.rs). One loop iteration is one triangle test or one voxel step.

#include "common.glsl"
#include "texfetch.glsl"
#include "intersect.glsl"
#include "tritex.glsl"
#include "traverse_grid.glsl"

EARLY_TESTS

layout(location = OUT_STATE1) out vec4 o_state1;

void main() {
    ivec2 px = ivec2(gl_FragCoord.xy);
    Ray r = load_ray(px);
    Best b = load_best(px);
    GridState s = GridState(0.0, vec3(0.0), ivec3(0), 0);
    if (u_first == 0) {
        vec4 s0 = texelFetch(u_state0_in, px, 0);
        vec4 s1 = texelFetch(u_state1_in, px, 0);
        s.status = s0.GRID_STATUS;
        s.t_max = s0.xyz;
        s.cell = ivec3(IDX(s1.x), IDX(s1.y), IDX(s1.z));
        s.k = IDX(s1.GRID_TRI);
    }
    int it = grid_traverse(r, b, s, u_first != 0, u_iters);
    vec4 s0 = vec4(s.t_max, 0.0);
    s0.GRID_STATUS = s.status;
    vec4 s1 = vec4(IDXF(s.cell.x), IDXF(s.cell.y), IDXF(s.cell.z), 0.0);
    s1.GRID_TRI = IDXF(s.k);
    o_state0 = s0;
    o_state1 = s1;
    write_best(b, it, s.status == GRID_DONE);
}
