"""satf.build_database: build (or load from the cache) the scene's HRIR-DB.

Interactive: the build runs on a worker thread while a modal timer shows
progress in the status bar; Esc cancels and nothing is written. In background
mode (batch, scripts) it runs to the end in execute().
"""

import time

import bpy

from ..hrir import db as hrir_db
from ..hrir import db_cache
from .adapters import cache
from .live.worker import WorkerOperator


class SATF_OT_build_database(WorkerOperator, bpy.types.Operator):
    """Build the HRIR database for the scene's resolution, or load it from the cache"""

    bl_idname = "satf.build_database"
    bl_label = "Build HRIR Database"
    bl_options = {"REGISTER"}

    _refusals = (ValueError,)

    def _prepare(self, context):
        self._params = cache.scene_params(context.scene)
        self._folder = cache.cache_folder()
        self._done = [0, 1]
        self._result = None
        self._error = None
        self._started = time.perf_counter()

    def _progress(self, done, total):
        self._done[:] = [done, total]
        return self._cancel

    def _work(self):
        try:
            self._result = db_cache.cached(self._folder, self._params, progress=self._progress)
        except Exception as exc:  # reported on the main thread by _finish
            self._error = exc

    def _finish(self, context):
        seconds = time.perf_counter() - self._started
        if isinstance(self._error, hrir_db.BuildCancelled):
            self.report({"WARNING"}, "HRIR database build cancelled; nothing was written")
            return {"CANCELLED"}
        if self._error is not None:
            self.report({"ERROR"}, f"HRIR database failed: {self._error}")
            return {"CANCELLED"}
        db = self._result
        context.scene.satf.db_path = str(db.path)
        self.report({"INFO"}, f"HRIR database ready: {db.path.name}, {db.params.samples} samples, {seconds:.1f} s")
        return {"FINISHED"}

    def _status(self):
        done, total = self._done
        return done / max(total, 1), f"HRIR database: {done} / {total} samples"


CLASSES = (SATF_OT_build_database,)
