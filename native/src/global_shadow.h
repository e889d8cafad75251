/* global_shadow.h — the global shadows' light-space grid in native code (NOTES §7.4,
 * hrir/global_shadow.py): the sectors' extinction masses splatted trilinearly
 * into an n³ grid aligned with the light, summed toward it, read back at the
 * sectors. The arithmetic of hrir/global_shadow.py's numpy path, bit for bit
 * (the splat in its order, on one thread; the read-back on every core).
 */
#ifndef SATF_GLOBAL_SHADOW_H
#define SATF_GLOBAL_SHADOW_H

#include "hrirdb.h"

#ifdef __cplusplus
extern "C" {
#endif

#define SATF_GLOBAL_SHADOW_MAX_CELLS 1024 /* cells a side */

/* A light's grid: a cube of cells a side (2..SATF_GLOBAL_SHADOW_MAX_CELLS) of
 * size h and volume volume (h³, as the caller computes it); a point p lies at
 * ((p − origin) · basis + half) / h cells, basis' columns u, v, w (w toward
 * the light). */
typedef struct satf_global_shadow_grid {
    double origin[3];
    double basis[3][3]; /* row i: the world axis i's components along u, v, w */
    double half, h, volume;
    int cells;
} satf_global_shadow_grid;

/* One light's optical depth at m points (centres, m x 3, world space) with
 * extinction masses mass (m): splatted trilinearly into the grid (points outside
 * clipped into it), summed toward the light, read back. out (m): the depth from
 * the light down to each point, its own cell's density left out, at least 0.
 * threads 0: one a core; any count gives the same depths. Non-finite points,
 * masses or grids and absurd sizes are refused by name. */
HRIRDB_API int satf_global_shadow_depth(const satf_global_shadow_grid *grid, const double *centres,
                                        const double *mass, size_t m, int threads, double *out,
                                        hrirdb_error *err);

#ifdef __cplusplus
}
#endif
#endif
