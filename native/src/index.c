/* index.c — the look-up of records by (tau, phi_v, phi_l) (NOTES §4, §6).
 *
 * tau is found in an implicit k-d tree over the weighted features: the node of
 * a range [lo, hi) is its middle element, split on the axis of widest spread.
 * Nearest queries are exact and break ties toward the lower sample index, so
 * they equal a brute-force search. Angles index a uniform grid of bins. */
#include "internal.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#define LEAF 16
#define KMAX HRIRDB_KMAX
#define PREFETCH_AHEAD 2 /* records whose memory is asked for while one is blended */

typedef struct tree {
    const double *xyz[3]; /* the weighted points in kd order, one array per axis */
    const uint32_t *id; /* sample index of each point */
    const uint8_t *axis;
} tree;

static int less_on(const double *pts, const uint32_t *ids, uint32_t a, uint32_t b, int ax)
{
    const double x = pts[3 * a + ax], y = pts[3 * b + ax];
    return x < y || (x == y && ids[a] < ids[b]);
}

static void swap_at(double *pts, uint32_t *ids, uint32_t a, uint32_t b)
{
    double t[3];
    memcpy(t, pts + 3 * a, sizeof t);
    memcpy(pts + 3 * a, pts + 3 * b, sizeof t);
    memcpy(pts + 3 * b, t, sizeof t);
    uint32_t i = ids[a];
    ids[a] = ids[b];
    ids[b] = i;
}

/* Quickselect: put the k-th smallest on axis ax at k, smaller before it. */
static void select_kth(double *pts, uint32_t *ids, uint32_t lo, uint32_t hi, uint32_t k,
                       int ax)
{
    while (hi - lo > 1) {
        swap_at(pts, ids, (lo + hi) / 2, hi - 1); /* middle as pivot */
        uint32_t store = lo;
        for (uint32_t i = lo; i + 1 < hi; ++i)
            if (less_on(pts, ids, i, hi - 1, ax))
                swap_at(pts, ids, i, store++);
        swap_at(pts, ids, store, hi - 1);
        if (store == k)
            return;
        if (k < store)
            hi = store;
        else
            lo = store + 1;
    }
}

static void build_range(double *pts, uint32_t *ids, uint8_t *axis, uint32_t lo, uint32_t hi)
{
    if (hi - lo <= LEAF)
        return;
    double mn[3] = {INFINITY, INFINITY, INFINITY}, mx[3] = {-INFINITY, -INFINITY, -INFINITY};
    for (uint32_t i = lo; i < hi; ++i)
        for (int a = 0; a < 3; ++a) {
            const double v = pts[3 * i + a];
            mn[a] = v < mn[a] ? v : mn[a];
            mx[a] = v > mx[a] ? v : mx[a];
        }
    int ax = 0;
    for (int a = 1; a < 3; ++a)
        if (mx[a] - mn[a] > mx[ax] - mn[ax])
            ax = a;
    const uint32_t mid = lo + (hi - lo) / 2;
    select_kth(pts, ids, lo, hi, mid, ax);
    axis[mid] = (uint8_t)ax;
    build_range(pts, ids, axis, lo, mid);
    build_range(pts, ids, axis, mid + 1, hi);
}

/* Whether n floats are the same bits: a loop the compiler vectorizes (memcmp
 * here became Zig's byte-by-byte bcmp, half of a DB load's time). */
static int same_bits(const float *a, const float *b, size_t n)
{
    uint32_t differ = 0;
    for (size_t i = 0; i < n; ++i) {
        uint32_t x, y;
        memcpy(&x, a + i, sizeof x);
        memcpy(&y, b + i, sizeof y);
        differ |= x ^ y;
    }
    return differ == 0;
}

/* Whether every record's alpha is the same in all its view's light bins (as the
 * tracer makes them, eq. 5): then a look-up blends alpha from one light bin. */
