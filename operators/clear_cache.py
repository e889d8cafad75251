"""satf.clear_cache: delete the extension's cached HRIR databases."""

import bpy

from . import cache


class SATF_OT_clear_cache(bpy.types.Operator):
    """Delete every cached HRIR database file (they are rebuilt when needed)"""

    bl_idname = "satf.clear_cache"
    bl_label = "Clear HRIR Cache"

    def execute(self, context):
        files = cache.cache_files(cache.cache_folder())
        size = sum(f.stat().st_size for f in files)
        for f in files:
            f.unlink()
        context.scene.satf.db_path = ""
        self.report({"INFO"}, f"Removed {len(files)} cached database(s), {size / 2**20:.1f} MiB")
        return {"FINISHED"}


CLASSES = (SATF_OT_clear_cache,)
