"""Blender's side of the extension. This folder holds the bpy operators
themselves (build_clusters, build_database, refresh_maps, remove_shells,
clear_cache, import_groom) and registers them with the handlers and the
viewport's timer; what they use lives in three rooms below them, each reading
only the rooms under it: adapters/ (Blender data in and out) ← live/ (the
session that keeps the maps in step) ← jobs/ (batch renders, the farm, the
demo) ← the operators here. The method itself lives in hrir/."""

import bpy

from ..hrir import native
from . import build_clusters, build_database, clear_cache, import_groom, refresh_maps, remove_shells
from .live import handlers, viewport

CLASSES = (
    *build_database.CLASSES,
    *build_clusters.CLASSES,
    *refresh_maps.CLASSES,
    *remove_shells.CLASSES,
    *clear_cache.CLASSES,
    *import_groom.CLASSES,
)


def register():
    if not native.AVAILABLE:  # said once a session, in the log; the panel says it while it lasts
        print(f"SATF Hair: {native.status()}")
    for cls in CLASSES:
        bpy.utils.register_class(cls)
    handlers.register_handlers()
    viewport.register()
    import_groom.register_menu()


def unregister():
    import_groom.unregister_menu()
    viewport.unregister()
    handlers.unregister_handlers()
    for cls in reversed(CLASSES):
        bpy.utils.unregister_class(cls)