static int alpha_per_view(const hrirdb *db)
{
    const hrirdb_params *p = &db->header->params;
    const size_t P = p->pixels, rec = 2 * P, L = p->light_bins;
    for (size_t sv = 0; sv < (size_t)p->samples * p->view_bins; ++sv) {
        const float *first = db->records + sv * L * rec + P;
        for (size_t l = 1; l < L; ++l)
            if (!same_bits(first, first + l * rec, P))
                return 0;
    }
    return 1;
}

int hrirdb_index_build(hrirdb *db)
{
    db->alpha_per_view = alpha_per_view(db);
    const uint32_t S = db->header->params.samples;
    double *pts = malloc(sizeof(double) * 3 * S);
    uint32_t *ids = malloc(sizeof(uint32_t) * S);
    uint8_t *axis = calloc(S, 1);
    if (!pts || !ids || !axis) {
        free(pts);
        free(ids);
        free(axis);
        return HRIRDB_ENOMEM;
    }
    for (uint32_t i = 0; i < S; ++i) {
        ids[i] = i;
        for (int a = 0; a < 3; ++a)
            pts[3 * i + a] = (double)db->features[3 * i + a] * (double)db->weights[a];
    }
    build_range(pts, ids, axis, 0, S);
    double *soa = malloc(sizeof(double) * 3 * S); /* per-axis arrays: leaf scans vectorize */
    if (!soa) {
        free(pts);
        free(ids);
        free(axis);
        return HRIRDB_ENOMEM;
    }
    for (uint32_t i = 0; i < S; ++i)
        for (int a = 0; a < 3; ++a)
            soa[(size_t)a * S + i] = pts[3 * i + a];
    free(pts);
    db->kd_points = soa;
    db->kd_perm = ids;
    db->kd_axis = axis;
    return HRIRDB_OK;
}

void hrirdb_index_free(hrirdb *db)
{
    free(db->kd_points);
    free(db->kd_perm);
    free(db->kd_axis);
    db->kd_points = NULL;
    db->kd_perm = NULL;
    db->kd_axis = NULL;
}

typedef struct best {
    int k, n;
    double d[KMAX];
    uint32_t id[KMAX];
} best;

static inline double worst(const best *b) { return b->n < b->k ? INFINITY : b->d[b->n - 1]; }

static void insert(best *b, double d, uint32_t id)
{
    if (b->n == b->k && d == b->d[b->n - 1] && id > b->id[b->n - 1])
        return;
    int at = b->n < b->k ? b->n++ : b->n - 1;
    while (at > 0 && (b->d[at - 1] > d || (b->d[at - 1] == d && b->id[at - 1] > id))) {
        b->d[at] = b->d[at - 1];
        b->id[at] = b->id[at - 1];
        --at;
    }
    b->d[at] = d;
    b->id[at] = id;
}

/* Most candidates are farther than the k-th best: reject those inline. */
static inline void offer(best *b, double d, uint32_t id)
{
    if (d <= worst(b))
        insert(b, d, id);
}

static inline double dist2(const tree *t, uint32_t i, const double q[3])
{
    const double a = t->xyz[0][i] - q[0], b = t->xyz[1][i] - q[1], c = t->xyz[2][i] - q[2];
    return a * a + b * b + c * c;
}

/* Depth-first search with an explicit stack. Each pending range carries the
 * per-axis offsets from q to its cell and their squared sum (incremental
 * distance, Arya & Mount), a lower bound of any distance inside; a range is
 * skipped only when that bound exceeds the k-th best, so ties are still seen. */
typedef struct pending {
    uint32_t lo, hi;
    double off[3];
    double bound;
} pending;

