"""The viewport's and the handlers' maps made off the UI thread (issue 13: an artist
100 K-strand groom): one update at a time runs on a worker thread (numpy and
the native library only, no bpy; the library's calls release the GIL), and
its maps are written into the images on the main thread once it is done, so
the UI waits only for the upload. Anything else that would use a groom's
session state first settles the update in flight (waits for it and writes its
maps: at most one update's wait) or discards it (the state is going away).
As in operators/live/worker.py, bpy is touched only by `finish`, on the main thread.
"""

import dataclasses
import threading
from collections.abc import Callable


@dataclasses.dataclass
class _Job:
    thread: threading.Thread
    finish: Callable[[object], None]  # main thread: given the work's result (or the exception it raised)
    result: object = None


_JOB: list[_Job | None] = [None]


def start(work: Callable[[], object], finish: Callable[[object], None]) -> None:
    """Run `work` on a worker thread; `finish(result)` runs on the main thread in
    settle(). Any update in flight is settled first: one at a time."""
    settle()
    job = _Job(threading.Thread(target=lambda: _run(job, work), name="SATF Hair maps", daemon=True), finish)
    _JOB[0] = job
    job.thread.start()


def _run(job: _Job, work) -> None:
    try:
        job.result = work()
    except BaseException as exc:  # carried to the main thread, raised or reported there
        job.result = exc


def busy() -> bool:
    """Whether an update is still being made."""
    job = _JOB[0]
    return job is not None and job.thread.is_alive()


def wait() -> None:
    """Wait until the update in flight, if any, is made (not yet written: settle())."""
    job = _JOB[0]
    if job is not None:
        job.thread.join()


def settle() -> None:
    """Wait for the update in flight, if any, and finish it here (the main thread)."""
    job, _JOB[0] = _JOB[0], None
    if job is not None:
        job.thread.join()
        job.finish(job.result)


def discard() -> None:
    """Wait for the update in flight, if any, and drop its maps (its state is going away)."""
    job, _JOB[0] = _JOB[0], None
    if job is not None:
        job.thread.join()
