/* sector.c — parameters, random generalized sectors and their features τ
 * (NOTES §3–4, §6). */
#include "internal.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

int hrirdb_fail(hrirdb_error *err, int code, const char *fmt, ...)
{
    if (err) {
        va_list ap;
        va_start(ap, fmt);
        err->code = code;
        vsnprintf(err->message, sizeof err->message, fmt, ap);
        va_end(ap);
    }
    return code;
}

void hrirdb_params_default(hrirdb_params *p)
{
    memset(p, 0, sizeof *p);
    p->grid = 16;
    p->pixels = 16;
    p->samples = 1000;
    p->view_bins = 16;
    p->light_bins = 16;
    p->max_strands = 12;
    p->seed = 20060626u;
    p->sigma_min = 0.03;
    p->sigma_max = 0.10;
    p->c_alpha = 0.35;
    p->k_diffuse = 0.8;
    p->k_specular = 0.4;
    p->phong_exponent = 16.0;
    p->epsilon = 1e-4;
    p->smooth_ratio = 6.0; /* the paper's 1.5 draws strand detail where the strands are not: bench_study */
}

static int check_u32(hrirdb_error *err, const char *name, uint32_t v,
                     uint32_t lo, uint32_t hi)
{
    if (v < lo || v > hi)
        return hrirdb_fail(err, HRIRDB_EINVAL, "%s = %u is outside [%u, %u]",
                           name, v, lo, hi);
    return HRIRDB_OK;
}

static int check_f64(hrirdb_error *err, const char *name, double v, double lo,
                     double hi, int open_lo)
{
    if (!isfinite(v) || v < lo || v > hi || (open_lo && v == lo))
        return hrirdb_fail(err, HRIRDB_EINVAL, "%s = %g is outside %c%g, %g]",
                           name, v, open_lo ? '(' : '[', lo, hi);
    return HRIRDB_OK;
}

int hrirdb_params_check(const hrirdb_params *p, hrirdb_error *err)
{
    int rc;
    if (!p)
        return hrirdb_fail(err, HRIRDB_EINVAL, "params is NULL");
    if ((rc = check_u32(err, "grid", p->grid, 2, 256)) ||
        (rc = check_u32(err, "pixels", p->pixels, 1, HRIRDB_MAX_PIXELS)) ||
        (rc = check_u32(err, "samples", p->samples, 1, 1u << 20)) ||
        (rc = check_u32(err, "view_bins", p->view_bins, 1, 720)) ||
        (rc = check_u32(err, "light_bins", p->light_bins, 1, 720)) ||
        (rc = check_u32(err, "max_strands", p->max_strands, 0, 256)) ||
        (rc = check_f64(err, "sigma_min", p->sigma_min, 0.0, 1.0, 1)) ||
        (rc = check_f64(err, "sigma_max", p->sigma_max, 0.0, 1.0, 1)) ||
        (rc = check_f64(err, "c_alpha", p->c_alpha, 0.0, 1e6, 1)) ||
        (rc = check_f64(err, "k_diffuse", p->k_diffuse, 0.0, 100.0, 0)) ||
        (rc = check_f64(err, "k_specular", p->k_specular, 0.0, 100.0, 0)) ||
        (rc = check_f64(err, "phong_exponent", p->phong_exponent, 0.0, 1e4, 0)) ||
        (rc = check_f64(err, "epsilon", p->epsilon, 0.0, 0.5, 1)) ||
        (rc = check_f64(err, "smooth_ratio", p->smooth_ratio, 0.0, 10.0, 0)))
        return rc;
    if (p->sigma_min > p->sigma_max)
        return hrirdb_fail(err, HRIRDB_EINVAL,
                           "sigma_min = %g is larger than sigma_max = %g",
                           p->sigma_min, p->sigma_max);
    double bytes = (double)p->samples * p->view_bins * p->light_bins * 2.0 *
                   p->pixels * sizeof(float);
    if (bytes > 4.0 * 1024 * 1024 * 1024)
        return hrirdb_fail(err, HRIRDB_EINVAL,
                           "samples x view_bins x light_bins x pixels makes "
                           "%.0f MiB of records, over the 4096 MiB limit",
                           bytes / (1024.0 * 1024.0));
    return HRIRDB_OK;
}

uint64_t hrirdb_splitmix64(uint64_t *state)
{
    uint64_t z = (*state += 0x9E3779B97F4A7C15ull);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    return z ^ (z >> 31);
}

static double uniform01(uint64_t *state)
{
    return (double)(hrirdb_splitmix64(state) >> 11) * (1.0 / 9007199254740992.0);
}

/* Sample i draws from its own stream, so samples are independent of the
 * order (and thread) they are made in. The Python reference repeats this. */
