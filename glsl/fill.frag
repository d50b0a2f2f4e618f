// A pass that only updates the stencil buffer (colour writes off): used to renumber the
// stencil values of active and finished rays before they would wrap (src/gpu/passes.rs).

void main() {
}
