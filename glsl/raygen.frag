// Ray generation (Figure 3-5, first box): one primary ray per pixel from the camera
// uniforms, with the convention of src/base/camera.rs:
//   x = (2 (i + 0.5) / W - 1) tan(fov / 2) W / H,  y = (1 - 2 (j + 0.5) / H) tan(fov / 2)
//   direction = normalize(x right + y up2 + forward), origin = eye
// with i the column from the left and j the row from the TOP (gl_FragCoord counts rows
// from the bottom). Where the GPU has float64 (HAVE_FP64) the basis arrives as the exact
// bits of the CPU's float64 values and the direction is computed in float64 operation for
// operation as RayGen::dir64 does, then rounded to float32 once: the rays are the CPU's,
// bit for bit. Otherwise it is computed in float32 (rays may differ in the last bits).
//
// Outputs: see common.glsl (u_ray_o, u_ray_d with its sign mask, u_ray_inv; a camera
// ray's direction component is never subnormal in practice, so the mask's d[a] > 0 on the
// GPU is the CPU's). The reciprocal is 1/d rounded
// to float32 (computed in float64 where available, which rounds exactly as the CPU's
// float32 division); an axis whose reciprocal would overflow (|d| <= 2^-128, zero
// included) is flagged parallel and its reciprocal stored as 0.

uniform vec3 u_eye;
uniform ivec2 u_size;
#ifdef HAVE_FP64
// right xyz, up2 xyz, forward xyz, tan(fov / 2) (BASIS64 values): float64 bit patterns as
// (low, high) words.
uniform uvec2 u_basis64[BASIS64];
#endif
uniform vec3 u_right;
uniform vec3 u_up2;
uniform vec3 u_forward;
uniform float u_tan_half;

layout(location = RAY_O) out vec4 o_ray_o;
layout(location = RAY_D) out vec4 o_ray_d;
layout(location = RAY_INV) out vec4 o_ray_inv;

// PARALLEL_LIMIT (and PARALLEL_LIMIT64, as a double) = 2^-128, the largest |d| whose float32
// reciprocal overflows (1 / 2^-128 = 2^128), and the masks' AXIS_BITS come from
// src/gpu/layout/texels.rs.

void main() {
    int i = int(gl_FragCoord.x);
    int j = u_size.y - 1 - int(gl_FragCoord.y);
    vec3 d;
    vec3 inv;
#ifdef HAVE_FP64
    double w = double(u_size.x);
    double h = double(u_size.y);
    double tan_half = packDouble2x32(u_basis64[BASIS64 - 1]);
    dvec3 right = dvec3(packDouble2x32(u_basis64[0]), packDouble2x32(u_basis64[1]), packDouble2x32(u_basis64[2]));
    dvec3 up2 = dvec3(packDouble2x32(u_basis64[3]), packDouble2x32(u_basis64[4]), packDouble2x32(u_basis64[5]));
    dvec3 fwd = dvec3(packDouble2x32(u_basis64[6]), packDouble2x32(u_basis64[7]), packDouble2x32(u_basis64[8]));
    precise double x = (2.0lf * (double(i) + 0.5lf) / w - 1.0lf) * tan_half * w / h;
    precise double y = (1.0lf - 2.0lf * (double(j) + 0.5lf) / h) * tan_half;
    precise dvec3 v = right * x + up2 * y + fwd;
    precise double len = sqrt(v.x * v.x + v.y * v.y + v.z * v.z);
    precise double rl = 1.0lf / len;
    precise dvec3 dn = v * rl;
    d = vec3(dn);
    int mask = 0;
    for (int a = 0; a < 3; ++a) {
        // Compared in float64, where 2^-128 is a normal number.
        bool par = abs(double(d[a])) <= PARALLEL_LIMIT64;
        mask |= par ? AXIS_BITS[a] : 0;
        inv[a] = par ? 0.0 : float(1.0lf / double(d[a]));
    }
#else
    float w = float(u_size.x);
    float h = float(u_size.y);
    precise float x = DIV((DIV(2.0 * (float(i) + 0.5), w) - 1.0) * u_tan_half * w, h);
    precise float y = (1.0 - DIV(2.0 * (float(j) + 0.5), h)) * u_tan_half;
    precise vec3 v = u_right * x + u_up2 * y + u_forward;
    d = NORMALIZE(v);
    int mask = 0;
    for (int a = 0; a < 3; ++a) {
        // 2^-128 is subnormal in float32 and may be flushed to zero: then only zeros count.
        bool par = abs(d[a]) <= PARALLEL_LIMIT;
        mask |= par ? AXIS_BITS[a] : 0;
        inv[a] = par ? 0.0 : RCP(d[a]);
    }
#endif
    o_ray_o = vec4(u_eye, float(mask));
    int pos = 0;
    for (int a = 0; a < 3; ++a) {
        pos |= (d[a] > 0.0) ? AXIS_BITS[a] : 0;
    }
    o_ray_d = vec4(d, float(pos));
    o_ray_inv = vec4(inv, 0.0);
}
