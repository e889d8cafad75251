"""colour: the artist's Principled Hair on the demo groom, the SATF shells in EEVEE
against Cycles' own render of the same curves and material (issue 29's colour suite).

Cases: black, brown and blonde hair (HAIR_SHADING §4.6's melanin presets, and each
one's absorption through Direct Coloring as well, which must give the same fibre)
x a sun in front (on the camera's side, 20° from the view and 20° up), a sun behind
(across the hair from the camera, 30° up: the hair back-lit) and an HDRI world alone
(Blender's bundled forest.exr). (Before 2026-12-25 the two suns' names were swapped:
`_sun_towards` aims at an angle from the direction to the camera, so 180° is behind.) Cycles'
reference: REFERENCE samples, clamps off, glossy filter 0, 64 bounces of every kind,
Chiang model, linear EXR; beside it Cycles at 16 and 64 samples (the noise of a
quick render). All at SIZE², film transparent, filter 1.5 px.

Figures (over every case): `colour_shading_ratio_min`/`_max` (ours ÷ Cycles' mean
luminance of the unpremultiplied colour where both are opaque, α > 0.5);
`colour_coverage_ratio_min`/`_max` (mean α on Cycles' hair pixels, ours ÷
Cycles'); `colour_hue_spread_max` (the per-channel ratios' spread, max − min, of
the mean colour where both are opaque); `colour_psnr_min` (ours vs the reference,
both scaled by the reference's brightest hair pixel); per case the same and
Cycles-16's and -64's PSNR; the seconds of each render.
SATF_COLOUR_SAMPLES=256,16,64 runs a quicker pass (reference, quick, mid).
"""

import math
import os

import bench_scene
import common
import numpy as np

SIZE = 128
HDRI = "forest.exr"
SAMPLES = {"reference": 1024, "quick": 16, "mid": 64}
if os.environ.get("SATF_COLOUR_SAMPLES"):
    SAMPLES = dict(zip(SAMPLES, map(int, os.environ["SATF_COLOUR_SAMPLES"].split(",")), strict=True))
PRESETS = {"black": (0.95, 0.05), "brown": (0.65, 0.35), "blonde": (0.25, 0.60)}  # melanin, redness
SUN_E = 3.0  # W/m²
Y = np.array([0.2126, 0.7152, 0.0722])


def main():
    import bpy

    with common.registered_addon() as addon:
        figures, settings = _run(bpy, addon)
    targets = {
        "colour_shading_ratio": "0.90-1.10",
        "colour_coverage_ratio": "0.95-1.05",
        "colour_hue_spread_max": "<= 0.05",
        "colour_psnr_min": ">= 30 dB",
    }
    common.write("colour", settings, figures, {"targets": targets})


def _cycles_reference_settings(sc):
    c = sc.cycles
    c.device = "CPU"
    c.use_denoising = False
    c.seed = 1
    c.sample_clamp_direct = 0.0
    c.sample_clamp_indirect = 0.0
    c.blur_glossy = 0.0
    for name in ("max_bounces", "glossy_bounces", "transmission_bounces", "transparent_max_bounces"):
        setattr(c, name, 64)
    c.diffuse_bounces = 4
    sc.view_settings.view_transform = "Standard"
    sc.view_settings.look = "None"


def _sun_towards(sc, sun, centre, cam, degrees_from_view: float, up_degrees: float):
    """Aim the sun so its light arrives at `degrees_from_view` from the direction to the camera."""
    from mathutils import Matrix, Vector

    to_cam = (Vector(cam.location) - Vector(centre)).normalized()
    axis = to_cam.cross(Vector((0, 0, 1))).normalized()
    towards_light = Matrix.Rotation(math.radians(degrees_from_view), 3, Vector((0, 0, 1))) @ to_cam
    towards_light = Matrix.Rotation(math.radians(up_degrees), 3, axis) @ towards_light
    sun.rotation_euler = (-towards_light).to_track_quat("-Z", "Y").to_euler()


def _colour(rgba, mask):
    a = np.maximum(rgba[..., 3:4], 1e-6)
    return (rgba[..., :3] / a)[mask].mean(axis=0)


def _psnr(ours, reference, hair):
    peak = float((reference[..., :3] @ Y)[hair].max()) or 1.0
    mse = float(np.mean((ours[..., :3] / peak - reference[..., :3] / peak) ** 2))
    return 10.0 * math.log10(1.0 / max(mse, 1e-12))


def _set_material(node, melanin, redness, parametrization, colour=None):
    node.parametrization = parametrization
    if parametrization == "MELANIN":
        node.inputs["Melanin"].default_value = melanin
        node.inputs["Melanin Redness"].default_value = redness
    else:
        node.inputs["Color"].default_value = (*colour, 1.0)


