// Data textures (thesis section 3.3, Figure 3-6; layouts in src/gpu/textures.rs and
// src/accel/*/gpu.rs): RGBA32F texels addressed in 2D with a fixed width as in Equation 3-1,
//   x = index mod W, y = floor(index / W).
// Every data texture is exactly u_tex_width texels wide.

uniform int u_tex_width;

ivec2 tex_addr(int index) {
    return ivec2(index % u_tex_width, index / u_tex_width);
}

vec4 fetch(sampler2D s, int index) {
    return texelFetch(s, tex_addr(index), 0);
}
