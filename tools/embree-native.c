/* Native Intel Embree 3 on wattcast's primary rays: the build, and two measurements of
 * three ways of tracing, a lean harness in the manner of Embree's own examples.
 *
 * Built and run by tools/embree-compare (cc -O3 -march=native ... -lembree3 -lpthread, as
 * Embree's examples are compiled; Debian's libembree-dev, Embree 3.13). Reads a mesh as an
 * OBJ (`v` and `f` lines; a polygon becomes the fan (v0, vk, vk+1); triangle k is
 * primitive k, as in wattcast and scene::write_obj; or the binary PLY that --obj-out
 * writes), builds one scene with RTC_BUILD_QUALITY_MEDIUM on the device's `threads=N`
 * (timed: geometry, buffers and rtcCommitScene), then casts every pixel's primary ray
 * through the camera of README's "Camera convention":
 *
 *   forward = normalize(target - eye); right = normalize(cross(forward, up)); up2 = cross(right, forward)
 *   x = (2 (i + 0.5) / W - 1) tan(fov / 2) W / H;  y = (1 - 2 (j + 0.5) / H) tan(fov / 2)
 *   direction = normalize(x right + y up2 + forward), origin = eye, t in (0, inf)
 *
 * Two works (--work kernel,frame; both by default), each timed as the fastest of --repeat:
 *
 *   kernel  (--precomputed: this alone) the traversal and the id and distance writes
 *           alone, over rays made before the clock starts in one flat array per direction
 *           component: wattcast's own rays, computed in double and rounded to float once
 *           in its order of operations (its RayTable: right x per column and up2 y per row,
 *           then per pixel (right x + up2 y) + forward, normalised as v * (1 / sqrt(v.v)),
 *           no fused multiply-adds), so that the ids can be checked against wattcast's
 *           pixel for pixel. The counterpart of `wattcast render --trace-only`.
 *   frame   a wattcast frame's work: the rays made inline in float as a renderer written
 *           for Embree makes them (base + i vx + j vy, normalised; fusing allowed), the
 *           head-light grey of wattcast's base/output.rs from the hit's geometric normal,
 *           and the same four buffers (cost, id, depth, RGBA8 grey). Embree counts no
 *           work, so the cost buffer gets 1 per ray cast. The counterpart of `wattcast
 *           render`'s trace_ms.
 *
 * Modes: 1 = rtcIntersect1 pixel by pixel (row-major, default context), 8 = rtcIntersect8
 * over 4x2-pixel packets and 16 = rtcIntersect16 over 4x4-pixel packets, lanes row-major,
 * both with RTC_INTERSECT_CONTEXT_FLAG_COHERENT. The packets are filled from the flat
 * arrays (or the float camera) and written back by straight loops over the lanes, with no
 * branch or division per lane; the ray fields Embree does not write are set once per tile.
 * The image is cut into 16x16-pixel tiles handed out to --trace-threads threads (1: the
 * calling thread alone). Prints one JSON object on stdout.
 *
 * Usage: embree-native MESH.obj --size WxH --eye x,y,z --target x,y,z [--up 0,1,0]
 *        [--fov 45] [--threads N] [--trace-threads N] [--repeat 5] [--modes 1,8,16]
 *        [--work kernel,frame] [--precomputed] [--build-repeat 1]
 *        [--prim-out P.npy] [--depth-out D.npy]
 *        [--copies N --obj-out OUT.obj|OUT.ply]  (N copies of the mesh side by side, written
 *        out as an OBJ or, named .ply, a binary PLY)
 *
 * --prim-out writes the primitive ids of the last mode's last work (the kernel's where it
 * runs) as a .npy uint32 (H, W), 0xFFFFFFFF on a miss; --depth-out the distances,
 * float32, inf on a miss: the layout of `wattcast render --prim-out/--depth-out`.
 */
#define _GNU_SOURCE
#include <embree3/rtcore.h>
#include <math.h>
#include <pthread.h>
#include <stdatomic.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#define TILE 16

static void die(const char *msg, const char *arg) {
    fprintf(stderr, "embree-native: %s%s%s\n", msg, arg ? ": " : "", arg ? arg : "");
    exit(2);
}

static double now_ms(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec * 1e3 + ts.tv_nsec * 1e-6;
}

/* ---- mesh -------------------------------------------------------------------------- */

typedef struct {
    float *v;      /* 3 floats per vertex */
    size_t nv, cv;
    uint32_t *t;   /* 3 indices per triangle */
    size_t nt, ct;
} Mesh;

static void push_v(Mesh *m, float x, float y, float z) {
    if (m->nv == m->cv) {
        m->cv = m->cv ? 2 * m->cv : 1 << 16;
        m->v = realloc(m->v, m->cv * 3 * sizeof(float));
        if (!m->v) die("out of memory", NULL);
    }
    m->v[3 * m->nv] = x, m->v[3 * m->nv + 1] = y, m->v[3 * m->nv + 2] = z;
    m->nv++;
}

