/* update.h — the on-line SATF maps in native code (NOTES §7.1–7.4, eq. 4, 6, 7, 12).
 *
 * The arithmetic of hrir/satf.py's numpy path (MapBuilder.update), which the
 * tests hold it to: per sector the view and light azimuths, per HSV eq. 6's
 * uniformity test, one texel row a sector (an HSV spans its two sectors' rows;
 * eq. 7 is the bilinear filter between them) showing the record at the mean
 * parameters of a uniform HSV beside it (its top row before its bottom) or
 * else the sector's own, written into the reflectance, α and world atlases at
 * the texels hrir.shells.hsv_texels gives (a bottom row that the HSV above
 * starts on is written once), then eq. 12's self-shadow from the α of the
 * layers outside. The static part (sector axes, DB neighbours, eq. 6's τ
 * part, texels) is the caller's, found once per groom.
 */
#ifndef SATF_UPDATE_H
#define SATF_UPDATE_H

#include "hrirdb.h"

#ifdef __cplusplus
extern "C" {
#endif

#define SATF_UPDATE_MAX_LIGHTS 64

enum { SATF_SHADOW_NONE = -1, SATF_SHADOW_SUM = 0, SATF_SHADOW_PRODUCT = 1 };

/* The camera or a light, as the sector centres see it. */
typedef struct satf_update_source {
    int from_point; /* 1: toward `at` from each sector centre; 0: along `at` everywhere (a sun, an orthographic view) */
    double at[3];
} satf_update_source;

typedef struct satf_update {
    /* the groom's layout: sectors C x L x S x U, HSVs in face order C x L x (S-1) x U (the geometry's order) */
    uint32_t clusters, sections, layers, sectors;
    const double *centres, *e_s, *e_t;                /* per sector x 3 */
    const int32_t *sector_ids; const double *sector_w; /* per sector x HRIRDB_KMAX (ids -1 past the last; a DB
                                                          has at most 2^20 samples, so 32 bits: half the bytes) */
    const int32_t *mean_ids; const double *mean_w;     /* per HSV x HRIRDB_KMAX: at each HSV's mean τ */
    const double *dtau2;                               /* per HSV: eq. 6's τ part, squared */
    const int64_t *texel;                              /* per HSV: its top row's first texel */
    const uint8_t *skip;                               /* per cluster: 1 keeps its texels as they are (out of view), or NULL */
    const uint8_t *hidden;                             /* per cluster x section (C x S): 1 where the camera cannot see
                                                          the section's ring, or NULL (none): a row whose section and
                                                          the (kept) sections beside it are all hidden keeps its texels
                                                          and gets no record (its HSVs' eq. 6 not tested) */
    const uint8_t *level;                              /* per cluster: level of detail, or NULL (all 0): at level n
                                                          only every 2^n-th section's sectors (and the last's) get a
                                                          record, written in order to the tile's first rows (where
                                                          hrir.shells.level_mesh's quads sample them; the rows after
                                                          are left as they are; eq. 6 not tested) */
    const uint8_t *mesh_level;                         /* per cluster: the level whose rows are written (the mesh
                                                          it shows), at most its `level`, or NULL (its level's):
                                                          finer, each row between two record sections gets
                                                          their lerp at its place (eq. 7), so a moving view's
                                                          coarser records need no other mesh */
    int64_t map_width, map_height;                     /* the atlases; a bottom row is one width above its top */
    /* this view and these lights */
    satf_update_source camera;
    satf_update_source lights[SATF_UPDATE_MAX_LIGHTS];
    int n_lights;                  /* 0: only α, at a light azimuth of 0 */
    double kappa;                  /* eq. 6's threshold */
    const double *lit[SATF_UPDATE_MAX_LIGHTS]; /* per light: the share past shadows per sector, or NULL (all) */
    const double *light_phi[SATF_UPDATE_MAX_LIGHTS]; /* per light: its azimuth at every sector as
                                                        satf_update_azimuths makes it (a light that stands
                                                        between updates: kept by the caller), or NULL (made here) */
    const double *world_lit;       /* per sector: the world's light reaching it, or NULL (no world atlas) */
    int shadow_form;               /* SATF_SHADOW_*: eq. 12 */
    double k_shadow;
    int threads;                   /* 0: one a core */
} satf_update;

typedef struct satf_update_maps {
    int64_t stride;                                 /* floats from one texel of a map to the next: 1, or 4 for
                                                       maps that are channels of RGBA images (each pointer at its channel) */
    int64_t whole_texels;                           /* 1: alpha's image is RGBA (stride 4) with the shadow, world and
                                                       first reflectance maps in G, B and A; its HSV texels are
                                                       written whole, a channel without a map this update as
                                                       hrir.satf.Images holds it (1 shadow, 1 world, 0 reflectance) */
    float *alpha;                                   /* map_height x map_width texels */
    float *reflectance[SATF_UPDATE_MAX_LIGHTS];     /* one per light */
    float *shadow;                                  /* or NULL: with shadow_form SATF_SHADOW_NONE */
    float *world;                                   /* or NULL: with world_lit NULL */
    uint8_t *uniform;                               /* per HSV: 1 where eq. 6 passed; may be NULL */
    uint64_t lookups;                               /* out: records blended, every light counted */
} satf_update_maps;

/* Fill the maps' HSV texels (the atlas padding is left as it is: 0 for the
 * maps, 1 for the shadow is what the numpy path leaves there). Refuses, naming
 * it, a size or texel outside the atlas, a neighbour that is not a sample of
 * `db`, a weight outside [0, 1], a NaN setting or source, and a direction that
 * is not finite at some sector. */
HRIRDB_API int satf_update_run(const hrirdb *db, const satf_update *u, satf_update_maps *out, hrirdb_error *err);

/* Every sector's azimuth of `source` in its frame (the update's own
 * arithmetic, bit for bit), into out[n]: what satf_update.light_phi takes for
 * a light that stands while the view moves. Refuses a source that is not
 * finite and, naming it, a sector where the azimuth is not. */
HRIRDB_API int satf_update_azimuths(const satf_update_source *source, const double *centres, const double *e_s,
                                    const double *e_t, uint64_t n, int threads, double *out, hrirdb_error *err);

#ifdef __cplusplus
}
#endif
#endif
