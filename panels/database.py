"""The HRIR database section: its resolution, size and build time estimate
before building, and the cache state (sidebar panel, and a box in the
Object properties' hair panel)."""

import bpy

from ..hrir import accuracy, db_cache, native
from ..hrir import db as hrir_db
from ..operators.adapters import cache


def draw_database(layout, scene):
    """The scene's DB resolution, its size and build time before building, the cache state."""
    settings = scene.satf
    if not native.AVAILABLE:
        box = layout.box()
        box.label(text="Native library not available: running on numpy", icon="ERROR")
        box.label(text="(slower, the same look; the system console says why)")
    layout.prop(settings, "accuracy_preset")
    if settings.accuracy_preset != "custom":
        layout.label(text=accuracy.describe(settings.accuracy_preset))
    col = layout.column(align=True)
    for name in ("db_samples", "db_angle_bins", "db_pixels", "db_grid"):
        col.prop(settings, name)
    try:
        params = cache.scene_params(scene)
    except ValueError as exc:
        layout.label(text=str(exc), icon="ERROR")
        return
    path = db_cache.cache_path(cache.cache_folder(), params)
    layout.label(text=f"Size: {params.record_bytes() / 2**20:.1f} MiB")
    layout.label(text=f"Build: about {hrir_db.estimate_seconds(params):.1f} s here")
    cached = path.exists()
    layout.label(text="Cached" if cached else "Not built yet", icon="CHECKMARK" if cached else "INFO")
    layout.operator("satf.build_database", icon="FILE_REFRESH")


class SATF_PT_database(bpy.types.Panel):
    bl_label = "HRIR Database"
    bl_idname = "SATF_PT_database"
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "SATF Hair"

    def draw(self, context):
        draw_database(self.layout, context.scene)


CLASSES = (SATF_PT_database,)
