"""eevee: the EEVEE frame of the shells against the plain curves (issue 12 §4), the
demo groom at 128², 4 samples, software GL. Side by side in one run: every
configuration's first frame (shaders compiled in it), then every second frame.

Configurations: the shells with the hair's shadow off (curves out of renders),
the shells with the curves as an invisible shadow caster (the default), the
plain curves, and the shells casting into EEVEE's shadow maps themselves (how
it was before: the cost this removes); and the shells' level meshes (the
default: each cluster's mesh at its maps' level of detail) against every
cluster's fine mesh, the same maps (issue 13)."""

import common
import numpy as np

SIZE = 128
SAMPLES = 4
LEVEL_ROUNDS = 3  # level meshes against fine meshes, alternated (software GL swings ±10 % frame to frame)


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
    demo = importlib.import_module("satf_hair.operators.jobs.demo")
    visibility = importlib.import_module("satf_hair.operators.adapters.visibility")
    sc, obj = demo.build_scene(demo.demo_groom(), SIZE)
    demo.principled_hair_material(obj)
    assert bpy.ops.satf.build_clusters() == {"FINISHED"}
    sc.render.engine = ops.adapters.material.eevee_engine()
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

    state = ops.live.session.state_of(obj)
    collection = obj.satf.shells_collection

    def shells_fine_meshes():  # the same maps, every cluster's fine mesh: what the level meshes save
        shells_without_hair_shadows()
        ops.adapters.shell_mesh.show_levels(collection.objects, state.shells, None)

    def shells_level_meshes():
        shells_without_hair_shadows()
        ops.adapters.shell_mesh.show_levels(collection.objects, state.shells, state.levels)

    def shells_casting():  # before: no caster curves, the shells in the shadow maps
        shells_without_hair_shadows()
        for o in shells:
            o.visible_shadow = True

    configs = {
        "shells": shells_level_meshes,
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
    meshes = {"level": [], "fine": []}  # alternated, LEVEL_ROUNDS each, the least of each kept
    for _ in range(LEVEL_ROUNDS):
        meshes["level"].append(frame(shells_level_meshes))
        meshes["fine"].append(frame(shells_fine_meshes))
    figures = {
        "shells_vs_curves": second["shells"] / second["curves"],
        "shells_with_hair_shadows_vs_curves": second["shells_with_hair_shadows"] / second["curves"],
        "shells_casting_shadows_vs_curves": second["shells_casting_shadows"] / second["curves"],
        "level_meshes_vs_fine_meshes": min(meshes["level"]) / min(meshes["fine"]),
        "level_meshes_frame_s": meshes["level"],
        "fine_meshes_frame_s": meshes["fine"],
        "faces_shown": ops.adapters.shell_mesh.show_levels(collection.objects, state.shells, state.levels),
        "faces_fine": 2 * state.shells.hsv_count,
        "clusters_at_level": [int(n) for n in np.bincount(state.levels, minlength=3)],
        **{f"{name}_second_frame_s": s for name, s in second.items()},
        **{f"{name}_first_frame_s": s for name, s in first.items()},
    }
    settings = {
        "size": SIZE,
        "samples": SAMPLES,
        "engine": sc.render.engine,
        "groom": f"{state.shells.clusters} clusters, {state.shells.hsv_count} HSVs",
        "gl": "Mesa software OpenGL (headless)",
    }
    return figures, settings
