"""What a farm worker runs (operators/jobs/farm.py sends it by value, so a worker
needs only Python, Dask and a way to run the renderer: it never imports bpy or
this package itself).

A worker keeps its renderer across a job's tasks: a child process
(`python -m satf_hair farm-renderer BLEND --output PATTERN --db PATH`, or
`blender -b` running the same) that imports bpy, opens the .blend and loads the
client's DB once (it never builds one), then renders the frames each task sends
it over a line protocol, each written under a temporary name and renamed:

    worker -> renderer   render FRAME "PATH"                (the path as a JSON string)
                         quit
    renderer -> worker   satf-farm ready PID
                         satf-farm done FRAME SIZE SHA256
                         satf-farm error FRAME "MESSAGE"    (that frame failed; it goes on)
                         satf-farm failed "MESSAGE"         (it cannot start or go on; it exits)

(the renderer's other output goes to its stderr, kept for messages). The kept
renderers live in the worker process (Renderers, under sys.modules[HOME]: this
module is unpickled afresh for each task), one a job and a worker thread: a
renderer that died is replaced by the next task, a new job's (or a changed
.blend's: size and mtime) opens the .blend again, and the client closes a job's
renderers when it ends (an idle one left behind exits by itself after IDLE
seconds, and with its worker). A cancelled job's tasks stop at the next frame
boundary (the client pushes the word to every worker, `cancel`; a task also
reads the job's Event when it starts). Frames already whole from this job (an earlier
try of the task) are not rendered again. The task returns every frame's path,
size and checksum; a frame that fails, or a renderer that dies under it, raises
FarmTaskError, which Dask retries once.
"""

import collections
import contextlib
import hashlib
import json
import os
import queue
import signal
import subprocess
import sys
import threading
import time
import types

TAIL = 30  # lines of the renderer's output kept for an error message
PARENT = "SATF_HAIR_FARM_PARENT"  # the worker's pid, in its renderer's environment
PROTOCOL = "satf-farm"  # the first word of the renderer's replies on its stdout
IDLE = 120.0  # seconds a kept renderer waits for its next frame before it exits
CHECK_EVERY = 10.0  # seconds between a running task's looks at the job's cancel Event (a scheduler round trip;
# the client also pushes the word to every worker, looked at before every frame)
HOME = "_satf_hair_farm_renderers_v1"  # the worker process's kept renderers, in sys.modules


class FarmTaskError(RuntimeError):
    """A chunk's frames could not be rendered; the message holds why (and the
    renderer's last lines)."""


# What crosses between the client, the scheduler and the workers is named under a module
# no process has (farm.by_value): Dask's first try, plain pickle, would import satf_hair
# (and bpy with it) wherever it can, to name it by reference; this way it fails at once
# and cloudpickle sends the code itself.
BY_VALUE = "satf_hair_farm_task_by_value"
FarmTaskError.__module__ = BY_VALUE


class FrameFailed(Exception):
    """The renderer could not render a frame and goes on; the message is its reason."""


class RendererGone(Exception):
    """The renderer exited (killed, crashed, or could not go on)."""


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
    """In a farm worker's renderer: be killed with the worker that started it
    (Linux: PR_SET_PDEATHSIG; the worker starts it from a thread that lives as
    long as it does, Renderers), so a worker killed mid-frame leaves no renderer
    behind to race the task's retry; gone already, stop now. Set by the child
    itself (a worker has threads: nothing may run between its fork and exec)."""
    parent = os.environ.get(PARENT)
    if not parent:
        return
    if sys.platform.startswith("linux"):
        import ctypes

        with contextlib.suppress(OSError, AttributeError):
            ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    if orphaned():
        os._exit(3)


def orphaned() -> bool:
    """In a renderer: the worker that started it is gone (where no signal says so)."""
    parent = os.environ.get(PARENT)
    return bool(parent) and str(os.getppid()) != parent


BLENDER_EXPR = (  # the extension's command line inside `blender -b` (its module: SATF_HAIR_MODULE, default below)
    "import importlib, os, sys; "
    "m = importlib.import_module(os.environ.get('SATF_HAIR_MODULE', 'bl_ext.user_default.satf_hair') + '.__main__'); "
    "sys.exit(m.main(sys.argv[sys.argv.index('--') + 1:]))"
)


