// The OpenGL raster baseline (the thesis' seventh configuration): the active triangles
// drawn as ordinary triangles with a depth buffer, through a perspective projection whose
// frustum is the ray caster's (src/gpu/raster.rs builds it from the same camera basis).

uniform mat4 u_mvp;

layout(location = ATTR_POS) in vec3 a_pos;
layout(location = ATTR_PRIM) in uint a_prim;
layout(location = ATTR_NORMAL) in vec3 a_normal;

out vec3 v_pos;
flat out uint v_prim;
flat out vec3 v_normal;

void main() {
    v_pos = a_pos;
    v_prim = a_prim;
    v_normal = a_normal;
    gl_Position = u_mvp * vec4(a_pos, 1.0);
}
