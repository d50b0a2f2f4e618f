// The raster baseline's cost map: every fragment rasterised adds 1 (additive blending, no
// depth test), so a pixel's count is its depth complexity.

layout(location = 0) out vec4 o_count;

void main() {
    o_count = vec4(1.0, 0.0, 0.0, 0.0);
}
