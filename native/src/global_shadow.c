/* global_shadow.c — one light's optical depth through the hair (global_shadow.h), the
 * numpy path of hrir/global_shadow.py step by step: the same clips, the same
 * corner order and the same order of every sum, so the depths are its bits. */
#include "global_shadow.h"

#include "internal.h"

#include <math.h>
#include <stdlib.h>

typedef struct depth_ctx {
    const double *centres;
    const satf_global_shadow_grid *grid;
    const double *above;
    int64_t n;
    int64_t *flat; /* per point: its cell's lowest corner */
    double *frac;  /* per point x 3: where in the cell */
    double *out;
} depth_ctx;

/* A point's cell (its lowest corner, flat) and where in it the point lies, as
 * global_shadow._corners: clipped into [0, n − 1], the corner at most n − 2. */
static int64_t cell_of(const double *g, int64_t n, double f[3])
{
    int64_t base[3];
    for (int d = 0; d < 3; ++d) {
        double x = g[d] > 0.0 ? g[d] : 0.0;
        x = x < (double)(n - 1) ? x : (double)(n - 1);
        const int64_t b = (int64_t)x;
        base[d] = b < n - 2 ? b : n - 2;
        f[d] = x - (double)base[d];
    }
    return (base[0] * n + base[1]) * n + base[2];
}

/* Corner c's (dx dy dz, c = 4 dx + 2 dy + dz) weight and flat index. */
static double corner(int c, const double f[3], int64_t flat, int64_t n, int64_t *index)
{
    const int dx = c >> 2, dy = (c >> 1) & 1, dz = c & 1;
    const double wx = dx ? f[0] : 1.0 - f[0];
    const double wxy = wx * (dy ? f[1] : 1.0 - f[1]);
    *index = flat + ((int64_t)dx * n + dy) * n + dz;
    return wxy * (dz ? f[2] : 1.0 - f[2]);
}

/* A point in the light's grid, in cells: ((p − origin) · basis + half) / h per
 * axis, the products summed in the numpy path's order (hrir/global_shadow.py). */
static void in_grid(const satf_global_shadow_grid *gr, const double *p, double g[3])
{
    const double d0 = p[0] - gr->origin[0], d1 = p[1] - gr->origin[1], d2 = p[2] - gr->origin[2];
    for (int j = 0; j < 3; ++j) {
        double x = d0 * gr->basis[0][j] + d1 * gr->basis[1][j];
        x = x + d2 * gr->basis[2][j];
        g[j] = (x + gr->half) / gr->h;
    }
}

static int find_cells(uint64_t begin, uint64_t end, void *arg, int worker)
{
    (void)worker;
    const depth_ctx *c = arg;
    for (uint64_t i = begin; i < end; ++i) {
        double g[3];
        in_grid(c->grid, c->centres + 3 * i, g);
        c->flat[i] = cell_of(g, c->n, c->frac + 3 * i);
    }
    return HRIRDB_OK;
}

static int read_back(uint64_t begin, uint64_t end, void *arg, int worker)
{
    (void)worker;
    const depth_ctx *c = arg;
    for (uint64_t i = begin; i < end; ++i) {
        int64_t at;
        const double *f = c->frac + 3 * i;
        double sum = corner(0, f, c->flat[i], c->n, &at) * c->above[at];
        for (int k = 1; k < 8; ++k) {
            const double w = corner(k, f, c->flat[i], c->n, &at);
            sum += w * c->above[at];
        }
        c->out[i] = sum >= 0.0 || isnan(sum) ? sum : 0.0; /* as np.maximum: NaN stays (and is refused) */
    }
    return HRIRDB_OK;
}

static int finite_n(const double *v, int k)
{
    for (int i = 0; i < k; ++i)
        if (!isfinite(v[i]))
            return 0;
    return 1;
}

int satf_global_shadow_depth(const satf_global_shadow_grid *grid, const double *centres, const double *mass,
                             size_t m, int threads, double *out, hrirdb_error *err)
{
    if (!grid || (m && (!centres || !mass || !out)))
        return hrirdb_fail(err, HRIRDB_EINVAL, "the grid, points, masses or depths buffer is NULL");
    const int n = grid->cells;
    const double h = grid->h, volume = grid->volume;
    if (n < 2 || n > SATF_GLOBAL_SHADOW_MAX_CELLS)
        return hrirdb_fail(err, HRIRDB_EINVAL, "%d cells a side: 2 to %d", n, SATF_GLOBAL_SHADOW_MAX_CELLS);
    if (!(isfinite(h) && h > 0.0 && isfinite(volume) && volume > 0.0))
        return hrirdb_fail(err, HRIRDB_EINVAL, "cell size %g and volume %g must be finite and > 0", h, volume);
    if (!(finite_n(grid->origin, 3) && finite_n(&grid->basis[0][0], 9) && isfinite(grid->half)))
        return hrirdb_fail(err, HRIRDB_EINVAL, "the grid's origin, basis or half size is not finite");
    if (threads < 0 || threads > 256)
        return hrirdb_fail(err, HRIRDB_EINVAL, "threads = %d must be 0 (one a core) to 256", threads);
    if (m > ((size_t)1 << 40))
        return hrirdb_fail(err, HRIRDB_EINVAL, "%zu points: at most 2^40", m);
    for (size_t i = 0; i < m; ++i)
        if (!(finite_n(centres + 3 * i, 3) && isfinite(mass[i])))
            return hrirdb_fail(err, HRIRDB_EINVAL, "point %zu or its mass is not finite", i);
    const int64_t cells = (int64_t)n * n * n;
    double *kappa = calloc((size_t)cells, sizeof(double));
    int64_t *flat = malloc(sizeof(int64_t) * (m ? m : 1));
    double *frac = malloc(sizeof(double) * 3 * (m ? m : 1));
    int rc = kappa && flat && frac ? HRIRDB_OK : HRIRDB_ENOMEM;
    depth_ctx c = {centres, grid, kappa, n, flat, frac, out};
    const int workers = hrirdb_thread_count(threads);
    if (!rc && m)
        rc = hrirdb_parallel(m, 4096, workers, find_cells, &c, NULL, NULL);
    if (!rc) {
        for (int k = 0; k < 8; ++k) /* np.bincount's order: every point's corner k, then k + 1 */
            for (size_t i = 0; i < m; ++i) {
                int64_t at;
                const double w = corner(k, frac + 3 * i, flat[i], n, &at);
                kappa[at] += w * mass[i];
            }
        for (int64_t j = 0; j < cells; ++j)
            kappa[j] /= volume;
        /* toward the light (the last axis, high first): the sum above each cell, less the cell, times h */
        for (int64_t row = 0; row < (int64_t)n * n; ++row) {
            double *k = kappa + row * n, sum = 0.0;
            for (int64_t z = n - 1; z >= 0; --z) {
                sum = z == n - 1 ? k[z] : sum + k[z];
                k[z] = (sum - k[z]) * h;
            }
        }
        if (m)
            rc = hrirdb_parallel(m, 4096, workers, read_back, &c, NULL, NULL);
    }
    free(kappa), free(flat), free(frac);
    for (size_t i = 0; !rc && i < m; ++i)
        if (!isfinite(out[i]))
            return hrirdb_fail(err, HRIRDB_EINVAL, "the optical depth overflows at point %zu: masses too large for "
                               "a cell volume of %g", i, volume);
    if (rc == HRIRDB_ENOMEM)
        return hrirdb_fail(err, rc, "no memory for a %d³ shadow grid and %zu points", n, m);
    return rc ? hrirdb_fail(err, rc, "the shadow grid failed") : HRIRDB_OK;
}