static void push_t(Mesh *m, uint32_t a, uint32_t b, uint32_t c) {
    if (m->nt == m->ct) {
        m->ct = m->ct ? 2 * m->ct : 1 << 16;
        m->t = realloc(m->t, m->ct * 3 * sizeof(uint32_t));
        if (!m->t) die("out of memory", NULL);
    }
    m->t[3 * m->nt] = a, m->t[3 * m->nt + 1] = b, m->t[3 * m->nt + 2] = c;
    m->nt++;
}

/* The binary PLY that write_obj below writes (float x, y, z; uchar count, int indices). */
static void load_ply(const char *path, Mesh *m) {
    FILE *f = fopen(path, "rb");
    if (!f) die("cannot open", path);
    char line[256];
    size_t nv = 0, nf = 0;
    int binary = 0;
    while (fgets(line, sizeof line, f)) {
        if (!strncmp(line, "format binary_little_endian", 27)) binary = 1;
        sscanf(line, "element vertex %zu", &nv);
        sscanf(line, "element face %zu", &nf);
        if (!strncmp(line, "end_header", 10)) break;
    }
    if (!binary) die("only the binary PLY that --obj-out writes is read here", path);
    for (size_t i = 0; i < nv; i++) {
        float p[3];
        if (fread(p, sizeof(float), 3, f) != 3) die("truncated PLY", path);
        push_v(m, p[0], p[1], p[2]);
    }
    for (size_t i = 0; i < nf; i++) {
        unsigned char c;
        uint32_t t[3];
        if (fread(&c, 1, 1, f) != 1 || c != 3 || fread(t, sizeof(uint32_t), 3, f) != 3) die("truncated PLY or not triangles", path);
        push_t(m, t[0], t[1], t[2]);
    }
    fclose(f);
    for (size_t i = 0; i < 3 * m->nt; i++)
        if (m->t[i] >= m->nv) die("vertex index out of range in", path);
}

static void load_obj(const char *path, Mesh *m) {
    size_t len = strlen(path);
    if (len > 4 && !strcmp(path + len - 4, ".ply")) {
        load_ply(path, m);
        return;
    }
    FILE *f = fopen(path, "rb");
    if (!f) die("cannot open", path);
    fseek(f, 0, SEEK_END);
    long n = ftell(f);
    fseek(f, 0, SEEK_SET);
    char *buf = malloc((size_t)n + 1);
    if (!buf || fread(buf, 1, (size_t)n, f) != (size_t)n) die("cannot read", path);
    buf[n] = 0;
    fclose(f);
    uint32_t poly[64];
    for (char *p = buf; *p;) {
        char *end = strchr(p, '\n');
        if (end) *end = 0;
        while (*p == ' ' || *p == '\t') p++;
        if (p[0] == 'v' && (p[1] == ' ' || p[1] == '\t')) {
            char *q = p + 2;
            float x = strtof(q, &q), y = strtof(q, &q), z = strtof(q, &q);
            push_v(m, x, y, z);
        } else if (p[0] == 'f' && (p[1] == ' ' || p[1] == '\t')) {
            char *q = p + 2;
            int k = 0;
            for (;;) {
                while (*q == ' ' || *q == '\t' || *q == '\r') q++;
                if (!*q) break;
                char *e;
                long idx = strtol(q, &e, 10);
                if (e == q) die("bad f line in", path);
                if (k == 64) die("polygon of more than 64 corners in", path);
                poly[k++] = (uint32_t)(idx > 0 ? idx - 1 : (long)m->nv + idx);
                q = e;
                while (*q && *q != ' ' && *q != '\t' && *q != '\r') q++; /* skip /vt/vn */
            }
            for (int j = 1; j + 1 < k; j++) push_t(m, poly[0], poly[j], poly[j + 1]);
        }
        if (!end) break;
        p = end + 1;
    }
    free(buf);
    for (size_t i = 0; i < 3 * m->nt; i++)
        if (m->t[i] >= m->nv) die("vertex index out of range in", path);
}

/* N copies of m side by side on a grid in x and z (7 columns), each offset by 1.1 times the
 * mesh's extent; the offsets are added in float. */
static void copies(Mesh *m, int n) {
    float lo[3] = {INFINITY, INFINITY, INFINITY}, hi[3] = {-INFINITY, -INFINITY, -INFINITY};
    for (size_t i = 0; i < m->nv; i++)
        for (int a = 0; a < 3; a++) {
            lo[a] = fminf(lo[a], m->v[3 * i + a]);
            hi[a] = fmaxf(hi[a], m->v[3 * i + a]);
        }
    size_t nv = m->nv, nt = m->nt;
    for (int c = 1; c < n; c++) {
        float ox = (float)(c % 7) * 1.1f * (hi[0] - lo[0]), oz = (float)(c / 7) * 1.1f * (hi[2] - lo[2]);
        size_t base = m->nv;
        for (size_t i = 0; i < nv; i++) push_v(m, m->v[3 * i] + ox, m->v[3 * i + 1], m->v[3 * i + 2] - oz);
        for (size_t i = 0; i < nt; i++)
            push_t(m, m->t[3 * i] + base, m->t[3 * i + 1] + base, m->t[3 * i + 2] + base);
    }
}

