"""scene: the demo groom on a head in an artist's scene (issue 12), EEVEE shells
against Cycles' Principled Hair on the same curves, hair pixels only (the head
is hidden from the camera and still casts shadows).

Cases: (a) an HDRI only; (b) the HDRI and a spot from behind-left that the head
blocks for part of the hair; (c) an area light alone. Cycles at 256 samples against
its own converged 1024, and Cycles at 16 beside it (the noise a quick Cycles
render carries, the side-by-side the README shows).

Figures: `hdri_luminance_ratio` (ours ÷ Cycles' mean hair luminance under the
HDRI alone); `occluded_darkening_ratio` (in case b, the hair the head shadows:
its luminance with the head casting ÷ with the head out of shadows, ours ÷
Cycles'); per case `psnr_vs_cycles_db` (ours against Cycles 1024, both scaled
by Cycles' brightest hair pixel) and `cycles16_psnr_db`; and the seconds of each.
"""

import os
import statistics
import tempfile
import time
from pathlib import Path

import common
import numpy as np

SIZE = 128
HDRI = "forest.exr"
SAMPLES = {"reference": 1024, "cycles": 256, "quick": 16}
LAMP_E = 2.0  # W/m² at the hair's centre from each lamp
if os.environ.get("SATF_SCENE_SAMPLES"):  # a quick dry run: SATF_SCENE_SAMPLES=64,32,4
    SAMPLES = dict(zip(SAMPLES, map(int, os.environ["SATF_SCENE_SAMPLES"].split(",")), strict=True))


def main():
    import bpy

    with common.registered_addon() as addon:
        figures, settings = _run(bpy, addon)
    targets = {"hdri_luminance_ratio": "0.8-1.25", "occluded_darkening_ratio": "0.75-1.33"}
    common.write("scene", settings, figures, {"targets": targets})


def _head(bpy, groom):
    """A UV sphere fitted to the strands' roots (least squares), a little inside them."""
    roots = groom.roots().astype(np.float64)
    a = np.column_stack([2 * roots, np.ones(len(roots))])
    sol, *_ = np.linalg.lstsq(a, (roots**2).sum(1), rcond=None)
    centre = sol[:3]
    radius = float(np.sqrt(sol[3] + centre @ centre))
    bpy.ops.mesh.primitive_uv_sphere_add(segments=48, ring_count=24, radius=0.96 * radius, location=tuple(centre))
    head = bpy.context.active_object
    head.name = "Head"
    head.visible_camera = False  # hair pixels only; it still casts shadows
    bpy.ops.object.shade_smooth()
    return head, centre, radius


def hdri_world(bpy, name: str = HDRI):
    """A world lit by Blender's bundled HDRI `name` alone (bench_colour's too)."""
    path = Path(bpy.utils.system_resource("DATAFILES")) / "studiolights" / "world" / name
    world = bpy.data.worlds.new("HDRI")
    tree = world.node_tree if bpy.app.version >= (5, 0, 0) else (setattr(world, "use_nodes", True) or world.node_tree)
    background = next(n for n in tree.nodes if n.bl_idname == "ShaderNodeBackground")
    env = tree.nodes.new("ShaderNodeTexEnvironment")
    env.image = bpy.data.images.load(str(path))
    tree.links.new(env.outputs["Color"], background.inputs["Color"])
    return world, path


def _world(bpy, sc):
    sc.world, path = hdri_world(bpy)
    return path


def _lamp(bpy, sc, kind, location, target, energy, **settings):
    from mathutils import Vector

    data = bpy.data.lights.new(kind, kind)
    data.energy = energy
    for name, value in settings.items():
        setattr(data, name, value)
    obj = bpy.data.objects.new(kind, data)
    sc.collection.objects.link(obj)
    obj.location = location
    obj.rotation_euler = (Vector(target) - obj.location).to_track_quat("-Z", "Y").to_euler()
    return obj


def render_image(bpy, sc, engine, samples=None):
    """The scene rendered by `engine` to linear float RGBA, and the seconds it took
    (bench_colour renders with it too)."""
    sc.render.engine = engine
    if samples is not None:
        sc.cycles.samples = samples
    sc.render.filepath = tempfile.mktemp(suffix=".exr")
    started = time.perf_counter()
    bpy.ops.render.render(write_still=True)
    seconds = time.perf_counter() - started
    import OpenImageIO as oiio

    pixels = oiio.ImageBuf(sc.render.filepath).get_pixels(oiio.FLOAT)
    Path(sc.render.filepath).unlink()
    return np.asarray(pixels, np.float64), seconds


def _luminance(rgba, mask):
    """Mean luminance of the unpremultiplied hair colour over `mask`."""
    a = np.maximum(rgba[..., 3], 1e-6)
    y = (rgba[..., :3] @ np.array([0.2126, 0.7152, 0.0722])) / a
    return float(y[mask].mean())


def _psnr(ours, reference):
    peak = float(reference[..., :3].max()) or 1.0
    mse = float(np.mean((ours[..., :3] / peak - reference[..., :3] / peak) ** 2))
    return 10.0 * np.log10(1.0 / max(mse, 1e-12))


