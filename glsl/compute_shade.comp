// The compute pipeline's shading (src/gpu/compute.rs): one invocation per pixel of the
// dispatch's rectangle (as cast.glsl), the grey of shade.glsl from the result image and the
// pixel's camera ray, made again exactly as the cast made it (camera.glsl: no ray is
// stored), written as level / 255 into the RGBA8 shade image; misses are black.

#include "camera.glsl"
#include "shade.glsl"

layout(local_size_x = CAST_GROUP, local_size_y = CAST_GROUP) in;

layout(rgba32f, binding = IMG_RESULT) readonly uniform highp image2D u_result_img;
layout(rgba8, binding = IMG_SHADE) writeonly uniform highp image2D u_shade_img;

uniform ivec2 u_origin;
uniform ivec2 u_extent;

void main() {
    ivec2 g = ivec2(gl_GlobalInvocationID.xy);
    if (g.x >= u_extent.x || g.y >= u_extent.y) {
        return;
    }
    ivec2 px = u_origin + g;
    vec4 h = imageLoad(u_result_img, px);
    int prim = IDX(h.HIT_PRIM);
    if (prim < 0) {
        imageStore(u_shade_img, px, vec4(0.0, 0.0, 0.0, 1.0));
        return;
    }
    vec3 d;
    vec3 inv;
    int mask;
    int pos;
    camera_ray(px.x, u_size.y - 1 - px.y, d, inv, mask, pos);
    imageStore(u_shade_img, px, vec4(vec3(shade_grey(prim, d)), 1.0));
}
