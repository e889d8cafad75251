"""bpy operators and the bpy adapters they use; the method itself lives in hrir/."""

import bpy

from ..hrir import native
from . import (
    build_clusters,
    build_database,
    clear_cache,
    handlers,
    import_groom,
    refresh_maps,
    remove_shells,
    viewport,
)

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
