/* trace.c — planar ray tracing of one generalized sector (NOTES §5, eq. 5).
 *
 * For a view azimuth, P parallel rays cross the sector's (s, t) square along
 * d = -(cos phi_v, sin phi_v), one step per grid cell. At each step the local
 * opacity is alpha(h) = min(1, c_alpha * rho(h)) and the reflectance re(h) is
 * Phong lit from phi_l with the normal n = -grad rho / |grad rho| (pointing
 * out of the strands). Accumulation is front to back (eq. 5):
 *     e  += (1 - alpha_R) * alpha(h) * re(h)
 *     alpha_R += (1 - alpha_R) * alpha(h)
 * until alpha_R >= 1 - epsilon. Since the weights (1 - alpha_R) alpha(h) do not
 * depend on the light, a view is marched once and shaded for every light bin.
 *
 * Flat density (grad rho -> 0) has no normal: re blends continuously to the
 * diffuse average k_d / pi with the weight |g|^2 / (|g|^2 + g0^2), g0 = 1e-3
 * [choice; keeps re continuous where the normal is undefined].
 *
 * Both arrays are then smoothed by a normalized 1-D Gaussian of width
 * smooth_ratio x the mean strand width (NOTES §5: the paper's 1.5x; the default is 6,
 * hrir/db.py says why), edges replicated.
 */
#include "internal.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#define GRAD_FLOOR 1e-3

int hrirdb_tracer_init(hrirdb_tracer *t, const hrirdb_params *p)
{
    memset(t, 0, sizeof *t);
    t->p = p;
    const size_t G = p->grid, P = p->pixels;
    t->max_steps = (size_t)ceil(1.5 * (double)G) + 4;
    const size_t rs = P * t->max_steps;
    const size_t kr = (size_t)ceil(3.0 * p->smooth_ratio * (double)P) + 2;
    t->grad_s = malloc(sizeof(double) * G * G);
    t->grad_t = malloc(sizeof(double) * G * G);
    t->weight = malloc(sizeof(double) * rs);
    t->nx = malloc(sizeof(double) * rs);
    t->ny = malloc(sizeof(double) * rs);
    t->nw = malloc(sizeof(double) * rs);
    t->step_count = malloc(sizeof(uint32_t) * P);
    t->acc_e = malloc(sizeof(double) * P);
    t->acc_a = malloc(sizeof(double) * P);
    t->kernel = malloc(sizeof(double) * (2 * kr + 1));
    t->tmp = malloc(sizeof(double) * P);
    if (!t->grad_s || !t->grad_t || !t->weight || !t->nx || !t->ny || !t->nw ||
        !t->step_count || !t->acc_e || !t->acc_a || !t->kernel || !t->tmp) {
        hrirdb_tracer_free(t);
        return HRIRDB_ENOMEM;
    }
    return HRIRDB_OK;
}

void hrirdb_tracer_free(hrirdb_tracer *t)
{
    free(t->grad_s);
    free(t->grad_t);
    free(t->weight);
    free(t->nx);
    free(t->ny);
    free(t->nw);
    free(t->step_count);
    free(t->acc_e);
    free(t->acc_a);
    free(t->kernel);
    free(t->tmp);
    memset(t, 0, sizeof *t);
}

/* Central differences inside, one-sided at the edges (numpy.gradient). */
static void gradient(uint32_t G, const double *rho, double *gs, double *gt)
{
    const double h = 1.0 / G;
    for (uint32_t j = 0; j < G; ++j)
        for (uint32_t i = 0; i < G; ++i) {
            const size_t at = (size_t)j * G + i;
            if (i == 0)
                gs[at] = (rho[at + 1] - rho[at]) / h;
            else if (i == G - 1)
                gs[at] = (rho[at] - rho[at - 1]) / h;
            else
                gs[at] = (rho[at + 1] - rho[at - 1]) / (2.0 * h);
            if (j == 0)
                gt[at] = (rho[at + G] - rho[at]) / h;
            else if (j == G - 1)
                gt[at] = (rho[at] - rho[at - G]) / h;
            else
                gt[at] = (rho[at + G] - rho[at - G]) / (2.0 * h);
        }
}

typedef struct bilinear {
    size_t at;
    double fx, fy;
} bilinear;

/* Cell-centred samples at (i + 0.5) / G; outside the centres, clamped. */
static bilinear bilinear_at(uint32_t G, double s, double t)
{
    bilinear b;
    double u = s * G - 0.5, v = t * G - 0.5;
    const double top = (double)(G - 1);
    u = u < 0.0 ? 0.0 : (u > top ? top : u);
    v = v < 0.0 ? 0.0 : (v > top ? top : v);
    uint32_t i = (uint32_t)u, j = (uint32_t)v;
    if (i > G - 2)
        i = G - 2;
    if (j > G - 2)
        j = G - 2;
    b.fx = u - i;
    b.fy = v - j;
    b.at = (size_t)j * G + i;
    return b;
}

