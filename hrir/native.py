"""The door to the native library (native/, `satf_hair_native._hrirdb`): the
only hrir module that imports it, and the only one that reads its names. The
rest of hrir/ calls the functions below: hrir/db.py (the HRIR-DB) the DB's,
hrir/composite.py the frame, hrir/satf.py the update; the tests of the binding
itself read `ext`.

Where the library is missing or cannot load (no build for this platform, a
binary the system blocks, one of another layout), `ext` is hrir/fallback.py,
the same face in numpy, AVAILABLE is False and PROBLEM says why; the update
and the frame then take their numpy paths (hrir.satf, hrir.composite). The
environment variable SATF_HAIR_NATIVE=off forces the fallback (tests, and a
user working around a bad binary)."""

from __future__ import annotations

import os

import numpy as np

PROBLEM: str | None = None
try:
    if os.environ.get("SATF_HAIR_NATIVE", "").strip().lower() in ("0", "off", "no", "false"):
        raise ImportError("the native library is turned off (SATF_HAIR_NATIVE=off)")
    from satf_hair_native import _hrirdb as ext
except (ImportError, OSError) as exc:  # LibraryError is an ImportError
    from . import fallback as ext

    PROBLEM = str(exc) or type(exc).__name__

AVAILABLE = PROBLEM is None

# The DB's part of the binding (hrir/db.py): its file format, look-up modes and the
# status codes of its file errors, by name.
FORMAT_VERSION = ext.FORMAT_VERSION
LOOKUP_NEAREST, LOOKUP_BLEND = ext.LOOKUP_NEAREST, ext.LOOKUP_BLEND
FILE_STATUS = {
    name: getattr(ext, f"STATUS_{name}")
    for name in ("EFORMAT", "ECHECKSUM", "EVERSION", "EENDIAN", "ETRUNCATED", "ENOTDB")
}
FormatError, Cancelled = ext.FormatError, ext.Cancelled
UPDATE_MAX_LIGHTS = ext.MAX_LIGHTS  # lights one on-line update takes (native/src/update.h), not the planner's


def default_params() -> dict:
    return ext.default_params()


def check_params(params: dict) -> dict:
    return ext.check_params(params)


def file_bytes(params: dict) -> int:
    return ext.file_bytes(params)


def build_db(params: dict, threads: int, progress):
    """A built DB handle (FormatError, Cancelled)."""
    return ext.build(params, threads, progress)


def load_db(path: str):
    """A loaded DB handle (FormatError naming the file's problem)."""
    return ext.load(path)


def sample_sector(params: dict, index: int, out) -> tuple:
    return ext.sample(params, index, out)


def features_of(density) -> tuple:
    return ext.features_of(density)


def trace(params: dict, density, sigma_mean: float, phi_v: float, phi_l: float, out_e, out_alpha) -> None:
    ext.trace(params, density, sigma_mean, phi_v, phi_l, out_e, out_alpha)


def status() -> str:
    """One line for the panel and the log: which implementation runs and, if not the native one, why."""
    if AVAILABLE:
        return "native library loaded"
    same = "the same maps and frames (sections hidden behind hair are made, not skipped)"
    return f"native library not available ({PROBLEM}); running on numpy: slower, {same}"


def frame(camera, sizes, look, mesh, maps, lights, out, world=None, world_map=None, fibre=None) -> np.ndarray:
    """The CPU compositor's frame by the native code (hrir.composite packs the
    arguments). camera f64[13], sizes (ortho, width, height, samples, two_sided,
    threads), look f64[11] (hrir.lighting.packed: hrir.shading_settings.PACKED's order), mesh (positions, tangents,
    normals, faces, uv, spread), maps (alpha, shadow, reflectance list), lights
    f64[N, 16] (hrir.lights.Light.packed), world f64[9, 3] SH radiance or None,
    world_map f32[H, W] (the world's light reaching each texel) or None, fibre
    (terms f64[T, F, 10], lobes f64[T, 10]: hrir.fibre.Slice); fills out (h x w x 4)."""
    terms, albedo = fibre if fibre is not None else (None, None)
    ext.frame(camera, sizes, look, *mesh, *maps, lights, out, world, world_map, terms, albedo)
    return out


def update(db, **named) -> int:
    """The on-line maps by the native code (native/src/update.h), into the
    output arrays given; hrir.satf.MapBuilder names the arguments. Returns
    the records blended."""
    return db.handle.update(**named)


def azimuths(source, centres, e_s, e_t, out) -> np.ndarray:
    """Each sector's azimuth of a camera or light (hrir.satf._source's form) in
    its frame, as the native update makes it (native/src/update.h), for a
    light that stands while the view moves (hrir.satf.MapBuilder keeps them);
    fills and returns out f64[M]."""
    return ext.azimuths(source, centres, e_s, e_t, out)


def shadow_depth(centres, mass, origin, basis, half: float, h: float, volume: float, cells: int, out) -> np.ndarray:
    """One light's optical depth through the hair at the sector centres by the
    native code (native/src/global_shadow.h; hrir.global_shadow packs the grid:
    origin, basis with columns u, v, w, half size, cell size and volume, cells
    a side); fills and returns out f64[M]."""
    return ext.shadow_depth(centres, mass, origin, basis, half, h, volume, cells, out)


def hidden_depth(rings, order, width: int, height: int, out, threads: int = 0) -> np.ndarray:
    """The least optical depth in front of each ring of hair, drawn front to back
    into a width x height buffer by the native code (native/src/hidden.h;
    hrir.hidden packs the rings; the same depths on any threads); fills and
    returns out f64[N]."""
    return ext.hidden_depth(rings, order, width, height, out, threads)


def fibre_bake(sizes, ior: float, radial_roughness: float, threads: int = 0) -> np.ndarray:
    """The fibre's azimuthal table (hrir.fibre.azimuthal_table defines it) by the
    native code (native/src/fibre.h): sizes (n_theta, n_u, n_phi, n_h)."""
    return ext.fibre_bake(*sizes, ior, radial_roughness, threads)
