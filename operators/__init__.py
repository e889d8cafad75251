"""bpy operators and the bpy adapters they use; the method itself lives in hrir/."""

import bpy

from . import build_clusters, build_database, clear_cache

CLASSES = (*build_database.CLASSES, *build_clusters.CLASSES, *clear_cache.CLASSES)


def register():
    for cls in CLASSES:
        bpy.utils.register_class(cls)


def unregister():
    for cls in reversed(CLASSES):
        bpy.utils.unregister_class(cls)
