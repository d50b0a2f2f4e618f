/* A stand-in for libnvidia-ml.so.1 with two GPUs, for tests/nvml.rs: NVML's C signatures,
 * deterministic readings. GPU 0 "Fake GPU A" at 00000000:01:00.0 counts 1000 mJ per
 * reading, GPU 1 "Fake GPU B" at 00000000:02:00.0 counts 5000 mJ. With FAKE_NVML_POWER=1
 * neither has the energy counter and both report power: 30 W and 70 W. Their UUIDs are
 * GPU-00000000-0000-0000-0000-00000000000a and ...0b. Compiled with -DFAKE_NVML_MIG, GPU B
 * is in MIG mode; GPU A never supports MIG (NVML_ERROR_NOT_SUPPORTED). */
#include <stdlib.h>
#include <string.h>

typedef struct { int id; } dev_t_;
static dev_t_ devs[2] = {{0}, {1}};
static unsigned long long mj[2] = {0, 0};

typedef struct {
    char busIdLegacy[16];
    unsigned int domain, bus, device, pciDeviceId, pciSubSystemId;
    char busId[32];
} pci_t;

static int power_only(void) { const char *v = getenv("FAKE_NVML_POWER"); return v && v[0] == '1'; }

int nvmlInit_v2(void) { return 0; }
int nvmlShutdown(void) { return 0; }
const char *nvmlErrorString(int r) { return r == 3 ? "Not Supported" : "Unknown Error"; }
int nvmlDeviceGetCount_v2(unsigned int *n) { *n = 2; return 0; }
int nvmlDeviceGetHandleByIndex_v2(unsigned int i, void **h) {
    if (i > 1) return 2;
    *h = &devs[i];
    return 0;
}
int nvmlDeviceGetName(void *h, char *buf, unsigned int len) {
    const char *n = ((dev_t_ *)h)->id == 0 ? "Fake GPU A" : "Fake GPU B";
    strncpy(buf, n, len);
    buf[len - 1] = 0;
    return 0;
}
int nvmlDeviceGetPciInfo_v3(void *h, pci_t *p) {
    memset(p, 0, sizeof *p);
    p->bus = ((dev_t_ *)h)->id + 1;
    return 0;
}
int nvmlDeviceGetTotalEnergyConsumption(void *h, unsigned long long *out) {
    if (power_only()) return 3;
    int k = ((dev_t_ *)h)->id;
    mj[k] += k == 0 ? 1000 : 5000;
    *out = mj[k];
    return 0;
}
int nvmlDeviceGetPowerUsage(void *h, unsigned int *mw) {
    *mw = ((dev_t_ *)h)->id == 0 ? 30000 : 70000;
    return 0;
}
int nvmlDeviceGetUUID(void *h, char *buf, unsigned int len) {
    const char *u = ((dev_t_ *)h)->id == 0 ? "GPU-00000000-0000-0000-0000-00000000000a"
                                           : "GPU-00000000-0000-0000-0000-00000000000b";
    if (len < strlen(u) + 1) return 7; /* NVML_ERROR_INSUFFICIENT_SIZE */
    strcpy(buf, u);
    return 0;
}
int nvmlDeviceGetMigMode(void *h, unsigned int *current, unsigned int *pending) {
    if (((dev_t_ *)h)->id == 0) return 3;
#ifdef FAKE_NVML_MIG
    *current = *pending = 1;
#else
    *current = *pending = 0;
#endif
    return 0;
}
