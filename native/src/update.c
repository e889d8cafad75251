/* update.c — the on-line SATF maps (update.h), one cluster a work unit and in
 * it one sector column after another: the column's azimuths, eq. 6 for its
 * HSVs, each record it needs blended once, then eq. 12 over its layers. No
 * two units write the same texel, none waits for another, and a cluster's
 * tile (its rows of every map) stays in cache while it is written. */
#include "update.h"

#include "internal.h"

#include <math.h>
#include <stdatomic.h>
#include <stdlib.h>
#include <string.h>

#define ALPHA_FLOOR 1e-6f /* hrir.satf.ALPHA_FLOOR */

typedef struct run_ctx {
    const hrirdb *db;
    const satf_update *u;
    satf_update_maps *out;
    int n_phi;                     /* the camera and each light (or one light azimuth of 0) */
    atomic_uint_fast64_t lookups;
    atomic_int what;               /* the first failure's kind (BAD_*), 0: none */
    atomic_uint_fast64_t where;    /* its sector or HSV */
} run_ctx;

enum { BAD_DIRECTION = 1, BAD_SECTOR_NEIGHBOURS, BAD_HSV_NEIGHBOURS, BAD_TEXEL, BAD_SHARE };

/* Note the first failure of any worker (what, where); returns EINVAL. */
static int fail(run_ctx *c, int what, uint64_t where)
{
    int none = 0;
    if (atomic_compare_exchange_strong(&c->what, &none, what))
        atomic_store(&c->where, where);
    return HRIRDB_EINVAL;
}

/* d − 2π round(d / 2π), halves to even (numpy's round): the difference of two
 * azimuths is within ±2π, so the whole turns are found by comparing. */
static double wrap(double d)
{
    const double x = d * (1.0 / HRIRDB_TWO_PI);
    const double turns = x > 0.5 ? (x < 1.5 ? 1.0 : nearbyint(x)) : (x < -0.5 ? (x > -1.5 ? -1.0 : nearbyint(x)) : 0.0);
    return d - HRIRDB_TWO_PI * turns;
}

static double azimuth(const satf_update_source *src, const double *c, const double *es, const double *et)
{
    double d[3];
    for (int i = 0; i < 3; ++i)
        d[i] = src->from_point ? src->at[i] - c[i] : src->at[i];
    if (src->from_point) { /* unit, as the numpy path's to_eye / to_light make it */
        double n = sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
        n = n > 1e-300 ? n : 1e-300;
        d[0] /= n, d[1] /= n, d[2] /= n;
    }
    return atan2(d[0] * et[0] + d[1] * et[1] + d[2] * et[2], d[0] * es[0] + d[1] * es[1] + d[2] * es[2]);
}

/* One record to blend: its neighbours, where it goes, what to name if it is
 * bad, and (once `prepare`d) its neighbours checked and the DB records of its
 * first light with their weights. */
typedef struct job {
    const int64_t *ids;
    const double *ws;
    float world;
    int what;
    int64_t at, also, where;
    int k;                         /* neighbours (0: bad) */
    uint32_t id[HRIRDB_KMAX];
    hrirdb_corners corners;
} job;

#define PREFETCH_AHEAD 2 /* jobs whose records are asked for while one is blended */

/* A job's neighbours checked and its first light's records found and asked for. */
static void prepare(const run_ctx *c, job *jb, const float *ang)
{
    jb->k = hrirdb_query_neighbours(c->db, jb->ids, jb->ws, jb->id);
    if (!jb->k)
        return;
    hrirdb_record_corners(c->db, jb->k, jb->id, jb->ws, ang[0], ang[1], &jb->corners);
    hrirdb_prefetch_corners(c->db, &jb->corners);
}

/* A record's pixels into a map. Stride 1 in blocks of a fixed size, which the
 * compiler writes as vector moves: as a plain loop clang made it a call to
 * memcpy, and Zig's memcpy (linked into the library) is slow at 64 bytes. */
static void copy_pixels(float *restrict to, const float *restrict from, uint32_t n, int64_t stride)
{
    if (stride == 1) {
        uint32_t j = 0;
        for (; j + 16 <= n; j += 16)
            memcpy(to + j, from + j, 16 * sizeof(float));
        for (; j < n; ++j)
            to[j] = from[j];
    } else
        for (uint32_t j = 0; j < n; ++j)
            to[j * stride] = from[j];
}

/* One record per light at the job's neighbours and these angles, into the
 * texels at `at` (and `also`, when >= 0): α once, re = e / α times the share
 * lit, the world's light repeated over the record's pixels. */