void hrirdb_sample_into(const hrirdb_params *p, uint32_t index, double *density,
                        double *sigma_mean)
{
    const uint32_t G = p->grid;
    uint64_t state = p->seed ^ ((uint64_t)index * 0xD1B54A32D192ED03ull);
    (void)hrirdb_splitmix64(&state);
    uint32_t count = (uint32_t)(uniform01(&state) * (p->max_strands + 1));
    if (count > p->max_strands)
        count = p->max_strands;
    memset(density, 0, sizeof(double) * G * G);
    double sum_sigma = 0.0;
    for (uint32_t k = 0; k < count; ++k) {
        double cs = uniform01(&state);
        double ct = uniform01(&state);
        double sg = p->sigma_min + (p->sigma_max - p->sigma_min) * uniform01(&state);
        double inv = 1.0 / (2.0 * sg * sg);
        sum_sigma += sg;
        for (uint32_t j = 0; j < G; ++j) {
            double dt = (j + 0.5) / G - ct;
            for (uint32_t i = 0; i < G; ++i) {
                double ds = (i + 0.5) / G - cs;
                density[j * G + i] += exp(-(ds * ds + dt * dt) * inv);
            }
        }
    }
    *sigma_mean = count ? sum_sigma / count : 0.0;
}

/* τ = (mean density, density-weighted centroid along s, along t); the centroid
 * of an empty sector is its centre (0.5, 0.5) [choice, NOTES §4]. */
void hrirdb_tau(uint32_t grid, const double *density, float tau[3])
{
    double sum = 0.0, ms = 0.0, mt = 0.0;
    for (uint32_t j = 0; j < grid; ++j)
        for (uint32_t i = 0; i < grid; ++i) {
            double r = density[j * grid + i];
            sum += r;
            ms += r * ((i + 0.5) / grid);
            mt += r * ((j + 0.5) / grid);
        }
    tau[0] = (float)(sum / ((double)grid * grid));
    if (sum > 1e-12) {
        tau[1] = (float)(ms / sum);
        tau[2] = (float)(mt / sum);
    } else {
        tau[1] = tau[2] = 0.5f;
    }
}

int hrirdb_sample(const hrirdb_params *p, uint32_t index, double *density,
                  double *sigma_mean, float tau[3], hrirdb_error *err)
{
    int rc = hrirdb_params_check(p, err);
    if (rc)
        return rc;
    if (!density || !sigma_mean || !tau)
        return hrirdb_fail(err, HRIRDB_EINVAL, "an output buffer is NULL");
    hrirdb_sample_into(p, index, density, sigma_mean);
    hrirdb_tau(p->grid, density, tau);
    return HRIRDB_OK;
}

static int check_density(uint32_t grid, const double *density, hrirdb_error *err)
{
    if (!density)
        return hrirdb_fail(err, HRIRDB_EINVAL, "density is NULL");
    for (size_t i = 0; i < (size_t)grid * grid; ++i)
        if (!isfinite(density[i]) || density[i] < 0.0)
            return hrirdb_fail(err, HRIRDB_EINVAL,
                               "density[%zu] = %g is not a finite value >= 0", i,
                               density[i]);
    return HRIRDB_OK;
}

int hrirdb_features_of(uint32_t grid, const double *density, float tau[3],
                       hrirdb_error *err)
{
    int rc;
    if (grid < 2 || grid > 256)
        return hrirdb_fail(err, HRIRDB_EINVAL, "grid = %u is outside [2, 256]", grid);
    if ((rc = check_density(grid, density, err)))
        return rc;
    hrirdb_tau(grid, density, tau);
    return HRIRDB_OK;
}

int hrirdb_trace(const hrirdb_params *p, const double *density,
                 double sigma_mean, double phi_v, double phi_l, float *out_e,
                 float *out_alpha, hrirdb_error *err)
{
    int rc;
    if ((rc = hrirdb_params_check(p, err)) || (rc = check_density(p->grid, density, err)))
        return rc;
    if (!isfinite(sigma_mean) || sigma_mean < 0.0 || sigma_mean > 1.0)
        return hrirdb_fail(err, HRIRDB_EINVAL, "sigma_mean = %g is outside [0, 1]",
                           sigma_mean);
    if (!isfinite(phi_v) || !isfinite(phi_l))
        return hrirdb_fail(err, HRIRDB_EINVAL, "phi_v = %g, phi_l = %g: not finite",
                           phi_v, phi_l);
    if (!out_e || !out_alpha)
        return hrirdb_fail(err, HRIRDB_EINVAL, "an output buffer is NULL");
    hrirdb_tracer t;
    if (hrirdb_tracer_init(&t, p))
        return hrirdb_fail(err, HRIRDB_ENOMEM, "out of memory for the tracer");
    hrirdb_trace_one(&t, density, sigma_mean, phi_v, phi_l, out_e, out_alpha);
    hrirdb_tracer_free(&t);
    return HRIRDB_OK;
}
