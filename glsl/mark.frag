// The occlusion-query pass after each traversal pass (Purcell et al. 2002): drawn with the
// stencil test passing only rays that were active in the pass just run. A ray that has
// finished is discarded; one still active survives, is counted by the occlusion query and
// has its stencil value incremented, so that only it passes the next traversal pass's
// stencil test (the masking scheme is described in src/gpu/fragment/mod.rs).

uniform sampler2D u_result;

void main() {
    if (texelFetch(u_result, ivec2(gl_FragCoord.xy), 0).HIT_DONE != HIT_ACTIVE) {
        discard;
    }
}
