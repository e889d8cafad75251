"""eevee: the EEVEE frame of the shells against the plain curves (issue 12 §4), the
demo groom at 128², 4 samples, software GL. Side by side in one run: every
configuration's first frame (shaders compiled in it), then every second frame.

Configurations: the shells with the hair's shadow off (curves out of renders),
the shells with the curves as an invisible shadow caster (the default), the
plain curves, and the shells casting into EEVEE's shadow maps themselves (how
it was before: the cost this removes)."""

import common

SIZE = 128
SAMPLES = 4


def main():
    import bpy

    with common.registered_addon() as addon:
        figures, settings = _frames(bpy, addon)
    common.write(
        "eevee",
        settings,
        figures,
        {"targets": {"shells_vs_curves": "<= 1.0", "shells_with_hair_shadows_vs_curves": "<= 1.5"}},
    )


def _frames(bpy, addon):
    import importlib

    ops = addon.operators
    demo = importlib.import_module("satf_hair.operators.demo")
    visibility = importlib.import_module("satf_hair.operators.visibility")
    sc, obj = demo.build_scene(demo.demo_groom(), SIZE)
    demo.principled_hair_material(obj)
    assert bpy.ops.satf.build_clusters() == {"FINISHED"}
    sc.render.engine = ops.material.eevee_engine()
    sc.eevee.taa_render_samples = SAMPLES
    shells = list(obj.satf.shells_collection.objects)

    def shells_without_hair_shadows():
        obj.satf.hair_casts_shadows = False
        visibility.render_plain_curves(obj, False)

    def shells_with_hair_shadows():
        obj.satf.hair_casts_shadows = True
        visibility.render_plain_curves(obj, False)

    def plain_curves():
        visibility.render_plain_curves(obj, True)

    def shells_casting():  # before: no caster curves, the shells in the shadow maps
        shells_without_hair_shadows()
        for o in shells:
            o.visible_shadow = True

    configs = {
        "shells": shells_without_hair_shadows,
        "shells_with_hair_shadows": shells_with_hair_shadows,
        "curves": plain_curves,
        "shells_casting_shadows": shells_casting,
    }

    def frame(setup):
        setup()
        seconds = common.seconds(lambda: bpy.ops.render.render(write_still=False))
        for o in shells:
            o.visible_shadow = False
        return seconds

    first = {name: frame(setup) for name, setup in configs.items()}
    second = {name: frame(setup) for name, setup in configs.items()}
    figures = {
        "shells_vs_curves": second["shells"] / second["curves"],
        "shells_with_hair_shadows_vs_curves": second["shells_with_hair_shadows"] / second["curves"],
        "shells_casting_shadows_vs_curves": second["shells_casting_shadows"] / second["curves"],
        **{f"{name}_second_frame_s": s for name, s in second.items()},
        **{f"{name}_first_frame_s": s for name, s in first.items()},
    }
    state = ops.session.state_of(obj)
    settings = {
        "size": SIZE,
        "samples": SAMPLES,
        "engine": sc.render.engine,
        "groom": f"{state.shells.clusters} clusters, {state.shells.hsv_count} HSVs",
        "gl": "Mesa software OpenGL (headless)",
    }
    return figures, settings
