// Uniform grid traversal + intersection pass (section 4.1.3): Amanatides–Woo over the cell
// texels (Equation 4-2), each voxel's triangles in the vertex textures, resuming from the
// two state textures of Figure 4-5 (layouts in src/gpu/layout/grid.rs, whose CPU decoder
// runs this same state machine; the traversal is the CPU's, src/accel/grid/mod.rs). One
// loop iteration is one triangle test or one voxel step.
// With WATERTIGHT (intersect.glsl; the rules are in src/gpu/layout/grid.rs): the box test is
// conservative and a voxel's hit ends the ray up to its exit distance times WT_WIDEN.

#include "common.glsl"
#include "texfetch.glsl"
#include "intersect.glsl"
#include "tritex.glsl"

EARLY_TESTS

layout(location = OUT_STATE1) out vec4 o_state1;

uniform sampler2D u_grid_cells;
uniform vec3 u_grid_min;
uniform vec3 u_grid_max;
uniform vec3 u_grid_voxel;
uniform ivec3 u_grid_res;

void cell_texel(ivec3 c, out int count, out int first) {
    int v = c.x + c.y * u_grid_res.x + c.z * u_grid_res.x * u_grid_res.y;
    vec4 t = fetch(u_grid_cells, v);
    count = IDX(t.GRID_COUNT);
    first = IDX(t.GRID_FIRST);
}

void main() {
    ivec2 px = ivec2(gl_FragCoord.xy);
    Ray r = load_ray(px);
    Best b = load_best(px);
    // Recomputed on every pass: the box interval, step directions and tDelta.
    float t_enter, t_exit;
    bool inside = ray_box(r, u_grid_min, u_grid_max, 0.0, INF, t_enter, t_exit);
    if (!inside) {
        t_exit = 0.0;
    }
    ivec3 stp = ivec3(0);
    precise vec3 t_delta = vec3(INF);
    for (int a = 0; a < 3; ++a) {
        if (r.par[a]) {
            continue;
        }
        if (D_POS(r, a)) {
            stp[a] = 1;
            t_delta[a] = u_grid_voxel[a] * r.inv[a];
        } else {
            stp[a] = -1;
            t_delta[a] = -u_grid_voxel[a] * r.inv[a];
        }
    }
    float status;
    precise vec3 t_max = vec3(0.0);
    ivec3 cell = ivec3(0);
    int k = 0;
    if (u_first != 0) {
        status = GRID_INIT;
    } else {
        vec4 s0 = texelFetch(u_state0_in, px, 0);
        vec4 s1 = texelFetch(u_state1_in, px, 0);
        status = s0.GRID_STATUS;
        t_max = s0.xyz;
        cell = ivec3(IDX(s1.x), IDX(s1.y), IDX(s1.z));
        k = IDX(s1.GRID_TRI);
    }
    if (status == GRID_INIT) {
        if (!inside) {
            status = GRID_DONE;
        } else {
            // Equation 4-1 at the entry point, clamped into the grid; seed tMax.
            precise vec3 p = ray_at(r, t_enter);
            for (int a = 0; a < 3; ++a) {
                cell[a] = 0;
                if (u_grid_voxel[a] > 0.0) {
                    precise float f = floor(DIV(p[a] - u_grid_min[a], u_grid_voxel[a]));
                    cell[a] = int(clamp(f, 0.0, float(u_grid_res[a] - 1)));
                }
            }
            for (int a = 0; a < 3; ++a) {
                t_max[a] = INF;
                if (r.par[a]) {
                    continue;
                }
                precise float lo = u_grid_min[a] + u_grid_voxel[a] * float(cell[a]);
                if (D_POS(r, a)) {
                    t_max[a] = (lo + u_grid_voxel[a] - r.o[a]) * r.inv[a];
                } else {
                    t_max[a] = (lo - r.o[a]) * r.inv[a];
                }
            }
            k = 0;
            status = GRID_WALK;
        }
    }
    int count = 0;
    int first = 0;
    if (status == GRID_WALK) {
        cell_texel(cell, count, first);
    }
    int it = 0;
    while (it < u_iters && status == GRID_WALK) {
        ++it;
        if (k >= 0 && k < count) {
            // Test the voxel's next triangle.
            test_tri(r, first + k, b);
            k += 1;
            continue;
        }
        // The voxel is done: finish, or step across the nearest face(s).
        float t_next = min(min(t_max.x, t_max.y), t_max.z);
#ifdef WATERTIGHT
        precise float t_accept = t_next * WT_WIDEN;
#else
        float t_accept = t_next;
#endif
        if ((b.prim >= 0 && b.t <= t_accept) || t_next > t_exit) {
            status = GRID_DONE;
            break;
        }
        for (int a = 0; a < 3; ++a) {
            if (t_max[a] == t_next) {
                int nc = cell[a] + stp[a];
                if (nc < 0 || nc >= u_grid_res[a]) {
                    status = GRID_DONE;
                    break;
                }
                cell[a] = nc;
                t_max[a] += t_delta[a];
            }
        }
        if (status == GRID_WALK) {
            k = 0;
            cell_texel(cell, count, first);
        }
    }
    if (status == GRID_WALK && k >= count) {
        k = int(GRID_STEP);
    }
    vec4 s0 = vec4(t_max, 0.0);
    s0.GRID_STATUS = status;
    vec4 s1 = vec4(IDXF(cell.x), IDXF(cell.y), IDXF(cell.z), 0.0);
    s1.GRID_TRI = IDXF(k);
    o_state0 = s0;
    o_state1 = s1;
    write_best(b, it, status == GRID_DONE);
}
