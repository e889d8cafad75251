/* fuzz_update.c — libFuzzer target: any bytes as an on-line update (update.h)
 * on a small built DB. The input gives the layout (small), the sector
 * centres and axes, the DB neighbours and weights (any ids, any weights, NaN
 * and Inf wherever the bytes say), eq. 6's τ part, the texels (in the atlas or
 * not), the camera and lights, κ, the shadow form, the stride, the shares,
 * the skip mask, the hidden sections and the levels of detail; satf_update_run must refuse or fill,
 * never crash, and maps it fills must hold finite values. The bytes left make a global shadow's grid
 * over the same centres (global_shadow.h), then rings of hair in a view buffer (hidden.h): refused or
 * finite depths >= 0. */
#include "../src/global_shadow.h"
#include "../src/hidden.h"
#include "../src/update.h"

#include <math.h>
#include <stddef.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

typedef struct reader {
    const uint8_t *p;
    size_t left;
} reader;

static uint8_t next_byte(reader *r)
{
    if (!r->left)
        return 0;
    --r->left;
    return *r->p++;
}

static double next_double(reader *r)
{
    float x = 0; /* floats: NaN, Inf and huge values at 4 bytes each */
    if (r->left >= 4) {
        memcpy(&x, r->p, 4);
        r->p += 4, r->left -= 4;
    }
    return x;
}

