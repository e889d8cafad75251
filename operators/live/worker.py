"""Long operators the Blender way: the work on a worker thread, a modal timer
showing progress in the status bar, Esc to cancel, the result applied on the
main thread. In background mode (batch, scripts) everything runs in execute.

A subclass defines `_prepare(context)` (main thread; raises to refuse),
`_work()` (worker thread: no bpy), `_finish(context)` (main thread: applies
the result or reports the failure), and `_status()` → (fraction, text);
`self._cancel` turns true on Esc.
"""

import threading

import bpy


class WorkerOperator:
    _timer = None
    _thread = None
    _refusals: tuple = ()  # exceptions of _prepare reported as errors

    def _start(self, context) -> bool:
        self._cancel = False
        try:
            self._prepare(context)
        except self._refusals as exc:
            self.report({"ERROR"}, str(exc))
            return False
        return True

    def execute(self, context):
        if not self._start(context):
            return {"CANCELLED"}
        self._work()
        return self._finish(context)

    def invoke(self, context, event):
        if bpy.app.background or context.window is None:
            return self.execute(context)
        if not self._start(context):
            return {"CANCELLED"}
        self._thread = threading.Thread(target=self._work, daemon=True)
        self._thread.start()
        wm = context.window_manager
        self._timer = wm.event_timer_add(0.1, window=context.window)
        wm.progress_begin(0, 100)
        wm.modal_handler_add(self)
        return {"RUNNING_MODAL"}

    def modal(self, context, event):
        wm = context.window_manager
        if event.type == "ESC":
            self._cancel = True
        if event.type == "TIMER":
            fraction, text = self._status()
            wm.progress_update(int(100 * fraction))
            context.workspace.status_text_set(f"{text} (Esc cancels)")
            if not self._thread.is_alive():
                wm.event_timer_remove(self._timer)
                wm.progress_end()
                context.workspace.status_text_set(None)
                return self._finish(context)
        return {"RUNNING_MODAL"}
