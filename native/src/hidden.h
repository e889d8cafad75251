/* hidden.h — which rings of hair the camera cannot see through the hair in
 * front of them (hrir/hidden.py; issue 13: work only where it shows).
 *
 * Every ring (a section of a cluster: its centre line on screen, its half
 * width and its mean optical depth across its footprint) is drawn front to
 * back into a coarse screen buffer of optical depths. Before its own is
 * added, each ring reads the least depth over the cells whose centres its
 * footprint holds: the hair in front of its least hidden cell. Its own depth
 * goes into the same cells at a cylinder's chord profile (4/π √(1 − ρ²) times
 * the mean, ρ the centre's distance from the line over the half width).
 * How far the result may be trusted is the caller's to measure (hrir/hidden.py's
 * HIDDEN_DEPTH, tested against the compositor's own transmittance).
 */
#ifndef SATF_HIDDEN_H
#define SATF_HIDDEN_H

#include "hrirdb.h"

#ifdef __cplusplus
extern "C" {
#endif

#define SATF_HIDDEN_MAX_CELLS 4096 /* the buffer's cells a side */
#define SATF_HIDDEN_RING 6         /* doubles a ring: ax, ay, bx, by (cells), half width (cells), depth */

/* rings: n x SATF_HIDDEN_RING. The footprint is the rectangle of the ring's
 * half width about its centre line a → b (cells; cell (x, y) spans [x, x + 1)
 * x [y, y + 1)). order: the rings' indices front to back (each once), or NULL (as
 * given). threads 0: one a core (the buffer drawn in stripes of rows; any count
 * gives the same depths). out (n): the least optical depth in front of each
 * ring over the cells it holds (0 where it holds none). Non-finite or negative values, an order
 * that is not a permutation and absurd sizes are refused by name. */
HRIRDB_API int satf_hidden_depth(const double *rings, const int64_t *order, size_t n, int width, int height,
                                 int threads, double *out, hrirdb_error *err);

#ifdef __cplusplus
}
#endif
#endif