def renderer(spec: dict) -> list:
    """The renderer's argv before its command: the worker's own choice where it
    makes one (SATF_HAIR_BLENDER: a Blender with the extension installed, run as
    `blender -b`, the extension's module SATF_HAIR_MODULE; SATF_HAIR_PYTHON: a
    Python with the bpy module and satf_hair), else the client's (its own
    Python, right for a cluster on its machine)."""
    if os.environ.get("SATF_HAIR_BLENDER"):
        return [os.environ["SATF_HAIR_BLENDER"], "-b", "--python-expr", BLENDER_EXPR, "--"]
    if os.environ.get("SATF_HAIR_PYTHON"):
        return [os.environ["SATF_HAIR_PYTHON"], "-m", "satf_hair"]
    return list(spec["command"])


def renderer_of(spec: dict) -> tuple[tuple, list, dict]:
    """The key of the renderer a task of `spec` can use (its job, command line,
    environment and the .blend's size and mtime: a .blend saved again is opened
    again), its argv and its environment."""
    argv = [*renderer(spec), "farm-renderer", spec["blend"], "--output", spec["pattern"], "--db", spec["db"]]
    try:
        st = os.stat(spec["blend"])
        stamp = (st.st_size, st.st_mtime_ns)
    except OSError:
        stamp = None  # the renderer says why it cannot open it
    key = (spec["cancel"], tuple(argv), tuple(sorted(spec["env"].items())), stamp)
    return key, argv, {**_node_environ(), **spec["env"], PARENT: str(os.getpid())}


def _node_environ() -> dict:
    """The worker's environment less what Dask's nanny sets for a worker process
    alone (`distributed.nanny.pre-spawn-environ`: OMP_NUM_THREADS,
    MKL_NUM_THREADS, OPENBLAS_NUM_THREADS = 1 and MALLOC_TRIM_THRESHOLD_) where
    they hold its values: the renderer is the node's one program using its cores
    [found: a renderer under them rendered its frames ~14 % slower here]."""
    env = dict(os.environ)
    try:
        import dask
        import distributed  # noqa: F401 (its defaults, in dask's config)

        worker_only = dask.config.get("distributed.nanny.pre-spawn-environ", default={}) or {}
    except (ImportError, AttributeError, TypeError):
        return env
    for name, value in worker_only.items():
        if value is not None and env.get(name) == str(value):
            del env[name]
    return env


class Renderer:
    """One kept renderer (the protocol: this module's docstring). Started by
    Renderers, which hands it to one task at a time."""

    def __init__(self, key: tuple, argv: list, env: dict, spawn):
        self.key, self.job = key, key[0]
        self.fresh, self.served = True, 0  # started for the task holding it; frames done for that task
        self.tail = collections.deque(maxlen=TAIL)
        self.process = spawn(
            lambda: subprocess.Popen(
                argv,
                stdin=subprocess.PIPE,
                stdout=subprocess.PIPE,
                stderr=subprocess.PIPE,
                text=True,
                bufsize=1,
                env=env,
            )
        )
        self.pid = self.process.pid
        self._drain = threading.Thread(target=self._keep_output, name=f"satf-farm-output-{self.pid}", daemon=True)
        self._drain.start()
        reply = self._reply()
        if reply is None or reply[0] != "ready":
            said = _decoded(reply[1]) if reply is not None and reply[0] == "failed" else "it exited"
            code = self._ended()
            raise FarmTaskError(f"the renderer could not start (exit status {code}):\n{self.said()}\n{said}")

    def _keep_output(self):
        for line in self.process.stderr:
            self.tail.append(line.rstrip())

    def _reply(self):
        """The renderer's next reply (kind, the rest), or None when it has exited."""
        for line in self.process.stdout:
            if line.startswith(PROTOCOL + " "):
                kind, _, rest = line[len(PROTOCOL) + 1 :].rstrip("\n").partition(" ")
                return kind, rest
            self.tail.append(line.rstrip())
        return None

    def _ended(self):
        """The exit status of a renderer that has gone (killed after 10 s if it has not)."""
        try:
            code = self.process.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self.process.kill()
            code = self.process.wait()
        self._drain.join(timeout=2)
        return code

    def said(self) -> str:
        return "\n".join(self.tail) or "(no output)"

    def alive(self) -> bool:
        return self.process.poll() is None

    def render(self, frame: int, path: str) -> dict:
        """Render `frame` to `path`: its size and checksum; FrameFailed (the
        renderer goes on) or RendererGone."""
        try:
            self.process.stdin.write(f"render {frame} {json.dumps(path)}\n")
            self.process.stdin.flush()
            reply = self._reply()
        except OSError:  # its stdin closed: it is gone
            reply = None
        if reply is None or reply[0] == "failed":
            why = f": {_decoded(reply[1])}" if reply is not None else ""
            code = self._ended()
            raise RendererGone(f"the renderer (pid {self.pid}) exited with {code}{why}:\n{self.said()}")
        kind, rest = reply
        words = rest.split(" ", 2)
        if kind == "done" and len(words) == 3 and words[0] == str(frame):
            self.served += 1
            return {"size": int(words[1]), "sha256": words[2]}
        if kind == "error":
            raise FrameFailed(_decoded(words[-1]))
        self.close()
        raise RendererGone(f"the renderer (pid {self.pid}) answered {kind} {rest!r} to frame {frame}")

    def close(self) -> None:
        """Ask it to quit (killed after 10 s), without waiting."""

        def end():
            with contextlib.suppress(OSError, ValueError):
                self.process.stdin.write("quit\n")
                self.process.stdin.close()
            self._ended()

        threading.Thread(target=end, name=f"satf-farm-close-{self.pid}", daemon=True).start()