static int write_record(const run_ctx *c, const job *jb, const float *phi, const double *lit, int has_world)
{
    const satf_update *u = c->u;
    const uint32_t P = hrirdb_get_params(c->db)->pixels;
    const int64_t st = c->out->stride, at = jb->at * st, also = jb->also >= 0 ? jb->also * st : -1;
    const float world = jb->world;
    if (!jb->k)
        return HRIRDB_EINVAL;
    float e[HRIRDB_MAX_PIXELS], a[HRIRDB_MAX_PIXELS], re[HRIRDB_MAX_PIXELS];
    const int passes = u->n_lights ? u->n_lights : 1;
    for (int n = 0; n < passes; ++n) {
        if (n == 0)
            hrirdb_blend_corners(c->db, &jb->corners, e, a);
        else
            hrirdb_blend_record(c->db, jb->k, jb->id, jb->ws, phi[0], phi[1 + n], e, a);
        if (n == 0) {
            copy_pixels(c->out->alpha + at, a, P, st);
            if (also >= 0)
                copy_pixels(c->out->alpha + also, a, P, st);
        }
        if (!u->n_lights)
            break;
        const float share = lit[n] < 0 ? 1.0f : (float)lit[n];
        for (uint32_t j = 0; j < P; ++j) {
            float r = a[j] <= ALPHA_FLOOR ? 0.0f : e[j] / (a[j] > ALPHA_FLOOR ? a[j] : ALPHA_FLOOR);
            re[j] = lit[n] < 0 ? r : r * share;
        }
        copy_pixels(c->out->reflectance[n] + at, re, P, st);
        if (also >= 0)
            copy_pixels(c->out->reflectance[n] + also, re, P, st);
    }
    if (has_world)
        for (uint32_t j = 0; j < P; ++j) {
            c->out->world[at + j * st] = world;
            if (also >= 0)
                c->out->world[also + j * st] = world;
        }
    return HRIRDB_OK;
}

static float clip01(float x) { return x < 0 ? 0 : (x > 1 ? 1 : x); }

/* Eq. 12 over one unit's layers at every texel of its HSVs, from the outside
 * in, a record's pixels at a time (the arithmetic of hrir.shadow.self_shadow). */
static void shadow_column(const run_ctx *c, uint32_t cl, uint32_t col)
{
    const satf_update *u = c->u;
    const uint32_t L = u->layers, S = u->sections, U = u->sectors, P = hrirdb_get_params(c->db)->pixels;
    const float k = (float)u->k_shadow, minus_k = (float)-u->k_shadow;
    const float *alpha = c->out->alpha;
    float *shadow = c->out->shadow;
    const int64_t st = c->out->stride;
    float carried[HRIRDB_MAX_PIXELS];
    for (uint32_t s = 0; s + 1 < S; ++s)
        for (int64_t row = 0; row < 2; ++row) {
            int64_t at[64];
            for (uint32_t l = 0; l < L; ++l)
                at[l] = (u->texel[(((int64_t)cl * L + l) * (S - 1) + s) * U + col] + row * u->map_width) * st;
            const float *a = alpha + at[L - 1];
            float *o = shadow + at[L - 1];
            for (uint32_t j = 0; j < P; ++j) {
                o[j * st] = 1.0f;
                carried[j] = u->shadow_form == SATF_SHADOW_SUM ? clip01(a[j * st]) : clip01(1.0f - k * clip01(a[j * st]));
            }
            for (int l = (int)L - 2; l >= 0; --l) {
                a = alpha + at[l], o = shadow + at[l];
                if (u->shadow_form == SATF_SHADOW_SUM) {
                    for (uint32_t j = 0; j < P; ++j) {
                        const float x = carried[j] * minus_k + 1.0f;
                        o[j * st] = x > 0 ? x : 0;
                    }
                    if (l)
                        for (uint32_t j = 0; j < P; ++j)
                            carried[j] += clip01(a[j * st]);
                } else {
                    for (uint32_t j = 0; j < P; ++j)
                        o[j * st] = carried[j];
                    if (l)
                        for (uint32_t j = 0; j < P; ++j)
                            carried[j] *= clip01(clip01(a[j * st]) * minus_k + 1.0f);
                }
            }
        }
}

