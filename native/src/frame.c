/* frame.c — the CPU compositor's inner loop (frame.h; NOTES §7.3–7.6, eq. 8–14):
 * rasterize the shell quads, shade each (pixel, triangle) once at the centroid
 * of its covered sub-samples, composite every sub-sample near to far, average.
 * The same arithmetic as hrir/composite.py's numpy path, which tests hold it to.
 */
#include "frame.h"

#include "fibre.h"

#include "internal.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#define EDGE_SLACK 1e-9
#define ALPHA_CEILING (1.0 - 1e-6)
#define MIN(a, b) ((a) < (b) ? (a) : (b))
#define MAX(a, b) ((a) > (b) ? (a) : (b))
#define FACES_PER_CHUNK 2048

typedef struct fragment {
    uint32_t sub;   /* sub-sample id, row-major from the bottom row */
    uint32_t tri;   /* 2 x face + 0 or 1: breaks depth ties the same way on any thread count */
    double depth;   /* view depth at the shading point (float64, as the numpy path sorts it) */
    float alpha;
    float rgb[3];   /* colour times alpha */
} fragment;

typedef struct fragments {
    fragment *v;
    size_t n, cap;
} fragments;

static int push(fragments *f, fragment x)
{
    if (f->n == f->cap) {
        size_t cap = f->cap ? 2 * f->cap : 4096;
        fragment *v = realloc(f->v, cap * sizeof *v);
        if (!v)
            return -1;
        f->v = v;
        f->cap = cap;
    }
    f->v[f->n++] = x;
    return 0;
}

static double dot3(const double *a, const double *b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }

static void normalize3(double *a, double floor)
{
    double n = sqrt(dot3(a, a));
    n = n > floor ? n : floor;
    a[0] /= n, a[1] /= n, a[2] /= n;
}

/* Bilinear, clamped edges, texel centres at (i + 0.5) / size (composite.sample). */
static double sample(const float *map, int w, int h, double u, double v)
{
    double x = u * w - 0.5, y = v * h - 0.5;
    x = !(x > 0) ? 0 : (x > w - 1 ? w - 1 : x); /* NaN to 0: never an undefined cast */
    y = !(y > 0) ? 0 : (y > h - 1 ? h - 1 : y);
    int x0 = (int)x, y0 = (int)y;
    if (x0 > (w > 1 ? w - 2 : 0))
        x0 = w > 1 ? w - 2 : 0;
    if (y0 > (h > 1 ? h - 2 : 0))
        y0 = h > 1 ? h - 2 : 0;
    const double fx = x - x0, fy = y - y0;
    const int x1 = x0 + 1 < w ? x0 + 1 : w - 1, y1 = y0 + 1 < h ? y0 + 1 : h - 1;
    const float *r0 = map + (size_t)y0 * w, *r1 = map + (size_t)y1 * w;
    const double top = r0[x0] * (1 - fx) + r0[x1] * fx;
    const double bottom = r1[x0] * (1 - fx) + r1[x1] * fx;
    return top * (1 - fy) + bottom * fy;
}

/* Irradiance and unit direction to the light at p (hrir/lights.py, Light.irradiance). */
static double light_at(const satf_light *L, const double *p, double *l)
{
    if (L->kind == SATF_LIGHT_SUN) {
        for (int i = 0; i < 3; ++i)
            l[i] = -L->direction[i];
        return L->strength;
    }
    const double d[3] = {p[0] - L->position[0], p[1] - L->position[1], p[2] - L->position[2]};
    double dist2 = dot3(d, d);
    for (int i = 0; i < 3; ++i)
        l[i] = -d[i];
    normalize3(l, 1e-300);
    dist2 = dist2 > 1e-30 ? dist2 : 1e-30;
    const double cosine = dot3(d, L->direction) / sqrt(dist2);
    double out;
    if (L->kind == SATF_LIGHT_AREA) /* Lambertian, P cos / (π (d² + A/π)) */
        out = L->strength * (cosine > 0 ? cosine : 0) /
              (0.5 * HRIRDB_TWO_PI * (dist2 + L->area / (0.5 * HRIRDB_TWO_PI)));
    else
        out = L->strength / (2.0 * HRIRDB_TWO_PI * dist2); /* 4π d² */
    if (L->kind == SATF_LIGHT_SPOT) { /* smoothstep over the blend (lights.spot_mask) */
        double f = (cosine - L->spot_edge) / (L->spot_smooth > 1e-9 ? L->spot_smooth : 1e-9);
        f = f < 0 ? 0 : (f > 1 ? 1 : f);
        out *= f * f * (3.0 - 2.0 * f);
    }
    if (L->cutoff >= 0 && dist2 > L->cutoff * L->cutoff)
        out = 0;
    return out;
}

