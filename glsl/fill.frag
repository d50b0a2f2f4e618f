// A pass that only updates the stencil buffer (colour writes off): used to renumber the
// stencil values of active and finished rays before they would wrap (src/gpu/fragment/pipeline.rs).

void main() {
}
