"""satf.remove_shells: delete a groom's generated shells, material and maps,
and show its curves in renders again if the shells had hidden them."""

import bpy

from .adapters import curves
from .live import ownership


class SATF_OT_remove_shells(bpy.types.Operator):
    """Delete the generated shells of the active hair Curves object and restore its render visibility"""

    bl_idname = "satf.remove_shells"
    bl_label = "Remove Hair Shells"
    bl_options = {"REGISTER", "UNDO"}

    def execute(self, context):
        obj = curves.active_groom(self, context)
        if obj is None:
            return {"CANCELLED"}
        copied = obj.satf.shells_collection is not None and not ownership.owns(obj)
        if copied:  # a copy's collection is the original's: never removed from here
            self.report({"INFO"}, ownership.give_none(obj))
            return {"FINISHED"}
        if not ownership.remove(obj):
            self.report({"WARNING"}, f"'{obj.name}' has no shells")
            return {"CANCELLED"}
        self.report({"INFO"}, f"'{obj.name}': shells removed")
        return {"FINISHED"}


CLASSES = (SATF_OT_remove_shells,)
