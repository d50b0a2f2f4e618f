// Data textures (thesis section 3.3, Figure 3-6; layouts in src/gpu/layout/texels.rs and
// src/gpu/layout/*.rs): RGBA32F texels addressed in 2D with a fixed width as in Equation 3-1,
//   x = index mod W, y = floor(index / W).
// Every data texture is exactly u_tex_width texels wide.

uniform int u_tex_width;

// With TEX_SHIFT defined (the width is 2^TEX_SHIFT; src/gpu/programs.rs Programs) the same
// x and y come from a mask and a shift: llvmpipe has no vector integer division.
ivec2 tex_addr(int index) {
#ifdef TEX_SHIFT
    return ivec2(index & ((1 << TEX_SHIFT) - 1), index >> TEX_SHIFT);
#else
    return ivec2(index % u_tex_width, index / u_tex_width);
#endif
}

vec4 fetch(sampler2D s, int index) {
    return texelFetch(s, tex_addr(index), 0);
}