/* (sin θ_i, sin θ_o, cos φ) of l and v about the unit tangent t (hrir.fibre.angles). */
static void fibre_angles(const double *t, const double *l, const double *v, double *out)
{
    double si = dot3(l, t), so = dot3(v, t);
    si = si < -1 ? -1 : (si > 1 ? 1 : si);
    so = so < -1 ? -1 : (so > 1 ? 1 : so);
    double lp[3], vp[3];
    for (int i = 0; i < 3; ++i) {
        lp[i] = l[i] - si * t[i];
        vp[i] = v[i] - so * t[i];
    }
    const double norm = sqrt(dot3(lp, lp)) * sqrt(dot3(vp, vp));
    double c = norm > 1e-12 ? dot3(lp, vp) / norm : 1.0;
    out[0] = si;
    out[1] = so;
    out[2] = c < -1 ? -1 : (c > 1 ? 1 : c);
}

/* A slice's terms (theta x phi x 10) at |sin θ_o| and φ = acos(cos φ), bilinear (hrir.fibre.sample_terms). */
static void fibre_terms(const satf_frame_inputs *in, double sin_o, double cos_phi, double *out)
{
    const int nt = in->fibre_theta, np_ = in->fibre_phi;
    double x = fabs(sin_o);
    x = (x > 1 ? 1 : x) * (nt - 1);
    const double y = acos(cos_phi) * ((np_ - 1) / (0.5 * HRIRDB_TWO_PI));
    int i = (int)x, j = (int)y;
    i = i > nt - 2 ? nt - 2 : i;
    j = j > np_ - 2 ? np_ - 2 : j;
    const double fx = x - i, fy = y - j;
    const double *a = in->fibre_terms + ((size_t)i * np_ + j) * 10, *b = a + 10;
    const double *c = a + (size_t)np_ * 10, *d = c + 10;
    for (int k = 0; k < 10; ++k) {
        const double top = a[k] * (1 - fy) + b[k] * fy, bottom = c[k] * (1 - fy) + d[k] * fy;
        out[k] = top * (1 - fx) + bottom * fx;
    }
}

/* A map's share of the light in one channel, share^p (hrir.lighting.tinted: the
 * share clipped to [0, 1], then the power; p = 1 leaves it as it is). */
static double tinted(double share, double p)
{
    const double x = share < 0 ? 0 : share > 1 ? 1 : share;
    return p == 1.0 ? x : pow(x, p);
}

/* The tilted view angles of R, TT, TRT (hrir.fibre.tilted, Cycles' hair_alpha_angles, α = −offset). */
static void fibre_tilted(double so, double co, double offset, double *angles)
{
    const double a = -offset, s1 = sin(a), c1 = cos(a);
    const double s2 = 2 * s1 * c1, c2 = c1 * c1 - s1 * s1, s4 = 2 * s2 * c2, c4 = c2 * c2 - s2 * s2;
    angles[0] = so * c2 - co * s2;
    angles[1] = fabs(co * c2 + so * s2);
    angles[2] = so * c1 + co * s1;
    angles[3] = fabs(co * c1 - so * s1);
    angles[4] = so * c4 + co * s4;
    angles[5] = fabs(co * c4 - so * s4);
    angles[6] = so;
    angles[7] = co;
}

/* S̄ per channel (hrir.fibre.bcsdf): the slice's azimuthal terms times Cycles' M_p,
 * each lobe's variance widened by the strands' tangent spread σ: v + 4σ² (hrir.fibre.spread_variance). */