static void write_obj(const Mesh *m, const char *path) {
    size_t n = strlen(path);
    if (n > 4 && !strcmp(path + n - 4, ".ply")) { /* binary PLY: quicker to write and to read */
        FILE *f = fopen(path, "wb");
        if (!f) die("cannot write", path);
        fprintf(f, "ply\nformat binary_little_endian 1.0\ncomment written by tools/embree-native\n"
                   "element vertex %zu\nproperty float x\nproperty float y\nproperty float z\n"
                   "element face %zu\nproperty list uchar int vertex_indices\nend_header\n", m->nv, m->nt);
        fwrite(m->v, sizeof(float), 3 * m->nv, f);
        for (size_t i = 0; i < m->nt; i++) {
            unsigned char c = 3;
            fwrite(&c, 1, 1, f);
            fwrite(&m->t[3 * i], sizeof(uint32_t), 3, f);
        }
        if (fclose(f)) die("cannot write", path);
        return;
    }
    FILE *f = fopen(path, "w");
    if (!f) die("cannot write", path);
    fprintf(f, "# %zu triangles, written by tools/embree-native\n", m->nt);
    /* %.9g: every float32 reads back bit for bit */
    for (size_t i = 0; i < m->nv; i++) fprintf(f, "v %.9g %.9g %.9g\n", m->v[3 * i], m->v[3 * i + 1], m->v[3 * i + 2]);
    for (size_t i = 0; i < m->nt; i++) fprintf(f, "f %u %u %u\n", m->t[3 * i] + 1, m->t[3 * i + 1] + 1, m->t[3 * i + 2] + 1);
    if (fclose(f)) die("cannot write", path);
}

/* ---- camera (wattcast's RayGen and RayTable) ---------------------------------------- */

/* No fused multiply-adds in the double camera, so that its rays round exactly as wattcast's
 * (the rest of the program is compiled -O3 -march=native, which lets GCC fuse). */
#if defined(__clang__)
#pragma clang fp contract(off)
#elif defined(__GNUC__)
#pragma GCC push_options
#pragma GCC optimize("fp-contract=off")
#endif

typedef struct { double x, y, z; } D3;
static D3 d3(double x, double y, double z) { D3 r = {x, y, z}; return r; }
static D3 sub(D3 a, D3 b) { return d3(a.x - b.x, a.y - b.y, a.z - b.z); }
static D3 scale(D3 a, double s) { return d3(a.x * s, a.y * s, a.z * s); }
static double dot(D3 a, D3 b) { return a.x * b.x + a.y * b.y + a.z * b.z; }
static D3 cross(D3 a, D3 b) { return d3(a.y * b.z - b.y * a.z, a.z * b.x - b.z * a.x, a.x * b.y - b.x * a.y); }
static D3 normalize(D3 a) { return scale(a, 1.0 / sqrt(dot(a, a))); }

typedef struct {
    float eye[3];
    int w, h;
    double *cx, *cy, *cz; /* right * x_i per column */
    double *rx, *ry, *rz; /* up2 * y_j per row */
    D3 fwd;
} Cam;

static Cam camera(D3 eye, D3 target, D3 up, double fov, int w, int h) {
    Cam c;
    D3 fwd = normalize(sub(target, eye));
    D3 u = normalize(up);
    D3 right = normalize(cross(fwd, u));
    D3 up2 = cross(right, fwd);
    double th = tan(fov * (M_PI / 180.0) * 0.5);
    double W = w, H = h;
    c.eye[0] = (float)eye.x, c.eye[1] = (float)eye.y, c.eye[2] = (float)eye.z;
    c.w = w, c.h = h, c.fwd = fwd;
    c.cx = malloc(w * sizeof(double)), c.cy = malloc(w * sizeof(double)), c.cz = malloc(w * sizeof(double));
    c.rx = malloc(h * sizeof(double)), c.ry = malloc(h * sizeof(double)), c.rz = malloc(h * sizeof(double));
    for (int i = 0; i < w; i++) {
        double x = (2.0 * (i + 0.5) / W - 1.0) * th * W / H;
        D3 v = scale(right, x);
        c.cx[i] = v.x, c.cy[i] = v.y, c.cz[i] = v.z;
    }
    for (int j = 0; j < h; j++) {
        double y = (1.0 - 2.0 * (j + 0.5) / H) * th;
        D3 v = scale(up2, y);
        c.rx[j] = v.x, c.ry[j] = v.y, c.rz[j] = v.z;
    }
    return c;
}

