"""satf.build_clusters: the active hair Curves object to clusters and layered
shell meshes (NOTES §1–3). Everything is computed before the scene is touched,
so a failure leaves the file as it was; undo removes the result."""

import time

import bpy

from ..hrir.groom import GroomError
from . import curves, online, pipeline, shell_mesh

FAILURES = (curves.NotHairCurves, GroomError, ValueError, FloatingPointError)


class SATF_OT_build_clusters(bpy.types.Operator):
    """Fit generalized-cylinder clusters to the active hair Curves object and build its layered shell meshes"""

    bl_idname = "satf.build_clusters"
    bl_label = "Build Hair Shells"
    bl_options = {"REGISTER", "UNDO"}

    def execute(self, context):
        obj = context.active_object
        wm = context.window_manager
        started = time.perf_counter()
        wm.progress_begin(0, pipeline.STEPS)
        try:
            groom, fit, out = pipeline.build_for_object(context, obj, wm.progress_update)
        except FAILURES as exc:
            self.report({"ERROR"}, str(exc))
            return {"CANCELLED"}
        finally:
            wm.progress_end()
        try:
            db = online.db_for(context.scene)
        except (ValueError, OSError) as exc:
            self.report({"ERROR"}, f"HRIR database: {exc}")
            return {"CANCELLED"}
        mat = online.attach(context, obj, out, db)
        first = obj.satf.shells_collection is None
        shell_mesh.replace_shells(context, obj, out, mat)
        hidden = ""
        if obj.satf.hide_source:
            if first:
                obj.satf.source_was_hidden = obj.hide_render
            obj.hide_render = True
            hidden = "; the curves are hidden in renders (Remove Shells shows them again)"
        try:
            online.refresh(context.scene, obj, force=True)
        except ValueError as exc:
            self.report({"WARNING"}, f"shells built, maps not made yet: {exc}")
        macro = int((fit.macro == range(fit.count)).sum())
        skipped = f", {groom.skipped} bad strands skipped" if groom.skipped else ""
        self.report(
            {"INFO"},
            f"'{obj.name}': {fit.count} clusters ({macro} macro-clusters), {out.layers} layers, "
            f"{out.hsv_count} HSVs from {groom.strand_count} strands{skipped}, {time.perf_counter() - started:.2f} s"
            f"{hidden}",
        )
        return {"FINISHED"}


CLASSES = (SATF_OT_build_clusters,)