static void shade(const satf_frame *f, const satf_frame_inputs *in, const double *t, const double *l,
                  const double *v, double spread, double *rgb)
{
    double a[3], n[10], tilt[8], m[4];
    fibre_angles(t, l, v, a);
    fibre_terms(in, a[1], a[2], n);
    const double ci = sqrt(fmax(1.0 - a[0] * a[0], 0.0)), co = sqrt(fmax(1.0 - a[1] * a[1], 0.0));
    fibre_tilted(a[1], co, f->offset, tilt);
    for (int p = 0; p < 4; ++p)
        m[p] = satf_fibre_longitudinal(a[0], ci, tilt[2 * p], tilt[2 * p + 1], f->lobe_v[p] + 4.0 * spread * spread);
    for (int c = 0; c < 3; ++c)
        rgb[c] = m[0] * n[0] + m[1] * n[1 + c] + m[2] * n[4 + c] + m[3] * n[7 + c] / HRIRDB_TWO_PI;
}

/* S_l(a) = Σ_m L_lm Y_lm(a), l = 0, 1, 2, of SH radiance sh (9 x 3) at unit a (world.bands). */
static void sh_bands(const double *sh, const double *a, double band[3][3])
{
    const double x = a[0], y = a[1], z = a[2];
    const double Y[9] = {0.28209479177387814,       0.4886025119029199 * y,
                         0.4886025119029199 * z,    0.4886025119029199 * x,
                         1.0925484305920792 * x * y, 1.0925484305920792 * y * z,
                         0.31539156525252005 * (3.0 * z * z - 1.0), 1.0925484305920792 * x * z,
                         0.5462742152960396 * (x * x - y * y)};
    static const int degree[9] = {0, 1, 1, 1, 2, 2, 2, 2, 2};
    for (int l = 0; l < 3; ++l)
        for (int c = 0; c < 3; ++c)
            band[l][c] = 0;
    for (int k = 0; k < 9; ++k)
        for (int c = 0; c < 3; ++c)
            band[degree[k]][c] += Y[k] * sh[3 * k + c];
}

/* The world's light on the fibre (hrir.world.colour): each lobe's albedo at θ_o times
 * the world where it gathers it, R and TRT about the mirror direction, TT about −v
 * (cosine-weighted means: (π S0 + 2π/3 S1 + π/4 S2)/π), the residual as the
 * fibre's cylinder gathers it, (S0(t) − S2(t)/8). */
static void shade_world(const satf_frame_inputs *in, const double *sh, const double *t, const double *v, double *rgb)
{
    const double so = dot3(v, t);
    double x = fabs(so);
    x = (x > 1 ? 1 : x) * (in->fibre_theta - 1);
    int i = (int)x;
    i = i > in->fibre_theta - 2 ? in->fibre_theta - 2 : i;
    const double w = x - i;
    double lb[10];
    for (int k = 0; k < 10; ++k)
        lb[k] = in->fibre_albedo[10 * i + k] * (1 - w) + in->fibre_albedo[10 * (i + 1) + k] * w;
    double mirror[3], back[3], band[3][3], front_l[3], back_l[3];
    for (int k = 0; k < 3; ++k) {
        mirror[k] = v[k] - 2.0 * so * t[k];
        back[k] = -v[k];
    }
    sh_bands(sh, mirror, band);
    for (int c = 0; c < 3; ++c)
        front_l[c] = band[0][c] + band[1][c] * (2.0 / 3.0) + band[2][c] * 0.25;
    sh_bands(sh, back, band);
    for (int c = 0; c < 3; ++c)
        back_l[c] = band[0][c] + band[1][c] * (2.0 / 3.0) + band[2][c] * 0.25;
    sh_bands(sh, t, band);
    for (int c = 0; c < 3; ++c)
        rgb[c] = (lb[0] + lb[4 + c]) * front_l[c] + lb[1 + c] * back_l[c] + lb[7 + c] * (band[0][c] - band[2][c] / 8.0);
}