static inline void dir(const Cam *c, int i, int j, float *dx, float *dy, float *dz) {
    double x = (c->cx[i] + c->rx[j]) + c->fwd.x;
    double y = (c->cy[i] + c->ry[j]) + c->fwd.y;
    double z = (c->cz[i] + c->rz[j]) + c->fwd.z;
    double r = 1.0 / sqrt(x * x + y * y + z * z);
    *dx = (float)(x * r), *dy = (float)(y * r), *dz = (float)(z * r);
}

#if defined(__clang__)
#pragma clang fp contract(on)
#elif defined(__GNUC__)
#pragma GCC pop_options
#endif

/* ---- tracing ------------------------------------------------------------------------ */

/* The float camera of a renderer written for Embree (as its tutorials' ISPCCamera): the
 * unnormalised direction through pixel (i, j) is base + i vx + j vy, made per lane in float
 * and normalised as v * (1 / sqrt(v.v)); the compiler may fuse (-O3 -march=native). */
typedef struct { float base[3], vx[3], vy[3]; } FCam;

static FCam fcam(D3 eye, D3 target, D3 up, double fov, int w, int h) {
    D3 fwd = normalize(sub(target, eye)), right = normalize(cross(fwd, normalize(up)));
    D3 up2 = cross(right, fwd);
    double th = tan(fov * (M_PI / 180.0) * 0.5), W = w, H = h;
    /* x_i = (2 (i + 0.5) / W - 1) th W / H = i sx + ox;  y_j = (1 - 2 (j + 0.5) / H) th = j sy + oy */
    double sx = 2.0 * th / H, ox = (1.0 / W - 1.0) * th * W / H, sy = -2.0 * th / H, oy = (1.0 - 1.0 / H) * th;
    D3 base = d3(fwd.x + ox * right.x + oy * up2.x, fwd.y + ox * right.y + oy * up2.y, fwd.z + ox * right.z + oy * up2.z);
    FCam c = {{(float)base.x, (float)base.y, (float)base.z},
              {(float)(sx * right.x), (float)(sx * right.y), (float)(sx * right.z)},
              {(float)(sy * up2.x), (float)(sy * up2.y), (float)(sy * up2.z)}};
    return c;
}

/* The head-light grey of wattcast's base/output.rs (0.15 + 0.85 |cos| between the ray and
 * the unit geometric normal, rounded to 8 bits), from the hit's Ng as an Embree renderer
 * reads it, as an RGBA8 pixel (a miss: black); branch-free. */
static inline uint32_t grey(int hit, float nx, float ny, float nz, float dx, float dy, float dz) {
    float r = 1.0f / sqrtf(nx * nx + ny * ny + nz * nz);
    float c = fminf(fabsf((nx * dx + ny * dy + nz * dz) * r), 1.0f);
    uint32_t g = (uint32_t)((0.15f + 0.85f * c) * 255.0f + 0.5f);
    return 0xFF000000u | (hit ? g * 0x010101u : 0u);
}

/* What is traced: the kernel (rays precomputed in flat arrays, ids and distances written)
 * or the whole frame (rays made inline in float, shaded, four buffers written). */
enum { KERNEL = 0, FRAME = 1 };

/* The four buffers of a frame, row-major, pixel (i, j) at j W + i: prim (0xFFFFFFFF on a
 * miss), depth (inf on a miss), and for FRAME also cost (Embree counts no work: 1 per ray
 * cast, written so that the frame writes what wattcast's does) and rgba (RGBA8 grey). */
typedef struct {
    RTCScene scene;
    int w, h, mode, work;
    float eye[3];
    const float *dx, *dy, *dz; /* KERNEL: the directions, one array per component */
    FCam fc;                   /* FRAME: the float camera */
    uint32_t *prim, *cost, *rgba;
    float *depth;
    atomic_int next;
    int tiles_x, tiles;
    atomic_ullong hits;
} Job;

static void tile1(Job *jb, int i0, int j0, int i1, int j1, unsigned long long *hits) {
    struct RTCIntersectContext ctx;
    rtcInitIntersectContext(&ctx);
    struct RTCRayHit rh;
    rh.ray.org_x = jb->eye[0], rh.ray.org_y = jb->eye[1], rh.ray.org_z = jb->eye[2];
    rh.ray.tnear = 0.0f, rh.ray.time = 0.0f, rh.ray.mask = 0xFFFFFFFFu, rh.ray.id = 0, rh.ray.flags = 0;
    const FCam *c = &jb->fc;
    unsigned long long nh = 0;
    for (int j = j0; j < j1; j++)
        for (int i = i0; i < i1; i++) {
            size_t q = (size_t)j * jb->w + i;
            if (jb->work == KERNEL) {
                rh.ray.dir_x = jb->dx[q], rh.ray.dir_y = jb->dy[q], rh.ray.dir_z = jb->dz[q];
            } else {
                float fi = (float)i, fj = (float)j;
                float x = c->base[0] + fi * c->vx[0] + fj * c->vy[0];
                float y = c->base[1] + fi * c->vx[1] + fj * c->vy[1];
                float z = c->base[2] + fi * c->vx[2] + fj * c->vy[2];
                float r = 1.0f / sqrtf(x * x + y * y + z * z);
                rh.ray.dir_x = x * r, rh.ray.dir_y = y * r, rh.ray.dir_z = z * r;
            }
            rh.ray.tfar = INFINITY;
            rh.hit.geomID = RTC_INVALID_GEOMETRY_ID, rh.hit.instID[0] = RTC_INVALID_GEOMETRY_ID;
            rtcIntersect1(jb->scene, &ctx, &rh);
            int hit = rh.hit.geomID != RTC_INVALID_GEOMETRY_ID;
            jb->prim[q] = hit ? rh.hit.primID : 0xFFFFFFFFu;
            jb->depth[q] = rh.ray.tfar;
            nh += hit;
            if (jb->work == FRAME) {
                jb->cost[q] = 1;
                jb->rgba[q] = grey(hit, rh.hit.Ng_x, rh.hit.Ng_y, rh.hit.Ng_z, rh.ray.dir_x, rh.ray.dir_y, rh.ray.dir_z);
            }
        }
    *hits += nh;
}

