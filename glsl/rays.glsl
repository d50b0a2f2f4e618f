// The ray textures (layout in common.glsl): the fragment pipeline's traversal passes read
// each pixel's ray from them, and the compute pipeline reads given rays from them
// (GpuSession::trace_rays).

#include "hit.glsl"

uniform sampler2D u_ray_o;
uniform sampler2D u_ray_d;
uniform sampler2D u_ray_inv;

Ray load_ray(ivec2 px) {
    vec4 a = texelFetch(u_ray_o, px, 0);
    int m = int(a.w);
    Ray r;
    r.o = a.xyz;
    vec4 dd = texelFetch(u_ray_d, px, 0);
    int sm = int(dd.w);
    r.d = dd.xyz;
    r.inv = texelFetch(u_ray_inv, px, 0).xyz;
    r.par = notEqual(ivec3(m) & AXIS_BITS, ivec3(0));
    r.pos = notEqual(ivec3(sm) & AXIS_BITS, ivec3(0));
    return r;
}