static int check_frame(const satf_frame *f, const satf_frame_inputs *in, hrirdb_error *err)
{
    if (f->width < 1 || f->height < 1 || f->width > 16384 || f->height > 16384)
        return hrirdb_fail(err, HRIRDB_EINVAL, "image size %d x %d is outside 1..16384", f->width,
                           f->height);
    if (f->samples < 1 || f->samples > 8)
        return hrirdb_fail(err, HRIRDB_EINVAL, "samples = %d must be 1..8", f->samples);
    if ((uint64_t)f->width * f->height * f->samples * f->samples > (1u << 26))
        return hrirdb_fail(err, HRIRDB_EINVAL, "%d x %d pixels at %d x %d samples is too many",
                           f->width, f->height, f->samples, f->samples);
    const double *numbers[] = {f->position, f->forward, f->right, f->up, f->background};
    for (size_t i = 0; i < sizeof numbers / sizeof *numbers; ++i)
        for (int k = 0; k < 3; ++k)
            if (!isfinite(numbers[i][k]))
                return hrirdb_fail(err, HRIRDB_EINVAL, "the camera or appearance holds NaN or Inf");
    const double scalars[] = {f->scale, f->lobe_v[0], f->lobe_v[1], f->lobe_v[2], f->lobe_v[3]};
    for (size_t i = 0; i < sizeof scalars / sizeof *scalars; ++i)
        if (!isfinite(scalars[i]) || scalars[i] < 0)
            return hrirdb_fail(err, HRIRDB_EINVAL, "frame setting %zu is not a finite value >= 0", i);
    for (int p = 0; p < 4; ++p)
        if (!(f->lobe_v[p] > 0))
            return hrirdb_fail(err, HRIRDB_EINVAL, "lobe %d's variance %g must be > 0", p, f->lobe_v[p]);
    if (!isfinite(f->offset) || fabs(f->offset) > 1.5707963267948966 + 1e-9)
        return hrirdb_fail(err, HRIRDB_EINVAL, "the cuticle offset %g rad is outside ±90°", f->offset);
    for (int k = 0; k < 3; ++k)
        if (!(isfinite(f->tint[k]) && f->tint[k] > 0 && f->tint[k] <= 1e6))
            return hrirdb_fail(err, HRIRDB_EINVAL, "the shares' power %g (channel %d) must be in (0, 1e6]", f->tint[k], k);
    if (!in->fibre_terms || !in->fibre_albedo || in->fibre_theta < 2 || in->fibre_phi < 2 ||
        in->fibre_theta > 4096 || in->fibre_phi > 4096)
        return hrirdb_fail(err, HRIRDB_EINVAL, "the fibre's slice is missing or %d x %d is outside 2..4096",
                           in->fibre_theta, in->fibre_phi);
    for (size_t k = 0; k < (size_t)in->fibre_theta * in->fibre_phi * 10; ++k)
        if (!isfinite(in->fibre_terms[k]) || in->fibre_terms[k] < 0)
            return hrirdb_fail(err, HRIRDB_EINVAL, "the fibre's slice holds %g", in->fibre_terms[k]);
    for (size_t k = 0; k < (size_t)in->fibre_theta * 10; ++k)
        if (!isfinite(in->fibre_albedo[k]) || in->fibre_albedo[k] < 0)
            return hrirdb_fail(err, HRIRDB_EINVAL, "the fibre's albedo holds %g", in->fibre_albedo[k]);
    if (!(f->scale > 0))
        return hrirdb_fail(err, HRIRDB_EINVAL, "the camera's scale must be > 0");
    if (in->map_width < 1 || in->map_height < 1)
        return hrirdb_fail(err, HRIRDB_EINVAL, "map size %d x %d is empty", in->map_width,
                           in->map_height);
    if (in->n_lights < 0 || in->n_lights > 64)
        return hrirdb_fail(err, HRIRDB_EINVAL, "%d lights: 0..64 are supported", in->n_lights);
    for (int i = 0; i < in->n_lights; ++i) {
        const satf_light *L = &in->lights[i];
        if (L->kind < SATF_LIGHT_SUN || L->kind > SATF_LIGHT_AREA)
            return hrirdb_fail(err, HRIRDB_EINVAL, "light %d: kind %d is unknown", i, L->kind);
        const double v[] = {L->position[0], L->position[1], L->position[2], L->direction[0],
                            L->direction[1], L->direction[2], L->colour[0], L->colour[1],
                            L->colour[2], L->strength, L->spot_edge, L->cutoff, L->spot_smooth, L->area};
        for (size_t k = 0; k < sizeof v / sizeof *v; ++k)
            if (!isfinite(v[k]))
                return hrirdb_fail(err, HRIRDB_EINVAL, "light %d holds NaN or Inf", i);
        if (L->spot_smooth < 0 || L->area < 0)
            return hrirdb_fail(err, HRIRDB_EINVAL, "light %d has a negative spot blend or area", i);
    }
    for (int k = 0; in->world && k < 27; ++k)
        if (!isfinite(in->world[k]))
            return hrirdb_fail(err, HRIRDB_EINVAL, "the world's light holds NaN or Inf");
    const float *attributes[] = {in->tangents, in->normals};
    for (size_t a = 0; a < 2; ++a)
        for (size_t i = 0; i < 3 * in->n_vertices; ++i)
            if (!isfinite(attributes[a][i]))
                return hrirdb_fail(err, HRIRDB_EINVAL, "vertex %zu's %s holds NaN or Inf", i / 3,
                                   a ? "normal" : "tangent");
    for (size_t i = 0; i < 8 * in->n_faces; ++i)
        if (!isfinite(in->uv[i]))
            return hrirdb_fail(err, HRIRDB_EINVAL, "face %zu's uv holds NaN or Inf", i / 8);
    for (size_t q = 0; q < 4 * in->n_faces; ++q)
        if (in->faces[q] < 0 || (uint64_t)in->faces[q] >= in->n_vertices)
            return hrirdb_fail(err, HRIRDB_EINVAL, "face corner %zu names vertex %lld of %zu", q,
                               (long long)in->faces[q], in->n_vertices);
    return HRIRDB_OK;
}

