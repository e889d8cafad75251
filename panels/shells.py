"""The hair shells section: cluster and shell settings of the active hair
Curves object and the button that builds them, in the 3D viewport sidebar and
in the Object properties."""

import bpy
import numpy as np

from ..hrir import satf
from ..operators.adapters import hair_material, pipeline, shell_mesh
from ..operators.live import background_update, ownership, session
from .database import draw_database

MAPS = (
    "k_shadow",
    "shadow_form",
    "kappa",
    "scattering",
    "see_through",
    "global_shadows",
    "use_lighting",
    "use_shadows",
    "level_of_detail",
    "coarse_while_moving",
)

SETTINGS = (
    "clusters",
    "strands_per_cluster",
    "max_clusters",
    "seed",
    "layers",
    "sections",
    "sectors",
    "core_radius",
    "strand_width",
    "skip_bad",
    "hide_source",
    "hair_casts_shadows",
)


def draw_shells(layout, obj):
    if obj is None or obj.type != "CURVES":
        layout.label(text="Select a hair Curves object", icon="INFO")
        return
    col = layout.column(align=True)
    for name in SETTINGS:
        col.prop(obj.satf, name)
    draw_cost(layout, obj)
    layout.operator("satf.build_clusters", icon="OUTLINER_OB_CURVES")
    problem = session.problem_of(obj)
    if problem:
        layout.label(text=problem, icon="ERROR")
    made = obj.satf.shells_collection if ownership.owns(obj) else None
    if made is not None:
        layout.label(text=f"Shells in '{made.name}'", icon="CHECKMARK")
        if not shell_mesh.in_scene(made, bpy.context.scene):
            layout.label(text="Not in this scene: renders show neither; Build Hair Shells links it again", icon="ERROR")
        row = layout.row(align=True)
        row.operator("satf.refresh_maps", icon="FILE_REFRESH")
        row.operator("satf.remove_shells", icon="TRASH")
        draw_appearance(layout, obj)
        draw_effects(layout, obj)


def draw_cost(layout, obj):
    """What these settings cost: clusters, HSVs, map memory, the last update's time."""
    try:
        c = pipeline.cost(obj, bpy.context.scene.satf.db_pixels)
    except ValueError as exc:
        layout.label(text=str(exc), icon="ERROR")
        return
    layout.label(text=f"{c['clusters']:,} clusters, {c['hsvs']:,} HSVs, {c['map_bytes'] / 2**20:,.0f} MiB a map")
    state = session.state_of(obj)
    if state is not None and state.updates:
        kept = f", {state.skipped} clusters out of view kept" if state.skipped else ""
        kept += f", {state.hidden:,} unseen sections kept" if state.hidden else ""
        kept += ", coarse while the view moves" if state.coarse else ""
        layout.label(text=f"Last update {1e3 * state.seconds:.0f} ms for {state.shells.hsv_count:,} HSVs{kept}")
        if background_update.busy():  # the viewport's or the handlers' update, off the UI thread
            layout.label(text="Making the maps…", icon="TIME")
        if state.shown:  # two-sided: each HSV's quad twice at level 0
            layout.label(text=f"{state.shown:,} faces shown of {2 * state.shells.hsv_count:,} (level of detail)")
            if state.levels is not None and state.levels.any():
                counts = " / ".join(f"{n:,}" for n in np.bincount(state.levels, minlength=satf.LEVELS))
                layout.label(text=f"Clusters at levels {' / '.join(map(str, range(satf.LEVELS)))}: {counts}")


def draw_appearance(layout, obj):
    """What the shells shade with (the curves' own material, and what of it was
    taken instead) and the map settings."""
    box = layout.box()
    box.label(text="Appearance", icon="SHADING_RENDERED")
    reading = hair_material.read(obj)
    box.label(text=f"Shaded as {reading.source}", icon="MATERIAL")
    for note in hair_material.notes_of(obj, reading):
        box.label(text=note, icon="ERROR" if reading.fallback else "INFO")
    col = box.column(align=True)
    for name in MAPS:
        col.prop(obj.satf, name)


def draw_effects(layout, obj):
    """What the effects planner decided at the last refresh, with its reasons."""
    state = session.state_of(obj)
    box = layout.box()
    box.label(text="Effects", icon="LIGHT")
    if state is None or state.plan is None:
        box.label(text="Not planned yet this session")
        return
    for d in state.plan.decisions:
        box.label(text=str(d), icon="CHECKMARK" if d.runs else "X")
    for line in state.warnings:
        box.label(text=line, icon="ERROR")
    box.label(text=f"Last maps: {1e3 * state.seconds:.1f} ms")


class SATF_PT_shells(bpy.types.Panel):
    bl_label = "Hair Shells"
    bl_idname = "SATF_PT_shells"
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "SATF Hair"

    def draw(self, context):
        draw_shells(self.layout, context.active_object)


class SATF_PT_object_shells(bpy.types.Panel):
    bl_label = "SATF Hair Shells"
    bl_idname = "SATF_PT_object_shells"
    bl_space_type = "PROPERTIES"
    bl_region_type = "WINDOW"
    bl_context = "object"

    @classmethod
    def poll(cls, context):
        return context.object is not None and context.object.type == "CURVES"

    def draw(self, context):
        draw_shells(self.layout, context.object)
        box = self.layout.box()
        box.label(text="HRIR Database", icon="FILE_CACHE")
        draw_database(box, context.scene)


CLASSES = (SATF_PT_shells, SATF_PT_object_shells)