/* The section step of a cluster's level of detail (1: every sector its own record). */
static uint32_t lod_step(const satf_update *u, uint32_t cl)
{
    if (!u->level || !u->level[cl])
        return 1;
    const uint32_t level = u->level[cl] < 8 ? u->level[cl] : 8, most = u->sections - 1;
    const uint32_t step = 1u << level;
    return step < most ? step : (most > 1 ? most : 1);
}

/* The kept sector nearest to sector s (multiples of step, and the last): a lower one on ties. */
static uint32_t kept_sector(uint32_t s, uint32_t step, uint32_t S)
{
    const uint32_t below = s / step * step, above = below + step < S - 1 ? below + step : S - 1;
    return s - below <= above - s ? below : above;
}

static void copy_texels(const run_ctx *c, int64_t from, int64_t to)
{
    const int64_t st = c->out->stride, P = hrirdb_get_params(c->db)->pixels;
    for (int64_t j = 0; j < P; ++j) {
        c->out->alpha[(to + j) * st] = c->out->alpha[(from + j) * st];
        for (int n = 0; n < c->u->n_lights; ++n)
            c->out->reflectance[n][(to + j) * st] = c->out->reflectance[n][(from + j) * st];
        if (c->out->world)
            c->out->world[(to + j) * st] = c->out->world[(from + j) * st];
    }
}

/* At a coarser level every HSV row shows its nearest kept sector's record:
 * from the row that record was written to (a kept sector's top row, the
 * last sector's bottom row). */
static void copy_kept_rows(const run_ctx *c, uint32_t cl, uint32_t col, uint32_t step)
{
    const satf_update *u = c->u;
    const uint32_t L = u->layers, S = u->sections, U = u->sectors;
    for (uint32_t l = 0; l < L; ++l) {
        const int64_t base = ((int64_t)cl * L + l) * (S - 1);
#define HSV_ROW(s) (u->texel[(base + (s)) * U + col])
#define SECTOR_ROW(k) ((k) + 1 < S ? HSV_ROW(k) : HSV_ROW(S - 2) + u->map_width)
        for (uint32_t s = 0; s + 1 < S; ++s) {
            const int64_t top = HSV_ROW(s), bottom = top + u->map_width;
            const int64_t from_top = SECTOR_ROW(kept_sector(s, step, S));
            const int64_t from_bottom = SECTOR_ROW(kept_sector(s + 1, step, S));
            if (from_top != top)
                copy_texels(c, from_top, top);
            if (from_bottom != bottom)
                copy_texels(c, from_bottom, bottom);
        }
#undef SECTOR_ROW
#undef HSV_ROW
    }
}

/* A sector's shares of each light and of the world: in [0, 1], and finite and >= 0. */
static int share_ok(const satf_update *u, int64_t n)
{
    for (int i = 0; i < u->n_lights; ++i)
        if (u->lit[i] && !(u->lit[i][n] >= 0.0 && u->lit[i][n] <= 1.0))
            return 0;
    return !u->world_lit || (u->world_lit[n] >= 0.0 && isfinite(u->world_lit[n]));
}