def _run(bpy, addon):
    import importlib

    from hrir import fibre

    demo = importlib.import_module("satf_hair.operators.jobs.demo")
    visibility = importlib.import_module("satf_hair.operators.adapters.visibility")
    groom = demo.demo_groom()
    sc, obj = demo.build_scene(groom, SIZE)
    sun = sc.objects["Sun"]
    sun.data.energy = SUN_E
    demo.principled_hair_material(obj)
    node = next(n for n in obj.data.materials[0].node_tree.nodes if n.bl_idname == "ShaderNodeBsdfHairPrincipled")
    sc.render.film_transparent = True
    sc.render.image_settings.file_format = "OPEN_EXR"
    sc.render.filter_size = 1.5
    _cycles_reference_settings(sc)
    sc.eevee.taa_render_samples = 16
    bpy.context.view_layer.objects.active = obj
    assert bpy.ops.satf.build_clusters() == {"FINISHED"}
    state = addon.operators.live.session.state_of(obj)
    eevee = addon.operators.adapters.material.eevee_engine()
    grey, (sky, _) = sc.world, bench_scene.hdri_world(bpy, HDRI)
    lights = {"sun_front": (-20.0, 20.0), "sun_behind": (180.0, 30.0), "hdri": None}
    figures, per_case = {}, {}
    shading, coverage, spread, psnr = [], [], [], []
    for colour_name, (melanin, redness) in PRESETS.items():
        sigma = fibre.absorption_from_melanin(melanin, redness, (1, 1, 1), 0.3)
        direct = np.exp(-np.sqrt(sigma) * fibre._albedo_scale(0.3))  # the same σ_a by Direct Coloring
        for light_name, aim in lights.items():
            if aim is None:
                sc.world, sun.hide_render = sky, True
            else:
                sc.world, sun.hide_render = None, False
                _sun_towards(sc, sun, state.centre, sc.camera, *aim)
            case = f"{colour_name}_{light_name}"
            _set_material(node, melanin, redness, "MELANIN")
            bpy.context.view_layer.update()
            addon.operators.live.online.refresh(sc, obj, force=True)
            visibility.render_plain_curves(obj, False)
            ours, t_ours = bench_scene.render_image(bpy, sc, eevee)
            _set_material(node, melanin, redness, "COLOR", direct)
            bpy.context.view_layer.update()
            addon.operators.live.online.refresh(sc, obj, force=True)
            ours_direct, _ = bench_scene.render_image(bpy, sc, eevee)
            _set_material(node, melanin, redness, "MELANIN")
            visibility.render_plain_curves(obj, True)
            reference, t_ref = bench_scene.render_image(bpy, sc, "CYCLES", SAMPLES["reference"])
            quick, t_quick = bench_scene.render_image(bpy, sc, "CYCLES", SAMPLES["quick"])
            mid, t_mid = bench_scene.render_image(bpy, sc, "CYCLES", SAMPLES["mid"])
            hair = reference[..., 3] > 0.5
            both = hair & (ours[..., 3] > 0.5)
            ratio = _colour(ours, both) / np.maximum(_colour(reference, both), 1e-9)
            lum = float((_colour(ours, both) @ Y) / max(_colour(reference, both) @ Y, 1e-9))
            cov = float(ours[..., 3][hair].mean() / max(reference[..., 3][hair].mean(), 1e-9))
            entry = {
                "shading_ratio": lum,
                "channel_ratios": [float(x) for x in ratio],
                "hue_spread": float(ratio.max() - ratio.min()),
                "coverage_ratio": cov,
                "psnr_db": _psnr(ours, reference, hair),
                "cycles16_psnr_db": _psnr(quick, reference, hair),
                "cycles64_psnr_db": _psnr(mid, reference, hair),
                "direct_colouring_psnr_vs_melanin_db": _psnr(ours_direct, ours, hair),
                "seconds": {"eevee": t_ours, "cycles_reference": t_ref, "cycles16": t_quick, "cycles64": t_mid},
            }
            per_case[case] = entry
            shading.append(lum)
            coverage.append(cov)
            spread.append(entry["hue_spread"])
            psnr.append(entry["psnr_db"])
            print(case, {k: v for k, v in entry.items() if k != "seconds"}, flush=True)
    sc.world = grey
    figures.update(
        colour_shading_ratio_min=min(shading),
        colour_shading_ratio_max=max(shading),
        colour_coverage_ratio_min=min(coverage),
        colour_coverage_ratio_max=max(coverage),
        colour_hue_spread_max=max(spread),
        colour_psnr_min=min(psnr),
    )
    figures["cases"] = per_case
    settings = {
        "size": SIZE,
        "samples": SAMPLES,
        "eevee_samples": 16,
        "cycles": "Chiang, clamps 0, glossy filter 0, 64 bounces (diffuse 4), no denoiser, Standard view",
        "presets": PRESETS,
        "hdri": HDRI,
        "sun_e": SUN_E,
        "groom": f"{state.shells.clusters} clusters, {state.shells.hsv_count} HSVs",
    }
    return figures, settings


if __name__ == "__main__":
    main()
