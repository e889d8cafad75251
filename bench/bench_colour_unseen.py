"""colour_unseen: bench colour's comparison with Cycles on what the shading was not
worked out on, so that a look matched to one scene shows where it does not
carry: TressFX's ratboy mohawk (not the ponytail), auburn and light blonde hair
(not the three presets), a sun from the side as well as in front and behind,
and courtyard.exr (not forest.exr). Each case with dual scattering's local term
(hrir.dual_scattering) and with Single Scattering, beside Cycles' Principled
Hair at REFERENCE samples with every bounce (bench colour's settings) and at 0
bounces (what Cycles' own multiple scattering adds: `cycles_multiple_vs_single`).

Figures per case: `shading_ratio` (ours ÷ Cycles' mean luminance where both are
opaque), `channel_ratios`, `psnr_db` for each of dual and single; over every
case `unseen_shading_ratio_min` / `_max` (dual). SATF_UNSEEN_SAMPLES overrides
REFERENCE. Where ../shared/data is absent, a procedural groom stands in (said in
the settings).
"""

import importlib
import os
from pathlib import Path

import bench_colour
import bench_scene
import common
import numpy as np

SIZE = 128
REFERENCE = int(os.environ.get("SATF_UNSEEN_SAMPLES", "256"))
GROOM = Path(__file__).resolve().parents[2] / "shared" / "data" / "tressfx" / "ratboy_mohawk.tfx"
COLOURS = {"auburn": (0.45, 0.9), "light_blonde": (0.12, 0.3)}  # melanin, redness
SUNS = {"sun_front": (-20.0, 20.0), "sun_side": (90.0, 40.0), "sun_behind": (180.0, 30.0)}
HDRI = "courtyard.exr"


def main():
    import bpy

    with common.registered_addon() as addon:
        figures, settings = _run(bpy, addon)
    common.write("colour_unseen", settings, figures, {"targets": {"unseen_shading_ratio": "0.90-1.10"}})


def _groom():
    from hrir import groom as hrir_groom
    from hrir import synthetic

    if GROOM.exists():
        return hrir_groom.load(GROOM), "TressFX ratboy mohawk"
    return synthetic.scalp_groom(3000, 20, seed=5), "procedural scalp groom (../shared/data absent)"


def _case(bpy, addon, sc, obj, eevee, reference):
    """Ours with dual and single scattering against `reference`, and the seconds of ours."""
    visibility = importlib.import_module("satf_hair.operators.adapters.visibility")
    hair = reference[..., 3] > 0.5
    out = {}
    for mode in ("dual", "single"):
        obj.satf.scattering = mode
        bpy.context.view_layer.update()
        addon.operators.live.online.refresh(sc, obj, force=True)
        visibility.render_plain_curves(obj, False)
        ours, seconds = bench_scene.render_image(bpy, sc, eevee)
        visibility.render_plain_curves(obj, True)
        both = hair & (ours[..., 3] > 0.5)
        mean = bench_colour._colour(ours, both)
        want = bench_colour._colour(reference, both)
        out[mode] = {
            "shading_ratio": float((mean @ bench_colour.Y) / max(want @ bench_colour.Y, 1e-9)),
            "channel_ratios": [float(x) for x in mean / np.maximum(want, 1e-9)],
            "psnr_db": bench_colour._psnr(ours, reference, hair),
            "seconds": seconds,
        }
    obj.satf.scattering = "dual"
    return out


def _run(bpy, addon):
    demo = importlib.import_module("satf_hair.operators.jobs.demo")
    groom, name = _groom()
    sc, obj = demo.build_scene(groom, SIZE)
    sun = sc.objects["Sun"]
    sun.data.energy = bench_colour.SUN_E
    demo.principled_hair_material(obj)
    node = next(n for n in obj.data.materials[0].node_tree.nodes if n.bl_idname == "ShaderNodeBsdfHairPrincipled")
    sc.render.film_transparent = True
    sc.render.image_settings.file_format = "OPEN_EXR"
    sc.render.filter_size = 1.5
    bench_colour._cycles_reference_settings(sc)
    sc.eevee.taa_render_samples = 16
    bpy.context.view_layer.objects.active = obj
    assert bpy.ops.satf.build_clusters() == {"FINISHED"}
    state = addon.operators.live.session.state_of(obj)
    visibility = importlib.import_module("satf_hair.operators.adapters.visibility")
    eevee = addon.operators.adapters.material.eevee_engine()
    sky, _ = bench_scene.hdri_world(bpy, HDRI)
    cases = {}
    for colour, (melanin, redness) in COLOURS.items():
        bench_colour._set_material(node, melanin, redness, "MELANIN")
        for light, aim in (*SUNS.items(), ("hdri", None)):
            if aim is None:
                sc.world, sun.hide_render = sky, True
            else:
                sc.world, sun.hide_render = None, False
                bench_colour._sun_towards(sc, sun, state.centre, sc.camera, *aim)
            bpy.context.view_layer.update()
            visibility.render_plain_curves(obj, True)  # Cycles renders the curves, not the shells
            reference, _ = bench_scene.render_image(bpy, sc, "CYCLES", REFERENCE)
            bounces = sc.cycles.max_bounces
            sc.cycles.max_bounces = 0
            single, _ = bench_scene.render_image(bpy, sc, "CYCLES", REFERENCE)
            sc.cycles.max_bounces = bounces
            hair = reference[..., 3] > 0.5
            entry = _case(bpy, addon, sc, obj, eevee, reference)
            entry["cycles_multiple_vs_single"] = float(
                (bench_colour._colour(reference, hair) @ bench_colour.Y)
                / max(bench_colour._colour(single, hair) @ bench_colour.Y, 1e-9)
            )
            entry["dual_scattering"] = next(str(d) for d in state.plan.decisions if d.effect == "dual scattering")
            cases[f"{colour}_{light}"] = entry
            print(colour, light, {k: v for k, v in entry.items()}, flush=True)
    dual = [c["dual"]["shading_ratio"] for c in cases.values()]
    figures = {"unseen_shading_ratio_min": min(dual), "unseen_shading_ratio_max": max(dual), "cases": cases}
    settings = {
        "size": SIZE,
        "groom": f"{name}, {groom.strand_count} strands",
        "colours": COLOURS,
        "suns": SUNS,
        "hdri": HDRI,
        "reference_samples": REFERENCE,
        "eevee_samples": 16,
        "cycles": "Chiang, clamps 0, glossy filter 0, 64 bounces (diffuse 4), and at 0 bounces",
    }
    return figures, settings
