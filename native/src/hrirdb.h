/* hrirdb.h — the HRIR database of pre-traced hair cross sections (NOTES §4–6).
 *
 * Pure C11. Caller-owned buffers, one opaque handle with a clear lifecycle:
 *
 *     hrirdb_params p; hrirdb_params_default(&p);
 *     hrirdb *db; hrirdb_error err;
 *     if (hrirdb_new(&p, &db, &err)) ...            -- validates p, allocates
 *     if (hrirdb_build(db, 0, NULL, NULL, &err)) ... -- traces every record
 *     hrirdb_lookup(db, n, tau, phi_v, phi_l, HRIRDB_LOOKUP_BLEND, 0, e, a, &err);
 *     hrirdb_save(db, "cache.hrirdb", &err);
 *     hrirdb_release(db);
 *
 * Every function that can fail returns an hrirdb_status and fills `err` (which
 * may be NULL) with the same code and a message naming the problem. Nothing
 * here calls exit or abort, whatever the input.
 */
#ifndef HRIRDB_H
#define HRIRDB_H

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

/* The library's entry points: the only symbols its shared library exports
 * (built with -fvisibility=hidden; the Python binding opens it with ctypes). */
#if defined(_WIN32) && defined(HRIRDB_SHARED)
#define HRIRDB_API __declspec(dllexport)
#elif defined(_WIN32)
#define HRIRDB_API
#else
#define HRIRDB_API __attribute__((visibility("default")))
#endif

#define HRIRDB_FORMAT_VERSION 1u
#define HRIRDB_KMAX 4 /* the samples a blended look-up mixes (hrirdb_neighbours' columns) */

typedef enum hrirdb_status {
    HRIRDB_OK = 0,
    HRIRDB_EINVAL = 1,     /* a parameter or input value is out of range      */
    HRIRDB_ENOMEM = 2,     /* an allocation failed                            */
    HRIRDB_EIO = 3,        /* the operating system refused a file operation   */
    HRIRDB_EFORMAT = 4,    /* not an HRIR-DB file, or a corrupt one           */
    HRIRDB_EVERSION = 5,   /* an HRIR-DB file of another format version       */
    HRIRDB_EENDIAN = 6,    /* an HRIR-DB file written with the other byte order */
    HRIRDB_ETRUNCATED = 7, /* the file is shorter than its header says        */
    HRIRDB_ECHECKSUM = 8,  /* the payload does not match its checksum         */
    HRIRDB_ECANCELLED = 9, /* the progress callback asked to stop             */
    HRIRDB_ESTATE = 10,    /* the handle is not in a state for this call      */
    HRIRDB_ENOTDB = 11     /* not an HRIR-DB file at all (magic, size)        */
} hrirdb_status;

typedef struct hrirdb_error {
    int code;             /* an hrirdb_status */
    char message[256];
} hrirdb_error;

/* Build parameters. Every field is stored in the file header. */
typedef struct hrirdb_params {
    uint32_t grid;           /* G: density grid is G x G over (s, t), 2..256        */
    uint32_t pixels;         /* P: pixels per record, 1..256                        */
    uint32_t samples;        /* random sectors, 1..1<<20                            */
    uint32_t view_bins;      /* V: view azimuth bins over [0, 2pi), 1..720          */
    uint32_t light_bins;     /* L: light azimuth bins over [0, 2pi), 1..720         */
    uint32_t max_strands;    /* strands per sample drawn from 0..max, 0..256        */
    uint64_t seed;           /* the same seed gives bit-identical records           */
    double sigma_min;        /* strand Gaussian width range, sector units, (0, 1]   */
    double sigma_max;
    double c_alpha;          /* opacity per unit density per grid step (eq. 5)      */
    double k_diffuse;        /* Phong diffuse weight of re(h)                       */
    double k_specular;       /* Phong specular weight of re(h)                      */
    double phong_exponent;   /* Phong exponent of re(h), 0..1e4                     */
    double epsilon;          /* early stop once alpha >= 1 - epsilon, (0, 0.5)      */
    double smooth_ratio;     /* 1-D smoothing width / strand width (paper 1.5; 6)   */
} hrirdb_params;

/* The defaults: a DB of about 16 MiB that builds in seconds on two cores. */
HRIRDB_API void hrirdb_params_default(hrirdb_params *p);

/* Check every field; HRIRDB_EINVAL with the field's name when one is off. */
HRIRDB_API int hrirdb_params_check(const hrirdb_params *p, hrirdb_error *err);

typedef struct hrirdb hrirdb;

/* Validate `p` and allocate an empty DB (records not yet traced). */
HRIRDB_API int hrirdb_new(const hrirdb_params *p, hrirdb **out, hrirdb_error *err);

/* Progress: called from the calling thread between chunks of work with the
 * number of samples done and the total. Return nonzero to cancel. */
typedef int (*hrirdb_progress_fn)(uint64_t done, uint64_t total, void *user);

/* Trace every record of a DB made by hrirdb_new on `threads` threads
 * (0: all cores). The records are bit-identical for a seed whatever the
 * thread count. On cancel returns HRIRDB_ECANCELLED and the DB stays unbuilt. */
HRIRDB_API int hrirdb_build(hrirdb *db, int threads, hrirdb_progress_fn progress,
                 void *user, hrirdb_error *err);