/* Packets of N = 4 x PH lanes, row-major (lane 4 r + c: row r, column c of the packet),
 * written out per width so that the structs keep their own types and alignment. The ray
 * fields Embree does not write (origin, tnear, time, mask, id, flags) are set once; per
 * packet the directions are filled and tfar and the ids reset by straight loops over the
 * lanes, and the hits written back the same way (no branch or division per lane). A packet
 * that the tile's edge cuts (only where W is not a multiple of 4 or H of PH) takes the
 * same code with its lanes outside the tile masked: `full` is a constant at both calls. */
#define PACKET_TILE(NAME, N, PH, RAYHIT, INTERSECT)                                                         \
    static inline __attribute__((always_inline)) unsigned long long NAME##_packet(                         \
        Job *jb, struct RTCIntersectContext *ctx, RAYHIT *rh, int *valid, int pi, int pj, int i1, int j1,   \
        const int full) {                                                                                  \
        const int w = jb->w, work = jb->work;                                                              \
        const FCam *c = &jb->fc;                                                                           \
        for (int r = 0; r < PH; r++)                                                                       \
            for (int l = 0; l < 4; l++) {                                                                  \
                int k = 4 * r + l, ok = full || (pi + l < i1 && pj + r < j1);                              \
                if (!full) valid[k] = ok ? -1 : 0;                                                         \
                size_t q = ok ? (size_t)(pj + r) * w + pi + l : (size_t)pj * w + pi;                       \
                if (work == KERNEL) {                                                                      \
                    rh->ray.dir_x[k] = jb->dx[q], rh->ray.dir_y[k] = jb->dy[q], rh->ray.dir_z[k] = jb->dz[q]; \
                } else {                                                                                   \
                    float fi = (float)(pi + l), fj = (float)(pj + r);                                      \
                    float x = c->base[0] + fi * c->vx[0] + fj * c->vy[0];                                  \
                    float y = c->base[1] + fi * c->vx[1] + fj * c->vy[1];                                  \
                    float z = c->base[2] + fi * c->vx[2] + fj * c->vy[2];                                  \
                    float s = 1.0f / sqrtf(x * x + y * y + z * z);                                         \
                    rh->ray.dir_x[k] = x * s, rh->ray.dir_y[k] = y * s, rh->ray.dir_z[k] = z * s;          \
                }                                                                                          \
                rh->ray.tfar[k] = INFINITY;                                                                \
                rh->hit.geomID[k] = RTC_INVALID_GEOMETRY_ID, rh->hit.instID[0][k] = RTC_INVALID_GEOMETRY_ID; \
            }                                                                                              \
        INTERSECT(valid, jb->scene, ctx, rh);                                                              \
        unsigned long long nh = 0;                                                                         \
        for (int r = 0; r < PH; r++)                                                                       \
            for (int l = 0; l < 4; l++) {                                                                  \
                int k = 4 * r + l;                                                                         \
                if (!full && !valid[k]) continue;                                                          \
                size_t q = (size_t)(pj + r) * w + pi + l;                                                  \
                int hit = rh->hit.geomID[k] != RTC_INVALID_GEOMETRY_ID;                                    \
                jb->prim[q] = hit ? rh->hit.primID[k] : 0xFFFFFFFFu;                                       \
                jb->depth[q] = rh->ray.tfar[k];                                                            \
                nh += hit;                                                                                 \
                if (work == FRAME) {                                                                       \
                    jb->cost[q] = 1;                                                                       \
                    jb->rgba[q] = grey(hit, rh->hit.Ng_x[k], rh->hit.Ng_y[k], rh->hit.Ng_z[k],             \
                                       rh->ray.dir_x[k], rh->ray.dir_y[k], rh->ray.dir_z[k]);              \
                }                                                                                          \
            }                                                                                              \
        return nh;                                                                                         \
    }                                                                                                      \
    static void NAME(Job *jb, int i0, int j0, int i1, int j1, unsigned long long *hits) {                  \
        struct RTCIntersectContext ctx;                                                                    \
        rtcInitIntersectContext(&ctx);                                                                     \
        ctx.flags = RTC_INTERSECT_CONTEXT_FLAG_COHERENT;                                                   \
        RAYHIT rh __attribute__((aligned(64)));                                                            \
        int valid[N] __attribute__((aligned(64)));                                                         \
        for (int k = 0; k < N; k++) {                                                                      \
            rh.ray.org_x[k] = jb->eye[0], rh.ray.org_y[k] = jb->eye[1], rh.ray.org_z[k] = jb->eye[2];      \
            rh.ray.tnear[k] = 0.0f, rh.ray.time[k] = 0.0f;                                                 \
            rh.ray.mask[k] = 0xFFFFFFFFu, rh.ray.id[k] = 0, rh.ray.flags[k] = 0;                           \
            valid[k] = -1;                                                                                 \
        }                                                                                                  \
        unsigned long long nh = 0;                                                                         \
        for (int pj = j0; pj < j1; pj += PH)                                                               \
            for (int pi = i0; pi < i1; pi += 4) {                                                          \
                if (pi + 4 <= i1 && pj + PH <= j1) {                                                       \
                    nh += NAME##_packet(jb, &ctx, &rh, valid, pi, pj, i1, j1, 1);                          \
                } else {                                                                                   \
                    nh += NAME##_packet(jb, &ctx, &rh, valid, pi, pj, i1, j1, 0);                          \
                    for (int k = 0; k < N; k++) valid[k] = -1;                                             \
                }                                                                                          \
            }                                                                                              \
        *hits += nh;                                                                                       \
    }
