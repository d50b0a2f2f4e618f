// What every traversal shares, in both pipelines (the fragment passes through common.glsl,
// the compute casts through cast.glsl): the ray as the traversals read it, the closest hit
// so far, and the rule that keeps the closer of two hits.

struct Ray {
    vec3 o;
    vec3 d;
    vec3 inv;
    bvec3 par;
    // d[a] > 0 as on the CPU, also for a subnormal component the GPU may flush to zero.
    bvec3 pos;
};

// The ray position o + d t, as Ray::at.
vec3 ray_at(Ray r, float t) {
    precise vec3 p = r.o + r.d * t;
    return p;
}

struct Best {
    float t;
    int prim;
    float cost;
};

// Keep the closer of the best hit and (t, prim): smaller t wins, an exact tie in t goes to
// the smaller primitive id (Hit::closer_than).
void keep_closer(inout Best b, float t, int prim) {
    if (b.prim < 0 || t < b.t || (t == b.t && prim < b.prim)) {
        b.t = t;
        b.prim = prim;
    }
}
