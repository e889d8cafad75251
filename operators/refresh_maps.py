"""satf.refresh_maps: remake the active groom's SATF maps now and report what
the effects planner decided (the handlers do this by themselves on change)."""

import bpy

from .adapters import curves
from .live import online, session


class SATF_OT_refresh_maps(bpy.types.Operator):
    """Remake the SATF maps of the active groom for the current camera and lights"""

    bl_idname = "satf.refresh_maps"
    bl_label = "Refresh SATF Maps"
    bl_options = {"REGISTER"}

    def execute(self, context):
        obj = curves.active_groom(self, context)
        if obj is None:
            return {"CANCELLED"}
        if session.state_of(obj) is None:
            self.report({"ERROR"}, f"'{obj.name}' has no shells in this session: build them first")
            return {"CANCELLED"}
        try:
            online.refresh(context.scene, obj, force=True)
        except ValueError as exc:
            self.report({"ERROR"}, str(exc))
            return {"CANCELLED"}
        state = session.state_of(obj)
        for decision in state.plan.decisions:
            print(f"SATF Hair: {decision}")
        self.report({"INFO"}, f"'{obj.name}': maps made in {1e3 * state.seconds:.1f} ms")
        return {"FINISHED"}


CLASSES = (SATF_OT_refresh_maps,)