/* Screen position (fine pixels, y up) and view depth of a vertex (scene.Camera.project). */
static void project(const satf_frame *f, const float *p, double *xy, double *depth)
{
    const double d[3] = {p[0] - f->position[0], p[1] - f->position[1], p[2] - f->position[2]};
    const double z = dot3(d, f->forward);
    double x = dot3(d, f->right), y = dot3(d, f->up);
    const double s = f->samples;
    if (!f->ortho) {
        const double safe = z > 1e-12 ? z : 1e-12;
        x /= safe, y /= safe;
    }
    xy[0] = x * f->scale * s + 0.5 * f->width * s;
    xy[1] = y * f->scale * s + 0.5 * f->height * s;
    *depth = z;
}

typedef struct corner {
    double xy[2], w;
    const float *pos, *tan, *nor, *uv;
} corner;

/* One triangle's covered sub-samples, shaded once per pixel it touches. */
/* The light a fragment at p (tangent t, map coordinates uv) sends toward the
 * eye, unpremultiplied (eq. 13): every lamp's fibre term times its share of the
 * light (per channel) and the self-shadow where it casts, and the world's. */
static void fragment_colour(const satf_frame *f, const satf_frame_inputs *in, const double p[3], double t[3],
                            const double uv[2], double spread, double rgb[3])
{
    double v[3];
    if (f->ortho) {
        for (int i = 0; i < 3; ++i)
            v[i] = -f->forward[i];
    } else {
        for (int i = 0; i < 3; ++i)
            v[i] = f->position[i] - p[i];
        normalize3(v, 1e-300);
    }
    normalize3(t, 1e-30);
    const double sh = in->shadow ? sample(in->shadow, in->map_width, in->map_height, uv[0], uv[1]) : 1.0;
    rgb[0] = rgb[1] = rgb[2] = 0;
    for (int i = 0; i < in->n_lights; ++i) {
        const satf_light *L = &in->lights[i];
        double l[3], y[3];
        const double strength = light_at(L, p, l);
        shade(f, in, t, l, v, spread, y);
        const double re = sample(in->reflectance[i], in->map_width, in->map_height, uv[0], uv[1]);
        const double cast = L->shadow && in->shadow ? sh : 1.0;
        for (int k = 0; k < 3; ++k)
            rgb[k] += y[k] * strength * L->colour[k] * (tinted(re, f->tint[k]) * cast);
    }
    if (in->world) { /* shadowed by the layers as a casting lamp is */
        double y[3];
        shade_world(in, in->world, t, v, y);
        const double lit = in->world_map ? sample(in->world_map, in->map_width, in->map_height, uv[0], uv[1]) : 1.0;
        for (int k = 0; k < 3; ++k)
            rgb[k] += y[k] * (sh * tinted(lit, f->tint[k]));
    }
}

