"""The farm's test and benchmark scene (tests/test_farm.py, bench/bench_farm.py):
the TressFX ponytail tail (a synthetic groom where ../shared/data is absent),
64², Cycles 1 sample, a camera moving round it over `frames` frames, saved to
`path`. Needs the extension registered (`satf_hair` importable)."""

from pathlib import Path

import numpy as np

from hrir import groom as hrir_groom
from hrir import synthetic

DATA = Path(__file__).resolve().parents[2] / "shared" / "data" / "tressfx" / "ponytail_tail.tfx"


def save_farm_blend(path: Path, frames: int = 8) -> Path:
    import bpy
    from mathutils import Vector
    from satf_hair.operators.adapters.curves import object_from_groom

    g = hrir_groom.load(DATA) if DATA.exists() else synthetic.scalp_groom(300, 16, length=0.3)
    object_from_groom(bpy.context, g)
    scene = bpy.context.scene
    lo, hi = g.bounds()
    centre, size = (lo + hi) / 2, float(np.linalg.norm(hi - lo))
    cam = scene.camera
    cam.data.clip_end = 100 * size
    for frame, side in ((1, -0.6), (frames, 0.6)):
        cam.location = Vector(centre + np.array([side * size, -1.6 * size, 0.2 * size]))
        cam.rotation_euler = (Vector(centre) - cam.location).to_track_quat("-Z", "Y").to_euler()
        cam.keyframe_insert("location", frame=frame)
        cam.keyframe_insert("rotation_euler", frame=frame)
    scene.render.engine = "CYCLES"
    scene.cycles.samples = 1
    scene.cycles.seed = 7
    scene.render.resolution_x = scene.render.resolution_y = 64
    scene.frame_start, scene.frame_end = 1, frames
    assert bpy.ops.satf.build_clusters() == {"FINISHED"}
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    return path