static double bilinear_get(const bilinear *b, uint32_t G, const double *a)
{
    const double *r = a + b->at;
    return (1.0 - b->fy) * ((1.0 - b->fx) * r[0] + b->fx * r[1]) +
           b->fy * ((1.0 - b->fx) * r[G] + b->fx * r[G + 1]);
}

/* The ray geometry of pixel j for view direction d: entry distance, length. */
typedef struct ray {
    double ox, oy, dx, dy, enter, length;
} ray;

static ray pixel_ray(uint32_t P, uint32_t j, double dx, double dy)
{
    ray r;
    const double px = -dy, py = dx;
    const double centre = 0.5 * (px + py);
    const double half = 0.5 * (fabs(px) + fabs(py));
    const double o = centre + half * (2.0 * (j + 0.5) / P - 1.0);
    r.ox = o * px;
    r.oy = o * py;
    r.dx = dx;
    r.dy = dy;
    double lo = -INFINITY, hi = INFINITY;
    const double org[2] = {r.ox, r.oy}, dir[2] = {dx, dy};
    for (int a = 0; a < 2; ++a) {
        if (fabs(dir[a]) < 1e-12) {
            if (org[a] < 0.0 || org[a] > 1.0)
                lo = INFINITY;
            continue;
        }
        double t1 = (0.0 - org[a]) / dir[a], t2 = (1.0 - org[a]) / dir[a];
        if (t1 > t2) {
            double x = t1;
            t1 = t2;
            t2 = x;
        }
        lo = t1 > lo ? t1 : lo;
        hi = t2 < hi ? t2 : hi;
    }
    r.enter = lo;
    r.length = (hi > lo && isfinite(lo)) ? hi - lo : 0.0;
    return r;
}

/* March the P rays of one view; fills weights, normals and acc_a. */
static uint64_t march_view(hrirdb_tracer *t, const double *rho, double phi_v)
{
    const hrirdb_params *p = t->p;
    const uint32_t G = p->grid, P = p->pixels;
    const double dx = -cos(phi_v), dy = -sin(phi_v), step = 1.0 / G;
    const double stop = 1.0 - p->epsilon;
    uint64_t steps = 0;
    for (uint32_t j = 0; j < P; ++j) {
        const ray r = pixel_ray(P, j, dx, dy);
        size_t n = (size_t)floor(r.length / step + 0.5);
        if (n > t->max_steps)
            n = t->max_steps;
        double alpha_r = 0.0;
        uint32_t kept = 0;
        double *w = t->weight + (size_t)j * t->max_steps;
        double *nx = t->nx + (size_t)j * t->max_steps;
        double *ny = t->ny + (size_t)j * t->max_steps;
        double *nw = t->nw + (size_t)j * t->max_steps;
        for (size_t k = 0; k < n; ++k) {
            ++steps;
            const double along = r.enter + (k + 0.5) * step;
            const bilinear b = bilinear_at(G, r.ox + along * r.dx, r.oy + along * r.dy);
            double a = p->c_alpha * bilinear_get(&b, G, rho);
            a = a > 1.0 ? 1.0 : (a > 0.0 ? a : 0.0);
            if (a <= 0.0)
                continue;
            const double wt = (1.0 - alpha_r) * a;
            const double gs = bilinear_get(&b, G, t->grad_s);
            const double gt = bilinear_get(&b, G, t->grad_t);
            const double g2 = gs * gs + gt * gt;
            const double gn = sqrt(g2);
            w[kept] = wt;
            nx[kept] = gn > 0.0 ? -gs / gn : 0.0;
            ny[kept] = gn > 0.0 ? -gt / gn : 0.0;
            nw[kept] = g2 / (g2 + GRAD_FLOOR * GRAD_FLOOR);
            ++kept;
            alpha_r += wt;
            if (alpha_r >= stop)
                break;
        }
        t->step_count[j] = kept;
        t->acc_a[j] = alpha_r > 1.0 ? 1.0 : alpha_r;
    }
    return steps;
}

static double power(double x, double e)
{
    if (e == floor(e) && e <= 64.0) {
        unsigned k = (unsigned)e;
        double r = 1.0;
        while (k) {
            if (k & 1u)
                r *= x;
            x *= x;
            k >>= 1;
        }
        return r;
    }
    return pow(x, e);
}