/* The sub-samples of pixel (px, py) inside the triangle (within its box x0..x1,
 * y0..y1): their ids in `covered`, their perspective-correct barycentrics summed
 * in `bary`; returns how many. */
static int pixel_coverage(const satf_frame *f, const corner *c, double inv, const int box[4], int px, int py,
                          uint32_t covered[64], double bary[3])
{
    const int s = f->samples, W = f->width * s;
    const double e1x = c[1].xy[0] - c[0].xy[0], e1y = c[1].xy[1] - c[0].xy[1];
    const double e2x = c[2].xy[0] - c[0].xy[0], e2y = c[2].xy[1] - c[0].xy[1];
    int count = 0;
    bary[0] = bary[1] = bary[2] = 0;
    for (int sy = py * s; sy < (py + 1) * s; ++sy) {
        if (sy < box[2] || sy > box[3])
            continue;
        for (int sx = px * s; sx < (px + 1) * s; ++sx) {
            if (sx < box[0] || sx > box[1])
                continue;
            const double dx = sx + 0.5 - c[0].xy[0], dy = sy + 0.5 - c[0].xy[1];
            const double l1 = (dx * e2y - dy * e2x) * inv;
            const double l2 = (e1x * dy - e1y * dx) * inv;
            if (l1 < -EDGE_SLACK || l2 < -EDGE_SLACK || l1 + l2 > 1.0 + EDGE_SLACK)
                continue;
            double b[3] = {(1.0 - l1 - l2) / c[0].w, l1 / c[1].w, l2 / c[2].w};
            const double sum = b[0] + b[1] + b[2];
            for (int k = 0; k < 3; ++k)
                bary[k] += b[k] / sum;
            covered[count++] = (uint32_t)sy * (uint32_t)W + (uint32_t)sx;
        }
    }
    return count;
}

/* The sub-sample box of a triangle (x0, x1, y0, y1), or 0 when it covers none,
 * faces away (one-sided), has a corner behind the eye, or is degenerate or NaN;
 * `inv` the reciprocal of its signed area. */
static int triangle_box(const satf_frame *f, const corner *c, int box[4], double *inv)
{
    const int s = f->samples, W = f->width * s, H = f->height * s;
    const double e1x = c[1].xy[0] - c[0].xy[0], e1y = c[1].xy[1] - c[0].xy[1];
    const double e2x = c[2].xy[0] - c[0].xy[0], e2y = c[2].xy[1] - c[0].xy[1];
    const double area = e1x * e2y - e1y * e2x;
    if (!(area > 1e-12 || (f->two_sided && area < -1e-12)))
        return 0; /* also drops NaN */
    if (!(c[0].w > 1e-9 && c[1].w > 1e-9 && c[2].w > 1e-9))
        return 0;
    for (int a = 0; a < 2; ++a) {
        const double mn = MIN(MIN(c[0].xy[a], c[1].xy[a]), c[2].xy[a]);
        const double mx = MAX(MAX(c[0].xy[a], c[1].xy[a]), c[2].xy[a]);
        const double limit = a ? H : W;
        if (!isfinite(mn) || !isfinite(mx) || mx < 0.5 || mn > limit - 0.5)
            return 0;
        const double lo = MAX(floor(mn - 0.5) + 1, 0), hi = MIN(floor(mx - 0.5), limit - 1);
        if (hi < lo)
            return 0;
        box[2 * a] = (int)lo, box[2 * a + 1] = (int)hi;
    }
    *inv = 1.0 / area;
    return 1;
}

