// The raster baseline's fragments: the primitive id, the distance from the eye to the
// interpolated surface point (the ray caster's t), and the same head-light grey as
// shade.frag with the direction from the eye to the point.

uniform vec3 u_eye;

in vec3 v_pos;
flat in uint v_prim;
flat in vec3 v_normal;

layout(location = RASTER_HIT) out vec4 o_hit;
layout(location = RASTER_COLOR) out vec4 o_color;

void main() {
    vec3 e = v_pos - u_eye;
    float t = length(e);
    vec3 d = DIV(e, t);
    float c = dot(v_normal, d);
    float s = 0.15 + 0.85 * min(abs(c), 1.0);
    float level = floor(s * 255.0 + 0.5);
    vec4 h = vec4(0.0);
    h.HIT_T = t;
    h.HIT_PRIM = IDXF(v_prim);
    h.HIT_DONE = HIT_FINISHED;
    o_hit = h;
    o_color = vec4(vec3(DIV(level, 255.0)), 1.0);
}