def _decoded(text: str) -> str:
    try:
        return str(json.loads(text))
    except ValueError:
        return text


class Renderers:
    """The renderers one worker process keeps: at most one idle a worker thread
    (a task of another job, or of a .blend saved since, closes the oldest idle
    one before it starts its own); started from one thread that lives as long as
    the process (a renderer's PR_SET_PDEATHSIG follows the thread that started
    it, not the process)."""

    def __init__(self):
        self.lock = threading.Lock()
        self.idle = []
        self.busy = 0
        self.released = set()  # jobs that ended: their renderers are closed when given back
        self.cancelled = set()  # jobs the client cancelled (cancel): their tasks stop at the next frame
        self.started = 0
        self._requests = queue.Queue()
        threading.Thread(target=self._starter, name="satf-farm-starter", daemon=True).start()

    def _starter(self):
        while True:
            start, box = self._requests.get()
            try:
                box.put((start(), None))
            except BaseException as exc:  # handed to the task that asked
                box.put((None, exc))

    def _spawn(self, start):
        box = queue.Queue(1)
        self._requests.put((start, box))
        value, exc = box.get()
        if exc is not None:
            raise exc
        return value

    def take(self, key: tuple, argv: list, env: dict, most: int = 1) -> Renderer:
        """An idle renderer of `key`, or a new one (`most`: the renderers this
        worker may hold, its threads)."""
        with self.lock:
            for r in [r for r in self.idle if not r.alive()]:
                self.idle.remove(r)
                r.close()
            for r in self.idle:
                if r.key == key:
                    self.idle.remove(r)
                    self.busy += 1
                    r.fresh, r.served = False, 0
                    return r
            while self.idle and len(self.idle) + self.busy >= most:
                self.idle.pop(0).close()
            self.busy += 1
            self.started += 1
        try:
            return Renderer(key, argv, env, self._spawn)
        except BaseException:
            with self.lock:
                self.busy -= 1
            raise

    def give_back(self, renderer: Renderer) -> None:
        with self.lock:
            self.busy -= 1
            if renderer.alive() and renderer.job not in self.released:
                self.idle.append(renderer)
                return
        renderer.close()

    def release(self, job: str) -> int:
        """Close the job's idle renderers (and its busy ones when given back)."""
        with self.lock:
            self.released.add(job)
            closing = [r for r in self.idle if r.job == job]
            self.idle = [r for r in self.idle if r.job != job]
        for r in closing:
            r.close()
        return len(closing)


def kept() -> Renderers:
    """This process's kept renderers (made on first use)."""
    home = sys.modules.get(HOME)
    if home is None:
        fresh = types.ModuleType(HOME)
        fresh.lock, fresh.renderers = threading.Lock(), None
        home = sys.modules.setdefault(HOME, fresh)  # one home, whichever thread set it first
    with home.lock:
        if home.renderers is None:
            home.renderers = Renderers()
        return home.renderers


def release(job: str) -> int:
    """Run by the client on every worker when a job ends (Client.run)."""
    home = sys.modules.get(HOME)
    return home.renderers.release(job) if home is not None and home.renderers is not None else 0


