// The BVH texel textures of both BVH walks (layouts in src/gpu/layout/bvh.rs and
// src/gpu/layout/bvh_ordered.rs): texel i holds (box min or v0, flag) in u_bvh0, (box max
// and escape offset, or v1 and primitive id) in u_bvh1, v2 in u_bvh2; u_bvh_count texels
// (per octant thread for the ordered walk).

uniform sampler2D u_bvh0;
uniform sampler2D u_bvh1;
uniform sampler2D u_bvh2;
uniform int u_bvh_count;
