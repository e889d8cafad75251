"""satf.build_clusters: the active hair Curves object to clusters, layered shell
meshes, a material and its maps (NOTES §1–3, §7), in one step.

The curves are read on the main thread; the fit, the shells and the DB run on
a worker thread while a modal timer shows progress and Esc cancels (scripts
and background mode run it all in execute). Everything is computed before the
scene is touched, so a failure or a cancel leaves the file as it was; undo
removes the result.
"""

import threading
import time

import bpy

from ..hrir import db as hrir_db
from ..hrir.groom import GroomError
from . import cache, curves, online, pipeline, shell_mesh

FAILURES = (curves.NotHairCurves, GroomError, ValueError, FloatingPointError, hrir_db.DBError, OSError)
STAGES = ("reading the curves", "fitting the clusters", "building the shells", "the HRIR database")


class SATF_OT_build_clusters(bpy.types.Operator):
    """Fit generalized-cylinder clusters to the active hair Curves object and build its shaded layered shells"""

    bl_idname = "satf.build_clusters"
    bl_label = "Build Hair Shells"
    bl_options = {"REGISTER", "UNDO"}

    _timer = None

    def _prepare(self, context):
        """Main-thread part: the source, its curves and plain settings for the worker."""
        self._obj = context.active_object
        self._started = time.perf_counter()
        self._groom = pipeline.read_groom(context, self._obj)
        self._settings = pipeline.settings_of(self._obj)
        self._db_args = (cache.cache_folder(), cache.scene_params(context.scene))
        self._stage = 1
        self._cancel = False
        self._result = self._error = None

    def _work(self):
        """Worker part: numpy and the native DB only, no bpy."""
        try:
            clusters, out = pipeline.fit(self._groom, self._settings, self._step)
            self._stage = 3
            db = hrir_db.cached(*self._db_args, progress=lambda done, total: self._cancel)
            self._result = (clusters, out, db)
        except Exception as exc:  # handed to the main thread by _finish
            self._error = exc

    def _step(self, stage):
        self._stage = stage
        if self._cancel:
            raise hrir_db.BuildCancelled("cancelled")

    def _finish(self, context):
        if self._cancel or isinstance(self._error, hrir_db.BuildCancelled):
            self.report({"WARNING"}, "Build Hair Shells cancelled; nothing was changed")
            return {"CANCELLED"}
        if self._error is not None:
            if not isinstance(self._error, FAILURES):
                raise self._error
            self.report({"ERROR"}, str(self._error))
            return {"CANCELLED"}
        obj, groom = self._obj, self._groom
        clusters, out, db = self._result
        mat = online.attach(context, obj, clusters, out, db)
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
        macro = int((clusters.macro == range(clusters.count)).sum())
        skipped = f", {groom.skipped} bad strands skipped" if groom.skipped else ""
        self.report(
            {"INFO"},
            f"'{obj.name}': {clusters.count} clusters ({macro} macro-clusters), {out.layers} layers, "
            f"{out.hsv_count} HSVs from {groom.strand_count} strands{skipped}, "
            f"{time.perf_counter() - self._started:.2f} s{hidden}",
        )
        return {"FINISHED"}

    def execute(self, context):
        try:
            self._prepare(context)
        except FAILURES as exc:
            self.report({"ERROR"}, str(exc))
            return {"CANCELLED"}
        self._work()
        return self._finish(context)

    def invoke(self, context, event):
        if bpy.app.background or context.window is None:
            return self.execute(context)
        try:
            self._prepare(context)
        except FAILURES as exc:
            self.report({"ERROR"}, str(exc))
            return {"CANCELLED"}
        self._thread = threading.Thread(target=self._work, daemon=True)
        self._thread.start()
        wm = context.window_manager
        self._timer = wm.event_timer_add(0.1, window=context.window)
        wm.progress_begin(0, len(STAGES))
        wm.modal_handler_add(self)
        return {"RUNNING_MODAL"}

    def modal(self, context, event):
        wm = context.window_manager
        if event.type == "ESC":
            self._cancel = True
        if event.type == "TIMER":
            wm.progress_update(self._stage)
            context.workspace.status_text_set(f"Hair shells: {STAGES[self._stage]}… (Esc cancels)")
            if not self._thread.is_alive():
                wm.event_timer_remove(self._timer)
                wm.progress_end()
                context.workspace.status_text_set(None)
                return self._finish(context)
        return {"RUNNING_MODAL"}


CLASSES = (SATF_OT_build_clusters,)
