// The screen-aligned quad every GPGPU pass draws (Purcell et al. 2002): two triangles as a
// strip of four vertices made from gl_VertexID, covering every pixel exactly once.

void main() {
    vec2 p = vec2(float(gl_VertexID & 1), float((gl_VertexID >> 1) & 1)) * 2.0 - 1.0;
    gl_Position = vec4(p, 0.0, 1.0);
}