static void search(const tree *t, uint32_t n, const double q[3], best *b)
{
    /* holds at most one pending sibling per tree level: at most 1 << 20 samples
     * in leaves of 16 make 17 levels, far below 128 */
    pending stack[128];
    int sp = 0;
    stack[sp++] = (pending){0, n, {0.0, 0.0, 0.0}, 0.0};
    while (sp) {
        pending cur = stack[--sp];
        if (cur.bound > worst(b))
            continue;
        while (cur.hi - cur.lo > LEAF) {
            const uint32_t mid = cur.lo + (cur.hi - cur.lo) / 2;
            const int ax = t->axis[mid];
            const double diff = q[ax] - t->xyz[ax][mid];
            offer(b, dist2(t, mid, q), t->id[mid]);
            pending far = cur;
            far.bound = cur.bound - cur.off[ax] * cur.off[ax] + diff * diff;
            far.off[ax] = diff;
            if (diff < 0.0) {
                far.lo = mid + 1;
                cur.hi = mid;
            } else {
                far.hi = mid;
                cur.lo = mid + 1;
            }
            if (far.bound <= worst(b) && far.hi > far.lo && sp < 128)
                stack[sp++] = far;
        }
        double d[LEAF];
        const uint32_t m = cur.hi - cur.lo;
        for (uint32_t i = 0; i < m; ++i)
            d[i] = dist2(t, cur.lo + i, q);
        for (uint32_t i = 0; i < m; ++i)
            offer(b, d[i], t->id[cur.lo + i]);
    }
}

static void knn(const hrirdb *db, const float *tau, best *b)
{
    const uint32_t S = db->header->params.samples;
    const double *soa = db->kd_points;
    const tree t = {{soa, soa + S, soa + 2 * (size_t)S}, db->kd_perm, db->kd_axis};
    double q[3];
    for (int a = 0; a < 3; ++a)
        q[a] = (double)tau[a] * (double)db->weights[a];
    b->n = 0;
    search(&t, S, q, b);
}

static int check_queries(const hrirdb *db, size_t n, const float *tau, const float *phi_v,
                         const float *phi_l, hrirdb_error *err)
{
    if (!db || !db->built)
        return hrirdb_fail(err, HRIRDB_ESTATE, "the DB is not built");
    if (n && !tau)
        return hrirdb_fail(err, HRIRDB_EINVAL, "tau is NULL");
    for (size_t i = 0; i < n; ++i) {
        if (!isfinite(tau[3 * i]) || !isfinite(tau[3 * i + 1]) || !isfinite(tau[3 * i + 2]))
            return hrirdb_fail(err, HRIRDB_EINVAL, "tau of query %zu is not finite", i);
        if (phi_v && (!isfinite(phi_v[i]) || !isfinite(phi_l[i])))
            return hrirdb_fail(err, HRIRDB_EINVAL, "an angle of query %zu is not finite", i);
    }
    return HRIRDB_OK;
}

typedef struct nearest_ctx {
    const hrirdb *db;
    const float *tau;
    int64_t *out;
} nearest_ctx;

static int nearest_chunk(uint64_t begin, uint64_t end, void *arg, int worker)
{
    (void)worker;
    const nearest_ctx *c = arg;
    best b = {1, 0, {0}, {0}};
    for (uint64_t i = begin; i < end; ++i) {
        knn(c->db, c->tau + 3 * i, &b);
        c->out[i] = b.id[0];
    }
    return HRIRDB_OK;
}

int hrirdb_nearest(const hrirdb *db, size_t n, const float *tau, int threads,
                   int64_t *out_index, hrirdb_error *err)
{
    int rc = check_queries(db, n, tau, NULL, NULL, err);
    if (rc)
        return rc;
    if (n && !out_index)
        return hrirdb_fail(err, HRIRDB_EINVAL, "out_index is NULL");
    nearest_ctx c = {db, tau, out_index};
    if (threads == 1 || n < 4096)
        return nearest_chunk(0, n, &c, 0);
    return hrirdb_parallel(n, 2048, threads, nearest_chunk, &c, NULL, NULL);
}

/* fmod(phi, 2 pi), out of line: a call the compiler cannot make for every
 * angle and then choose (it did, for both of a look-up's angles). */
