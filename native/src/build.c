/* build.c — the DB handle and the threaded build (NOTES §6); its memory's layout is layout.c's. */
#include "internal.h"

#include <stdlib.h>
#include <string.h>

int hrirdb_new(const hrirdb_params *p, hrirdb **out, hrirdb_error *err)
{
    int rc;
    if (!out)
        return hrirdb_fail(err, HRIRDB_EINVAL, "out is NULL");
    *out = NULL;
    if ((rc = hrirdb_params_check(p, err)))
        return rc;
    hrirdb_layout lay;
    hrirdb_layout_of(p, &lay);
    hrirdb *db = calloc(1, sizeof *db);
    if (!db)
        return hrirdb_fail(err, HRIRDB_ENOMEM, "out of memory for the DB handle");
    db->size = sizeof(hrirdb_header) + lay.end;
    db->base = hrirdb_image_alloc(db->size, sizeof(hrirdb_header) + lay.records, 1, &db->block);
    if (!db->base) {
        free(db);
        return hrirdb_fail(err, HRIRDB_ENOMEM, "out of memory for %zu bytes of records",
                           lay.end);
    }
    hrirdb_bind_pointers(db, &lay);
    hrirdb_header *h = db->header;
    memcpy(h->magic, "HRIRDB\r\n", 8);
    h->version = HRIRDB_FORMAT_VERSION;
    h->byte_order = HRIRDB_BYTE_ORDER_TAG;
    h->header_bytes = sizeof(hrirdb_header);
    h->params = *p;
    h->record_count = (uint64_t)p->samples * p->view_bins * p->light_bins;
    h->payload_bytes = lay.end;
    *out = db;
    return HRIRDB_OK;
}

typedef struct build_ctx {
    hrirdb *db;
    hrirdb_tracer *tracers; /* one per worker */
    double **density;       /* one per worker */
    uint64_t *steps;        /* one per worker */
} build_ctx;

static int build_chunk(uint64_t begin, uint64_t end, void *arg, int worker)
{
    build_ctx *c = arg;
    const hrirdb_params *p = &c->db->header->params;
    const size_t rec = (size_t)p->view_bins * p->light_bins * 2u * p->pixels;
    for (uint64_t i = begin; i < end; ++i) {
        double sigma_mean;
        double *rho = c->density[worker];
        hrirdb_sample_into(p, (uint32_t)i, rho, &sigma_mean);
        hrirdb_tau(p->grid, rho, c->db->features + 3 * i);
        c->db->sigma[i] = (float)sigma_mean;
        c->steps[worker] += hrirdb_trace_sector(&c->tracers[worker], rho, sigma_mean,
                                                c->db->records + rec * i);
    }
    return HRIRDB_OK;
}

/* The feature distance weighs mean density by 1 / its largest value, so all
 * three axes of tau span about [0, 1]. */
static void feature_weights(hrirdb *db)
{
    const uint32_t S = db->header->params.samples;
    float top = 0.0f;
    for (uint32_t i = 0; i < S; ++i)
        top = db->features[3 * i] > top ? db->features[3 * i] : top;
    db->weights[0] = top > 1e-12f ? 1.0f / top : 1.0f;
    db->weights[1] = 1.0f;
    db->weights[2] = 1.0f;
    db->weights[3] = 0.0f;
}

int hrirdb_build(hrirdb *db, int threads, hrirdb_progress_fn progress, void *user,
                 hrirdb_error *err)
{
    if (!db)
        return hrirdb_fail(err, HRIRDB_EINVAL, "db is NULL");
    if (db->loaded || db->built)
        return hrirdb_fail(err, HRIRDB_ESTATE, "this DB is already built");
    const hrirdb_params *p = &db->header->params;
    const int n = hrirdb_thread_count(threads);
    build_ctx c = {db, calloc((size_t)n, sizeof(hrirdb_tracer)),
                   calloc((size_t)n, sizeof(double *)), calloc((size_t)n, sizeof(uint64_t))};
    int rc = (c.tracers && c.density && c.steps) ? HRIRDB_OK : HRIRDB_ENOMEM;
    for (int i = 0; i < n && !rc; ++i) {
        c.density[i] = malloc(sizeof(double) * p->grid * p->grid);
        if (!c.density[i] || hrirdb_tracer_init(&c.tracers[i], p))
            rc = HRIRDB_ENOMEM;
    }
    if (!rc)
        rc = hrirdb_parallel(p->samples, 8, n, build_chunk, &c, progress, user);
    db->steps = 0;
    for (int i = 0; i < n && c.steps; ++i)
        db->steps += c.steps[i];
    for (int i = 0; i < n && c.tracers && c.density; ++i) {
        hrirdb_tracer_free(&c.tracers[i]);
        free(c.density[i]);
    }
    free(c.tracers);
    free(c.density);
    free(c.steps);
    if (rc == HRIRDB_ECANCELLED)
        return hrirdb_fail(err, rc, "the build was cancelled");
    if (rc)
        return hrirdb_fail(err, rc, "out of memory for %d tracers", n);
    feature_weights(db);
    if (hrirdb_index_build(db))
        return hrirdb_fail(err, HRIRDB_ENOMEM, "out of memory for the index");
    db->header->payload_checksum =
        hrirdb_hash(db->base + sizeof(hrirdb_header), db->header->payload_bytes);
    db->header->header_checksum = 0;
    db->header->header_checksum = hrirdb_hash(db->header, sizeof(hrirdb_header));
    db->built = 1;
    return HRIRDB_OK;
}

int hrirdb_is_built(const hrirdb *db) { return db && db->built; }
const hrirdb_params *hrirdb_get_params(const hrirdb *db) { return &db->header->params; }
const float *hrirdb_features(const hrirdb *db) { return db->features; }
const float *hrirdb_feature_weights(const hrirdb *db) { return db->weights; }
const float *hrirdb_records(const hrirdb *db) { return db->records; }
const float *hrirdb_sigma(const hrirdb *db) { return db->sigma; }
uint64_t hrirdb_checksum(const hrirdb *db) { return db->header->payload_checksum; }
uint64_t hrirdb_build_steps(const hrirdb *db) { return db->steps; }
size_t hrirdb_file_bytes(const hrirdb_params *p)
{
    hrirdb_layout lay;
    hrirdb_layout_of(p, &lay);
    return sizeof(hrirdb_header) + lay.end;
}
