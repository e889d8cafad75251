/* abi.c — what the Python binding (ctypes, satf_hair_native/_hrirdb.py) must
 * agree on with this library: the offsets and sizes of the structs it mirrors
 * and the constants it uses, read from here so that they have one home (the
 * headers) and a library of another layout is refused when it is opened. */
#include "frame.h"
#include "hrirdb.h"
#include "global_shadow.h"
#include "hidden.h"
#include "update.h"

#include <string.h>

typedef struct abi_field {
    const char *type, *field; /* field "" is the struct's size */
    size_t value;
} abi_field;

#define SIZE(T) {#T, "", sizeof(T)}
#define AT(T, F) {#T, #F, offsetof(T, F)}

static const abi_field FIELDS[] = {
    SIZE(hrirdb_error), AT(hrirdb_error, code), AT(hrirdb_error, message),
    SIZE(hrirdb_params), AT(hrirdb_params, grid), AT(hrirdb_params, pixels), AT(hrirdb_params, samples),
    AT(hrirdb_params, view_bins), AT(hrirdb_params, light_bins), AT(hrirdb_params, max_strands),
    AT(hrirdb_params, seed), AT(hrirdb_params, sigma_min), AT(hrirdb_params, sigma_max),
    AT(hrirdb_params, c_alpha), AT(hrirdb_params, k_diffuse), AT(hrirdb_params, k_specular),
    AT(hrirdb_params, phong_exponent), AT(hrirdb_params, epsilon), AT(hrirdb_params, smooth_ratio),
    SIZE(satf_update_source), AT(satf_update_source, from_point), AT(satf_update_source, at),
    SIZE(satf_global_shadow_grid), AT(satf_global_shadow_grid, origin), AT(satf_global_shadow_grid, basis),
    AT(satf_global_shadow_grid, half), AT(satf_global_shadow_grid, h), AT(satf_global_shadow_grid, volume),
    AT(satf_global_shadow_grid, cells),
    SIZE(satf_update), AT(satf_update, clusters), AT(satf_update, sections), AT(satf_update, layers),
    AT(satf_update, sectors), AT(satf_update, centres), AT(satf_update, e_s), AT(satf_update, e_t),
    AT(satf_update, sector_ids), AT(satf_update, sector_w), AT(satf_update, mean_ids), AT(satf_update, mean_w),
    AT(satf_update, dtau2), AT(satf_update, texel), AT(satf_update, skip), AT(satf_update, hidden),
    AT(satf_update, level), AT(satf_update, mesh_level),
    AT(satf_update, map_width), AT(satf_update, map_height), AT(satf_update, camera), AT(satf_update, lights),
    AT(satf_update, n_lights), AT(satf_update, kappa), AT(satf_update, lit), AT(satf_update, light_phi), AT(satf_update, world_lit),
    AT(satf_update, shadow_form), AT(satf_update, k_shadow), AT(satf_update, threads),
    SIZE(satf_update_maps), AT(satf_update_maps, stride), AT(satf_update_maps, whole_texels), AT(satf_update_maps, alpha),
    AT(satf_update_maps, reflectance), AT(satf_update_maps, shadow), AT(satf_update_maps, world),
    AT(satf_update_maps, uniform), AT(satf_update_maps, lookups),
    SIZE(satf_light), AT(satf_light, kind), AT(satf_light, shadow), AT(satf_light, position),
    AT(satf_light, direction), AT(satf_light, colour), AT(satf_light, strength), AT(satf_light, spot_edge),
    AT(satf_light, cutoff), AT(satf_light, spot_smooth), AT(satf_light, area),
    SIZE(satf_frame), AT(satf_frame, position), AT(satf_frame, forward), AT(satf_frame, right),
    AT(satf_frame, up), AT(satf_frame, scale), AT(satf_frame, ortho), AT(satf_frame, width),
    AT(satf_frame, height), AT(satf_frame, samples), AT(satf_frame, two_sided), AT(satf_frame, threads),
    AT(satf_frame, lobe_v), AT(satf_frame, offset), AT(satf_frame, tint), AT(satf_frame, background),
    SIZE(satf_frame_inputs), AT(satf_frame_inputs, positions), AT(satf_frame_inputs, tangents),
    AT(satf_frame_inputs, normals), AT(satf_frame_inputs, n_vertices), AT(satf_frame_inputs, faces),
    AT(satf_frame_inputs, uv), AT(satf_frame_inputs, spread), AT(satf_frame_inputs, n_faces),
    AT(satf_frame_inputs, alpha), AT(satf_frame_inputs, shadow), AT(satf_frame_inputs, reflectance),
    AT(satf_frame_inputs, map_width), AT(satf_frame_inputs, map_height), AT(satf_frame_inputs, lights),
    AT(satf_frame_inputs, n_lights), AT(satf_frame_inputs, world), AT(satf_frame_inputs, world_map),
    AT(satf_frame_inputs, fibre_terms), AT(satf_frame_inputs, fibre_albedo), AT(satf_frame_inputs, fibre_theta),
    AT(satf_frame_inputs, fibre_phi),
};

typedef struct abi_constant {
    const char *name;
    long long value;
} abi_constant;

#define CONSTANT(N) {#N, (long long)(N)}

static const abi_constant CONSTANTS[] = {
    CONSTANT(HRIRDB_FORMAT_VERSION), CONSTANT(HRIRDB_KMAX), CONSTANT(SATF_UPDATE_MAX_LIGHTS),
    CONSTANT(HRIRDB_OK), CONSTANT(HRIRDB_EINVAL), CONSTANT(HRIRDB_ENOMEM), CONSTANT(HRIRDB_EIO),
    CONSTANT(HRIRDB_EFORMAT), CONSTANT(HRIRDB_EVERSION), CONSTANT(HRIRDB_EENDIAN), CONSTANT(HRIRDB_ETRUNCATED),
    CONSTANT(HRIRDB_ECHECKSUM), CONSTANT(HRIRDB_ECANCELLED), CONSTANT(HRIRDB_ESTATE), CONSTANT(HRIRDB_ENOTDB),
    CONSTANT(HRIRDB_LOOKUP_NEAREST), CONSTANT(HRIRDB_LOOKUP_BLEND), CONSTANT(SATF_SHADOW_NONE),
    CONSTANT(SATF_SHADOW_SUM), CONSTANT(SATF_SHADOW_PRODUCT), CONSTANT(SATF_LIGHT_SUN),
    CONSTANT(SATF_LIGHT_POINT), CONSTANT(SATF_LIGHT_SPOT), CONSTANT(SATF_LIGHT_AREA),
    CONSTANT(SATF_GLOBAL_SHADOW_MAX_CELLS), CONSTANT(SATF_HIDDEN_MAX_CELLS), CONSTANT(SATF_HIDDEN_RING),
};

size_t hrirdb_abi_offset(const char *type, const char *field)
{
    for (size_t i = 0; type && field && i < sizeof FIELDS / sizeof *FIELDS; ++i)
        if (strcmp(FIELDS[i].type, type) == 0 && strcmp(FIELDS[i].field, field) == 0)
            return FIELDS[i].value;
    return (size_t)-1;
}

int hrirdb_abi_constant(const char *name, long long *value)
{
    for (size_t i = 0; name && i < sizeof CONSTANTS / sizeof *CONSTANTS; ++i)
        if (strcmp(CONSTANTS[i].name, name) == 0) {
            *value = CONSTANTS[i].value;
            return 1;
        }
    return 0;
}