static int run_chunk(uint64_t begin, uint64_t end, void *arg, int worker)
{
    (void)worker;
    run_ctx *c = arg;
    const satf_update *u = c->u;
    const uint32_t S = u->sections, L = u->layers, U = u->sectors;
    const int m = c->n_phi;
    const double kappa2 = u->kappa * u->kappa;
    const uint32_t P = hrirdb_get_params(c->db)->pixels;
    const int64_t size = u->map_width * u->map_height;
    const int nl = u->n_lights ? u->n_lights : 1;
    const size_t most = 2 * (size_t)S * L; /* jobs a column can need */
    double *phi = malloc(sizeof(double) * S * L * m), *lits = malloc(sizeof(double) * most * nl);
    uint8_t *uni = malloc((size_t)S * L);
    job *jobs = malloc(sizeof(job) * most);
    float *angles = malloc(sizeof(float) * most * m);
    if (!phi || !uni || !jobs || !angles || !lits) {
        free(phi), free(uni), free(jobs), free(angles), free(lits);
        return HRIRDB_ENOMEM;
    }
    uint64_t lookups = 0;
    int rc = HRIRDB_OK;
    for (uint64_t unit = begin * U; unit < end * U && !rc; ++unit) { /* a cluster's columns in turn: its tile stays in cache */
        const uint32_t cl = (uint32_t)(unit / U), col = (uint32_t)(unit % U);
        if (u->skip && u->skip[cl])
            continue;
        const uint32_t step = lod_step(u, cl); /* > 1: every step-th sector its own record, the rest copied */
        /* azimuths of every sector of the column that gets a record: camera, then the lights */
        for (uint32_t s = 0; s < S && !rc; ++s)
            for (uint32_t l = 0; l < L && !(step > 1 && s % step && s + 1 != S); ++l) {
                const int64_t n = (((int64_t)cl * S + s) * L + l) * U + col;
                double *p = phi + ((size_t)s * L + l) * m;
                const double *ce = u->centres + 3 * n, *es = u->e_s + 3 * n, *et = u->e_t + 3 * n;
                p[0] = azimuth(&u->camera, ce, es, et);
                for (int i = 0; i < u->n_lights; ++i)
                    p[1 + i] = azimuth(&u->lights[i], ce, es, et);
                if (!u->n_lights)
                    p[1] = 0.0;
                for (int i = 0; i < m; ++i)
                    if (!isfinite(p[i]))
                        rc = fail(c, BAD_DIRECTION, (uint64_t)n);
            }
        if (rc)
            break;
        /* eq. 6 per HSV (not at a coarser level): the τ part, then each angle's, in the numpy path's order */
        for (uint32_t l = 0; l < L; ++l)
            for (uint32_t s = 0; s + 1 < S; ++s) {
                const int64_t h = (((int64_t)cl * L + l) * (S - 1) + s) * U + col;
                const int64_t t = u->texel[h];
                if (t < 0 || t % u->map_width > u->map_width - (int64_t)P || t + u->map_width + (int64_t)P > size)
                    rc = fail(c, BAD_TEXEL, (uint64_t)h);
                double d2 = u->dtau2[h];
                if (step == 1) {
                    const double *top = phi + ((size_t)s * L + l) * m, *bot = phi + ((size_t)(s + 1) * L + l) * m;
                    for (int i = 0; i < m; ++i) {
                        const double da = wrap(bot[i] - top[i]) * (2.0 / HRIRDB_TWO_PI); /* 1 / π */
                        d2 += da * da;
                    }
                }
                uni[s * L + l] = step == 1 && d2 < kappa2;
                if (c->out->uniform)
                    c->out->uniform[h] = uni[s * L + l];
            }
        if (rc)
            break;
        /* the records the column needs, as jobs: each sector's own where an HSV
         * it bounds is not uniform, then a uniform HSV's one at its mean */
        size_t n_jobs = 0;
        for (uint32_t l = 0; l < L; ++l)
            for (uint32_t s = 0; s < S; ++s) {
                const int64_t below = s > 0 ? (((int64_t)cl * L + l) * (S - 1) + s - 1) * U + col : -1;
                const int64_t above = s + 1 < S ? (((int64_t)cl * L + l) * (S - 1) + s) * U + col : -1;
                int as_bottom = below >= 0 && !uni[(s - 1) * L + l];
                const int as_top = above >= 0 && !uni[s * L + l];
                if (!as_bottom && !as_top)
                    continue;
                if (step > 1) {
                    if (s % step && s + 1 != S)
                        continue; /* copied from a kept sector below */
                    as_bottom = !as_top; /* only the last section's is written as a bottom row */
                }
                const int64_t n = (((int64_t)cl * S + s) * L + l) * U + col;
                const double *p = phi + ((size_t)s * L + l) * m;
                job *jb = jobs + n_jobs;
                float *ang = angles + n_jobs * m;
                double *lit = lits + n_jobs * (size_t)nl;
                for (int i = 0; i < m; ++i)
                    ang[i] = (float)p[i];
                for (int i = 0; i < u->n_lights; ++i)
                    lit[i] = u->lit[i] ? u->lit[i][n] : -1.0;
                if (!share_ok(u, n))
                    rc = fail(c, BAD_SHARE, (uint64_t)n);
                jb->ids = u->sector_ids + HRIRDB_KMAX * n, jb->ws = u->sector_w + HRIRDB_KMAX * n;
                jb->world = u->world_lit ? (float)u->world_lit[n] : 0.0f;
                jb->at = as_top ? u->texel[above] : u->texel[below] + u->map_width;
                jb->also = as_top && as_bottom ? u->texel[below] + u->map_width : -1;
                jb->what = BAD_SECTOR_NEIGHBOURS, jb->where = n;
                ++n_jobs;
            }
        for (uint32_t l = 0; l < L; ++l)
            for (uint32_t s = 0; s + 1 < S; ++s) {
                if (!uni[s * L + l])
                    continue;
                const int64_t h = (((int64_t)cl * L + l) * (S - 1) + s) * U + col;
                const int64_t nt = (((int64_t)cl * S + s) * L + l) * U + col, nb = nt + (int64_t)L * U;
                const double *top = phi + ((size_t)s * L + l) * m, *bot = phi + ((size_t)(s + 1) * L + l) * m;
                job *jb = jobs + n_jobs;
                float *ang = angles + n_jobs * m;
                double *lit = lits + n_jobs * (size_t)nl;
                for (int i = 0; i < m; ++i)
                    ang[i] = (float)(top[i] + 0.5 * wrap(bot[i] - top[i]));
                for (int i = 0; i < u->n_lights; ++i)
                    lit[i] = u->lit[i] ? 0.5 * (u->lit[i][nt] + u->lit[i][nb]) : -1.0;
                if (!share_ok(u, nt) || !share_ok(u, nb))
                    rc = fail(c, BAD_SHARE, (uint64_t)(share_ok(u, nt) ? nb : nt));
                jb->ids = u->mean_ids + HRIRDB_KMAX * h, jb->ws = u->mean_w + HRIRDB_KMAX * h;
                jb->world = u->world_lit ? (float)(0.5 * (u->world_lit[nt] + u->world_lit[nb])) : 0.0f;
                jb->at = u->texel[h], jb->also = u->texel[h] + u->map_width;
                jb->what = BAD_HSV_NEIGHBOURS, jb->where = h;
                ++n_jobs;
            }
        if (rc)
            break;
        /* blended in turn, the records of the one PREFETCH_AHEAD on asked for meanwhile */
        for (size_t i = 0; i < n_jobs && i < PREFETCH_AHEAD; ++i)
            prepare(c, jobs + i, angles + i * m);
        for (size_t i = 0; i < n_jobs && !rc; ++i) {
            if (i + PREFETCH_AHEAD < n_jobs)
                prepare(c, jobs + i + PREFETCH_AHEAD, angles + (i + PREFETCH_AHEAD) * m);
            const job *jb = jobs + i;
            if (write_record(c, jb, angles + i * m, lits + i * (size_t)nl, u->world_lit != NULL))
                rc = fail(c, jb->what, (uint64_t)jb->where);
        }
        lookups += n_jobs;
        if (step > 1 && !rc)
            copy_kept_rows(c, cl, col, step);
        if (c->out->shadow && !rc)
            shadow_column(c, cl, col);
    }
    atomic_fetch_add(&c->lookups, lookups * (uint64_t)(u->n_lights ? u->n_lights : 1));
    free(phi), free(uni), free(jobs), free(angles), free(lits);
    return rc;
}

