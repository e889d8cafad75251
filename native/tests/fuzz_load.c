/* fuzz_load.c — libFuzzer target: any bytes as an HRIR-DB file image. A file
 * that loads is then queried, so the index and look-ups see crafted data too.
 * Built with -DHRIRDB_FUZZING, which lets bad checksums through. */
#include "../src/hrirdb.h"

#include <math.h>
#include <stddef.h>
#include <stdint.h>

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    hrirdb *db = NULL;
    hrirdb_error err;
    if (hrirdb_load_memory(data, size, &db, &err) != HRIRDB_OK)
        return 0;
    const hrirdb_params *p = hrirdb_get_params(db);
    float tau[4 * 3] = {0, 0.5f, 0.5f, 1, 0, 1, 0.25f, 1, 0, 1e30f, -1e30f, 0.5f};
    float pv[4] = {0, 3.1f, -100, 1e20f}, pl[4] = {6.3f, 0, 1e-30f, -2};
    int64_t idx[4];
    float e[4 * 256], a[4 * 256];
    if (p->pixels <= 256) {
        hrirdb_nearest(db, 4, tau, 1, idx, &err);
        hrirdb_lookup(db, 4, tau, pv, pl, HRIRDB_LOOKUP_BLEND, 1, e, a, &err);
        hrirdb_lookup(db, 4, tau, pv, pl, HRIRDB_LOOKUP_NEAREST, 1, e, a, &err);
        int64_t ids[4 * 4];
        double w[4 * 4];
        if (hrirdb_neighbours(db, 4, tau, 1, ids, w, &err) == HRIRDB_OK)
            hrirdb_blend(db, 4, ids, w, pv, pl, 1, e, a, &err);
    }
    hrirdb_release(db);
    return 0;
}
