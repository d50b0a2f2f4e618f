// Ray generation (Figure 3-5, first box): one primary ray per pixel from the camera
// uniforms (camera.glsl, shared with the compute pipeline), with i the column from the left
// and j the row from the TOP (gl_FragCoord counts rows from the bottom).
//
// Outputs: see common.glsl (u_ray_o with its parallel mask, u_ray_d with its sign mask,
// u_ray_inv).

#include "camera.glsl"

layout(location = RAY_O) out vec4 o_ray_o;
layout(location = RAY_D) out vec4 o_ray_d;
layout(location = RAY_INV) out vec4 o_ray_inv;

void main() {
    int i = int(gl_FragCoord.x);
    int j = u_size.y - 1 - int(gl_FragCoord.y);
    vec3 d;
    vec3 inv;
    int mask;
    int pos;
    camera_ray(i, j, d, inv, mask, pos);
    o_ray_o = vec4(u_eye, float(mask));
    o_ray_d = vec4(d, float(pos));
    o_ray_inv = vec4(inv, 0.0);
}
