"""UI: panels, preferences and the property groups they edit."""

import bpy

from . import database, preferences, properties, shells

CLASSES = (*properties.CLASSES, *preferences.CLASSES, *shells.CLASSES, *database.CLASSES)


def register():
    for cls in CLASSES:
        bpy.utils.register_class(cls)
    properties.attach()


def unregister():
    properties.detach()
    for cls in reversed(CLASSES):
        bpy.utils.unregister_class(cls)