static hrirdb *small_db(void)
{
    static hrirdb *db;
    if (!db) {
        hrirdb_params p;
        hrirdb_params_default(&p);
        p.samples = 24, p.view_bins = 4, p.light_bins = 3, p.pixels = 4, p.grid = 6;
        if (hrirdb_new(&p, &db, NULL) || hrirdb_build(db, 1, NULL, NULL, NULL))
            abort();
    }
    return db;
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    reader r = {data, size};
    hrirdb *db = small_db();
    const int P = 4;
    satf_update u;
    memset(&u, 0, sizeof u);
    u.clusters = 1 + next_byte(&r) % 3, u.sections = 1 + next_byte(&r) % 4;
    u.layers = 1 + next_byte(&r) % 3, u.sectors = 1 + next_byte(&r) % 3;
    const size_t n = (size_t)u.clusters * u.sections * u.layers * u.sectors;
    const size_t h = u.sections > 1 ? (size_t)u.clusters * (u.sections - 1) * u.layers * u.sectors : 0;
    u.map_width = P * (1 + next_byte(&r) % 4), u.map_height = 2 + next_byte(&r) % 12;
    const int64_t stride = 1 + next_byte(&r) % 4;
    const size_t texels = (size_t)(u.map_width * u.map_height);
    double *centres = calloc(3 * n, sizeof(double)), *es = calloc(3 * n, sizeof(double));
    double *et = calloc(3 * n, sizeof(double)), *sw = calloc(HRIRDB_KMAX * n, sizeof(double));
    double *mw = calloc(HRIRDB_KMAX * (h + 1), sizeof(double)), *dtau2 = calloc(h + 1, sizeof(double));
    double *lit = calloc(n, sizeof(double)), *world_lit = calloc(n, sizeof(double)), *light_phi = calloc(n, sizeof(double));
    int32_t *sid = calloc(HRIRDB_KMAX * n, sizeof(int32_t)), *mid = calloc(HRIRDB_KMAX * (h + 1), sizeof(int32_t));
    int64_t *texel = calloc(h + 1, sizeof(int64_t));
    uint8_t *skip = calloc(u.clusters, 1), *uniform = calloc(h + 1, 1), *level = calloc(u.clusters, 1);
    uint8_t *hidden = calloc((size_t)u.clusters * u.sections, 1);
    float *maps = calloc(4 * texels * stride, sizeof(float));
    if (!centres || !es || !et || !sw || !mw || !dtau2 || !lit || !world_lit || !light_phi || !sid || !mid || !texel || !skip ||
        !uniform || !level || !hidden || !maps)
        abort();
    for (size_t i = 0; i < 3 * n; ++i)
        centres[i] = next_double(&r), es[i] = next_double(&r), et[i] = next_double(&r);
    const int sane = next_byte(&r) & 1; /* half the inputs keep ids and texels in range: deeper paths */
    for (size_t i = 0; i < HRIRDB_KMAX * n; ++i) {
        const uint8_t b = next_byte(&r);
        sid[i] = sane ? (i % HRIRDB_KMAX < 2 ? b % 24 : -1) : (int32_t)(int8_t)b;
        sw[i] = sane ? (i % HRIRDB_KMAX < 2 ? 0.5 : 0.0) : next_double(&r);
    }
    for (size_t i = 0; i < HRIRDB_KMAX * h; ++i) {
        const uint8_t b = next_byte(&r);
        mid[i] = sane ? (i % HRIRDB_KMAX == 0 ? b % 24 : -1) : (int32_t)(int8_t)b * 7;
        mw[i] = sane ? (i % HRIRDB_KMAX == 0 ? 1.0 : 0.0) : next_double(&r);
    }
    for (size_t i = 0; i < h; ++i) {
        dtau2[i] = next_double(&r);
        const int64_t t = (int64_t)next_byte(&r) * (sane ? P : 1) + (int64_t)next_byte(&r) * u.map_width;
        texel[i] = sane ? t % (int64_t)(texels - u.map_width - P + 1) / P * P : t - 100;
    }
    for (size_t i = 0; i < n; ++i)
        lit[i] = next_double(&r), world_lit[i] = next_double(&r), light_phi[i] = next_double(&r);
    for (uint32_t c = 0; c < u.clusters; ++c)
        skip[c] = next_byte(&r) % 4 == 0, level[c] = next_byte(&r);
    u.centres = centres, u.e_s = es, u.e_t = et, u.sector_ids = sid, u.sector_w = sw;
    u.mean_ids = mid, u.mean_w = mw, u.dtau2 = dtau2, u.texel = texel;
    u.skip = next_byte(&r) & 1 ? skip : NULL;
    u.level = next_byte(&r) & 1 ? level : NULL;
    uint8_t *mesh_level = malloc(u.clusters);
    if (!mesh_level)
        abort();
    for (uint32_t c = 0; c < u.clusters; ++c)
        mesh_level[c] = next_byte(&r); /* any byte: one above the cluster's level is taken as its level */
    u.mesh_level = next_byte(&r) & 1 ? mesh_level : NULL;
    for (size_t i = 0; i < (size_t)u.clusters * u.sections; ++i)
        hidden[i] = next_byte(&r) % 3 == 0;
    u.hidden = next_byte(&r) & 1 ? hidden : NULL;
    u.camera.from_point = next_byte(&r) & 1;
    for (int i = 0; i < 3; ++i)
        u.camera.at[i] = next_double(&r);
    u.n_lights = next_byte(&r) % 4;
    satf_update_maps out;
    memset(&out, 0, sizeof out);
    out.stride = stride;
    for (int l = 0; l < u.n_lights; ++l) {
        u.lights[l].from_point = next_byte(&r) & 1;
        for (int i = 0; i < 3; ++i)
            u.lights[l].at[i] = next_double(&r);
        u.lit[l] = next_byte(&r) & 1 ? lit : NULL;
        u.light_phi[l] = next_byte(&r) & 1 ? light_phi : NULL; /* a standing light's kept azimuths: any doubles */
        out.reflectance[l] = maps + texels * stride * (l % 3) + (stride > 1 ? 1 + l % (stride - 1) : 0);
    }
    u.kappa = next_double(&r);
    u.shadow_form = (int)(next_byte(&r) % 3) - 1;
    u.k_shadow = next_double(&r);
    u.world_lit = next_byte(&r) & 1 ? world_lit : NULL;
    u.threads = 1 + next_byte(&r) % 2;
    out.alpha = maps + texels * stride * 3;
    out.shadow = u.shadow_form >= 0 ? maps : NULL; /* a map of its own or a channel beside others: any */
    out.world = u.world_lit ? maps + texels * stride : NULL;
    out.uniform = uniform;
    if (stride == 4 && next_byte(&r) & 1) { /* RGBA written whole (hrir.satf.Images) */
        out.whole_texels = 1;
        out.shadow = out.shadow ? out.alpha + 1 : NULL;
        out.world = out.world ? out.alpha + 2 : NULL;
        if (u.n_lights)
            out.reflectance[0] = out.alpha + 3;
    }
    if (satf_update_run(db, &u, &out, NULL) == HRIRDB_OK) /* one section: refused, by name */
        for (size_t i = 0; i < 4 * texels * stride; ++i)
            if (!isfinite(maps[i]))
                abort(); /* a map it filled holds NaN or Inf */
    /* the camera's azimuths at every sector as a standing light's are kept: refused or in [-π, π] */
    if (satf_update_azimuths(&u.camera, centres, es, et, n, u.threads, light_phi, NULL) == HRIRDB_OK)
        for (size_t i = 0; i < n; ++i)
            if (!(fabs(light_phi[i]) <= 3.14159265358979323846))
                abort(); /* an azimuth it gave is NaN or outside [-π, π] */
    /* the same bytes as a global shadow's grid over the sector centres (global_shadow.h) */
    satf_global_shadow_grid grid = {.cells = (int)(next_byte(&r) % 12) - 1};
    for (int i = 0; i < 3; ++i) {
        grid.origin[i] = next_double(&r);
        for (int j = 0; j < 3; ++j)
            grid.basis[i][j] = next_double(&r);
    }
    grid.half = next_double(&r), grid.h = next_double(&r), grid.volume = next_double(&r);
    double *depth = malloc(sizeof(double) * n);
    if (depth && satf_global_shadow_depth(&grid, centres, lit, n, 1 + next_byte(&r) % 2, depth, NULL) == HRIRDB_OK)
        for (size_t i = 0; i < n; ++i)
            if (!(isfinite(depth[i]) && depth[i] >= 0.0))
                abort(); /* a depth it gave is NaN, Inf or negative */
    free(depth);
    /* the same bytes as rings of hair in a view buffer (hidden.h): refused or finite depths >= 0 */
    const size_t rings = n < 64 ? n : 64;
    double *ring = malloc(sizeof(double) * SATF_HIDDEN_RING * (rings + 1)), *seen = malloc(sizeof(double) * (rings + 1));
    int64_t *order = malloc(sizeof(int64_t) * (rings + 1));
    if (!ring || !seen || !order)
        abort();
    for (size_t i = 0; i < rings; ++i) {
        for (int k = 0; k < SATF_HIDDEN_RING; ++k)
            ring[i * SATF_HIDDEN_RING + k] = sane ? fmod(fabs(next_double(&r)), 40.0) : next_double(&r);
        order[i] = sane ? (int64_t)(rings - 1 - i) : (int64_t)(next_byte(&r) % (rings + 1));
    }
    const int bw = (int)next_byte(&r) % 40, bh = (int)next_byte(&r) % 40;
    if (satf_hidden_depth(ring, next_byte(&r) & 1 ? order : NULL, rings, bw, bh, 1 + next_byte(&r) % 2, seen, NULL) ==
        HRIRDB_OK)
        for (size_t i = 0; i < rings; ++i)
            if (!(isfinite(seen[i]) && seen[i] >= 0.0))
                abort(); /* a depth it gave is NaN, Inf or negative */
    free(ring), free(seen), free(order);
    free(centres), free(es), free(et), free(sw), free(mw), free(dtau2), free(lit), free(world_lit), free(light_phi);
    free(sid), free(mid), free(texel), free(skip), free(uniform), free(level), free(mesh_level), free(hidden);
    free(maps);
    return 0;
}
