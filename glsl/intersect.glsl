// The two intersection tests every structure shares, ported operation for operation from
// src/intersect.rs so that the GPU rounds as the CPU does:
// - moller_trumbore: Möller–Trumbore in the form of Thrane and Simonsen (Figure 3-2), no
//   epsilon: det == 0 is a miss, a hit needs u in [0, 1], v >= 0, u + v <= 1 and t > 0;
// - ray_box: Woo's slab test (Figure 4-1), an axis the ray does not move along tested by
//   the origin alone.
// Every intermediate is `precise` (where GLSL has it): no fused multiply-adds, no
// reassociation. Dot and cross products are spelled out in the CPU's order (glam's).

float dot3(vec3 a, vec3 b) {
    precise float r = a.x * b.x + a.y * b.y + a.z * b.z;
    return r;
}

vec3 cross3(vec3 a, vec3 b) {
    precise vec3 r = vec3(a.y * b.z - b.y * a.z, a.z * b.x - b.z * a.x, a.x * b.y - b.x * a.y);
    return r;
}

// The distance t > 0 at which the ray crosses triangle (v0, v1, v2), or -1 for none.
float moller_trumbore(Ray r, vec3 v0, vec3 v1, vec3 v2) {
    precise vec3 e1 = v1 - v0;
    precise vec3 e2 = v2 - v0;
    precise vec3 p = cross3(r.d, e2);
    precise float det = dot3(e1, p);
    if (det == 0.0) {
        return -1.0;
    }
    precise float inv_det = 1.0 / det;
    precise vec3 s = r.o - v0;
    precise float u = dot3(s, p) * inv_det;
    if (!(u >= 0.0 && u <= 1.0)) {
        return -1.0;
    }
    precise vec3 q = cross3(s, e1);
    precise float v = dot3(r.d, q) * inv_det;
    precise float uv = u + v;
    if (v < 0.0 || uv > 1.0) {
        return -1.0;
    }
    precise float t = dot3(e2, q) * inv_det;
    return (t > 0.0) ? t : -1.0;
}

// Woo's slab test: whether the ray meets box [bmin, bmax] within [t_min, t_max]; the
// interval is returned in t0, t1.
bool ray_box(Ray r, vec3 bmin, vec3 bmax, float t_min, float t_max, out float t0, out float t1) {
    precise float a0 = t_min;
    precise float a1 = t_max;
    t0 = a0;
    t1 = a1;
    for (int a = 0; a < 3; ++a) {
        if (r.par[a]) {
            if (r.o[a] < bmin[a] || r.o[a] > bmax[a]) {
                return false;
            }
            continue;
        }
        precise float tn = (bmin[a] - r.o[a]) * r.inv[a];
        precise float tf = (bmax[a] - r.o[a]) * r.inv[a];
        if (tn > tf) {
            precise float x = tn;
            tn = tf;
            tf = x;
        }
        if (tn > a0) {
            a0 = tn;
        }
        if (tf < a1) {
            a1 = tf;
        }
        if (a0 > a1) {
            return false;
        }
    }
    t0 = a0;
    t1 = a1;
    return true;
}
