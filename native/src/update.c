/* update.c — the on-line SATF maps (update.h), one cluster a work unit: its
 * sectors' azimuths, eq. 6 for its HSVs, each record it needs blended once
 * into the worker's tile (one row of every map a sector, in cache), then the
 * tile into the atlases in the order their texels lie with eq. 12 made on the
 * way, a whole RGBA texel a store where the maps are hrir.satf.Images'
 * channels. No two units write the same texel and none waits for another. */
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
    struct scratch *scratch;       /* one per worker */
} run_ctx;

enum { BAD_DIRECTION = 1, BAD_SECTOR_NEIGHBOURS, BAD_HSV_NEIGHBOURS, BAD_TEXEL, BAD_SHARE, BAD_KEPT_AZIMUTH };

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
 * bad, and (once `prepare`d) its neighbours checked. */
typedef struct job {
    const int32_t *ids;
    const double *ws;
    float world;
    int what;
    int64_t at, also, where;
    int k;                         /* neighbours (0: bad) */
    uint32_t id[HRIRDB_KMAX];
} job;

#define PREFETCH_AHEAD 2 /* jobs whose records are asked for while one is blended */
#define NEIGHBOURS_AHEAD 8 /* jobs whose DB neighbours and weights are asked for */
#define IN_FLIGHT (PREFETCH_AHEAD + 1) /* the jobs whose DB corners are held: a ring, not one a job */

