// The Kd-tree node texels of Figure 4-8 (src/gpu/layout/kd.rs) and the tree's bounds, read
// by both Kd traversals.

uniform sampler2D u_kd_nodes;
uniform vec3 u_kd_min;
uniform vec3 u_kd_max;