PACKET_TILE(tile8, 8, 2, struct RTCRayHit8, rtcIntersect8)
PACKET_TILE(tile16, 16, 4, struct RTCRayHit16, rtcIntersect16)

static void *worker(void *arg) {
    Job *jb = arg;
    unsigned long long hits = 0;
    for (;;) {
        int t = atomic_fetch_add(&jb->next, 1);
        if (t >= jb->tiles) break;
        int i0 = (t % jb->tiles_x) * TILE, j0 = (t / jb->tiles_x) * TILE;
        int i1 = i0 + TILE < jb->w ? i0 + TILE : jb->w;
        int j1 = j0 + TILE < jb->h ? j0 + TILE : jb->h;
        if (jb->mode == 1) tile1(jb, i0, j0, i1, j1, &hits);
        else if (jb->mode == 8) tile8(jb, i0, j0, i1, j1, &hits);
        else tile16(jb, i0, j0, i1, j1, &hits);
    }
    atomic_fetch_add(&jb->hits, hits);
    return NULL;
}

/* One frame; returns its milliseconds. */
static double frame(Job *jb, int threads) {
    atomic_store(&jb->next, 0);
    atomic_store(&jb->hits, 0);
    pthread_t th[256];
    double t0 = now_ms();
    for (int k = 1; k < threads; k++)
        if (pthread_create(&th[k], NULL, worker, jb)) die("cannot start a thread", NULL);
    worker(jb);
    for (int k = 1; k < threads; k++) pthread_join(th[k], NULL);
    return now_ms() - t0;
}

/* ---- output ------------------------------------------------------------------------- */

static void write_npy(const char *path, const char *descr, const void *data, size_t elem, int h, int w) {
    char hdr[128];
    int n = snprintf(hdr, sizeof hdr, "{'descr': '%s', 'fortran_order': False, 'shape': (%d, %d), }", descr, h, w);
    int total = 10 + n + 1;
    int pad = (64 - total % 64) % 64;
    FILE *f = fopen(path, "wb");
    if (!f) die("cannot write", path);
    uint16_t len = (uint16_t)(n + pad + 1);
    fwrite("\x93NUMPY\x01\x00", 1, 8, f);
    fwrite(&len, 2, 1, f); /* little-endian on x86 */
    fwrite(hdr, 1, n, f);
    for (int k = 0; k < pad; k++) fputc(' ', f);
    fputc('\n', f);
    fwrite(data, elem, (size_t)w * h, f);
    if (fclose(f)) die("cannot write", path);
}

static D3 parse3(const char *s, const char *what) {
    D3 v;
    char *e;
    v.x = strtod(s, &e);
    if (*e != ',') die("expected x,y,z for", what);
    v.y = strtod(e + 1, &e);
    if (*e != ',') die("expected x,y,z for", what);
    v.z = strtod(e + 1, &e);
    if (*e) die("expected x,y,z for", what);
    return v;
}

/* --work: a comma-separated list of kernel and frame. */
static int parse_work(const char *s) {
    int works = 0;
    for (const char *p = s; *p;) {
        size_t len = strcspn(p, ",");
        if (len == 6 && !strncmp(p, "kernel", 6)) works |= 1 << KERNEL;
        else if (len == 5 && !strncmp(p, "frame", 5)) works |= 1 << FRAME;
        else die("--work: each of kernel, frame", s);
        p += len;
        if (*p) p++;
    }
    if (!works) die("--work: each of kernel, frame", s);
    return works;
}

