/* internal.h — what the native modules share; not part of the public API. */
#ifndef HRIRDB_INTERNAL_H
#define HRIRDB_INTERNAL_H

#include "hrirdb.h"

#include <stdarg.h>

#define HRIRDB_TWO_PI 6.283185307179586476925286766559
#define HRIRDB_MAX_PIXELS 256 /* the largest P that params_check accepts */

/* The file layout, which is also the in-memory layout of a built DB, so that
 * save is one write and load is one read. Fields in the writer's byte order,
 * tagged by byte_order so that a reader of the other order refuses the file. */
typedef struct hrirdb_header {
    char magic[8];            /* "HRIRDB\r\n" */
    uint32_t version;         /* HRIRDB_FORMAT_VERSION */
    uint32_t byte_order;      /* 0x01020304 as written by the writer */
    uint32_t header_bytes;    /* sizeof(hrirdb_header) */
    uint32_t reserved0;
    hrirdb_params params;
    uint64_t record_count;    /* samples * view_bins * light_bins */
    uint64_t payload_bytes;   /* everything after the header */
    uint64_t payload_checksum;
    uint64_t header_checksum; /* of the header with this field zero */
} hrirdb_header;

#define HRIRDB_BYTE_ORDER_TAG 0x01020304u

struct hrirdb {
    unsigned char *block;  /* the allocation: base lies in it (hrirdb_image_alloc) */
    unsigned char *base;   /* header, then payload */
    size_t size;
    int loaded;            /* 1: read from a file or a buffer (never rebuilt) */
    int built;
    hrirdb_header *header;
    float *features;       /* samples x 3 */
    float *weights;        /* 3 (padded to 4) */
    float *sigma;          /* samples (padded to even) */
    float *records;        /* samples x V x L x 2P */
    uint64_t steps;
    /* the index over weighted features (built on new/load) */
    uint32_t *kd_perm;     /* samples: sample index of each kd point */
    void *kd_points;       /* samples x 3 doubles, weighted, in kd order */
    uint8_t *kd_axis;      /* samples: split axis of each node */
    int alpha_per_view;    /* 1: every record's alpha is its view's, the same in all light bins (eq. 5) */
};

int hrirdb_fail(hrirdb_error *err, int code, const char *fmt, ...);

/* Offsets of the payload blocks for parameters p (bytes from payload start). */
typedef struct hrirdb_layout {
    size_t features, weights, sigma, records, end;
} hrirdb_layout;
/* A DB image of `size` bytes (header, then payload) whose records start at a
 * multiple of HRIRDB_RECORD_ALIGN in memory, `records_at` bytes into it: a
 * record's e and α rows (64 bytes each at P = 16) then lie in one cache line
 * each, not across two (where records_at is a multiple of 8, as the layout
 * makes it for an even sample count: the header's 8-byte fields stay aligned).
 * Returns the image (in *block, the allocation to free), or NULL. `zero`: cleared. */
#define HRIRDB_RECORD_ALIGN 128
unsigned char *hrirdb_image_alloc(size_t size, size_t records_at, int zero, unsigned char **block);
/* Where the records of a DB with this header would start (0 when the header is not a valid one). */
size_t hrirdb_records_at(const void *header, size_t bytes);
int hrirdb_layout_of(const hrirdb_params *p, hrirdb_layout *lay);
void hrirdb_bind_pointers(hrirdb *db, const hrirdb_layout *lay);

/* sector.c */
uint64_t hrirdb_splitmix64(uint64_t *state);
void hrirdb_sample_into(const hrirdb_params *p, uint32_t index, double *density,
                        double *sigma_mean);
void hrirdb_tau(uint32_t grid, const double *density, float tau[3]);

