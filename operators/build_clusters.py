"""satf.build_clusters: the active hair Curves object to clusters, layered shell
meshes, a material and its maps (NOTES §1–3, §7), in one step.

The curves are read on the main thread; the fit, the shells, the DB, the
maps' look-ups and their images' buffer (satf.MapBuilder, satf.Images) run on
a worker thread while a modal timer shows progress and Esc cancels (scripts
and background mode run it all in execute). Everything is computed before the
scene is touched, so a failure or a cancel leaves the file as it was; undo
removes the result. Run modal from the UI, the first maps are then made off
the UI thread as every later refresh's are (`_first_maps`).
"""

import time

import bpy

from ..hrir import db as hrir_db
from ..hrir import db_cache, satf
from ..hrir.groom import GroomError
from .adapters import cache, curves, pipeline, shell_mesh, visibility
from .live import handlers, maps_job, online, ownership
from .live.worker import WorkerOperator

FAILURES = (curves.NotHairCurves, GroomError, ValueError, FloatingPointError, hrir_db.DBError, OSError)
STAGES = (
    "reading the curves",
    "fitting the clusters",
    "building the shells",
    "the HRIR database",
    "the maps' look-ups",
)


class SATF_OT_build_clusters(WorkerOperator, bpy.types.Operator):
    """Fit generalized-cylinder clusters to the active hair Curves object and build its shaded layered shells"""

    bl_idname = "satf.build_clusters"
    bl_label = "Build Hair Shells"
    bl_options = {"REGISTER", "UNDO"}

    _refusals = FAILURES

    def _prepare(self, context):
        """Main-thread part: the source, its curves and plain settings for the worker."""
        self._obj = context.active_object
        self._started = time.perf_counter()
        self._groom = pipeline.read_groom(context, self._obj)
        self._settings = pipeline.settings_of(self._obj)
        self._db_args = (cache.cache_folder(), cache.scene_params(context.scene))
        self._stage = 1
        self._result = self._error = None

    def _work(self):
        """Worker part: numpy and the native DB only, no bpy."""
        try:
            clusters, out = pipeline.fit(self._groom, self._settings, self._step)
            self._stage = 3
            db = db_cache.cached(*self._db_args, progress=lambda done, total: self._cancel, unsaved=cache.say_unsaved)
            self._step(4)
            builder = satf.MapBuilder(out, db)  # its look-ups and the images' buffer here, not on the main thread
            self._result = (clusters, out, db, builder, satf.Images.new(builder.height, builder.width))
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
        clusters, out, db, builder, images = self._result
        if obj.satf.shells_collection is not None and not ownership.owns(obj):
            ownership.give_none(obj)  # a copy: its shells and key become its own, the original's stay
        mat = online.attach(context, obj, clusters, out, db, builder, images)
        first = obj.satf.shells_collection is None
        shell_mesh.replace_shells(context, obj, out, mat, levels=obj.satf.level_of_detail)
        if first:
            visibility.save(obj)
        hidden = visibility.stand_in(obj)
        maps = ""
        try:
            maps = self._first_maps(context, obj)
        except online.REFRESH_FAILURES as exc:
            self.report({"WARNING"}, f"shells built, maps not made yet: {exc}")
        macro = int((clusters.macro == range(clusters.count)).sum())
        skipped = f", {groom.skipped} bad strands skipped" if groom.skipped else ""
        self.report(
            {"INFO"},
            f"'{obj.name}': {clusters.count} clusters ({macro} macro-clusters), {out.layers} layers, "
            f"{out.hsv_count} HSVs from {groom.strand_count} strands{skipped}, "
            f"{time.perf_counter() - self._started:.2f} s{hidden}{maps}",
        )
        return {"FINISHED"}

    def _first_maps(self, context, obj) -> str:
        """The new shells' first maps. Run from the UI (modal), they are made off
        the UI thread as the handlers' are (operators/live/maps_job.py; the viewport's
        timer writes them): at 100 K strands they took ~6 s with the world's and
        the global shadows, the UI frozen meanwhile. A script or batch run gets
        them in step. Returns what the report adds."""
        if self._thread is None or not handlers.in_ui():
            online.refresh(context.scene, obj, force=True)
            return ""
        pending = online.prepare(context.scene, obj, force=True)
        maps_job.make([] if pending is None else [(obj.name, pending)], handlers.said, background=True)
        return "; its maps are being made"

    def _status(self):
        return self._stage / len(STAGES), f"Hair shells: {STAGES[self._stage]}…"


CLASSES = (SATF_OT_build_clusters,)
