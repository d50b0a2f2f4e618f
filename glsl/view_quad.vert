// The viewer's blit (src/app/view/window.rs): one quad, four vertices from gl_VertexID drawn as a
// triangle strip, no vertex buffer. The window prepends the #version line (330 core, or
// 300 es with a default precision).
//
// u_rect: the quad's corners in normalised device coordinates (left, bottom, right, top).
// u_tilt: identity, or the perspective turn that shows the ray-cast texture on a
// non-screen-aligned quad as in the thesis' Figure 2-2.
uniform vec4 u_rect;
uniform mat4 u_tilt;
out vec2 v_uv;

void main() {
    vec2 c = vec2(float(gl_VertexID & 1), float(gl_VertexID >> 1));
    // Texture row 0 is the image's top row (frames are stored top to bottom).
    v_uv = vec2(c.x, 1.0 - c.y);
    gl_Position = u_tilt * vec4(mix(u_rect.xy, u_rect.zw, c), 0.0, 1.0);
}
