/* fibre.h — the hair fibre model's native half (hrir/fibre.py is its home and
 * the numpy oracle of both entries): Cycles' Principled Hair (Chiang) in the
 * far field. satf_fibre_bake fills the h-averaged azimuthal table of one
 * (IOR, radial roughness); satf_fibre_longitudinal is Cycles' M_p, which the
 * CPU compositor's frame evaluates per texel. Errors as hrirdb.h reports them.
 */
#ifndef SATF_FIBRE_H
#define SATF_FIBRE_H

#include "hrirdb.h"

#ifdef __cplusplus
extern "C" {
#endif

/* The azimuthal table into out (n_theta x n_u x n_phi x 4 doubles): N̄_R, N̄_TT,
 * N̄_TRT (each averaged over its φ bin) and Ā_res at |sin θ_o| = i/(n_theta−1),
 * u = e^{−σ_a} = j/(n_u−1), φ = k·π/(n_phi−1), over n_h midpoints in γ_o
 * (hrir/fibre.py `azimuthal_table` defines it). ior >= 1; radial_roughness is
 * clamped to [0.001, 1] as Cycles does; sizes 2..4096 (n_h 1..65536).
 * threads: 0 one a core; any count gives the same table. */
HRIRDB_API int satf_fibre_bake(int n_theta, int n_u, int n_phi, int n_h, double ior,
                               double radial_roughness, int threads, double *out, hrirdb_error *err);

/* Cycles' longitudinal M(θ_i, θ_o; v): exp(ln I0(cos_i cos_o / v) − sin_i sin_o / v + c(v)),
 * c(v) = −ln(2v sinh(1/v)), ln I0 as Cycles' (its 10-term series, the asymptote above 12). */
double satf_fibre_longitudinal(double sin_i, double cos_i, double sin_o, double cos_o, double v);

/* ln(2v sinh(1/v)) negated, without overflow at small v. */
double satf_fibre_normalizer(double v);

#ifdef __cplusplus
}
#endif
#endif
