// The triangle vertex textures (section 3.3; layout in src/gpu/layout/texels.rs): triangle
// texel k holds v0 in u_tri0, v1 in u_tri1, v2 in u_tri2, its primitive id in u_tri0's
// TRI_PRIM channel (IDX, common.glsl).

uniform sampler2D u_tri0;
uniform sampler2D u_tri1;
uniform sampler2D u_tri2;

// Intersect triangle texel k and keep the closer hit (hit_triangle: Möller–Trumbore, or the
// watertight test; intersect.glsl).
void test_tri(Ray r, int k, inout Best b) {
    ivec2 a = tex_addr(k);
    vec4 t0 = texelFetch(u_tri0, a, 0);
    vec4 t1 = texelFetch(u_tri1, a, 0);
    vec4 t2 = texelFetch(u_tri2, a, 0);
    float t = hit_triangle(r, t0.xyz, t1.xyz, t2.xyz);
    if (t > 0.0) {
        keep_closer(b, t, IDX(t0.TRI_PRIM));
    }
}