static int finite3(const double *v) { return isfinite(v[0]) && isfinite(v[1]) && isfinite(v[2]); }

static int check(const hrirdb *db, const satf_update *u, const satf_update_maps *out, hrirdb_error *err)
{
    if (!db || !hrirdb_is_built(db))
        return hrirdb_fail(err, HRIRDB_ESTATE, "the DB is not built");
    if (!u || !out)
        return hrirdb_fail(err, HRIRDB_EINVAL, "no update or no maps");
    const uint32_t P = hrirdb_get_params(db)->pixels;
    if (u->clusters < 1 || u->sections < 2 || u->layers < 1 || u->layers > 64 || u->sectors < 1 ||
        (uint64_t)u->clusters * u->sections * u->layers * u->sectors > (1ull << 31))
        return hrirdb_fail(err, HRIRDB_EINVAL,
                           "layout %u clusters x %u sections x %u layers x %u sectors: need at least 1 x 2 x 1 x 1, "
                           "at most 64 layers and 2^31 sectors",
                           u->clusters, u->sections, u->layers, u->sectors);
    if (u->n_lights < 0 || u->n_lights > SATF_UPDATE_MAX_LIGHTS)
        return hrirdb_fail(err, HRIRDB_EINVAL, "%d lights: 0 to %d", u->n_lights, SATF_UPDATE_MAX_LIGHTS);
    if (!(isfinite(u->kappa) && u->kappa >= 0))
        return hrirdb_fail(err, HRIRDB_EINVAL, "kappa = %g must be a finite value >= 0", u->kappa);
    if (u->shadow_form < SATF_SHADOW_NONE || u->shadow_form > SATF_SHADOW_PRODUCT)
        return hrirdb_fail(err, HRIRDB_EINVAL, "shadow form %d is not one of -1, 0, 1", u->shadow_form);
    if (u->shadow_form != SATF_SHADOW_NONE && !(isfinite(u->k_shadow) && u->k_shadow >= 0))
        return hrirdb_fail(err, HRIRDB_EINVAL, "k_shadow = %g must be a finite value >= 0", u->k_shadow);
    if ((u->shadow_form != SATF_SHADOW_NONE) != (out->shadow != NULL))
        return hrirdb_fail(err, HRIRDB_EINVAL, "a shadow map needs a shadow form and a form a map");
    if ((u->world_lit != NULL) != (out->world != NULL))
        return hrirdb_fail(err, HRIRDB_EINVAL, "a world map needs the world's light per sector and the light a map");
    if (out->stride < 1 || out->stride > 4)
        return hrirdb_fail(err, HRIRDB_EINVAL, "stride = %lld: 1 (one map an array) to 4 (RGBA images)",
                           (long long)out->stride);
    if (u->threads < 0 || u->threads > 256)
        return hrirdb_fail(err, HRIRDB_EINVAL, "threads = %d must be 0 (one a core) to 256", u->threads);
    if (!finite3(u->camera.at))
        return hrirdb_fail(err, HRIRDB_EINVAL, "the camera's position or direction is not finite");
    for (int i = 0; i < u->n_lights; ++i) {
        if (!finite3(u->lights[i].at))
            return hrirdb_fail(err, HRIRDB_EINVAL, "light %d's position or direction is not finite", i);
        if (!out->reflectance[i])
            return hrirdb_fail(err, HRIRDB_EINVAL, "light %d has no reflectance map", i);
    }
    if (!out->alpha || !u->centres || !u->e_s || !u->e_t || !u->sector_ids || !u->sector_w || !u->mean_ids ||
        !u->mean_w || !u->dtau2 || !u->texel)
        return hrirdb_fail(err, HRIRDB_EINVAL, "an input or output buffer is NULL");
    if (u->map_width < P || u->map_height < 2 || u->map_width > (1 << 20) || u->map_height > (1 << 20))
        return hrirdb_fail(err, HRIRDB_EINVAL, "atlas %lld x %lld: at least %u x 2, at most 2^20 a side",
                           (long long)u->map_width, (long long)u->map_height, P);
    return HRIRDB_OK;
}