static __attribute__((noinline, cold)) double whole_turns_off(double phi)
{
    return fmod(phi, HRIRDB_TWO_PI);
}

/* phi in radians to a position in [0, bins) on the bin grid (bin b at 2 pi b / bins). */
static double bin_position(float phi, uint32_t bins)
{
    double u = (double)phi;
    if (!(fabs(u) < HRIRDB_TWO_PI)) /* rare: fmod's own value */
        u = whole_turns_off(u);
    if (u < 0.0)
        u += HRIRDB_TWO_PI;
    double x = u * bins / HRIRDB_TWO_PI;
    return x >= bins ? x - bins : x;
}

/* The k x 2 x 2 records a blended look-up mixes and their weights: the k
 * samples' weights ws times bilinear weights in both angles. Returns their count. */
void hrirdb_record_corners(const hrirdb *db, int k, const uint32_t *ids, const double *ws, float phi_v, float phi_l,
                           hrirdb_corners *c)
{
    const hrirdb_params *p = &db->header->params;
    const uint32_t V = p->view_bins, L = p->light_bins;
    const size_t rec = 2u * p->pixels;
    const double xv = bin_position(phi_v, V), xl = bin_position(phi_l, L);
    uint32_t v0 = (uint32_t)xv, l0 = (uint32_t)xl; /* bin_position is in [0, bins) */
    v0 = v0 < V ? v0 : v0 - V, l0 = l0 < L ? l0 : l0 - L;
    const double fv = xv - (double)(uint32_t)xv, fl = xl - (double)(uint32_t)xl; /* floor: xv, xl >= 0 */
    const uint32_t bv[2] = {v0, v0 + 1 < V ? v0 + 1 : 0}, bl[2] = {l0, l0 + 1 < L ? l0 + 1 : 0};
    /* one bin around the circle: both neighbours are that bin, whose weights sum to 1 */
    const double wv[2] = {V > 1 ? 1.0 - fv : 1.0, fv}, wl[2] = {L > 1 ? 1.0 - fl : 1.0, fl};
    const int nx = V > 1 ? 2 : 1, ny = L > 1 ? 2 : 1;
    if (nx == 2 && ny == 2 && db->alpha_per_view) { /* the usual case, unrolled: the same products and pointers */
        for (int s = 0; s < k; ++s) {
            const float *sample = db->records + (size_t)ids[s] * V * L * rec;
            for (int x = 0; x < 2; ++x) {
                const double wx = ws[s] * wv[x];
                const float *row = sample + (size_t)bv[x] * L * rec;
                c->w[4 * s + 2 * x] = wx * wl[0], c->w[4 * s + 2 * x + 1] = wx * wl[1];
                c->r[4 * s + 2 * x] = row + (size_t)bl[0] * rec, c->r[4 * s + 2 * x + 1] = row + (size_t)bl[1] * rec;
                c->wa[2 * s + x] = wx, c->ra[2 * s + x] = c->r[4 * s + 2 * x];
            }
        }
        c->m = 4 * k, c->ma = 2 * k;
        return;
    }
    int m = 0, ma = 0;
    for (int s = 0; s < k; ++s)
        for (int x = 0; x < nx; ++x) {
            for (int y = 0; y < ny; ++y, ++m) {
                c->w[m] = ws[s] * wv[x] * wl[y];
                c->r[m] = db->records + (((size_t)ids[s] * V + bv[x]) * L + bl[y]) * rec;
            }
            if (db->alpha_per_view) {
                c->wa[ma] = ws[s] * wv[x];
                c->ra[ma++] = c->r[m - ny];
            }
        }
    c->m = m;
    if (!db->alpha_per_view) {
        memcpy(c->wa, c->w, sizeof(double) * m);
        memcpy(c->ra, c->r, sizeof(c->r[0]) * m);
        ma = m;
    }
    c->ma = ma;
}

