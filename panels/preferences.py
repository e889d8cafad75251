"""The extension's preferences: where the HRIR-DB cache lives, how big it is."""

import bpy
from bpy.props import StringProperty

from ..operators import cache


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
        files = cache.cache_files(folder)
        size = sum(f.stat().st_size for f in files) / 2**20
        row = layout.row()
        row.label(text=f"{len(files)} database(s), {size:.1f} MiB in {folder}")
        row.operator("satf.clear_cache", icon="TRASH")


CLASSES = (SATF_Preferences,)
