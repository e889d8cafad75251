"""Render tier: the fibre model (hrir.fibre) against Cycles itself, one strand at a time.

A sheet of straight, parallel, well-spaced strands under a sun, seen by an
orthographic camera, no shadows (the curves cast none) and no bounces: every
hair pixel is Cycles' Principled Hair (Chiang) at one offset h across a strand,
so the hair's mean colour, Σ premultiplied RGB ÷ Σ α over all its pixels (edges
included, or the strands' centres would be over-weighted), is Cycles' response
averaged over h: the far-field S̄ the shells shade with, times the sun's
irradiance. Measured within 1 % at every direction below (and at 0°/40°, 180°/30°:
a sun on the camera's side, across, behind), for black and blonde.
"""

import math

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")
oiio = pytest.importorskip("OpenImageIO")

from hrir import fibre, fibre_cache  # noqa: E402
from hrir import groom as hrir_groom  # noqa: E402

pytestmark = [pytest.mark.bpy, pytest.mark.slow]
PRESETS = {"black": (0.95, 0.05), "blonde": (0.25, 0.60)}  # melanin, redness (bench/bench_colour.py)
SUN = 3.0


def sheet_scene(tmp_path):
    from mathutils import Vector
    from satf_hair.operators.adapters.curves import object_from_groom
    from satf_hair.operators.jobs import demo

    n, seg = 16, 4
    xs = np.linspace(-0.5, 0.5, n)
    line = np.linspace(0.0, 1.0, seg)
    pts = np.concatenate([np.stack([np.full(seg, x), np.zeros(seg), line], 1) for x in xs]).astype(np.float32)
    groom = hrir_groom.Groom(pts, np.arange(0, n * seg + 1, seg, dtype=np.int64))
    bpy.ops.wm.read_homefile(app_template="")
    sc = bpy.context.scene
    for o in list(sc.objects):
        if o.type in ("MESH", "LIGHT"):
            bpy.data.objects.remove(o)
    obj = object_from_groom(bpy.context, groom)
    radius = obj.data.attributes.new("radius", "FLOAT", "POINT")
    radius.data.foreach_set("value", np.full(len(obj.data.points), 0.015, np.float32))  # ~3 px wide
    obj.visible_shadow = False
    demo.principled_hair_material(obj)
    cam = sc.camera
    cam.data.type = "ORTHO"
    cam.data.ortho_scale = 1.3
    cam.location = (0.0, -5.0, 0.5)
    cam.rotation_euler = (math.pi / 2, 0.0, 0.0)  # looking along +y
    sun = bpy.data.objects.new("Sun", bpy.data.lights.new("Sun", "SUN"))
    sc.collection.objects.link(sun)
    sun.data.energy = SUN
    sun.data.angle = 0.0
    sc.world = None
    sc.render.engine = "CYCLES"
    sc.render.resolution_x = sc.render.resolution_y = 128
    sc.render.film_transparent = True
    sc.render.filter_size = 1.5
    sc.render.image_settings.file_format = "OPEN_EXR"
    c = sc.cycles
    c.device, c.samples, c.seed, c.use_denoising = "CPU", 32, 1, False
    c.max_bounces = 0
    c.sample_clamp_direct = c.sample_clamp_indirect = 0.0
    c.blur_glossy = 0.0
    sc.view_settings.view_transform = "Standard"
    sc.render.filepath = str(tmp_path / "sheet.exr")
    return sc, obj, sun, Vector


@pytest.mark.parametrize(
    ("colour", "azimuth", "elevation"),
    [("black", 0.0, 10.0), ("black", 90.0, 10.0), ("blonde", 160.0, 10.0), ("blonde", 90.0, 10.0)],
)
def test_the_fibre_is_cycles_principled_hair_averaged_over_the_strand(addon, tmp_path, colour, azimuth, elevation):
    sc, obj, sun, vector = sheet_scene(tmp_path)
    melanin, redness = PRESETS[colour]
    node = next(n for n in obj.data.materials[0].node_tree.nodes if n.bl_idname == "ShaderNodeBsdfHairPrincipled")
    node.parametrization = "MELANIN"
    node.inputs["Melanin"].default_value = melanin
    node.inputs["Melanin Redness"].default_value = redness
    a, e = math.radians(azimuth), math.radians(elevation)
    to_light = np.array([math.sin(a) * math.cos(e), -math.cos(a) * math.cos(e), math.sin(e)])  # 0°: the camera's side
    sun.rotation_euler = vector(tuple(-to_light)).to_track_quat("-Z", "Y").to_euler()
    bpy.context.view_layer.update()
    bpy.ops.render.render(write_still=True)
    rgba = oiio.ImageBuf(sc.render.filepath).get_pixels(oiio.FLOAT)
    assert rgba[..., 3].sum() > 100  # the strands were drawn
    cycles = rgba[..., :3].sum((0, 1)) / rgba[..., 3].sum()
    sigma = fibre.absorption_from_melanin(melanin, redness, (1, 1, 1), 0.3)
    piece = fibre_cache.slice_of(fibre.Fibre(sigma_a=tuple(sigma)))
    ours = fibre.bcsdf(piece, np.array([0.0, 0.0, 1.0]), to_light, np.array([0.0, -1.0, 0.0])) * SUN
    print(f"{colour} {azimuth:.0f}°/{elevation:.0f}°: Cycles {np.round(cycles, 4)}, ours {np.round(ours, 4)}")
    assert np.all(np.isfinite(cycles)) and np.allclose(ours, cycles, rtol=0.03, atol=2e-4)