void hrirdb_prefetch_corners(const hrirdb *db, const hrirdb_corners *c)
{
    const size_t P = db->header->params.pixels;
    const int m = c->m, ma = c->ma;
    if (P <= 16) { /* a record's e, and its α, in one line each (the default DB's): one ask a part. As
                    * two loops over the lines this was a fifth of the update's instructions (callgrind) */
        for (int q = 0; q < m; ++q)
            __builtin_prefetch(c->r[q]);
        for (int q = 0; q < ma; ++q)
            __builtin_prefetch(c->ra[q] + P);
        return;
    }
    for (int q = 0; q < m; ++q)
        for (size_t line = 0; line < P; line += 16)
            __builtin_prefetch(c->r[q] + line);
    for (int q = 0; q < ma; ++q)
        for (size_t line = 0; line < P; line += 16)
            __builtin_prefetch(c->ra[q] + P + line);
}

/* Weighted sums of n records' `count` floats from `offset`, sixteen at a time
 * in float32 registers, in record order (so any lane width gives the same
 * sums: no FMA, no reordering; weights summing to 1 keep float32's relative
 * error near 1e-6, far under a record's own). */
static inline __attribute__((always_inline)) void weighted_sum(const float *const *r, const double *w, int n,
                                                               size_t offset, size_t count, float *out)
{
    float wf[4 * KMAX];
    for (int q = 0; q < n; ++q)
        wf[q] = (float)w[q];
    size_t j = 0;
    for (; j + 16 <= count; j += 16) {
        float t[16] = {0};
        for (int q = 0; q < n; ++q)
            for (int i = 0; i < 16; ++i)
                t[i] += wf[q] * r[q][offset + j + i];
        memcpy(out + j, t, sizeof t);
    }
    for (; j < count; ++j) {
        float t = 0;
        for (int q = 0; q < n; ++q)
            t += wf[q] * r[q][offset + j];
        out[j] = t;
    }
}

/* alpha from its records (clamped to 1). */
static inline __attribute__((always_inline)) void alpha_body(const hrirdb *db, const hrirdb_corners *c, float *oa)
{
    const uint32_t P = db->header->params.pixels;
    weighted_sum(c->ra, c->wa, c->ma, P, P, oa);
    for (uint32_t i = 0; i < P; ++i)
        oa[i] = oa[i] > 1.0f ? 1.0f : oa[i];
}

/* e from its records, alpha from its own (clamped to 1). */
static inline __attribute__((always_inline)) void blend_body(const hrirdb *db, const hrirdb_corners *c, float *oe,
                                                             float *oa)
{
    weighted_sum(c->r, c->w, c->m, 0, db->header->params.pixels, oe);
    alpha_body(db, c, oa);
}

/* On x86-64 an AVX2 copy of the same arithmetic (no FMA: the same bits),
 * chosen once by cpuid, with every compiler and operating system: gcc's
 * target_clones needed glibc's ifuncs, and Zig's clang resolved them to the
 * default copy. */
#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__)) && !defined(HRIRDB_FUZZING)
#include <cpuid.h>
#include <stdatomic.h>

static __attribute__((target("avx2"))) void blend_avx2(const hrirdb *db, const hrirdb_corners *c, float *oe,
                                                      float *oa)
{
    blend_body(db, c, oe, oa);
}

static __attribute__((target("avx2"))) void alpha_avx2(const hrirdb *db, const hrirdb_corners *c, float *oa)
{
    alpha_body(db, c, oa);
}

static int cpu_has_avx2(void)
{
    unsigned a, b, c, d;
    if (!__get_cpuid(1, &a, &b, &c, &d) || !(c & bit_OSXSAVE) || !(c & bit_AVX))
        return 0;
    unsigned lo, hi;
    __asm__ volatile("xgetbv" : "=a"(lo), "=d"(hi) : "c"(0)); /* the OS saves the YMM registers */
    (void)hi;
    if ((lo & 6u) != 6u || !__get_cpuid_count(7, 0, &a, &b, &c, &d))
        return 0;
    return (b & bit_AVX2) != 0;
}

