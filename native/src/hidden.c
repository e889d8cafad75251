/* hidden.c — rings of hair drawn front to back into a buffer of optical
 * depths (hidden.h). One thread: each ring reads what the rings before it left. */
#include "hidden.h"

#include "internal.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#define FOUR_OVER_PI 1.27323954473516268

/* One ring's footprint in the buffer: its middle, its unit direction, its half
 * length and half width (and their reciprocals), and the rows it may cover. */
typedef struct footprint {
    double mx, my, ux, uy, half_length, half_width, inv_width;
    int x0, x1, y0, y1; /* cells [x0, x1) x [y0, y1), clipped to the buffer */
} footprint;

static int clip(double v, int n)
{
    if (!(v > 0.0))
        return 0;
    return v < (double)n ? (int)v : n;
}

static footprint footprint_of(const double *r, int width, int height)
{
    footprint f;
    const double dx = r[2] - r[0], dy = r[3] - r[1], length = sqrt(dx * dx + dy * dy);
    f.mx = 0.5 * (r[0] + r[2]), f.my = 0.5 * (r[1] + r[3]);
    f.ux = length > 1e-12 ? dx / length : 1.0, f.uy = length > 1e-12 ? dy / length : 0.0;
    f.half_width = r[4], f.half_length = 0.5 * length;
    f.inv_width = r[4] > 0.0 ? 1.0 / r[4] : 0.0;
    const double ex = fabs(f.ux) * f.half_length + fabs(f.uy) * f.half_width + 1.0; /* its extent, a cell around */
    const double ey = fabs(f.uy) * f.half_length + fabs(f.ux) * f.half_width + 1.0;
    f.x0 = clip(floor(f.mx - ex), width), f.x1 = clip(ceil(f.mx + ex), width);
    f.y0 = clip(floor(f.my - ey), height), f.y1 = clip(ceil(f.my + ey), height);
    return f;
}

/* ceil and floor of |v| < 2^31 by a truncation: the baseline x86-64 has no
 * rounding instruction, and libm's calls were most of the drawing's time. */
static int iceil(double v)
{
    const int t = (int)v;
    return t + ((double)t < v);
}

static int ifloor(double v)
{
    const int t = (int)v;
    return t - ((double)t > v);
}

#define MAX_STRIPE (SATF_HIDDEN_MAX_CELLS / 8) /* rows a stripe, at most */

/* One ring's rows [y0, y1) of the buffer (at most MAX_STRIPE): the least depth
 * over the cells whose centres its footprint holds there (INFINITY if none),
 * then its own depth added to them (the chord profile at each centre). */
static double draw_rows(const footprint *f, double depth, int y0, int y1, int width, double *buffer)
{
    /* each slab's x bounds of the centres are lines in y: a + y da and b + y da (slab() per row made them) */
    double a[2], b[2], da[2];
    int flat[2]; /* a slab parallel to the rows: a test on y alone */
    const double ax[2] = {f->ux, -f->uy}, ay[2] = {f->uy, f->ux}, half[2] = {f->half_length, f->half_width};
    for (int k = 0; k < 2; ++k) {
        flat[k] = fabs(ax[k]) < 1e-9;
        const double inv = flat[k] ? 0.0 : 1.0 / ax[k], off0 = (0.5 - f->my) * ay[k];
        a[k] = (-half[k] - off0) * inv + f->mx - 0.5, b[k] = (half[k] - off0) * inv + f->mx - 0.5;
        da[k] = -ay[k] * inv;
        if (a[k] > b[k]) { /* ax < 0: the bounds swap (both move with y alike) */
            const double t = a[k];
            a[k] = b[k], b[k] = t;
        }
    }
    double least = INFINITY;
    int spans[2 * MAX_STRIPE];
    for (int y = y0; y < y1; ++y) {
        int lo = f->x0, hi = f->x1;
        for (int k = 0; k < 2; ++k) {
            if (flat[k]) {
                if (fabs((y + 0.5 - f->my) * ay[k]) > half[k])
                    hi = lo;
                continue;
            }
            double p = a[k] + y * da[k], q = b[k] + y * da[k];
            p = p > -2.0 ? (p < 1e9 ? p : 1e9) : -2.0; /* the row's cells lie in [0, 2^12): clamped for the casts */
            q = q > -2.0 ? (q < 1e9 ? q : 1e9) : -2.0;
            const int first = iceil(p), last = ifloor(q) + 1;
            lo = first > lo ? first : lo, hi = last < hi ? last : hi;
        }
        hi = hi > lo ? hi : lo;
        spans[2 * (y - y0)] = lo, spans[2 * (y - y0) + 1] = hi;
        const double *row = buffer + (size_t)y * width;
        for (int x = lo; x < hi; ++x)
            least = row[x] < least ? row[x] : least;
    }
    if (!isfinite(least))
        return least; /* no centre in it here: nothing of its own drawn */
    const double tau = depth * FOUR_OVER_PI;
    for (int y = y0; y < y1; ++y) {
        double *row = buffer + (size_t)y * width;
        const double cy = (y + 0.5 - f->my) * f->ux, step = -f->uy;
        for (int x = spans[2 * (y - y0)]; x < spans[2 * (y - y0) + 1]; ++x) {
            const double rho = (cy + (x + 0.5 - f->mx) * step) * f->inv_width, q = 1.0 - rho * rho;
            row[x] += tau * sqrt(q > 0.0 ? q : 0.0);
        }
    }
    return least;
}