static int raster_triangle(const satf_frame *f, const satf_frame_inputs *in, const corner *c,
                           double spread, uint32_t tri, fragments *out)
{
    const int s = f->samples;
    int box[4];
    double inv;
    if (!triangle_box(f, c, box, &inv))
        return 0;
    /* pixels (of the final image) the box touches, each with its covered sub-samples */
    for (int py = box[2] / s; py <= box[3] / s; ++py)
        for (int px = box[0] / s; px <= box[1] / s; ++px) {
            uint32_t covered[64];
            double bary[3];
            const int count = pixel_coverage(f, c, inv, box, px, py, covered, bary);
            if (!count)
                continue;
            double p[3] = {0, 0, 0}, t[3] = {0, 0, 0}, uv[2] = {0, 0};
            for (int k = 0; k < 3; ++k) {
                const double b = bary[k] / count;
                for (int i = 0; i < 3; ++i) {
                    p[i] += b * c[k].pos[i];
                    t[i] += b * c[k].tan[i];
                }
                uv[0] += b * c[k].uv[0];
                uv[1] += b * c[k].uv[1];
            }
            double alpha = sample(in->alpha, in->map_width, in->map_height, uv[0], uv[1]);
            alpha = !(alpha > 0) ? 0 : (alpha > 1 ? 1 : alpha);
            if (alpha == 0)
                continue; /* adds nothing and hides nothing: eq. 14 is the same without it */
            double rgb[3];
            fragment_colour(f, in, p, t, uv, spread, rgb);
            const double d[3] = {p[0] - f->position[0], p[1] - f->position[1], p[2] - f->position[2]};
            fragment frag = {0, tri, dot3(d, f->forward), (float)alpha,
                             {(float)(rgb[0] * alpha), (float)(rgb[1] * alpha), (float)(rgb[2] * alpha)}};
            for (int k = 0; k < count; ++k) {
                frag.sub = covered[k];
                if (push(out, frag))
                    return -1;
            }
        }
    return 0;
}

typedef struct frame_job {
    const satf_frame *f;
    const satf_frame_inputs *in;
    const double *screen; /* n_vertices x 3: x, y (fine pixels), view depth */
    fragments *per_worker;
} frame_job;

static int raster_faces(uint64_t begin, uint64_t end, void *ctx, int worker)
{
    const frame_job *j = ctx;
    const satf_frame_inputs *in = j->in;
    fragments *out = &j->per_worker[worker];
    for (uint64_t q = begin; q < end; ++q) {
        corner c[4];
        for (int k = 0; k < 4; ++k) {
            const size_t v = (size_t)in->faces[4 * q + k];
            c[k].xy[0] = j->screen[3 * v], c[k].xy[1] = j->screen[3 * v + 1], c[k].w = j->screen[3 * v + 2];
            c[k].pos = in->positions + 3 * v;
            c[k].tan = in->tangents + 3 * v;
            c[k].nor = in->normals + 3 * v;
            c[k].uv = in->uv + 8 * q + 2 * k;
        }
        const double spread = in->spread ? in->spread[q] : 0.0;
        const corner first[3] = {c[0], c[1], c[2]}, second[3] = {c[0], c[2], c[3]};
        if (raster_triangle(j->f, in, first, spread, (uint32_t)(2 * q), out) ||
            raster_triangle(j->f, in, second, spread, (uint32_t)(2 * q + 1), out))
            return HRIRDB_ENOMEM;
    }
    return HRIRDB_OK;
}

static int nearer(const fragment *a, const fragment *b)
{
    return a->depth < b->depth || (a->depth == b->depth && a->tri < b->tri);
}