static int use_avx2(void)
{
    static atomic_int avx2 = -1; /* -1 not asked yet; every thread finds the same answer */
    int has = atomic_load_explicit(&avx2, memory_order_relaxed);
    if (has < 0)
        atomic_store_explicit(&avx2, has = cpu_has_avx2(), memory_order_relaxed);
    return has;
}

void hrirdb_blend_corners(const hrirdb *db, const hrirdb_corners *c, float *oe, float *oa)
{
    if (use_avx2())
        blend_avx2(db, c, oe, oa);
    else
        blend_body(db, c, oe, oa);
}

void hrirdb_blend_alpha(const hrirdb *db, const hrirdb_corners *c, float *oa)
{
    if (use_avx2())
        alpha_avx2(db, c, oa);
    else
        alpha_body(db, c, oa);
}
#else
void hrirdb_blend_corners(const hrirdb *db, const hrirdb_corners *c, float *oe, float *oa)
{
    blend_body(db, c, oe, oa);
}

void hrirdb_blend_alpha(const hrirdb *db, const hrirdb_corners *c, float *oa)
{
    alpha_body(db, c, oa);
}
#endif

void hrirdb_blend_record(const hrirdb *db, int k, const uint32_t *ids, const double *ws, float phi_v,
                         float phi_l, float *oe, float *oa)
{
    hrirdb_corners c;
    hrirdb_record_corners(db, k, ids, ws, phi_v, phi_l, &c);
    hrirdb_blend_corners(db, &c, oe, oa);
}

void hrirdb_blend_record_alpha(const hrirdb *db, int k, const uint32_t *ids, const double *ws, float phi_v,
                               float phi_l, float *oa)
{
    hrirdb_corners c;
    hrirdb_record_corners(db, k, ids, ws, phi_v, phi_l, &c);
    hrirdb_blend_alpha(db, &c, oa);
}

void hrirdb_prefetch_alpha(const hrirdb *db, const hrirdb_corners *c)
{
    const size_t P = db->header->params.pixels;
    for (int q = 0; q < c->ma; ++q)
        for (size_t line = 0; line < P; line += 16)
            __builtin_prefetch(c->ra[q] + P + line);
}

void hrirdb_prefetch_record(const hrirdb *db, int k, const uint32_t *ids, const double *ws, float phi_v, float phi_l)
{
    hrirdb_corners c;
    hrirdb_record_corners(db, k, ids, ws, phi_v, phi_l, &c);
    hrirdb_prefetch_corners(db, &c);
}

/* The blend weights of a k-nearest result: inverse square distance, normalized. */
static void blend_weights(const best *b, double *w)
{
    double total = 0.0;
    for (int s = 0; s < b->n; ++s)
        total += (w[s] = 1.0 / (b->d[s] + 1e-12));
    for (int s = 0; s < b->n; ++s)
        w[s] /= total;
}

static int blend_k(const hrirdb *db)
{
    const uint32_t S = db->header->params.samples;
    return S < KMAX ? (int)S : KMAX;
}

typedef struct lookup_ctx {
    const hrirdb *db;
    const float *tau, *phi_v, *phi_l;
    int mode;
    float *out_e, *out_a;
} lookup_ctx;