def cancel(job: str) -> None:
    """Run by the client on every worker when it cancels a job (Client.run)."""
    kept().cancelled.add(job)


def _cancelled(name: str) -> bool:
    if not name:
        return False
    try:
        from distributed import Event

        return Event(name).is_set()
    except (ValueError, RuntimeError, OSError):  # not on a worker (a test calling it directly)
        return False


def _worker():
    """(the worker's name, its threads)."""
    try:
        from distributed import get_worker

        worker = get_worker()
        return worker.address, max(1, int(getattr(worker, "nthreads", 1) or 1))
    except ValueError:
        return f"pid {os.getpid()}", 1


def _remove_partial(path: str, pid: int) -> None:
    """The temporary a renderer killed mid-frame left (batch._render_frame's name)."""
    folder, name = os.path.split(path)
    with contextlib.suppress(OSError):
        for entry in os.listdir(folder or "."):
            if entry.startswith(f".{name}.partial-{pid}"):
                os.unlink(os.path.join(folder, entry))


def _render_on_kept(spec: dict, todo: list[int], paths: dict, written, threads: int) -> tuple:
    """Render `todo` on this worker's kept renderer, looking for the job's cancel
    at each frame boundary; a kept renderer gone while idle is replaced and its
    frame tried again. (reported, failed, by_renderer, renderers started, cancelled)."""
    reported, failed, by_renderer, starts, cancelled = {}, {}, {}, 0, False
    renderers = kept()
    key, argv, env = renderer_of(spec)
    looked = time.monotonic()
    current = renderers.take(key, argv, env, threads)
    starts += current.fresh
    try:
        for f in todo:  # at each frame boundary: stop here when the job is cancelled
            if spec["cancel"] in renderers.cancelled:
                cancelled = True
                break
            if time.monotonic() - looked >= CHECK_EVERY:
                looked = time.monotonic()
                if _cancelled(spec["cancel"]):
                    cancelled = True
                    break
            while True:
                try:
                    reported[f] = current.render(f, paths[f])
                    by_renderer.setdefault(current.pid, []).append(f)
                except FrameFailed as exc:
                    failed[f] = str(exc)
                except RendererGone as exc:
                    _remove_partial(paths[f], current.pid)
                    if current.fresh or current.served:
                        raise FarmTaskError(f"frame {f}: {exc}") from None
                    # a kept renderer gone while idle (killed, or its IDLE passed): replaced, the frame tried again
                    stale, current = current, None
                    renderers.give_back(stale)
                    current = renderers.take(key, argv, env, threads)
                    starts += 1
                    if not written(f):  # (it went after renaming the frame into place: not rendered twice)
                        continue
                break
    finally:
        if current is not None:
            renderers.give_back(current)
    return reported, failed, by_renderer, starts, cancelled


def render_chunk(spec: dict, frames: list[int]) -> dict:
    """Render `frames` of the job `spec` (farm.JobSpec.as_task()) on this worker's
    kept renderer and report them."""
    started = time.perf_counter()
    paths = {int(k): v for k, v in spec["paths"].items()}
    before = {int(k): v for k, v in spec["before"].items()}

    def written(f):
        return written_in_job(paths[f], before.get(f))

    todo = [f for f in frames if not written(f)]
    worker, threads = _worker()
    reported, failed, by_renderer, starts = {}, {}, {}, 0
    cancelled = _cancelled(spec["cancel"])
    if todo and not cancelled:
        reported, failed, by_renderer, starts, cancelled = _render_on_kept(spec, todo, paths, written, threads)
    done = [f for f in frames if written(f)]
    missing = sorted(set(frames) - set(done))
    if missing and not cancelled:
        why = "\n".join(f"frame {f}: {failed.get(f, 'not written')}" for f in missing)
        raise FarmTaskError(f"frames {missing}: the renderer could not render them:\n{why}")
    return {
        "frames": [
            {
                "frame": f,
                "path": paths[f],
                **(reported.get(f) or {"size": os.path.getsize(paths[f]), "sha256": checksum(paths[f])}),
            }
            for f in done
        ],
        "rendered": sorted(set(todo) & set(done)),
        "reused": sorted(set(frames) - set(todo)),  # whole from an earlier try of this task (a killed worker's)
        "worker": worker,
        "renderers": by_renderer,  # renderer pid -> the frames it rendered
        "renderer_starts": starts,
        "seconds": time.perf_counter() - started,
        "cancelled": cancelled,
    }
