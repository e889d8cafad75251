"""The door to the native extension (native/, `satf_hair_native._hrirdb`): the
only hrir module that imports it. hrir/db.py (the HRIR-DB) and hrir/composite.py
(the CPU compositor's frame) sit on it."""

from __future__ import annotations

import numpy as np
from satf_hair_native import _hrirdb as ext


def frame(camera, sizes, look, mesh, maps, lights, out, world=None, world_map=None) -> np.ndarray:
    """The CPU compositor's frame by the native code (hrir.composite packs the
    arguments). camera f64[13], sizes (ortho, width, height, samples, two_sided,
    threads), look f64[12], mesh (positions, tangents, normals, faces, uv,
    spread), maps (alpha, shadow, reflectance list), lights f64[N, 16]
    (hrir.lights.Light.packed), world f64[9, 3] SH radiance or None, world_map
    f32[H, W] (the world's light reaching each texel) or None; fills out (h x w x 4)."""
    ext.frame(camera, sizes, look, *mesh, *maps, lights, out, world, world_map)
    return out


def update(db, **named) -> int:
    """The on-line maps by the native code (native/src/update.h), into the
    output arrays given; hrir.satf.MapBuilder names the arguments. Returns
    the records blended."""
    return db.handle.update(**named)
