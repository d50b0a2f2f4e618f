// The viewer's blit (src/app/view/window.rs): the ray-cast image, the status line or the key
// list, sampled as they are (blending is set by the caller for the text overlays).
uniform sampler2D u_tex;
in vec2 v_uv;
out vec4 o_color;

void main() {
    o_color = texture(u_tex, v_uv);
}