/* trace.c: the scratch space one tracer needs, caller-allocated. */
typedef struct hrirdb_tracer {
    const hrirdb_params *p;
    double *grad_s, *grad_t;   /* G x G */
    double *weight;            /* per ray-step: (1 - alpha_R) * alpha_h */
    double *nx, *ny, *nw;      /* per ray-step: normal and its gradient weight */
    uint32_t *step_count;      /* per ray */
    size_t max_steps;          /* per ray */
    double *acc_e, *acc_a;     /* P */
    double *kernel;            /* smoothing kernel, 2P+1 */
    double *tmp;               /* P */
} hrirdb_tracer;
int hrirdb_tracer_init(hrirdb_tracer *t, const hrirdb_params *p);
void hrirdb_tracer_free(hrirdb_tracer *t);
/* All V x L records of one sector into out (V x L x 2P floats); returns steps. */
uint64_t hrirdb_trace_sector(hrirdb_tracer *t, const double *density,
                             double sigma_mean, float *out);
/* One record at arbitrary angles. */
uint64_t hrirdb_trace_one(hrirdb_tracer *t, const double *density,
                          double sigma_mean, double phi_v, double phi_l,
                          float *out_e, float *out_a);

/* index.c */
int hrirdb_index_build(hrirdb *db);
/* A blended look-up of one query in two steps: the k x 2 x 2 records it mixes
 * and their weights (the samples' ws times bilinear weights in both finite
 * angles), and for alpha, which is the view's alone when the DB's alpha_per_view
 * holds, the k x 2 records of the first light bin weighted by ws and the view's
 * bilinear weights (the light's sum to 1); then their sums. */
typedef struct hrirdb_corners {
    int m, ma;                          /* records for e, for alpha */
    const float *r[4 * HRIRDB_KMAX];
    double w[4 * HRIRDB_KMAX];
    const float *ra[4 * HRIRDB_KMAX];
    double wa[4 * HRIRDB_KMAX];
} hrirdb_corners;
void hrirdb_record_corners(const hrirdb *db, int k, const uint32_t *ids, const double *ws, float phi_v, float phi_l,
                           hrirdb_corners *c);
void hrirdb_blend_corners(const hrirdb *db, const hrirdb_corners *c, float *oe, float *oa);
/* Their α alone (the map update's: it reads no e), the same bits as hrirdb_blend_corners' α. */
void hrirdb_blend_alpha(const hrirdb *db, const hrirdb_corners *c, float *oa);
/* Ask for the memory of those records (a hint only), a few queries ahead: e and α, or α alone. */
void hrirdb_prefetch_corners(const hrirdb *db, const hrirdb_corners *c);
void hrirdb_prefetch_alpha(const hrirdb *db, const hrirdb_corners *c);
/* One query's neighbours (HRIRDB_KMAX ids and weights) as the look-ups take them:
 * samples of this DB, then -1s of weight 0, weights in [0, 1]; their count, or
 * 0 for a query that breaks those rules (hrirdb_blend refuses it by name first). */
int hrirdb_query_neighbours(const hrirdb *db, const int64_t *ids, const double *ws, uint32_t *out);
/* The same for 32-bit ids (the update's, which it holds for millions of sectors). */
int hrirdb_query_neighbours32(const hrirdb *db, const int32_t *ids, const double *ws, uint32_t *out);
/* Both steps: the arithmetic of hrirdb_blend for one query. */
void hrirdb_blend_record(const hrirdb *db, int k, const uint32_t *ids, const double *ws, float phi_v,
                         float phi_l, float *oe, float *oa);
void hrirdb_blend_record_alpha(const hrirdb *db, int k, const uint32_t *ids, const double *ws, float phi_v,
                               float phi_l, float *oa);
void hrirdb_prefetch_record(const hrirdb *db, int k, const uint32_t *ids, const double *ws, float phi_v, float phi_l);
void hrirdb_index_free(hrirdb *db);

/* threads.c: run fn(i, ctx) for i in [0, n) on `threads` threads in chunks,
 * polling `progress` from the calling thread. */
typedef int (*hrirdb_chunk_fn)(uint64_t begin, uint64_t end, void *ctx, int worker);
int hrirdb_parallel(uint64_t n, uint64_t chunk, int threads, hrirdb_chunk_fn fn,
                    void *ctx, hrirdb_progress_fn progress, void *user);
int hrirdb_thread_count(int requested);

/* file.c */
uint64_t hrirdb_hash(const void *data, size_t n);
uint64_t hrirdb_hash_checked(const void *data, size_t n, int *nonfinite);

#endif
