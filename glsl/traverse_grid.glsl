// The uniform grid traversal's loop (section 4.1.3): Amanatides-Woo over the cell texels
// (Equation 4-2), each voxel's triangles in the vertex textures, shared by the fragment pass
// (trace_grid.frag, resuming from the two state textures of Figure 4-5) and the compute
// cast (compute_grid.comp). Layouts in src/gpu/layout/grid.rs, whose CPU decoder runs this
// same state machine; the traversal is the CPU's, src/accel/grid/mod.rs. One loop iteration
// is one triangle test or one voxel step.
// With WATERTIGHT (intersect.glsl; the rules are in src/gpu/layout/grid.rs): the box test is
// conservative and a voxel's hit ends the ray up to its exit distance times WT_WIDEN.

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

// The resume state (Figure 4-5): GRID_INIT, GRID_WALK or GRID_DONE, the next crossings
// tMax, the cell, and the next triangle of the cell (GRID_STEP: step to the next cell).
struct GridState {
    float status;
    vec3 t_max;
    ivec3 cell;
    int k;
};

// As naive_traverse (traverse_naive.glsl): at most `budget` iterations from s (or the
// start), the iterations run.
int grid_traverse(Ray r, inout Best b, inout GridState s, bool start, int budget) {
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
    if (start) {
        status = GRID_INIT;
    } else {
        status = s.status;
        t_max = s.t_max;
        cell = s.cell;
        k = s.k;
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
    while (it < budget && status == GRID_WALK) {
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
    s.status = status;
    s.t_max = t_max;
    s.cell = cell;
    s.k = k;
    return it;
}

bool grid_done(GridState s) {
    return s.status == GRID_DONE;
}
