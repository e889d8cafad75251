"""What a farm worker runs (operators/farm.py sends it by value, so a worker
needs only Python, Dask and a way to run the renderer: it never imports bpy or
this package itself). One task renders one chunk of frames in a child process
(`python -m satf_hair render --db PATH`, or `blender -b` running the same), which
loads the client's DB and never builds one, writes each frame under a temporary
name and renames it. Frames already whole from this job (an earlier try of the
task) are not rendered again. The task returns every frame's path, size and
checksum; a child that fails raises FarmTaskError, which Dask retries once.
"""

import hashlib
import os
import signal
import subprocess
import sys
import time

TAIL = 30  # lines of the child's output kept for an error message
PARENT = "SATF_HAIR_FARM_PARENT"  # the worker's pid, in its child's environment


class FarmTaskError(RuntimeError):
    """A chunk's child process failed; the message holds its last lines."""


def checksum(path: str) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def written_in_job(path: str, before) -> bool:
    """A frame this job already wrote (renamed into place, so whole): there now,
    and not the file that was there when the job started (`before`: its size and
    mtime in ns then, or None) [choice: not a clock comparison, which coarse
    file-system clocks would blur]."""
    try:
        st = os.stat(path)
    except OSError:
        return False
    return st.st_size > 0 and (before is None or [st.st_size, st.st_mtime_ns] != list(before))


def die_with_parent() -> None:
    """In a farm task's child: be killed with the worker that started it (Linux:
    PR_SET_PDEATHSIG), so a worker killed mid-frame leaves no renderer behind to
    race the task's retry; gone already, stop now. Set by the child itself (a
    worker has threads: nothing may run between its fork and exec)."""
    parent = os.environ.get(PARENT)
    if not parent:
        return
    if sys.platform.startswith("linux"):
        import contextlib
        import ctypes

        with contextlib.suppress(OSError, AttributeError):
            ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    if str(os.getppid()) != parent:
        os._exit(3)


BLENDER_EXPR = (  # the extension's command line inside `blender -b` (its module: SATF_HAIR_MODULE, default below)
    "import importlib, os, sys; "
    "m = importlib.import_module(os.environ.get('SATF_HAIR_MODULE', 'bl_ext.user_default.satf_hair') + '.__main__'); "
    "sys.exit(m.main(sys.argv[sys.argv.index('--') + 1:]))"
)


def renderer(spec: dict) -> list:
    """The child renderer's argv before "render": the worker's own choice where it
    makes one (SATF_HAIR_BLENDER: a Blender with the extension installed, run as
    `blender -b`, the extension's module SATF_HAIR_MODULE; SATF_HAIR_PYTHON: a
    Python with the bpy module and satf_hair), else the client's (its own
    Python, right for a cluster on its machine)."""
    if os.environ.get("SATF_HAIR_BLENDER"):
        return [os.environ["SATF_HAIR_BLENDER"], "-b", "--python-expr", BLENDER_EXPR, "--"]
    if os.environ.get("SATF_HAIR_PYTHON"):
        return [os.environ["SATF_HAIR_PYTHON"], "-m", "satf_hair"]
    return list(spec["command"])


def _cancelled(name: str) -> bool:
    if not name:
        return False
    try:
        from distributed import Event

        return Event(name).is_set()
    except (ValueError, RuntimeError, OSError):  # not on a worker (a test calling it directly)
        return False


def _worker_name() -> str:
    try:
        from distributed import get_worker

        return get_worker().address
    except ValueError:
        return f"pid {os.getpid()}"


def render_chunk(spec: dict, frames: list[int]) -> dict:
    """Render `frames` of the job `spec` (farm.JobSpec.as_task()) and report them."""
    started = time.perf_counter()
    paths = {int(k): v for k, v in spec["paths"].items()}
    before = {int(k): v for k, v in spec["before"].items()}

    def written(f):
        return written_in_job(paths[f], before.get(f))

    todo = [f for f in frames if not written(f)]
    tail, code, cancelled = [], 0, _cancelled(spec["cancel"])
    if todo and not cancelled:
        argv = [*renderer(spec), "render", spec["blend"], "--frames", ",".join(map(str, todo))]
        argv += ["--output", spec["pattern"], "--db", spec["db"]]
        child = subprocess.Popen(
            argv,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            env={**os.environ, **spec["env"], PARENT: str(os.getpid())},
        )
        for line in child.stdout:
            tail = [*tail[-(TAIL - 1) :], line.rstrip()]
            if line.startswith("[") and _cancelled(spec["cancel"]):  # a frame ended: stop at this boundary
                cancelled = True
                child.send_signal(signal.SIGINT)
        code = child.wait()
    done = [f for f in frames if written(f)]
    missing = sorted(set(frames) - set(done))
    if missing and not cancelled:
        said = "\n".join(tail[-TAIL:]) or "(no output)"
        raise FarmTaskError(f"frames {missing}: the renderer exited with {code}:\n{said}")
    return {
        "frames": [
            {"frame": f, "path": paths[f], "size": os.path.getsize(paths[f]), "sha256": checksum(paths[f])}
            for f in done
        ],
        "rendered": sorted(set(todo) & set(done)),
        "reused": sorted(set(frames) - set(todo)),  # whole from an earlier try of this task (a killed worker's)
        "worker": _worker_name(),
        "seconds": time.perf_counter() - started,
        "cancelled": cancelled,
    }