/* A job's neighbours checked and its first light's records found (into `corners`) and asked for. */
static void prepare(const run_ctx *c, job *jb, const float *ang, hrirdb_corners *corners)
{
    jb->k = hrirdb_query_neighbours32(c->db, jb->ids, jb->ws, jb->id);
    if (!jb->k)
        return;
    hrirdb_record_corners(c->db, jb->k, jb->id, jb->ws, ang[0], ang[1], corners);
    hrirdb_prefetch_alpha(c->db, corners); /* the maps read no e (hrir.satf.lit_texels) */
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

/* One worker's scratch for a cluster: its sectors' azimuths, its HSVs' eq. 6,
 * the records it needs as jobs with their angles and shares, and its tile:
 * every map's row of P texels of each of its sectors, in L x S x U order (an
 * HSV spans the rows of its two sectors). The maps are made there, where they
 * stay in cache, then written into the atlases in the order their texels lie. */
typedef struct scratch {
    double *phi, *lits;
    uint8_t *uni, *live, *need;                  /* eq. 6 per HSV; per row: written; per section: azimuths */
    job *jobs;
    float *angles, *carried;
    float *ones, *zeros;                         /* P of each: the channels without a map this update */
    float *alpha, *world, *reflectance;          /* the tile's maps; reflectance: one tile a light */
    size_t tile;                                 /* floats a map of the tile */
} scratch;

static void scratch_free(scratch *w)
{
    free(w->phi), free(w->lits), free(w->uni), free(w->live), free(w->need), free(w->jobs), free(w->angles);
    free(w->carried);
    free(w->ones), free(w->zeros);
    free(w->alpha), free(w->world), free(w->reflectance);
    memset(w, 0, sizeof *w);
}

static int scratch_alloc(scratch *w, const satf_update *u, const satf_update_maps *out, uint32_t P, int m)
{
    const size_t sectors = (size_t)u->sections * u->layers * u->sectors, most = 2 * sectors;
    const int nl = u->n_lights ? u->n_lights : 1;
    w->tile = (size_t)u->layers * u->sections * u->sectors * P;
    w->phi = malloc(sizeof(double) * sectors * m), w->lits = malloc(sizeof(double) * most * nl);
    w->uni = malloc(sectors), w->jobs = malloc(sizeof(job) * most), w->angles = malloc(sizeof(float) * most * m);
    w->live = malloc(u->sections), w->need = malloc(u->sections);
    w->carried = malloc(sizeof(float) * w->tile / u->layers); /* eq. 12's sums over the layers outside: one plane */
    w->alpha = malloc(sizeof(float) * w->tile);
    w->ones = malloc(sizeof(float) * P), w->zeros = calloc(P, sizeof(float));
    for (uint32_t j = 0; w->ones && j < P; ++j)
        w->ones[j] = 1.0f;
    w->reflectance = u->n_lights ? malloc(sizeof(float) * w->tile * u->n_lights) : NULL;
    w->world = out->world ? malloc(sizeof(float) * w->tile) : NULL;
    if (w->phi && w->lits && w->uni && w->live && w->need && w->jobs && w->angles && w->carried && w->alpha &&
        w->ones && w->zeros &&
        (w->reflectance || !u->n_lights) && (w->world || !out->world))
        return HRIRDB_OK;
    scratch_free(w);
    return HRIRDB_ENOMEM;
}

/* One record per light at the job's neighbours and these angles, into the
 * tile rows `at` (and `also`, when >= 0): α once, re the share lit where α shows,
 * the world's light repeated over the record's pixels. */
static int write_record(const run_ctx *c, const scratch *w, const job *jb, const hrirdb_corners *corners,
                        const float *phi, const double *lit)
{
    const satf_update *u = c->u;
    const uint32_t P = hrirdb_get_params(c->db)->pixels;
    const size_t at = (size_t)jb->at * P;
    const int64_t also = jb->also >= 0 ? jb->also * (int64_t)P : -1;
    if (!jb->k)
        return HRIRDB_EINVAL;
    float a_n[HRIRDB_MAX_PIXELS], *a = w->alpha + at;
    const int passes = u->n_lights ? u->n_lights : 1;
    for (int n = 0; n < passes; ++n) {
        const float *an = a; /* this light's α: the map's, unless the DB keeps one per light bin */
        if (n == 0) /* α alone: the records' e is not read (hrir.satf.lit_texels), half the lines */
            hrirdb_blend_alpha(c->db, corners, a);
        else {
            hrirdb_blend_record_alpha(c->db, jb->k, jb->id, jb->ws, phi[0], phi[1 + n], a_n);
            an = a_n;
        }
        if (!u->n_lights)
            break;
        /* re = the share of the light reaching the texel where its α is above the floor, 0
         * elsewhere (hrir.satf.lit_texels: the fibre shades the strands, the records' e is
         * not read); chosen without a branch, so the loop is vectorized */
        float *re = w->reflectance + (size_t)n * w->tile + at;
        const float share = lit[n] < 0 ? 1.0f : (float)lit[n]; /* all of it: × 1 leaves every bit */
        for (uint32_t j = 0; j < P; ++j)
            re[j] = an[j] <= ALPHA_FLOOR ? 0.0f : share;
        if (also >= 0)
            memcpy(re + (also - (int64_t)at), re, sizeof(float) * P);
    }
    if (also >= 0)
        memcpy(a + (also - (int64_t)at), a, sizeof(float) * P);
    if (w->world) {
        for (uint32_t j = 0; j < P; ++j)
            w->world[at + j] = jb->world;
        if (also >= 0)
            memcpy(w->world + also, w->world + at, sizeof(float) * P);
    }
    return HRIRDB_OK;
}

static float clip01(float x) { return x < 0 ? 0 : (x > 1 ? 1 : x); }

/* Eq. 12 at one tile row of layer l (the arithmetic of hrir.shadow.self_shadow),
 * the layers taken from the outside in: `carry` holds, per texel of the row,
 * the α of the layers outside so far (their sum, or the product's factors). */
static void shade_row(const run_ctx *c, int l, const float *a, float *carry, float *o, uint32_t P)
{
    const satf_update *u = c->u;
    const float k = (float)u->k_shadow, minus_k = (float)-u->k_shadow;
    const int sum = u->shadow_form == SATF_SHADOW_SUM;
    if (l == (int)u->layers - 1) {
        for (uint32_t j = 0; j < P; ++j) {
            o[j] = 1.0f;
            carry[j] = sum ? clip01(a[j]) : clip01(1.0f - k * clip01(a[j]));
        }
    } else if (sum) {
        for (uint32_t j = 0; j < P; ++j) {
            const float x = carry[j] * minus_k + 1.0f;
            o[j] = x > 0 ? x : 0;
        }
        if (l)
            for (uint32_t j = 0; j < P; ++j)
                carry[j] += clip01(a[j]);
    } else {
        for (uint32_t j = 0; j < P; ++j)
            o[j] = carry[j];
        if (l)
            for (uint32_t j = 0; j < P; ++j)
                carry[j] *= clip01(clip01(a[j]) * minus_k + 1.0f);
    }
}

/* The section step of a level of detail (1: every sector its own record). */
static uint32_t level_step(const satf_update *u, uint8_t level)
{
    if (!level)
        return 1;
    const uint32_t most = u->sections - 1, step = 1u << (level < 8 ? level : 8);
    return step < most ? step : (most > 1 ? most : 1);
}

/* Cluster cl's record step (its level's) and layout step (the rows written:
 * its mesh level's, at most the record step). */
static uint32_t lod_step(const satf_update *u, uint32_t cl) { return level_step(u, u->level ? u->level[cl] : 0); }
static uint32_t layout_step(const satf_update *u, uint32_t cl, uint32_t step)
{
    const uint32_t lay = u->mesh_level ? level_step(u, u->mesh_level[cl]) : step;
    return lay < step ? lay : step;
}

/* Sector (l, s, col)'s index in its cluster (sectors C x L x S x U), which is
 * also its tile row: the top row of HSV (l, s, col), the bottom row of HSV (l, s - 1, col). */
static int64_t tile_row(const satf_update *u, uint32_t l, uint32_t s, uint32_t col)
{
    return ((int64_t)l * u->sections + s) * u->sectors + col;
}

/* Whether section s has records of its own at a level's step: every step-th
 * and the last (hrir.shells.kept_sections). */
static int kept(uint32_t s, uint32_t step, uint32_t S) { return step == 1 || s % step == 0 || s + 1 == S; }

/* A level's tile rows: every step-th section and the last. */
static uint32_t row_count(uint32_t step, uint32_t S) { return step > 1 ? (S - 2) / step + 2 : S; }

/* The section whose records tile row i shows. */
static uint32_t section_of(uint32_t i, uint32_t step, uint32_t S) { return i * step < S - 1 ? i * step : S - 1; }

/* The record sections (kept at `step`) about section s: s0 <= s <= s1. */
static void record_sections(uint32_t s, uint32_t step, uint32_t S, uint32_t *s0, uint32_t *s1)
{
    *s0 = kept(s, step, S) ? s : s / step * step;
    *s1 = kept(s, step, S) ? s : (*s0 + step < S - 1 ? *s0 + step : S - 1);
}

/* Which of cluster cl's rows (at its layout's step `lay`) are written (live:
 * the row's section or a kept one beside it can be seen, update.h's `hidden`)
 * and which sections need records and azimuths (the record sections, at
 * `step`, about a live row's; at step 1 also those beside it, for eq. 6 of
 * the HSVs that touch it). Returns the live rows. */
static uint32_t cluster_rows(const satf_update *u, uint32_t cl, uint32_t step, uint32_t lay, uint8_t *live,
                             uint8_t *need)
{
    const uint32_t S = u->sections, rows = row_count(lay, S);
    const uint8_t *h = u->hidden ? u->hidden + (size_t)cl * S : NULL;
    uint32_t count = 0;
    for (uint32_t i = 0; i < rows; ++i) {
        const int seen = !h || !h[section_of(i, lay, S)] || (i > 0 && !h[section_of(i - 1, lay, S)]) ||
                         (i + 1 < rows && !h[section_of(i + 1, lay, S)]);
        count += (live[i] = (uint8_t)seen);
    }
    memset(need, 0, S);
    for (uint32_t i = 0; i < rows; ++i) {
        if (!live[i])
            continue;
        uint32_t s0, s1;
        record_sections(section_of(i, lay, S), step, S, &s0, &s1);
        need[s0] = need[s1] = 1;
    }
    for (uint32_t s = 0; step == 1 && s < S; ++s)
        need[s] |= (s > 0 && live[s - 1]) || (s + 1 < S && live[s + 1]);
    return count;
}

/* out = (1 − f) a + f b over n floats. */
static void lerp(float *restrict out, const float *a, const float *b, float f, uint32_t n)
{
    const float g = 1.0f - f;
    for (uint32_t j = 0; j < n; ++j)
        out[j] = g * a[j] + f * b[j];
}

/* A layout finer than the records (lay < step): each live layout row whose
 * section lies between two record sections gets their lerp at its place along
 * the cluster (α, each light's re, the world's light), as bilinear filtering
 * between those two sections' rows on the record level's mesh shows it
 * (eq. 7); its shadow is made from that α in flush_tile. */
static void expand_tile(const run_ctx *c, const scratch *w, uint32_t step, uint32_t lay)
{
    const satf_update *u = c->u;
    const uint32_t S = u->sections, L = u->layers, U = u->sectors, P = hrirdb_get_params(c->db)->pixels;
    const uint32_t rows = row_count(lay, S);
    for (uint32_t i = 0; i < rows; ++i) {
        const uint32_t s = section_of(i, lay, S);
        uint32_t s0, s1;
        record_sections(s, step, S, &s0, &s1);
        if (!w->live[i] || s0 == s)
            continue; /* not written, or a record section's own */
        const float f = (float)(s - s0) / (float)(s1 - s0);
        for (uint32_t l = 0; l < L; ++l)
            for (uint32_t col = 0; col < U; ++col) {
                const size_t to = (size_t)tile_row(u, l, s, col) * P, a = (size_t)tile_row(u, l, s0, col) * P;
                const size_t b = (size_t)tile_row(u, l, s1, col) * P;
                lerp(w->alpha + to, w->alpha + a, w->alpha + b, f, P);
                for (int n = 0; n < u->n_lights; ++n) {
                    float *re = w->reflectance + (size_t)n * w->tile;
                    lerp(re + to, re + a, re + b, f, P);
                }
                if (w->world)
                    lerp(w->world + to, w->world + a, w->world + b, f, P);
            }
    }
}

/* Stores that bypass the cache where the compiler has them: the atlases are
 * far larger than any cache and are read next by the upload, not by us. */
#if defined(__SSE2__)
#include <emmintrin.h>
#define HAVE_STREAM 1
static void store_texel(float *to, __m128 v)
{
    if (((uintptr_t)to & 15) == 0)
        _mm_stream_ps(to, v);
    else
        _mm_storeu_ps(to, v);
}
#endif

/* One tile row (and its eq. 12 shadow `shade`, or NULL) into the atlases at `at` (a texel index). */
static void flush_row(const run_ctx *c, const scratch *w, size_t from, const float *shade, int64_t at)
{
    const satf_update *u = c->u;
    const satf_update_maps *out = c->out;
    const int64_t st = out->stride;
    const uint32_t P = hrirdb_get_params(c->db)->pixels;
    at *= st;
    if (out->whole_texels) { /* R α, G shadow (1 without), B world (1 without), A light 0's (0 without) */
        float *to = out->alpha + at;
        const float *R = w->alpha + from, *G = shade ? shade : w->ones, *B = w->world ? w->world + from : w->ones;
        const float *A = u->n_lights ? w->reflectance + from : w->zeros;
        uint32_t j = 0;
#ifdef HAVE_STREAM
        for (; j + 4 <= P; j += 4) { /* four texels: their four channels transposed into place */
            __m128 r = _mm_loadu_ps(R + j), g = _mm_loadu_ps(G + j), b = _mm_loadu_ps(B + j), a = _mm_loadu_ps(A + j);
            _MM_TRANSPOSE4_PS(r, g, b, a);
            store_texel(to + 4 * j, r), store_texel(to + 4 * j + 4, g);
            store_texel(to + 4 * j + 8, b), store_texel(to + 4 * j + 12, a);
        }
#endif
        for (; j < P; ++j) {
            const float t[4] = {R[j], G[j], B[j], A[j]};
            memcpy(to + 4 * j, t, sizeof t);
        }
        for (int n = 1; n < u->n_lights; ++n)
            copy_pixels(out->reflectance[n] + at, w->reflectance + n * w->tile + from, P, st);
        return;
    }
    copy_pixels(out->alpha + at, w->alpha + from, P, st);
    for (int n = 0; n < u->n_lights; ++n)
        copy_pixels(out->reflectance[n] + at, w->reflectance + n * w->tile + from, P, st);
    if (shade)
        copy_pixels(out->shadow + at, shade, P, st);
    if (out->world)
        copy_pixels(out->world + at, w->world + from, P, st);
}

/* The tile's maps into the atlases, eq. 12 made on the way: layer by layer
 * from the outside in, each sector's row at the top row of the HSV it starts
 * and at the bottom row of the HSV it ends, once where the two are the same
 * texels (as hrir.shells.hsv_texels lays them out; any other layout gets
 * both), in face order within a layer, which is the atlas' row order. At a
 * coarser level (step > 1) only the kept sections have rows, written to the
 * tile's first rows in order (hrir.shells.kept_sections, whose level meshes
 * span them so); the rows after those are left as they are. */
static void flush_tile(const run_ctx *c, const scratch *w, uint32_t cl, uint32_t step)
{
    const satf_update *u = c->u;
    const uint32_t L = u->layers, S = u->sections, U = u->sectors, P = hrirdb_get_params(c->db)->pixels;
    const uint32_t rows = row_count(step, S);
    const size_t plane = w->tile / L;
    const int64_t *texel = u->texel + (int64_t)cl * L * (S - 1) * U;
    float shade[HRIRDB_MAX_PIXELS];
    const float *sh = c->out->shadow ? shade : NULL; /* eq. 12's row, when there is a shadow map */
    for (int l = (int)L - 1; l >= 0; --l)
        for (uint32_t i = 0; i < rows; ++i) {
            if (!w->live[i])
                continue; /* hidden: its texels stay as they are */
            const uint32_t s = section_of(i, step, S); /* the section whose records row i shows */
            for (uint32_t col = 0; col < U; ++col) {
                const size_t from = (size_t)tile_row(u, (uint32_t)l, s, col) * P;
                if (sh)
                    shade_row(c, l, w->alpha + from, w->carried + (from - l * plane), shade, P);
                const int64_t h = ((int64_t)l * (S - 1) + i) * U + col; /* the HSV it starts (i < S - 1) */
                const int64_t top = i + 1 < S ? texel[h] : -1, bottom = i > 0 ? texel[h - U] + u->map_width : -1;
                if (top >= 0)
                    flush_row(c, w, from, sh, top);
                if (bottom >= 0 && bottom != top)
                    flush_row(c, w, from, sh, bottom);
            }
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

/* Azimuths of every sector of cluster cl that gets a record (camera, then the
 * lights), in the sectors' order: phi[sector in the cluster][m]. */
static int cluster_azimuths(run_ctx *c, uint32_t cl, const uint8_t *need, double *phi)
{
    const satf_update *u = c->u;
    const uint32_t S = u->sections, L = u->layers, U = u->sectors;
    const int m = c->n_phi;
    for (uint32_t l = 0; l < L; ++l)
        for (uint32_t s = 0; s < S; ++s) {
            if (!need[s])
                continue; /* no row of its own at this level, or hidden with the sections beside it */
            for (uint32_t col = 0; col < U; ++col) {
                const int64_t local = tile_row(u, l, s, col), n = (int64_t)cl * S * L * U + local;
                double *p = phi + local * m;
                const double *ce = u->centres + 3 * n, *es = u->e_s + 3 * n, *et = u->e_t + 3 * n;
                p[0] = azimuth(&u->camera, ce, es, et);
                for (int i = 0; i < u->n_lights; ++i) {
                    if (!u->light_phi[i]) {
                        p[1 + i] = azimuth(&u->lights[i], ce, es, et);
                        continue;
                    }
                    p[1 + i] = u->light_phi[i][n]; /* a standing light's, as satf_update_azimuths made it */
                    if (!(fabs(p[1 + i]) <= 0.5 * HRIRDB_TWO_PI))
                        return fail(c, BAD_KEPT_AZIMUTH, (uint64_t)n); /* not atan2's: NaN, or out of [-π, π] */
                }
                if (!u->n_lights)
                    p[1] = 0.0;
                for (int i = 0; i < m; ++i)
                    if (!isfinite(p[i]))
                        return fail(c, BAD_DIRECTION, (uint64_t)n);
            }
        }
    return HRIRDB_OK;
}

/* Whether an HSV's two rows of P texels from t lie inside the atlas, each within one row of it. */
static int texel_ok(const satf_update *u, int64_t t, uint32_t P)
{
    const int64_t size = u->map_width * u->map_height;
    return t >= 0 && t % u->map_width <= u->map_width - (int64_t)P && t + u->map_width + (int64_t)P <= size;
}

/* At a coarser level eq. 6 is not tested (no HSV is uniform) and only the
 * tile's first rows (as many as the layout's step `lay` has) are written, at
 * the texels of each layer's and sector's first HSVs (flush_tile): those are
 * the texels checked. */
static int coarse_uniform(run_ctx *c, uint32_t cl, uint32_t lay, uint8_t *uni)
{
    const satf_update *u = c->u;
    const uint32_t S = u->sections, L = u->layers, U = u->sectors, P = hrirdb_get_params(c->db)->pixels;
    const uint32_t rows = row_count(lay, S), used = rows < S - 1 ? rows : S - 1;
    const int64_t first = (int64_t)cl * L * (S - 1) * U;
    const size_t hsvs = (size_t)L * (S - 1) * U;
    for (uint32_t l = 0; l < L; ++l)
        for (uint32_t s = 0; s < used; ++s)
            for (uint32_t col = 0; col < U; ++col) {
                const int64_t h = first + ((int64_t)l * (S - 1) + s) * U + col;
                if (!texel_ok(u, u->texel[h], P))
                    return fail(c, BAD_TEXEL, (uint64_t)h);
            }
    memset(uni, 0, hsvs);
    if (c->out->uniform)
        memset(c->out->uniform + first, 0, hsvs);
    return HRIRDB_OK;
}

/* Eq. 6 per HSV of cluster cl (coarse_uniform's at a coarser level, its rows
 * at the layout's step `lay`): the τ part, then each angle's, in the numpy
 * path's order; uni[HSV in the cluster]. */
static int cluster_uniform(run_ctx *c, uint32_t cl, uint32_t step, uint32_t lay, const double *phi,
                           const uint8_t *live, uint8_t *uni)
{
    if (step > 1)
        return coarse_uniform(c, cl, lay, uni);
    const satf_update *u = c->u;
    const uint32_t S = u->sections, L = u->layers, U = u->sectors, P = hrirdb_get_params(c->db)->pixels;
    const int m = c->n_phi;
    const double kappa2 = u->kappa * u->kappa;
    const int64_t first = (int64_t)cl * L * (S - 1) * U;
    for (uint32_t l = 0; l < L; ++l)
        for (uint32_t s = 0; s + 1 < S; ++s)
            for (uint32_t col = 0; col < U; ++col) {
                const int64_t local = ((int64_t)l * (S - 1) + s) * U + col, h = first + local;
                if (!texel_ok(u, u->texel[h], P))
                    return fail(c, BAD_TEXEL, (uint64_t)h);
                double d2 = u->dtau2[h];
                const int tested = live[s] || live[s + 1]; /* a row it touches is written */
                if (tested) {
                    const double *top = phi + tile_row(u, l, s, col) * m, *bot = top + (int64_t)U * m;
                    for (int i = 0; i < m; ++i) {
                        const double da = wrap(bot[i] - top[i]) * (2.0 / HRIRDB_TWO_PI); /* 1 / π */
                        d2 += da * da;
                    }
                }
                uni[local] = tested && d2 < kappa2;
                if (c->out->uniform)
                    c->out->uniform[h] = uni[local];
            }
    return HRIRDB_OK;
}

/* A job's record (its DB neighbours and weights), its world light, the tile
 * rows it fills and what to name if its neighbours are bad. */
static void set_job(job *jb, const int32_t *ids, const double *ws, float world, int64_t at, int64_t also, int what,
                    int64_t where)
{
    jb->ids = ids, jb->ws = ws, jb->world = world;
    jb->at = at, jb->also = also, jb->what = what, jb->where = where;
}

/* The records cluster cl needs, as jobs (tile rows to write), in the order
 * the sectors lie: per section and layer, a uniform HSV's one at its mean on
 * its top row and on its bottom row unless the HSV above is uniform too (that
 * one's top row before this one's bottom), then each sector's own where
 * neither HSV beside it is uniform (hrir.satf). Returns the count, or -1 after fail(). */
static int64_t cluster_jobs(run_ctx *c, uint32_t cl, uint32_t step, const scratch *w)
{
    const satf_update *u = c->u;
    const uint32_t S = u->sections, L = u->layers, U = u->sectors;
    const int m = c->n_phi, nl = u->n_lights ? u->n_lights : 1;
    const int64_t hsv0 = (int64_t)cl * L * (S - 1) * U, sector0 = (int64_t)cl * S * L * U;
    int64_t n_jobs = 0;
    for (uint32_t l = 0; l < L; ++l) /* the sectors' order: their neighbours and shares are read in turn */
        for (uint32_t s = 0; s < S; ++s) {
            for (uint32_t col = 0; s + 1 < S && col < U; ++col) {
                const int64_t local = ((int64_t)l * (S - 1) + s) * U + col, h = hsv0 + local;
                if (!w->uni[local])
                    continue;
                const int64_t nt = sector0 + tile_row(u, l, s, col), nb = nt + (int64_t)U;
                const double *top = w->phi + (nt - sector0) * m, *bot = w->phi + (nb - sector0) * m;
                job *jb = w->jobs + n_jobs;
                float *ang = w->angles + n_jobs * m;
                double *lit = w->lits + n_jobs * nl;
                for (int i = 0; i < m; ++i)
                    ang[i] = (float)(top[i] + 0.5 * wrap(bot[i] - top[i]));
                for (int i = 0; i < u->n_lights; ++i)
                    lit[i] = u->lit[i] ? 0.5 * (u->lit[i][nt] + u->lit[i][nb]) : -1.0;
                if (!share_ok(u, nt) || !share_ok(u, nb))
                    return fail(c, BAD_SHARE, (uint64_t)(share_ok(u, nt) ? nb : nt)), -1;
                set_job(jb, u->mean_ids + HRIRDB_KMAX * h, u->mean_w + HRIRDB_KMAX * h,
                        u->world_lit ? (float)(0.5 * (u->world_lit[nt] + u->world_lit[nb])) : 0.0f,
                        tile_row(u, l, s, col), s + 2 < S && w->uni[local + U] ? -1 : tile_row(u, l, s + 1, col),
                        BAD_HSV_NEIGHBOURS, h);
                ++n_jobs;
            }
            if (step == 1 ? !w->live[s] : !w->need[s])
                continue; /* no record of its own at this level, or a row that stays as it is */
            for (uint32_t col = 0; col < U; ++col) {
                const int64_t hb = ((int64_t)l * (S - 1) + s - 1) * U + col, ha = hb + U; /* in the cluster */
                if ((s > 0 && w->uni[hb]) || (s + 1 < S && w->uni[ha]))
                    continue; /* a uniform HSV's record shows on its row */
                const int64_t local = tile_row(u, l, s, col), n = sector0 + local;
                const double *p = w->phi + local * m;
                job *jb = w->jobs + n_jobs;
                float *ang = w->angles + n_jobs * m;
                double *lit = w->lits + n_jobs * nl;
                for (int i = 0; i < m; ++i)
                    ang[i] = (float)p[i];
                for (int i = 0; i < u->n_lights; ++i)
                    lit[i] = u->lit[i] ? u->lit[i][n] : -1.0;
                if (!share_ok(u, n))
                    return fail(c, BAD_SHARE, (uint64_t)n), -1;
                set_job(jb, u->sector_ids + HRIRDB_KMAX * n, u->sector_w + HRIRDB_KMAX * n,
                        u->world_lit ? (float)u->world_lit[n] : 0.0f, tile_row(u, l, s, col), -1,
                        BAD_SECTOR_NEIGHBOURS, n);
                ++n_jobs;
            }
        }
    return n_jobs;
}

static int run_chunk(uint64_t begin, uint64_t end, void *arg, int worker)
{
    run_ctx *c = arg;
    const satf_update *u = c->u;
    const int m = c->n_phi, nl = u->n_lights ? u->n_lights : 1;
    const scratch *w = c->scratch + worker;
    uint64_t lookups = 0;
    int rc = HRIRDB_OK;
    for (uint64_t cl = begin; cl < end && !rc; ++cl) { /* a cluster's tile (its rows of every map) stays in cache */
        if (u->skip && u->skip[cl])
            continue;
        const uint32_t step = lod_step(u, (uint32_t)cl); /* > 1: every step-th section's sectors (and the last's) */
        const uint32_t lay = layout_step(u, (uint32_t)cl, step); /* the rows written: the mesh's level */
        if (!cluster_rows(u, (uint32_t)cl, step, lay, w->live, w->need))
            continue; /* every row hidden: the cluster's texels stay as they are */
        if ((rc = cluster_azimuths(c, (uint32_t)cl, w->need, w->phi)) ||
            (rc = cluster_uniform(c, (uint32_t)cl, step, lay, w->phi, w->live, w->uni)))
            break;
        const int64_t n_jobs = cluster_jobs(c, (uint32_t)cl, step, w);
        if (n_jobs < 0) {
            rc = HRIRDB_EINVAL;
            break;
        }
        /* blended in turn, the records of the one PREFETCH_AHEAD on asked for meanwhile */
        hrirdb_corners ring[IN_FLIGHT];
        for (int64_t i = 0; i < n_jobs && i < PREFETCH_AHEAD; ++i)
            prepare(c, w->jobs + i, w->angles + i * m, ring + i % IN_FLIGHT);
        for (int64_t i = 0; i < n_jobs && !rc; ++i) {
            if (i + NEIGHBOURS_AHEAD < n_jobs) { /* the neighbours a prepare() reads, further ahead */
                __builtin_prefetch(w->jobs[i + NEIGHBOURS_AHEAD].ids);
                __builtin_prefetch(w->jobs[i + NEIGHBOURS_AHEAD].ws);
            }
            const int64_t next = i + PREFETCH_AHEAD;
            if (next < n_jobs)
                prepare(c, w->jobs + next, w->angles + next * m, ring + next % IN_FLIGHT);
            const job *jb = w->jobs + i;
            if (write_record(c, w, jb, ring + i % IN_FLIGHT, w->angles + i * m, w->lits + i * nl))
                rc = fail(c, jb->what, (uint64_t)jb->where);
        }
        lookups += (uint64_t)n_jobs;
        if (rc)
            break;
        if (lay < step)
            expand_tile(c, w, step, lay);
        flush_tile(c, w, (uint32_t)cl, lay);
    }
#ifdef HAVE_STREAM
    _mm_sfence(); /* the streamed texels before the caller reads them */
#endif
    atomic_fetch_add(&c->lookups, lookups * (uint64_t)(u->n_lights ? u->n_lights : 1));
    return rc;
}

static int finite3(const double *v) { return isfinite(v[0]) && isfinite(v[1]) && isfinite(v[2]); }

typedef struct azimuths_ctx {
    const satf_update_source *source;
    const double *centres, *e_s, *e_t;
    double *out;
    atomic_uint_fast64_t bad; /* the first sector (+ 1) whose azimuth is not finite, 0: none */
} azimuths_ctx;

static int azimuths_chunk(uint64_t begin, uint64_t end, void *arg, int worker)
{
    (void)worker;
    azimuths_ctx *c = arg;
    for (uint64_t n = begin; n < end; ++n) {
        c->out[n] = azimuth(c->source, c->centres + 3 * n, c->e_s + 3 * n, c->e_t + 3 * n);
        if (!isfinite(c->out[n])) {
            uint_fast64_t none = 0;
            atomic_compare_exchange_strong(&c->bad, &none, n + 1);
            return HRIRDB_EINVAL;
        }
    }
    return HRIRDB_OK;
}

int satf_update_azimuths(const satf_update_source *source, const double *centres, const double *e_s,
                         const double *e_t, uint64_t n, int threads, double *out, hrirdb_error *err)
{
    if (!source || (n && (!centres || !e_s || !e_t || !out)))
        return hrirdb_fail(err, HRIRDB_EINVAL, "no source, or an input or output buffer is NULL");
    if (!finite3(source->at))
        return hrirdb_fail(err, HRIRDB_EINVAL, "the source's position or direction is not finite");
    if (threads < 0 || threads > 256)
        return hrirdb_fail(err, HRIRDB_EINVAL, "threads = %d must be 0 (one a core) to 256", threads);
    azimuths_ctx c = {source, centres, e_s, e_t, out, 0};
    atomic_init(&c.bad, 0);
    const int rc = threads == 1 || n < 65536 ? azimuths_chunk(0, n, &c, 0)
                                              : hrirdb_parallel(n, 16384, threads, azimuths_chunk, &c, NULL, NULL);
    const unsigned long long bad = atomic_load(&c.bad);
    if (bad)
        return hrirdb_fail(err, HRIRDB_EINVAL, "the direction to the source is not finite at sector %llu", bad - 1);
    return rc ? hrirdb_fail(err, rc, "the azimuths stopped (status %d)", rc) : HRIRDB_OK;
}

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
    if (out->whole_texels && (out->stride != 4 || (out->shadow && out->shadow != out->alpha + 1) ||
                              (out->world && out->world != out->alpha + 2) ||
                              (u->n_lights && out->reflectance[0] != out->alpha + 3)))
        return hrirdb_fail(err, HRIRDB_EINVAL, "whole texels need stride 4 and the shadow, world and first "
                           "reflectance maps in the G, B and A channels of alpha's image");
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
    run_ctx c = {db, u, out, 1 + (u->n_lights ? u->n_lights : 1), 0, 0, 0, NULL};
    atomic_init(&c.lookups, 0);
    atomic_init(&c.what, 0);
    atomic_init(&c.where, 0);
    const int workers = u->threads == 1 || u->clusters < 2 ? 1 : hrirdb_thread_count(u->threads);
    scratch *w = calloc((size_t)workers, sizeof(scratch));
    for (int i = 0; w && i < workers && !rc; ++i)
        rc = scratch_alloc(w + i, u, out, hrirdb_get_params(db)->pixels, c.n_phi);
    if (!w)
        rc = HRIRDB_ENOMEM;
    c.scratch = w;
    if (!rc)
        rc = workers == 1 ? run_chunk(0, u->clusters, &c, 0)
                          : hrirdb_parallel(u->clusters, 1, workers, run_chunk, &c, NULL, NULL);
    for (int i = 0; w && i < workers; ++i)
        scratch_free(w + i);
    free(w);
    out->lookups = atomic_load(&c.lookups);
    const unsigned long long where = atomic_load(&c.where);
    switch (atomic_load(&c.what)) {
    case BAD_DIRECTION:
        return hrirdb_fail(err, HRIRDB_EINVAL, "the direction to the camera or a light is not finite at sector %llu", where);
    case BAD_KEPT_AZIMUTH:
        return hrirdb_fail(err, HRIRDB_EINVAL, "a light's kept azimuth at sector %llu is not in [-pi, pi]", where);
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