static void on_error(void *user, enum RTCError code, const char *str) {
    (void)user;
    fprintf(stderr, "embree-native: Embree error %d: %s\n", (int)code, str ? str : "");
    exit(3);
}

int main(int argc, char **argv) {
    const char *mesh_path = NULL, *prim_out = NULL, *depth_out = NULL, *obj_out = NULL, *modes_s = "1,8,16";
    int w = 1024, h = 1024, threads = 1, trace_threads = 1, repeat = 5, build_repeat = 1, works = (1 << KERNEL) | (1 << FRAME), ncopies = 1;
    int have_eye = 0, have_target = 0;
    D3 eye = {0, 0, 0}, target = {0, 0, 0}, up = {0, 1, 0};
    double fov = 45.0;
    for (int k = 1; k < argc; k++) {
        const char *a = argv[k];
        char opt[64];
        const char *eq = a[0] == '-' && a[1] == '-' ? strchr(a, '=') : NULL;
        if (eq && (size_t)(eq - a) < sizeof opt) { /* --opt=value */
            memcpy(opt, a, eq - a), opt[eq - a] = 0;
            argv[k] = (char *)eq + 1, a = opt, k--;
        }
#define VAL() (k + 1 < argc ? argv[++k] : (die("missing value for", a), ""))
        if (!strcmp(a, "--size")) {
            if (sscanf(VAL(), "%dx%d", &w, &h) != 2 || w <= 0 || h <= 0) die("--size: expected WxH", NULL);
        } else if (!strcmp(a, "--eye")) eye = parse3(VAL(), a), have_eye = 1;
        else if (!strcmp(a, "--target")) target = parse3(VAL(), a), have_target = 1;
        else if (!strcmp(a, "--up")) up = parse3(VAL(), a);
        else if (!strcmp(a, "--fov")) fov = atof(VAL());
        else if (!strcmp(a, "--threads")) threads = atoi(VAL());
        else if (!strcmp(a, "--trace-threads")) trace_threads = atoi(VAL());
        else if (!strcmp(a, "--repeat")) repeat = atoi(VAL());
        else if (!strcmp(a, "--build-repeat")) build_repeat = atoi(VAL());
        else if (!strcmp(a, "--modes")) modes_s = VAL();
        else if (!strcmp(a, "--precomputed")) works = 1 << KERNEL;
        else if (!strcmp(a, "--work")) works = parse_work(VAL());
        else if (!strcmp(a, "--prim-out")) prim_out = VAL();
        else if (!strcmp(a, "--depth-out")) depth_out = VAL();
        else if (!strcmp(a, "--copies")) ncopies = atoi(VAL());
        else if (!strcmp(a, "--obj-out")) obj_out = VAL();
        else if (a[0] == '-') die("unknown option", a);
        else mesh_path = a;
    }
    if (!mesh_path) die("usage: embree-native MESH.obj --size WxH --eye x,y,z --target x,y,z [options]", NULL);
    if (threads < 1 || trace_threads < 1 || trace_threads > 256 || repeat < 1 || build_repeat < 1 || ncopies < 1)
        die("--threads, --trace-threads, --repeat, --build-repeat and --copies must be positive", NULL);
    int modes[3], nmodes = 0;
    for (const char *p = modes_s; *p && nmodes < 3;) {
        int m = atoi(p);
        if (m != 1 && m != 8 && m != 16) die("--modes: each of 1, 8, 16", modes_s);
        modes[nmodes++] = m;
        p = strchr(p, ',');
        if (!p) break;
        p++;
    }

    Mesh m = {0};
    double tl = now_ms();
    load_obj(mesh_path, &m);
    if (ncopies > 1) copies(&m, ncopies);
    double load_ms = now_ms() - tl;
    if (obj_out) write_obj(&m, obj_out);
    if (m.nt == 0) die("no triangles in", mesh_path);

    char cfg[64];
    snprintf(cfg, sizeof cfg, "threads=%d", threads);
    RTCDevice dev = rtcNewDevice(cfg);
    if (!dev) die("rtcNewDevice failed", cfg);
    rtcSetDeviceErrorFunction(dev, on_error, NULL);

    RTCScene scene = NULL;
    double build_first = 0, build_best = INFINITY;
    for (int b = 0; b < build_repeat; b++) {
        if (scene) rtcReleaseScene(scene);
        double t0 = now_ms();
        scene = rtcNewScene(dev);
        rtcSetSceneBuildQuality(scene, RTC_BUILD_QUALITY_MEDIUM);
        RTCGeometry g = rtcNewGeometry(dev, RTC_GEOMETRY_TYPE_TRIANGLE);
        rtcSetGeometryBuildQuality(g, RTC_BUILD_QUALITY_MEDIUM);
        float *vb = rtcSetNewGeometryBuffer(g, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT3, 3 * sizeof(float), m.nv);
        memcpy(vb, m.v, m.nv * 3 * sizeof(float));
        uint32_t *ib = rtcSetNewGeometryBuffer(g, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3, 3 * sizeof(uint32_t), m.nt);
        memcpy(ib, m.t, m.nt * 3 * sizeof(uint32_t));
        rtcCommitGeometry(g);
        rtcAttachGeometry(scene, g);
        rtcReleaseGeometry(g);
        rtcCommitScene(scene);
        double ms = now_ms() - t0;
        if (b == 0) build_first = ms;
        if (ms < build_best) build_best = ms;
    }

    printf("{\"mesh\": \"%s\", \"triangles\": %zu, \"load_ms\": %.3f, \"embree\": \"%d.%d.%d\", \"native_ray8\": %s, \"native_ray16\": %s, "
           "\"build_quality\": \"medium\", \"build_threads\": %d, \"build_ms\": %.3f, \"build_ms_best\": %.3f, "
           "\"build_repeat\": %d",
           mesh_path, m.nt, load_ms, RTC_VERSION_MAJOR, RTC_VERSION_MINOR, RTC_VERSION_PATCH,
           rtcGetDeviceProperty(dev, RTC_DEVICE_PROPERTY_NATIVE_RAY8_SUPPORTED) ? "true" : "false",
           rtcGetDeviceProperty(dev, RTC_DEVICE_PROPERTY_NATIVE_RAY16_SUPPORTED) ? "true" : "false",
           threads, build_first, build_best, build_repeat);

    if (have_eye && have_target && nmodes > 0) {
        size_t n = (size_t)w * h;
        Job jb;
        memset(&jb, 0, sizeof jb);
        jb.scene = scene, jb.w = w, jb.h = h;
        jb.eye[0] = (float)eye.x, jb.eye[1] = (float)eye.y, jb.eye[2] = (float)eye.z;
        jb.fc = fcam(eye, target, up, fov, w, h);
        /* every buffer written before any clock starts */
        jb.prim = malloc(n * sizeof(uint32_t)), jb.depth = malloc(n * sizeof(float));
        jb.cost = malloc(n * sizeof(uint32_t)), jb.rgba = malloc(n * sizeof(uint32_t));
        float *pre = malloc(3 * n * sizeof(float));
        if (!jb.prim || !jb.depth || !jb.cost || !jb.rgba || !pre) die("out of memory", NULL);
        memset(jb.prim, 0xFF, n * sizeof(uint32_t)), memset(jb.depth, 0, n * sizeof(float));
        memset(jb.cost, 0, n * sizeof(uint32_t)), memset(jb.rgba, 0, n * sizeof(uint32_t));
        if (works & (1 << KERNEL)) { /* wattcast's rays (double, rounded once), made beforehand */
            Cam cam = camera(eye, target, up, fov, w, h);
            for (int j = 0; j < h; j++)
                for (int i = 0; i < w; i++) {
                    size_t q = (size_t)j * w + i;
                    dir(&cam, i, j, &pre[q], &pre[n + q], &pre[2 * n + q]);
                }
        }
        jb.dx = pre, jb.dy = pre + n, jb.dz = pre + 2 * n;
        jb.tiles_x = (w + TILE - 1) / TILE;
        jb.tiles = jb.tiles_x * ((h + TILE - 1) / TILE);
        printf(", \"width\": %d, \"height\": %d, \"trace_threads\": %d, \"repeat\": %d, \"modes\": {",
               w, h, trace_threads, repeat);
        for (int q = 0; q < nmodes; q++) {
            jb.mode = modes[q];
            printf("%s\"%d\": {", q ? ", " : "", modes[q]);
            /* the frame first, then the kernel (as wattcast render --trace-only); each the
             * fastest of --repeat, no separate warm-up */
            for (int k = 0, first = 1; k < 2; k++) {
                int work = k == 0 ? FRAME : KERNEL;
                if (!(works & (1 << work))) continue;
                jb.work = work;
                double best = INFINITY;
                for (int r = 0; r < repeat; r++) {
                    double ms = frame(&jb, trace_threads);
                    if (ms < best) best = ms;
                }
                printf("%s\"%s\": {\"ms\": %.4f, \"mrays_per_s\": %.4f, \"hits\": %llu}", first ? "" : ", ",
                       work == FRAME ? "frame" : "kernel", best, n / best / 1e3, (unsigned long long)atomic_load(&jb.hits));
                first = 0;
            }
            printf("}");
        }
        printf("}");
        if (prim_out) write_npy(prim_out, "<u4", jb.prim, 4, h, w);
        if (depth_out) write_npy(depth_out, "<f4", jb.depth, 4, h, w);
    }
    printf("}\n");
    rtcReleaseScene(scene);
    rtcReleaseDevice(dev);
    return 0;
}
