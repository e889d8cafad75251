"""The extension's preferences: where the HRIR-DB cache lives, how big it is."""

import bpy
from bpy.props import StringProperty

from ..hrir import db_cache
from ..operators.adapters import cache


class SATF_Preferences(bpy.types.AddonPreferences):
    bl_idname = cache.ADDON_PACKAGE

    cache_dir: StringProperty(
        name="Cache Folder",
        description="Folder for cached HRIR databases (empty: the extension's user directory)",
        subtype="DIR_PATH",
    )

    def draw(self, context):
        layout = self.layout
        layout.prop(self, "cache_dir")
        folder = cache.cache_folder()
        use = db_cache.cache_usage(folder)
        stale = f" (+{use['stale']} unfinished save(s))" if use["stale"] else ""
        row = layout.row()
        row.label(text=f"{use['databases']} database(s){stale}, {use['bytes'] / 2**20:.1f} MiB in {folder}")
        row.operator("satf.clear_cache", icon="TRASH")


CLASSES = (SATF_Preferences,)
