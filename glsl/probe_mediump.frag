// Probe (one pixel, src/gpu/mod.rs GpuSession::mediump_bits): how many mantissa bits this
// renderer's mediump float arithmetic keeps, whatever glGetShaderPrecisionFormat reports:
// the largest k <= 24 for which 1 + 2^-k, added in mediump, is still above 1. Round to
// nearest gives 10 where mediump is IEEE half precision and 23 where it is float32. The 1
// comes from gl_FragCoord (0.5 on a one-pixel target), so nothing can be folded when the
// shader is compiled.

precision mediump float;

layout(location = 0) out highp vec4 o_bits;

void main() {
    float one = float(gl_FragCoord.x) * 2.0;
    float eps = one;
    int bits = 0;
    for (int k = 1; k <= 24; k++) {
        eps *= 0.5;
        float sum = one + eps;
        if (sum <= one) {
            break;
        }
        bits = k;
    }
    o_bits = vec4(float(bits), 0.0, 0.0, 1.0);
}