/* The rings drawn in order into one stripe of rows each (a work unit): a ring
 * touches only its stripe's cells, so the stripes' least depths, their
 * minimum taken, are the whole buffer's, whatever the threads. The footprints
 * are in drawing order (read in turn, not at random). */
typedef struct draw_ctx {
    const footprint *feet;
    const double *depth;         /* per footprint: its ring's mean depth */
    const uint32_t *list, *from; /* per stripe: its rings (drawing-order indices) at list[from[st] .. from[st + 1]) */
    size_t n;
    int width, height, stripe;
    double *buffer, *least; /* least: per entry of list */
} draw_ctx;

static int draw_stripes(uint64_t begin, uint64_t end, void *arg, int worker)
{
    (void)worker;
    const draw_ctx *c = arg;
    for (uint64_t st = begin; st < end; ++st) {
        const int ys = (int)st * c->stripe, ye = ys + c->stripe < c->height ? ys + c->stripe : c->height;
        for (uint32_t j = c->from[st]; j < c->from[st + 1]; ++j) {
            const uint32_t i = c->list[j];
            const footprint *f = c->feet + i;
            const int y0 = f->y0 > ys ? f->y0 : ys, y1 = f->y1 < ye ? f->y1 : ye;
            c->least[j] = draw_rows(f, c->depth[i], y0, y1, c->width, c->buffer);
        }
    }
    return HRIRDB_OK;
}

/* The rings' values and the order, checked; 0 or the failure's code. */
static int check(const double *rings, const int64_t *order, size_t n, int width, int height, int threads,
                 const double *out, hrirdb_error *err)
{
    if (width < 1 || height < 1 || width > SATF_HIDDEN_MAX_CELLS || height > SATF_HIDDEN_MAX_CELLS)
        return hrirdb_fail(err, HRIRDB_EINVAL, "buffer %d x %d: 1 to %d cells a side", width, height,
                           SATF_HIDDEN_MAX_CELLS);
    if (threads < 0 || threads > 256)
        return hrirdb_fail(err, HRIRDB_EINVAL, "threads = %d must be 0 (one a core) to 256", threads);
    if (n && (!rings || !out))
        return hrirdb_fail(err, HRIRDB_EINVAL, "no rings or no output");
    if (n > ((size_t)1 << 30))
        return hrirdb_fail(err, HRIRDB_EINVAL, "%llu rings: at most 2^30", (unsigned long long)n);
    for (size_t i = 0; i < n; ++i) {
        const double *r = rings + i * SATF_HIDDEN_RING;
        for (int k = 0; k < SATF_HIDDEN_RING; ++k)
            if (!isfinite(r[k]) || fabs(r[k]) > 1e9)
                return hrirdb_fail(err, HRIRDB_EINVAL, "ring %llu: value %d (%g) is not finite or beyond 1e9",
                                   (unsigned long long)i, k, r[k]);
        if (r[4] < 0.0 || r[5] < 0.0)
            return hrirdb_fail(err, HRIRDB_EINVAL, "ring %llu: half width %g and depth %g must be >= 0",
                               (unsigned long long)i, r[4], r[5]);
    }
    if (!order)
        return HRIRDB_OK;
    unsigned char *seen = calloc(n ? n : 1, 1);
    if (!seen)
        return hrirdb_fail(err, HRIRDB_ENOMEM, "out of memory for %llu rings", (unsigned long long)n);
    int rc = HRIRDB_OK;
    for (size_t i = 0; !rc && i < n; ++i) {
        if (order[i] < 0 || (uint64_t)order[i] >= n || seen[order[i]])
            rc = hrirdb_fail(err, HRIRDB_EINVAL, "order[%llu] = %lld: the order must name each of the %llu rings once",
                             (unsigned long long)i, (long long)order[i], (unsigned long long)n);
        else
            seen[order[i]] = 1;
    }
    free(seen);
    return rc;
}

