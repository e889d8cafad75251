"""satf.clear_cache: delete the extension's cached HRIR databases."""

import bpy

from ..hrir import db_cache
from .adapters import cache


class SATF_OT_clear_cache(bpy.types.Operator):
    """Delete every cached HRIR database file (they are rebuilt when needed)"""

    bl_idname = "satf.clear_cache"
    bl_label = "Clear HRIR Cache"

    def execute(self, context):
        folder = cache.cache_folder()
        try:
            gone = db_cache.clear_cache(folder)
        except OSError as exc:
            self.report({"ERROR"}, f"cannot clear the HRIR cache in {folder}: {exc.strerror or exc}")
            return {"CANCELLED"}
        context.scene.satf.db_path = ""
        stale = f" and {gone['stale']} unfinished save(s)" if gone["stale"] else ""
        self.report({"INFO"}, f"Removed {gone['databases']} cached database(s){stale}, {gone['bytes'] / 2**20:.1f} MiB")
        return {"FINISHED"}


CLASSES = (SATF_OT_clear_cache,)