int satf_update_run(const hrirdb *db, const satf_update *u, satf_update_maps *out, hrirdb_error *err)
{
    int rc = check(db, u, out, err);
    if (rc)
        return rc;
    run_ctx c = {db, u, out, 1 + (u->n_lights ? u->n_lights : 1), 0, 0, 0};
    atomic_init(&c.lookups, 0);
    atomic_init(&c.what, 0);
    atomic_init(&c.where, 0);
    rc = u->threads == 1 || u->clusters < 2
             ? run_chunk(0, u->clusters, &c, 0)
             : hrirdb_parallel(u->clusters, 1, u->threads, run_chunk, &c, NULL, NULL);
    out->lookups = atomic_load(&c.lookups);
    const unsigned long long where = atomic_load(&c.where);
    switch (atomic_load(&c.what)) {
    case BAD_DIRECTION:
        return hrirdb_fail(err, HRIRDB_EINVAL, "the direction to the camera or a light is not finite at sector %llu", where);
    case BAD_SECTOR_NEIGHBOURS:
        return hrirdb_fail(err, HRIRDB_EINVAL, "sector %llu's DB neighbours or weights are not samples of this DB "
                           "(0..samples-1, then -1 with weight 0; weights in [0, 1])", where);
    case BAD_HSV_NEIGHBOURS:
        return hrirdb_fail(err, HRIRDB_EINVAL, "HSV %llu's mean DB neighbours or weights are not samples of this DB "
                           "(0..samples-1, then -1 with weight 0; weights in [0, 1])", where);
    case BAD_SHARE:
        return hrirdb_fail(err, HRIRDB_EINVAL, "sector %llu's share of a light is outside [0, 1], or its world "
                           "light is negative or not finite", where);
    case BAD_TEXEL:
        return hrirdb_fail(err, HRIRDB_EINVAL, "HSV %llu's texel: its two rows of %u leave the %lld x %lld atlas", where,
                           hrirdb_get_params(db)->pixels, (long long)u->map_width, (long long)u->map_height);
    default:
        break;
    }
    if (rc == HRIRDB_ENOMEM)
        return hrirdb_fail(err, rc, "out of memory for the update's scratch space");
    return rc ? hrirdb_fail(err, rc, "the update stopped (status %d)", rc) : HRIRDB_OK;
}