static int lookup_chunk(uint64_t begin, uint64_t end, void *arg, int worker)
{
    (void)worker;
    const lookup_ctx *c = arg;
    const hrirdb_params *p = &c->db->header->params;
    const uint32_t P = p->pixels, V = p->view_bins, L = p->light_bins;
    const size_t rec = 2u * P;
    const int k = c->mode == HRIRDB_LOOKUP_BLEND ? blend_k(c->db) : 1;
    for (uint64_t i = begin; i < end; ++i) {
        best b = {k, 0, {0}, {0}};
        knn(c->db, c->tau + 3 * i, &b);
        float *oe = c->out_e + i * P, *oa = c->out_a + i * P;
        if (c->mode != HRIRDB_LOOKUP_BLEND) {
            const double xv = bin_position(c->phi_v[i], V), xl = bin_position(c->phi_l[i], L);
            const uint32_t bv = (uint32_t)floor(xv + 0.5) % V, bl = (uint32_t)floor(xl + 0.5) % L;
            const float *r = c->db->records + (((size_t)b.id[0] * V + bv) * L + bl) * rec;
            memcpy(oe, r, sizeof(float) * P);
            memcpy(oa, r + P, sizeof(float) * P);
            continue;
        }
        double w[KMAX];
        blend_weights(&b, w);
        hrirdb_blend_record(c->db, b.n, b.id, w, c->phi_v[i], c->phi_l[i], oe, oa);
    }
    return HRIRDB_OK;
}

typedef struct neighbours_ctx {
    const hrirdb *db;
    const float *tau;
    int64_t *ids;
    double *weights;
} neighbours_ctx;

static int neighbours_chunk(uint64_t begin, uint64_t end, void *arg, int worker)
{
    (void)worker;
    const neighbours_ctx *c = arg;
    const int k = blend_k(c->db);
    for (uint64_t i = begin; i < end; ++i) {
        best b = {k, 0, {0}, {0}};
        knn(c->db, c->tau + 3 * i, &b);
        double w[KMAX];
        blend_weights(&b, w);
        for (int s = 0; s < KMAX; ++s) {
            c->ids[KMAX * i + s] = s < b.n ? (int64_t)b.id[s] : -1;
            c->weights[KMAX * i + s] = s < b.n ? w[s] : 0.0;
        }
    }
    return HRIRDB_OK;
}

int hrirdb_neighbours(const hrirdb *db, size_t n, const float *tau, int threads,
                      int64_t *out_ids, double *out_weights, hrirdb_error *err)
{
    int rc = check_queries(db, n, tau, NULL, NULL, err);
    if (rc)
        return rc;
    if (n && (!out_ids || !out_weights))
        return hrirdb_fail(err, HRIRDB_EINVAL, "an output buffer is NULL");
    neighbours_ctx c = {db, tau, out_ids, out_weights};
    if (threads == 1 || n < 4096)
        return neighbours_chunk(0, n, &c, 0);
    return hrirdb_parallel(n, 1024, threads, neighbours_chunk, &c, NULL, NULL);
}

int hrirdb_query_neighbours(const hrirdb *db, const int64_t *ids, const double *ws, uint32_t *out)
{
    const int64_t samples = db->header->params.samples;
    int k = 0;
    while (k < KMAX && ids[k] >= 0) {
        if (ids[k] >= samples || !(ws[k] >= 0.0 && ws[k] <= 1.0))
            return 0;
        out[k] = (uint32_t)ids[k];
        ++k;
    }
    for (int s = k; s < KMAX; ++s)
        if (ids[s] != -1 || ws[s] != 0.0)
            return 0;
    return k;
}

int hrirdb_query_neighbours32(const hrirdb *db, const int32_t *ids, const double *ws, uint32_t *out)
{
    int64_t wide[KMAX];
    for (int k = 0; k < KMAX; ++k)
        wide[k] = ids[k];
    return hrirdb_query_neighbours(db, wide, ws, out);
}

typedef struct blend_ctx {
    const hrirdb *db;
    const int64_t *ids;
    const double *weights;
    const float *phi_v, *phi_l;
    float *out_e, *out_a;
} blend_ctx;