int satf_frame_render(const satf_frame *f, const satf_frame_inputs *in, float *out,
                        hrirdb_error *err)
{
    int rc = check_frame(f, in, err);
    if (rc)
        return rc;
    if (in->n_faces > 0x7fffffffu)
        return hrirdb_fail(err, HRIRDB_EINVAL, "%zu faces: at most 2^31", in->n_faces);
    const int threads = hrirdb_thread_count(f->threads);
    double *screen = malloc((in->n_vertices ? in->n_vertices : 1) * 3 * sizeof *screen);
    fragments *per_worker = calloc((size_t)threads, sizeof *per_worker);
    if (!screen || !per_worker) {
        free(screen), free(per_worker);
        return hrirdb_fail(err, HRIRDB_ENOMEM, "no memory for the frame");
    }
    for (size_t v = 0; v < in->n_vertices; ++v)
        project(f, in->positions + 3 * v, screen + 3 * v, screen + 3 * v + 2);
    frame_job job = {f, in, screen, per_worker};
    const uint64_t chunks_of = in->n_faces / FACES_PER_CHUNK + 1;
    rc = hrirdb_parallel(in->n_faces, FACES_PER_CHUNK, chunks_of < (uint64_t)threads ? (int)chunks_of : threads,
                         raster_faces, &job, NULL, NULL);
    free(screen);
    size_t total = 0;
    for (int w = 0; w < threads; ++w)
        total += per_worker[w].n;
    fragments frags = {NULL, 0, 0};
    if (!rc) {
        frags.v = malloc((total ? total : 1) * sizeof *frags.v);
        for (int w = 0; frags.v && w < threads; ++w)
            if (per_worker[w].n) {
                memcpy(frags.v + frags.n, per_worker[w].v, per_worker[w].n * sizeof *frags.v);
                frags.n += per_worker[w].n;
            }
    }
    for (int w = 0; w < threads; ++w)
        free(per_worker[w].v);
    free(per_worker);
    if (rc || !frags.v) {
        free(frags.v);
        return hrirdb_fail(err, HRIRDB_ENOMEM, "no memory for the frame's fragments");
    }
    /* by sub-sample (a counting sort), then near to far within one (insertion:
     * a sub-sample holds a handful of fragments) */
    const int s = f->samples, W = f->width * s;
    const size_t subs = (size_t)W * f->height * s;
    uint32_t *start = calloc(subs + 1, sizeof *start);
    fragment *sorted = malloc((frags.n ? frags.n : 1) * sizeof *sorted);
    if (!start || !sorted) {
        free(start), free(sorted), free(frags.v);
        return hrirdb_fail(err, HRIRDB_ENOMEM, "no memory to sort the frame's fragments");
    }
    for (size_t i = 0; i < frags.n; ++i)
        ++start[frags.v[i].sub + 1];
    for (size_t i = 0; i < subs; ++i)
        start[i + 1] += start[i];
    for (size_t i = 0; i < frags.n; ++i)
        sorted[start[frags.v[i].sub]++] = frags.v[i];
    memset(out, 0, sizeof(float) * 4 * (size_t)f->width * f->height);
    const double share = 1.0 / (s * s);
    size_t i = 0;
    for (size_t id = 0; id < subs; ++id) {
        const size_t end = start[id]; /* start[id] now ends sub-sample id */
        for (size_t a = i + 1; a < end; ++a) {
            const fragment x = sorted[a];
            size_t b = a;
            for (; b > i && nearer(&x, &sorted[b - 1]); --b)
                sorted[b] = sorted[b - 1];
            sorted[b] = x;
        }
        double rgb[3] = {0, 0, 0}, through = 1.0;
        for (; i < end; ++i) {
            for (int k = 0; k < 3; ++k)
                rgb[k] += through * sorted[i].rgb[k];
            through *= 1.0 - fmin(sorted[i].alpha, ALPHA_CEILING);
        }
        const int sx = (int)(id % (size_t)W), sy = (int)(id / (size_t)W);
        /* image rows top first */
        float *o = out + 4 * ((size_t)(f->height - 1 - sy / s) * f->width + sx / s);
        for (int k = 0; k < 3; ++k)
            o[k] += (float)(share * (rgb[k] + through * f->background[k]));
        o[3] += (float)(share * (1.0 - through));
    }
    free(start);
    free(sorted);
    free(frags.v);
    return HRIRDB_OK;
}