/* Read a file written by hrirdb_save into memory the DB owns; header, sizes
 * and checksum verified. Later changes to the file do not reach the DB. Only
 * regular files (a FIFO or a device is refused, never waited on). */
HRIRDB_API int hrirdb_load(const char *path, hrirdb **out, hrirdb_error *err);

/* The same from a file image in memory (copied; the caller keeps `data`). */
HRIRDB_API int hrirdb_load_memory(const void *data, size_t size, hrirdb **out, hrirdb_error *err);

/* Write to a unique "<path>.tmp-<pid>-XXXXXX" beside it, fsync, then rename
 * over `path`: readers see the old file or the new one, never a part. */
HRIRDB_API int hrirdb_save(const hrirdb *db, const char *path, hrirdb_error *err);

/* Free a DB (NULL is fine). */
HRIRDB_API void hrirdb_release(hrirdb *db);

HRIRDB_API int hrirdb_is_built(const hrirdb *db);
HRIRDB_API const hrirdb_params *hrirdb_get_params(const hrirdb *db);
/* samples x 3 floats: tau = (mean density, centroid s, centroid t). */
HRIRDB_API const float *hrirdb_features(const hrirdb *db);
/* 3 floats: the per-axis weights of the feature distance used by look-ups. */
HRIRDB_API const float *hrirdb_feature_weights(const hrirdb *db);
/* samples floats: the mean strand width of each sample (0: empty). */
HRIRDB_API const float *hrirdb_sigma(const hrirdb *db);
/* samples x view_bins x light_bins x (e[P], alpha[P]) floats. */
HRIRDB_API const float *hrirdb_records(const hrirdb *db);
HRIRDB_API uint64_t hrirdb_checksum(const hrirdb *db);
/* Bytes of the file that valid parameters `p` make (header and payload). */
HRIRDB_API size_t hrirdb_file_bytes(const hrirdb_params *p);

typedef enum hrirdb_lookup_mode {
    HRIRDB_LOOKUP_NEAREST = 0, /* nearest sample, nearest angle bins            */
    HRIRDB_LOOKUP_BLEND = 1    /* 4 nearest samples (inverse square distance) x
                                  bilinear in the two angles                    */
} hrirdb_lookup_mode;

/* For n queries: the index of the sample whose weighted tau is nearest
 * (ties to the lower index), on `threads` threads (0: all cores). tau is n x 3. */
HRIRDB_API int hrirdb_nearest(const hrirdb *db, size_t n, const float *tau, int threads,
                   int64_t *out_index, hrirdb_error *err);

/* For n queries (tau n x 3, phi_v n, phi_l n, radians, any finite value):
 * the record, into out_e and out_alpha (n x P each). */
HRIRDB_API int hrirdb_lookup(const hrirdb *db, size_t n, const float *tau,
                  const float *phi_v, const float *phi_l, int mode, int threads,
                  float *out_e, float *out_alpha, hrirdb_error *err);

/* For n queries (tau n x 3): the k = min(4, samples) nearest samples of each
 * (out_ids n x 4, then -1) and their blend weights (inverse square distance,
 * summing to 1; 0 for unused slots). Hair that does not change keeps its tau,
 * so these are found once and blended under many angles by hrirdb_blend. */
HRIRDB_API int hrirdb_neighbours(const hrirdb *db, size_t n, const float *tau, int threads,
                      int64_t *out_ids, double *out_weights, hrirdb_error *err);

/* Records blended from neighbours as hrirdb_neighbours gives them, bilinear in
 * both angles: hrirdb_neighbours then hrirdb_blend gives exactly what
 * hrirdb_lookup(HRIRDB_LOOKUP_BLEND) gives. Ids outside the DB, weights outside
 * [0, 1] and non-finite angles are refused. */
HRIRDB_API int hrirdb_blend(const hrirdb *db, size_t n, const int64_t *ids, const double *weights,
                 const float *phi_v, const float *phi_l, int threads, float *out_e,
                 float *out_alpha, hrirdb_error *err);

/* Sample `index` of the DB's random sectors: density grid (G x G doubles,
 * row t, column s), the mean strand width (0 when the sector is empty), tau. */
HRIRDB_API int hrirdb_sample(const hrirdb_params *p, uint32_t index, double *density,
                  double *sigma_mean, float tau[3], hrirdb_error *err);

/* tau of any G x G density grid (NOTES §4). */
HRIRDB_API int hrirdb_features_of(uint32_t grid, const double *density, float tau[3],
                       hrirdb_error *err);

/* One record of any G x G density grid (NOTES §5, eq. 5) into e[P], alpha[P]. */
HRIRDB_API int hrirdb_trace(const hrirdb_params *p, const double *density,
                 double sigma_mean, double phi_v, double phi_l, float *out_e,
                 float *out_alpha, hrirdb_error *err);

/* Ray steps of the last build, counted per record: a view is marched once
 * for all its light bins but counted once for each (for throughput figures
 * comparable with a tracer that marches every record). */
HRIRDB_API uint64_t hrirdb_build_steps(const hrirdb *db);

/* For a binding that mirrors the structs (abi.c): the offset of `field` in the
 * struct named `type`, its size for field "", (size_t)-1 for a name not known;
 * and a named constant of these headers (1, or 0 for a name not known). */
HRIRDB_API size_t hrirdb_abi_offset(const char *type, const char *field);
HRIRDB_API int hrirdb_abi_constant(const char *name, long long *value);

#ifdef __cplusplus
}
#endif
#endif