/* Each stripe's rings in drawing order (a ring in every stripe its rows meet):
 * from (stripes + 1) and *list (allocated here, its length in *entries). */
static int list_stripes(const footprint *feet, size_t n, int stripe, int stripes, uint32_t *from, uint32_t **list,
                        size_t *entries)
{
    *entries = 0;
    for (size_t i = 0; i < n; ++i)
        for (int st = feet[i].y0 / stripe; feet[i].y0 < feet[i].y1 && st * stripe < feet[i].y1; ++st)
            ++from[st + 1], ++*entries;
    uint32_t *fill = malloc(sizeof(uint32_t) * (size_t)stripes);
    *list = malloc(sizeof(uint32_t) * (*entries ? *entries : 1));
    if (!fill || !*list) {
        free(fill);
        return HRIRDB_ENOMEM;
    }
    for (int st = 0; st < stripes; ++st)
        from[st + 1] += from[st];
    memcpy(fill, from, sizeof(uint32_t) * (size_t)stripes);
    for (size_t i = 0; i < n; ++i)
        for (int st = feet[i].y0 / stripe; feet[i].y0 < feet[i].y1 && st * stripe < feet[i].y1; ++st)
            (*list)[fill[st]++] = (uint32_t)i;
    free(fill);
    return HRIRDB_OK;
}

int satf_hidden_depth(const double *rings, const int64_t *order, size_t n, int width, int height, int threads,
                      double *out, hrirdb_error *err)
{
    int rc = check(rings, order, n, width, height, threads, out, err);
    if (rc)
        return rc;
    const int stripe = height < 128 ? 16 : (height + 7) / 8, stripes = (height + stripe - 1) / stripe;
    double *buffer = calloc((size_t)width * height, sizeof(double)), *least = NULL;
    footprint *feet = malloc(sizeof(footprint) * (n ? n : 1));
    double *depth = malloc(sizeof(double) * (n ? n : 1)); /* each ring's mean depth, then the least in front */
    uint32_t *from = calloc((size_t)stripes + 1, sizeof(uint32_t)), *list = NULL;
    size_t entries = 0;
    if (buffer && feet && depth && from) {
        for (size_t i = 0; i < n; ++i) { /* in drawing order */
            const size_t k = order ? (size_t)order[i] : i;
            feet[i] = footprint_of(rings + k * SATF_HIDDEN_RING, width, height);
            depth[i] = rings[k * SATF_HIDDEN_RING + 5];
        }
        rc = list_stripes(feet, n, stripe, stripes, from, &list, &entries);
    } else
        rc = HRIRDB_ENOMEM;
    if (!rc && !(least = malloc(sizeof(double) * (entries ? entries : 1))))
        rc = HRIRDB_ENOMEM;
    if (!rc) {
        draw_ctx c = {feet, depth, list, from, n, width, height, stripe, buffer, least};
        const int workers = threads == 1 || stripes < 2 ? 1 : hrirdb_thread_count(threads);
        rc = workers == 1 ? draw_stripes(0, (uint64_t)stripes, &c, 0)
                          : hrirdb_parallel((uint64_t)stripes, 1, workers, draw_stripes, &c, NULL, NULL);
        for (size_t i = 0; i < n; ++i)
            depth[i] = INFINITY;
        for (size_t j = 0; !rc && j < entries; ++j) /* the least over a ring's stripes */
            depth[list[j]] = least[j] < depth[list[j]] ? least[j] : depth[list[j]];
        for (size_t i = 0; !rc && i < n; ++i) /* no centre in it: nothing known in front */
            out[order ? (size_t)order[i] : i] = isfinite(depth[i]) ? depth[i] : 0.0;
    }
    free(buffer), free(least), free(feet), free(depth), free(from), free(list);
    if (rc == HRIRDB_ENOMEM)
        return hrirdb_fail(err, rc, "out of memory for a %d x %d buffer and %llu rings", width, height,
                           (unsigned long long)n);
    return rc ? hrirdb_fail(err, rc, "the view buffer stopped (status %d)", rc) : HRIRDB_OK;
}
