// The camera's primary ray of pixel (i, j), shared by the fragment pipeline's ray generation
// pass (raygen.frag) and the compute pipeline's casts (cast.glsl), so that both cast the
// same rays bit for bit. The convention of src/base/camera.rs:
//   x = (2 (i + 0.5) / W - 1) tan(fov / 2) W / H,  y = (1 - 2 (j + 0.5) / H) tan(fov / 2)
//   direction = normalize(x right + y up2 + forward), origin = eye
// with i the column from the left and j the row from the TOP. Where the GPU has float64
// (HAVE_FP64) the basis arrives as the exact bits of the CPU's float64 values and the
// direction is computed in float64 operation for operation as RayGen::dir64 does, then
// rounded to float32 once: the rays are the CPU's, bit for bit. Otherwise it is computed in
// float32 (rays may differ in the last bits).
//
// The reciprocal is 1/d rounded to float32 (computed in float64 where available, which
// rounds exactly as the CPU's float32 division); an axis whose reciprocal would overflow
// (|d| <= 2^-128, zero included) is flagged parallel in `mask` and its reciprocal is 0.
// `pos` has bit a set when d[a] > 0 (a camera ray's direction component is never subnormal
// in practice, so d[a] > 0 on the GPU is the CPU's). PARALLEL_LIMIT (and PARALLEL_LIMIT64,
// as a double) = 2^-128, the largest |d| whose float32 reciprocal overflows, and the masks'
// AXIS_BITS come from src/gpu/layout/texels.rs.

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

void camera_ray(int i, int j, out vec3 d, out vec3 inv, out int mask, out int pos) {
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
    mask = 0;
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
    mask = 0;
    for (int a = 0; a < 3; ++a) {
        // 2^-128 is subnormal in float32 and may be flushed to zero: then only zeros count.
        bool par = abs(d[a]) <= PARALLEL_LIMIT;
        mask |= par ? AXIS_BITS[a] : 0;
        inv[a] = par ? 0.0 : RCP(d[a]);
    }
#endif
    pos = 0;
    for (int a = 0; a < 3; ++a) {
        pos |= (d[a] > 0.0) ? AXIS_BITS[a] : 0;
    }
}
