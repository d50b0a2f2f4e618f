// The raster cost map without float blending, its second step (src/gpu/raster.rs): a
// screen-aligned quad drawn once per bit b of the 8-bit stencil value, the stencil test
// passing only pixels with that bit set and the blend constant 2^b/255 in green (colour
// writes to green only, GL_CONSTANT_COLOR x source + destination), so the green channel
// of the RGBA8 count target ends as the stencil value / 255.

layout(location = 0) out vec4 o_count;

void main() {
    o_count = vec4(1.0);
}
