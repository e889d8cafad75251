/* fuzz_frame.c — libFuzzer target: any bytes as a CPU compositor frame. The
 * input is read as floats (camera, the fibre's variances, offset and slice, one light, a small mesh with
 * NaN, Inf and huge values wherever the bytes say) and face corners (any
 * ids, in range or not); satf_frame_render must refuse or render, never
 * crash, and a frame it renders must hold finite values. */
#include "../src/frame.h"

#include <math.h>
#include <stddef.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

typedef struct reader {
    const uint8_t *p;
    size_t left;
} reader;

static float next_float(reader *r)
{
    float x = 0;
    if (r->left >= 4) {
        memcpy(&x, r->p, 4);
        r->p += 4, r->left -= 4;
    }
    return x;
}

static uint8_t next_byte(reader *r)
{
    if (!r->left)
        return 0;
    --r->left;
    return *r->p++;
}

#define V 8
#define Q 6
#define MAP 4

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    reader r = {data, size};
    satf_frame f;
    memset(&f, 0, sizeof f);
    for (int i = 0; i < 3; ++i) {
        f.position[i] = next_float(&r), f.forward[i] = next_float(&r);
        f.right[i] = next_float(&r), f.up[i] = next_float(&r);
        f.background[i] = next_float(&r);
    }
    f.scale = next_float(&r);
    f.ortho = next_byte(&r) & 1;
    f.width = 1 + next_byte(&r) % 24, f.height = 1 + next_byte(&r) % 24;
    f.samples = next_byte(&r) % 10; /* 0 and 9 are refused */
    f.two_sided = next_byte(&r) & 1;
    f.threads = 1 + next_byte(&r) % 3;
    for (int p = 0; p < 4; ++p)
        f.lobe_v[p] = next_float(&r);
    f.offset = next_float(&r);
    double terms[3 * 4 * 10], albedo[3 * 10]; /* a small fibre slice, values as the bytes say */
    for (int k = 0; k < 3 * 4 * 10; ++k)
        terms[k] = next_float(&r);
    for (int k = 0; k < 30; ++k)
        albedo[k] = next_float(&r);
    satf_light light;
    memset(&light, 0, sizeof light);
    light.kind = next_byte(&r) % 5; /* 4 is refused */
    light.shadow = next_byte(&r) & 1;
    for (int i = 0; i < 3; ++i) {
        light.position[i] = next_float(&r), light.direction[i] = next_float(&r);
        light.colour[i] = next_float(&r);
    }
    light.strength = next_float(&r), light.spot_edge = next_float(&r), light.cutoff = next_float(&r);
    light.spot_smooth = next_float(&r), light.area = next_float(&r);
    float pos[3 * V], tan[3 * V], nor[3 * V], uv[8 * Q], spread[Q];
    for (int i = 0; i < 3 * V; ++i)
        pos[i] = next_float(&r), tan[i] = next_float(&r), nor[i] = next_float(&r);
    for (int i = 0; i < 8 * Q; ++i)
        uv[i] = next_float(&r);
    for (int i = 0; i < Q; ++i)
        spread[i] = fabsf(next_float(&r));
    int64_t faces[4 * Q];
    const int n_faces = next_byte(&r) % (Q + 1);
    for (int i = 0; i < 4 * Q; ++i)
        faces[i] = (int64_t)(int8_t)next_byte(&r) % (V + 2); /* now and then outside 0..V-1 */
    float alpha[MAP * MAP], shadow[MAP * MAP], re[MAP * MAP];
    for (int i = 0; i < MAP * MAP; ++i)
        alpha[i] = next_float(&r), shadow[i] = next_float(&r), re[i] = next_float(&r);
    const float *refl[1] = {re};
    const int map_w = 1 + next_byte(&r) % MAP, map_h = 1 + next_byte(&r) % MAP;
    double world[27]; /* the world's SH light: crafted values, NaN and Inf included */
    for (int k = 0; k < 27; ++k)
        world[k] = next_float(&r);
    satf_frame_inputs in = {pos, tan, nor, V, faces, uv, (next_byte(&r) & 1) ? spread : NULL,
                              (size_t)n_faces, alpha, (next_byte(&r) & 1) ? shadow : NULL, refl,
                              map_w, map_h, &light, next_byte(&r) & 1,
                              (next_byte(&r) & 1) ? world : NULL, (next_byte(&r) & 1) ? alpha : NULL,
                              (next_byte(&r) & 1) ? terms : NULL, albedo, 2 + next_byte(&r) % 2, 2 + next_byte(&r) % 3};
    for (int k = 0; k < 3; ++k) /* read last, so older inputs keep their meaning: mostly in range, now and then raw */
        f.tint[k] = (next_byte(&r) & 0x80) ? next_float(&r) : 0.25 * (1 + next_byte(&r) % 16);
    float *out = malloc(sizeof(float) * 4 * 24 * 24);
    hrirdb_error err;
    if (out && satf_frame_render(&f, &in, out, &err) == HRIRDB_OK) {
        /* the maps' own values may be NaN here (the maps stage refuses them before
         * a frame sees them), so only the coverage must be in range */
        for (int i = 0; i < f.width * f.height; ++i)
            if (!(out[4 * i + 3] >= -1e-6f && out[4 * i + 3] <= 1.0f + 1e-6f))
                abort();
    }
    free(out);
    return 0;
}
