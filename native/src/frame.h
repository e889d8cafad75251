/* frame.h — the CPU compositor's frame in native code (NOTES §7.3–7.6, eq. 8–14):
 * rasterize the shell quads, shade each (pixel, triangle) once with the
 * fibre model (hrir/fibre.py: the material's slice and Cycles' M_p), composite near
 * to far. The arithmetic of hrir/composite.py's numpy path, which the tests
 * hold it to; errors as hrirdb.h reports them.
 */
#ifndef SATF_FRAME_H
#define SATF_FRAME_H

#include "hrirdb.h"

#ifdef __cplusplus
extern "C" {
#endif

enum { SATF_LIGHT_SUN = 0, SATF_LIGHT_POINT = 1, SATF_LIGHT_SPOT = 2, SATF_LIGHT_AREA = 3 };

/* A lamp in Blender's units; the model is hrir/lights.py's (light_at repeats it). */
typedef struct satf_light {
    int kind;            /* SATF_LIGHT_* */
    int shadow;          /* 1: the self-shadow map darkens it */
    double position[3];
    double direction[3]; /* unit: where a sun, spot or area light points */
    double colour[3];
    double strength;
    double spot_edge;    /* cos of half the spot's cone angle */
    double cutoff;       /* distance past which it stops; < 0: none */
    double spot_smooth;  /* the cone's soft edge in cosine: (1 − spot_edge) × Blender's spot_blend */
    double area;         /* an area lamp's emitting area, m² */
} satf_light;

typedef struct satf_frame {
    double position[3], forward[3], right[3], up[3]; /* the camera, unit axes */
    double scale;        /* pixels per unit at depth 1 (perspective) or per unit (ortho) */
    int ortho;
    int width, height;   /* pixels, 1..16384 */
    int samples;         /* sub-samples per pixel side, 1..8 */
    int two_sided;       /* 1: back faces too */
    int threads;         /* 0: one a core */
    /* the shading settings, declared with their units and ranges in hrir/shading_settings.py (PACKED,
     * in this order: tests/test_platform.py holds the two together) */
    double lobe_v[4];    /* the fibre's longitudinal variances v_R, v_TT, v_TRT, v_res (hrir.fibre) */
    double offset;       /* the cuticle tilt, radians (the node's Offset) */
    double tint[3];      /* the powers > 0 each channel raises the maps' shares to (hrir.lighting.share_tint) */
    double background[3];
} satf_frame;

typedef struct satf_frame_inputs {
    const float *positions, *tangents, *normals; /* n_vertices x 3 */
    size_t n_vertices;
    const int64_t *faces; /* n_faces x 4 vertex ids, counter-clockwise seen from outside */
    const float *uv;      /* n_faces x 4 x 2: map coordinates of each corner */
    const float *spread;  /* n_faces tangent spread (radians), or NULL */
    size_t n_faces;
    const float *alpha, *shadow; /* map_height x map_width; shadow may be NULL */
    const float *const *reflectance; /* one map per light */
    int map_width, map_height;
    const satf_light *lights;
    int n_lights;
    const double *world; /* 9 x 3 SH radiance coefficients of the world (hrir/world.py), or NULL */
    const float *world_map; /* map_height x map_width: the world's light reaching each texel, or NULL (1) */
    const double *fibre_terms;  /* fibre_theta x fibre_phi x 10: the material's slice (hrir.fibre.Slice) */
    const double *fibre_albedo; /* fibre_theta x 10: its lobes' directional albedos (hrir.fibre.Slice.lobes) */
    int fibre_theta, fibre_phi;
} satf_frame_inputs;

/* The composited image into out (height x width x 4 floats: RGB and coverage,
 * top row first): quads split (0,1,2), (0,2,3); each (pixel, triangle) shaded
 * once at the centroid of its covered sub-samples; every sub-sample composited
 * near to far (eq. 14) and the sub-samples averaged. Vertex ids outside the
 * vertices, NaN or Inf settings, tangents, normals or uv, and absurd sizes are
 * refused; triangles with a non-finite corner position are skipped. */
HRIRDB_API int satf_frame_render(const satf_frame *f, const satf_frame_inputs *in, float *out,
                        hrirdb_error *err);

#ifdef __cplusplus
}
#endif
#endif