def _run(bpy, addon):
    import importlib

    demo = importlib.import_module("satf_hair.operators.jobs.demo")
    visibility = importlib.import_module("satf_hair.operators.adapters.visibility")
    groom = demo.demo_groom()
    sc, obj = demo.build_scene(groom, SIZE)
    for o in [o for o in sc.objects if o.type == "LIGHT"]:
        bpy.data.objects.remove(o)
    demo.principled_hair_material(obj)
    head, centre, radius = _head(bpy, groom)
    hdri = _world(bpy, sc)
    sc.render.film_transparent = True
    sc.render.image_settings.file_format = "OPEN_EXR"
    sc.render.filter_size = 1.5
    sc.cycles.device = "CPU"
    sc.cycles.use_denoising = False
    sc.cycles.seed = 1
    sc.eevee.taa_render_samples = 16
    bpy.context.view_layer.objects.active = obj
    assert bpy.ops.satf.build_clusters() == {"FINISHED"}
    eevee = addon.operators.adapters.material.eevee_engine()
    # lamps placed around the head and powered for an irradiance of LAMP_E at the hair's centre
    hair = state_centre = addon.operators.live.session.state_of(obj).centre
    behind = centre + np.array([-1.5 * radius, 3.0 * radius, 0.2 * radius])  # the camera is at −y: back-left
    front = centre + np.array([2.5 * radius, -2.0 * radius, 1.5 * radius])
    d_spot, d_area = (float(np.linalg.norm(p - state_centre)) for p in (behind, front))
    cases = {
        "hdri": [],
        "hdri_spot": [("SPOT", behind, hair, LAMP_E * 4 * np.pi * d_spot**2, {"spot_size": 1.2, "spot_blend": 0.3})],
        "area": [("AREA", front, hair, LAMP_E * np.pi * d_area**2, {"size": radius})],
    }
    figures, seconds = {}, {}
    sky = sc.world
    for name, lamps in cases.items():
        sc.world = sky if name.startswith("hdri") else None  # (c) is the area lamp alone
        made = [_lamp(bpy, sc, kind, loc, tgt, energy, **kw) for kind, loc, tgt, energy, kw in lamps]
        bpy.context.view_layer.update()
        addon.operators.live.online.refresh(sc, obj, force=True)
        visibility.render_plain_curves(obj, False)
        ours, seconds[f"{name}_eevee_s"] = render_image(bpy, sc, eevee)
        visibility.render_plain_curves(obj, True)
        reference, seconds[f"{name}_cycles1024_s"] = render_image(bpy, sc, "CYCLES", SAMPLES["reference"])
        cycles, seconds[f"{name}_cycles256_s"] = render_image(bpy, sc, "CYCLES", SAMPLES["cycles"])
        quick, seconds[f"{name}_cycles16_s"] = render_image(bpy, sc, "CYCLES", SAMPLES["quick"])
        hair = reference[..., 3] > 0.5
        figures[f"{name}_psnr_vs_cycles_db"] = _psnr(ours, reference)
        figures[f"{name}_cycles256_psnr_db"] = _psnr(cycles, reference)
        figures[f"{name}_cycles16_psnr_db"] = _psnr(quick, reference)
        figures[f"{name}_luminance_ratio"] = _luminance(ours, hair & (ours[..., 3] > 0.05)) / _luminance(cycles, hair)
        if name == "hdri_spot":  # the same hair with the head out of shadows
            head.visible_shadow = False
            bpy.context.view_layer.update()
            addon.operators.live.online.refresh(sc, obj, force=True)
            visibility.render_plain_curves(obj, False)
            ours_free, _ = render_image(bpy, sc, eevee)
            visibility.render_plain_curves(obj, True)
            cycles_free, _ = render_image(bpy, sc, "CYCLES", SAMPLES["cycles"])
            head.visible_shadow = True
            lum = lambda img: img[..., :3] @ np.array([0.2126, 0.7152, 0.0722])  # noqa: E731
            shadowed = hair & (lum(cycles) < 0.7 * lum(cycles_free))
            figures["occluded_pixels"] = int(shadowed.sum())
            if shadowed.any():
                ours_ratio = lum(ours)[shadowed].mean() / max(lum(ours_free)[shadowed].mean(), 1e-9)
                cycles_ratio = lum(cycles)[shadowed].mean() / max(lum(cycles_free)[shadowed].mean(), 1e-9)
                figures["occluded_darkening_ours"] = float(ours_ratio)
                figures["occluded_darkening_cycles"] = float(cycles_ratio)
                figures["occluded_darkening_ratio"] = float(ours_ratio / cycles_ratio)
        for lamp in made:
            bpy.data.objects.remove(lamp)
    figures.update(seconds)
    state = addon.operators.live.session.state_of(obj)
    settings = {
        "size": SIZE,
        "hdri": hdri.name,
        "samples": SAMPLES,
        "eevee_samples": 16,
        "groom": f"{state.shells.clusters} clusters, {state.shells.hsv_count} HSVs",
        "head": f"UV sphere fitted to the roots, radius {0.96 * radius:.3g}",
        "median_cycles256_s": statistics.median(v for k, v in seconds.items() if "cycles256" in k),
    }
    return figures, settings