/* e[j] = sum over the kept steps of weight * re(h) for one light. */
static void shade_view(hrirdb_tracer *t, double phi_v, double phi_l)
{
    const hrirdb_params *p = t->p;
    const double vx = cos(phi_v), vy = sin(phi_v);
    const double lx = cos(phi_l), ly = sin(phi_l);
    const double flat = p->k_diffuse / 3.14159265358979323846;
    for (uint32_t j = 0; j < p->pixels; ++j) {
        const size_t base = (size_t)j * t->max_steps;
        double e = 0.0;
        for (uint32_t k = 0; k < t->step_count[j]; ++k) {
            const double nx = t->nx[base + k], ny = t->ny[base + k];
            const double gw = t->nw[base + k];
            const double ndl = nx * lx + ny * ly;
            double re = flat * (1.0 - gw);
            if (ndl > 0.0) {
                const double rx = 2.0 * ndl * nx - lx, ry = 2.0 * ndl * ny - ly;
                double rdv = rx * vx + ry * vy;
                rdv = rdv > 0.0 ? (rdv < 1.0 ? rdv : 1.0) : 0.0;
                re += gw * (p->k_diffuse * ndl + p->k_specular * power(rdv, p->phong_exponent));
            }
            e += t->weight[base + k] * re;
        }
        t->acc_e[j] = e;
    }
}

/* Build the normalized kernel for one view; returns its radius (0: none). */
static int smoothing_kernel(hrirdb_tracer *t, double phi_v, double sigma_mean)
{
    const hrirdb_params *p = t->p;
    const double dx = -cos(phi_v), dy = -sin(phi_v);
    const double extent = fabs(dx) + fabs(dy); /* the square seen across the rays */
    const double sigma_px = p->smooth_ratio * sigma_mean * p->pixels / extent;
    if (!(sigma_px >= 0.05))
        return 0;
    int radius = (int)ceil(3.0 * sigma_px);
    const int cap = (int)ceil(3.0 * p->smooth_ratio * (double)p->pixels) + 1;
    if (radius > cap)
        radius = cap;
    double sum = 0.0;
    for (int k = -radius; k <= radius; ++k) {
        const double v = exp(-0.5 * (k / sigma_px) * (k / sigma_px));
        t->kernel[k + radius] = v;
        sum += v;
    }
    for (int k = 0; k <= 2 * radius; ++k)
        t->kernel[k] /= sum;
    return radius;
}

static void smooth_into(hrirdb_tracer *t, int radius, const double *in, float *out)
{
    const int P = (int)t->p->pixels;
    for (int j = 0; j < P; ++j) {
        double v = 0.0;
        if (radius == 0) {
            v = in[j];
        } else {
            for (int k = -radius; k <= radius; ++k) {
                int at = j + k;
                at = at < 0 ? 0 : (at >= P ? P - 1 : at);
                v += t->kernel[k + radius] * in[at];
            }
        }
        out[j] = (float)v;
    }
}

uint64_t hrirdb_trace_one(hrirdb_tracer *t, const double *density,
                          double sigma_mean, double phi_v, double phi_l,
                          float *out_e, float *out_a)
{
    gradient(t->p->grid, density, t->grad_s, t->grad_t);
    const uint64_t steps = march_view(t, density, phi_v);
    shade_view(t, phi_v, phi_l);
    const int radius = smoothing_kernel(t, phi_v, sigma_mean);
    smooth_into(t, radius, t->acc_e, out_e);
    smooth_into(t, radius, t->acc_a, out_a);
    return steps;
}

uint64_t hrirdb_trace_sector(hrirdb_tracer *t, const double *density,
                             double sigma_mean, float *out)
{
    const hrirdb_params *p = t->p;
    const uint32_t P = p->pixels, V = p->view_bins, L = p->light_bins;
    uint64_t steps = 0;
    gradient(p->grid, density, t->grad_s, t->grad_t);
    for (uint32_t bv = 0; bv < V; ++bv) {
        const double phi_v = HRIRDB_TWO_PI * bv / V;
        steps += march_view(t, density, phi_v) * L; /* counted per record */
        const int radius = smoothing_kernel(t, phi_v, sigma_mean);
        for (uint32_t bl = 0; bl < L; ++bl) {
            float *rec = out + ((size_t)bv * L + bl) * 2 * P;
            shade_view(t, phi_v, HRIRDB_TWO_PI * bl / L);
            smooth_into(t, radius, t->acc_e, rec);
            if (bl == 0)
                smooth_into(t, radius, t->acc_a, rec + P);
            else
                memcpy(rec + P, out + (size_t)bv * L * 2 * P + P, sizeof(float) * P);
        }
    }
    return steps;
}
