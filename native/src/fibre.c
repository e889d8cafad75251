/* fibre.c — the fibre model's native half (fibre.h; hrir/fibre.py defines it). */
#include "fibre.h"

#include "internal.h"

#include <math.h>
#include <stdlib.h>

#define PI 3.14159265358979323846

double satf_fibre_normalizer(double v)
{
    return -1.0 / v - log(v) - log1p(-exp(-2.0 / v));
}

static double log_bessel_i0(double x)
{
    if (x > 12.0)
        return x + 0.5 * (1.0 / (8.0 * x) - log(2.0 * PI) - log(x));
    const double y = 0.25 * x * x;
    double total = 1.0, term = 1.0;
    for (int k = 1; k < 10; ++k) {
        term *= y / (double)(k * k);
        total += term;
    }
    return log(total);
}

double satf_fibre_longitudinal(double sin_i, double cos_i, double sin_o, double cos_o, double v)
{
    return exp(log_bessel_i0(cos_i * cos_o / v) - sin_i * sin_o / v + satf_fibre_normalizer(v));
}

static double fresnel(double c, double eta)
{
    c = fabs(c);
    const double g2 = eta * eta - 1.0 + c * c;
    if (!(g2 > 0.0))
        return 1.0;
    const double g = sqrt(g2);
    const double a = (g - c) / fmax(g + c, 1e-300);
    const double b = (c * (g + c) - 1.0) / fmax(c * (g - c) + 1.0, 1e-300);
    return 0.5 * a * a * (1.0 + b * b);
}

/* The cumulative of the trimmed logistic repeated every 2π. */
static double wrapped_cdf(double x, double s, double lo)
{
    const double k = floor((x + PI) / (2.0 * PI));
    const double y = x - 2.0 * PI * k;
    const double cdf = 1.0 / (1.0 + exp(fmin(-y / s, 700.0)));
    return k + (cdf - lo) / (1.0 - 2.0 * lo);
}

typedef struct bake_job {
    int n_theta, n_u, n_phi, n_h;
    double eta, s, lo;
    double *out;
} bake_job;

/* One |sin θ_o| row of the table: per h node its geometry, attenuations for every u and
 * bin-averaged logistics for every φ, summed into the row. */
static int bake_rows(uint64_t begin, uint64_t end, void *ctx, int worker)
{
    (void)worker;
    const bake_job *j = ctx;
    const int nu = j->n_u, nphi = j->n_phi;
    const double half = 0.5 * PI / (nphi - 1);
    double *a = malloc(sizeof(double) * (size_t)nu * 4);
    double *n = malloc(sizeof(double) * (size_t)nphi * 3);
    if (!a || !n) {
        free(a);
        free(n);
        return HRIRDB_ENOMEM;
    }
    for (uint64_t row = begin; row < end; ++row) {
        const double sin_o = (double)row / (j->n_theta - 1);
        const double cos_o = sqrt(fmax(1.0 - sin_o * sin_o, 0.0));
        const double sin_t = sin_o / j->eta;
        const double cos_t = sqrt(fmax(1.0 - sin_t * sin_t, 0.0));
        double *out = j->out + row * (size_t)nu * nphi * 4;
        for (size_t k = 0; k < (size_t)nu * nphi * 4; ++k)
            out[k] = 0.0;
        for (int hi = 0; hi < j->n_h; ++hi) {
            const double gamma_o = (hi + 0.5) * (PI / j->n_h) - 0.5 * PI;
            const double h = sin(gamma_o);
            const double weight = 0.5 * cos(gamma_o) * (PI / j->n_h);
            double sin_gt = h * cos_o / sqrt(fmax(j->eta * j->eta - sin_o * sin_o, 1e-300));
            sin_gt = fmin(fmax(sin_gt, -1.0), 1.0);
            const double gamma_t = asin(sin_gt);
            const double f = fresnel(cos_o * cos(gamma_o), j->eta);
            const double path = 2.0 * sqrt(1.0 - sin_gt * sin_gt) / fmax(cos_t, 1e-300);
            for (int ui = 0; ui < nu; ++ui) {
                const double u = (double)ui / (nu - 1);
                const double t = u > 0.0 ? exp(path * log(u)) : (path > 0.0 ? 0.0 : 1.0);
                const double tt = (1.0 - f) * (1.0 - f) * t, trt = tt * t * f, tf = t * f;
                double *ap = a + 4 * ui;
                ap[0] = f;
                ap[1] = tt;
                ap[2] = trt;
                ap[3] = trt * tf / fmax(1.0 - tf, 1e-300);
            }
            for (int p = 0; p < 3; ++p) {
                const double centre = 2.0 * p * gamma_t - 2.0 * gamma_o + p * PI;
                for (int k = 0; k < nphi; ++k) {
                    const double x = k * (PI / (nphi - 1)) - centre;
                    n[p * nphi + k] =
                        (wrapped_cdf(x + half, j->s, j->lo) - wrapped_cdf(x - half, j->s, j->lo)) / (2.0 * half);
                }
            }
            for (int ui = 0; ui < nu; ++ui) {
                double *cell = out + (size_t)ui * nphi * 4;
                const double *ap = a + 4 * ui;
                for (int k = 0; k < nphi; ++k) {
                    for (int p = 0; p < 3; ++p)
                        cell[4 * k + p] += weight * ap[p] * n[p * nphi + k];
                    cell[4 * k + 3] += weight * ap[3];
                }
            }
        }
    }
    free(a);
    free(n);
    return HRIRDB_OK;
}

int satf_fibre_bake(int n_theta, int n_u, int n_phi, int n_h, double ior, double radial_roughness,
                    int threads, double *out, hrirdb_error *err)
{
    if (!out)
        return hrirdb_fail(err, HRIRDB_EINVAL, "the table's buffer is NULL");
    if (n_theta < 2 || n_theta > 4096 || n_u < 2 || n_u > 4096 || n_phi < 2 || n_phi > 4096 || n_h < 1 ||
        n_h > 65536)
        return hrirdb_fail(err, HRIRDB_EINVAL, "table sizes %d x %d x %d over %d h nodes are outside 2..4096 (h 1..65536)",
                           n_theta, n_u, n_phi, n_h);
    if (!(ior >= 1.0) || !isfinite(ior))
        return hrirdb_fail(err, HRIRDB_EINVAL, "the IOR %g must be finite and >= 1", ior);
    if (!isfinite(radial_roughness))
        return hrirdb_fail(err, HRIRDB_EINVAL, "the radial roughness %g must be finite", radial_roughness);
    const double b = fmin(fmax(radial_roughness, 0.001), 1.0);
    const double s = sqrt(PI / 8.0) * (0.265 * b + 1.194 * b * b + 5.372 * pow(b, 22));
    bake_job j = {n_theta, n_u, n_phi, n_h, ior, s, PI / s < 700 ? 1.0 / (1.0 + exp(PI / s)) : 0.0, out};
    const int rc = hrirdb_parallel((uint64_t)n_theta, 1, threads, bake_rows, &j, NULL, NULL);
    if (rc != HRIRDB_OK)
        return hrirdb_fail(err, rc, "the fibre table's bake failed (out of memory)");
    return HRIRDB_OK;
}