static int blend_chunk(uint64_t begin, uint64_t end, void *arg, int worker)
{
    (void)worker;
    const blend_ctx *c = arg;
    const uint32_t P = c->db->header->params.pixels;
    for (uint64_t i = begin; i < end; ++i) {
        uint32_t ids[KMAX];
        if (i + PREFETCH_AHEAD < end) {
            const uint64_t n = i + PREFETCH_AHEAD;
            const int k = hrirdb_query_neighbours(c->db, c->ids + KMAX * n, c->weights + KMAX * n, ids);
            hrirdb_prefetch_record(c->db, k, ids, c->weights + KMAX * n, c->phi_v[n], c->phi_l[n]);
        }
        const int k = hrirdb_query_neighbours(c->db, c->ids + KMAX * i, c->weights + KMAX * i, ids);
        hrirdb_blend_record(c->db, k, ids, c->weights + KMAX * i, c->phi_v[i], c->phi_l[i],
                  c->out_e + i * P, c->out_a + i * P);
    }
    return HRIRDB_OK;
}

int hrirdb_blend(const hrirdb *db, size_t n, const int64_t *ids, const double *weights,
                 const float *phi_v, const float *phi_l, int threads, float *out_e,
                 float *out_alpha, hrirdb_error *err)
{
    if (!db || !db->built)
        return hrirdb_fail(err, HRIRDB_ESTATE, "the DB is not built");
    if (n && (!ids || !weights || !phi_v || !phi_l || !out_e || !out_alpha))
        return hrirdb_fail(err, HRIRDB_EINVAL, "an input or output buffer is NULL");
    const int64_t S = db->header->params.samples;
    for (size_t i = 0; i < n; ++i) {
        if (!isfinite(phi_v[i]) || !isfinite(phi_l[i]))
            return hrirdb_fail(err, HRIRDB_EINVAL, "an angle of query %zu is not finite", i);
        int ended = 0, any = 0;
        for (int s = 0; s < KMAX; ++s) {
            const int64_t id = ids[KMAX * i + s];
            const double w = weights[KMAX * i + s];
            if (id < -1 || id >= S || (id == -1 && w != 0.0) || (id >= 0 && ended))
                return hrirdb_fail(err, HRIRDB_EINVAL,
                                   "neighbour %d of query %zu is %lld: not a sample of this DB "
                                   "(0..%lld, then -1 with weight 0)",
                                   s, i, (long long)id, (long long)S - 1);
            if (!isfinite(w) || w < 0.0 || w > 1.0)
                return hrirdb_fail(err, HRIRDB_EINVAL,
                                   "weight %d of query %zu is %g: not in [0, 1]", s, i, w);
            ended |= id < 0;
            any |= id >= 0;
        }
        if (!any)
            return hrirdb_fail(err, HRIRDB_EINVAL, "query %zu has no neighbour", i);
    }
    blend_ctx c = {db, ids, weights, phi_v, phi_l, out_e, out_alpha};
    if (threads == 1 || n < 4096)
        return blend_chunk(0, n, &c, 0);
    return hrirdb_parallel(n, 1024, threads, blend_chunk, &c, NULL, NULL);
}

int hrirdb_lookup(const hrirdb *db, size_t n, const float *tau, const float *phi_v,
                  const float *phi_l, int mode, int threads, float *out_e, float *out_alpha,
                  hrirdb_error *err)
{
    if (n && (!phi_v || !phi_l || !out_e || !out_alpha))
        return hrirdb_fail(err, HRIRDB_EINVAL, "an angle or output buffer is NULL");
    int rc = check_queries(db, n, tau, phi_v, phi_l, err);
    if (rc)
        return rc;
    if (mode != HRIRDB_LOOKUP_NEAREST && mode != HRIRDB_LOOKUP_BLEND)
        return hrirdb_fail(err, HRIRDB_EINVAL, "mode = %d is not a look-up mode", mode);
    lookup_ctx c = {db, tau, phi_v, phi_l, mode, out_e, out_alpha};
    if (threads == 1 || n < 4096)
        return lookup_chunk(0, n, &c, 0);
    return hrirdb_parallel(n, 1024, threads, lookup_chunk, &c, NULL, NULL);
}
