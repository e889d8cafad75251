"""Render farms on Dask distributed (issue 16): `python -m satf_hair render
SCENE.blend --workers N` (a LocalCluster of N worker processes on this machine)
or `--scheduler tcp://HOST:8786` (an existing cluster: `dask scheduler` and
`dask worker` on the farm's machines, or dask-jobqueue / dask-kubernetes).

The client opens the .blend, builds or finds the HRIR-DB once in the cache
folder (content-hashed name, atomic writes, so many readers are safe), splits
the frames into chunks of `--chunk` and submits one task a chunk
(operators/jobs/farm_task.py, sent by value), retried once when it fails. Each
worker keeps one renderer a job (`serve`: bpy imported, the .blend opened and
the DB loaded once) and streams its tasks' frames to it; one that dies is
replaced, and the job's renderers are closed when it ends. A worker killed
mid-task has its task run again elsewhere (its renderer dies with it).
The client shows one progress line a finished chunk (frames, per worker,
ETA), keeps a manifest of every whole frame beside them (MANIFEST: path, size,
checksum and what made it, merged under a lock with other jobs' records), and
`resume` keeps only the frames its records vouch for: the rest are rendered.
SIGINT or SIGTERM cancels the job: the tasks stop at a frame boundary.
"""

import contextlib
import dataclasses
import json
import logging
import os
import queue
import sys
import threading
import time
import uuid
from pathlib import Path

import bpy

from ...hrir import db_cache
from ..adapters import cache
from ..live import session
from . import batch, farm_task

MANIFEST = ".satf-farm.json"


@dataclasses.dataclass
class JobSpec:
    """What every task of a job needs, in plain values (it travels to the workers)."""

    blend: str
    pattern: str
    extension: str
    db: str
    paths: dict  # frame -> its final path
    before: dict  # frame -> [size, mtime_ns] of the file its path held when the job started
    command: list  # the child renderer's argv before "render"
    env: dict  # added to the child's environment
    cancel: str  # the Dask Event that cancels the job
    source: dict  # what makes the frames (frame_source), recorded with each

    def as_task(self) -> dict:
        plain = dataclasses.asdict(self)
        plain.update(
            paths={str(k): v for k, v in self.paths.items()}, before={str(k): v for k, v in self.before.items()}
        )
        return plain


@dataclasses.dataclass
class FarmResult:
    frames: dict  # frame -> {"frame", "path", "size", "sha256", "source"} of every whole frame of the job
    rendered: list  # frames this job rendered (reported by the task that rendered them)
    reused: list  # frames a killed worker had finished, found whole by its task's next try
    skipped: list  # frames already whole (resume)
    missing: dict  # frame -> why it is missing
    per_worker: dict  # worker -> frames rendered
    seconds: float
    busy_seconds: float  # the tasks' own time, summed
    db_builds: int  # DB builds for the job: the client's (0 when it was cached); workers never build
    interrupted: int | None = None  # the signal that cancelled it
    again: dict = dataclasses.field(default_factory=dict)  # frame -> why resume renders it again
    unsaved: str | None = None  # why the manifest could not be saved, when it could not
    renderers: dict = dataclasses.field(default_factory=dict)  # worker -> {renderer pid: frames it rendered}
    renderer_starts: int = 0  # renderers started (bpy, the .blend and the DB loaded): one a worker, and replacements
    scheduler_seconds: float | None = None  # the scheduler process's CPU time during the job (None: not known)


def child_command() -> tuple[list, dict]:
    """The renderer the client suggests to its tasks (a worker's SATF_HAIR_BLENDER or
    SATF_HAIR_PYTHON wins, farm_task.renderer): this Python with the PyPI bpy
    module and this package on its path, right for workers on this machine."""
    package = Path(__file__).absolute().parents[2]  # the package as imported (a link keeps its name)
    path = os.pathsep.join([str(package.parent), os.environ.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    env = {"PYTHONPATH": path} if package.name == "satf_hair" else {}
    if "BLENDER_USER_RESOURCES" in os.environ:
        env["BLENDER_USER_RESOURCES"] = os.environ["BLENDER_USER_RESOURCES"]
    return [sys.executable, "-m", "satf_hair"], env


def frame_source(blend: Path, scene, extension: str) -> dict:
    """What makes a frame's pixels, recorded with it, so that --resume renders a
    frame made from another version again instead of keeping it beside new ones:
    the .blend's content, the scene, and the output settings (--output's
    extension chooses the format, which the .blend does not hold)."""
    r, image = scene.render, scene.render.image_settings
    output = f"{image.file_format} {image.color_mode} {image.color_depth}-bit {extension}"
    size = f"{r.resolution_x}x{r.resolution_y} at {r.resolution_percentage}%"
    return {"blend_sha256": farm_task.checksum(str(blend)), "scene": scene.name, "output": f"{output}, {size}"}


def _file_id(path: Path):
    """Changes when a save renames another file over `path`."""
    try:
        st = path.stat()
    except OSError:
        return None
    return st.st_ino, st.st_size, st.st_mtime_ns


def prepare(blend: str, frames: list[int] | None, output: str, say=print) -> tuple[JobSpec, list[int], int]:
    """Open the .blend (read-only), check it renders, and build or find its DB once.
    Returns the job, its frames and the DB builds it took (0 or 1)."""
    if frames is not None:
        frames = batch.checked_frames(frames, say)
    path = Path(blend).resolve()
    scene = batch.open_scene(blend)
    if frames is None:
        frames = list(range(scene.frame_start, scene.frame_end + 1))
    if not frames:
        span = f"{scene.frame_start}-{scene.frame_end}"
        raise batch.BatchError(f"{blend}: no frames to render (the scene's range is {span})")
    pattern = os.path.abspath(bpy.path.abspath(os.path.expanduser(output)))
    extension, why = batch.choose_format(scene, pattern)
    paths = {f: str(batch.output_path(pattern, f, extension)) for f in frames}
    batch.check_output_folder(Path(paths[frames[0]]).parent)  # before the DB, the cluster and any frame
    folder = cache.cache_folder()
    found = _file_id(db_cache.cache_path(folder, cache.scene_params(scene)))
    db = cache.scene_db(scene)
    if db.path is None:  # the cache folder could not hold it: the workers could not read it
        raise db_cache.CacheError(f"a farm's workers read the DB from the cache folder; {folder} cannot hold it")
    cached = found is not None and found == _file_id(db.path)  # not rebuilt over a bad file
    say(f"{path.name}: {len(frames)} frame(s), {why}; DB {db.path} ({'cached' if cached else 'built'})")
    command, env = child_command()
    spec = JobSpec(
        blend=str(path),
        pattern=pattern,
        extension=extension,
        db=str(db.path),
        paths=paths,
        before={},
        command=command,
        env=env,
        cancel=f"satf-farm-cancel-{uuid.uuid4().hex[:12]}",
        source=frame_source(path, scene, extension),
    )
    return spec, frames, 0 if cached else 1


def manifest_path(spec: JobSpec) -> Path:
    """Beside the frames: the folder of the first frame's path."""
    return Path(next(iter(spec.paths.values()))).parent / MANIFEST


MANIFEST_VERSION = 2  # records keyed by file name, each with its source; an older manifest is not trusted


def load_manifest(path: Path) -> dict:
    """The records of the frames in the manifest's folder: file name -> record."""
    try:
        data = json.loads(path.read_text())
        return dict(data["frames"]) if data.get("version") == MANIFEST_VERSION else {}
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        return {}


@contextlib.contextmanager
def _locked(path: Path):
    """An exclusive lock on the file `path` while a job merges its records, so
    that jobs writing into one folder keep each other's [choice: flock on POSIX,
    msvcrt.locking on Windows (it waits 10 s at most); the system frees both
    when the process dies, so no stale lock is left to clean]."""
    with open(path, "a+b") as f:
        if sys.platform != "win32":
            import fcntl

            fcntl.flock(f, fcntl.LOCK_EX)
            yield
            return
        import msvcrt

        f.seek(0)
        msvcrt.locking(f.fileno(), msvcrt.LK_LOCK, 1)
        try:
            yield
        finally:
            f.seek(0)
            msvcrt.locking(f.fileno(), msvcrt.LK_UNLCK, 1)


def save_manifest(path: Path, frames: dict) -> None:
    """This job's records (frame -> record) merged into the manifest's, under its
    lock; written atomically: a temporary beside it, then renamed over it."""
    with _locked(path.with_name(f"{path.name}.lock")):
        records = load_manifest(path)
        records.update({Path(entry["path"]).name: entry for entry in frames.values()})
        temporary = path.with_name(f"{path.name}.tmp-{os.getpid()}")
        temporary.write_text(
            json.dumps({"version": MANIFEST_VERSION, "frames": dict(sorted(records.items()))}, indent=1)
        )
        os.replace(temporary, path)


SOURCE_WORDS = {
    "blend_sha256": "another version of the .blend",
    "scene": "another scene",
    "output": "other output settings",
}


def why_again(path: str, entry: dict | None, source: dict) -> str | None:
    """Why --resume renders a frame again, or None to keep it: kept only as its
    record says it was written (size and checksum) and made from what makes it
    now (frame_source); a frame without a record is never trusted (an image cut
    short can still open)."""
    if not os.path.isfile(path):
        return "missing"
    if entry is None:
        return "no record of it"
    changed = [words for key, words in SOURCE_WORDS.items() if entry.get("source", {}).get(key) != source[key]]
    if changed:
        return f"made from {' and '.join(changed)}"
    if os.path.getsize(path) != entry.get("size") or farm_task.checksum(path) != entry.get("sha256"):
        return "unlike its record (size or checksum)"
    return None


def chunks(frames: list[int], size: int) -> list[list[int]]:
    if size < 1:
        raise batch.BatchError(f"--chunk {size}: at least 1 frame a task")
    return [frames[i : i + size] for i in range(0, len(frames), size)]


def task_key(n: int, part: list[int], job: str) -> str:
    """Unique for each chunk of a job whatever its frames (Dask merges the tasks of
    one key: two chunks with the same first and last frame were one)."""
    return f"satf-frames-{part[0]}-{part[-1]}-chunk{n}-{job}"


def _save(manifest: Path, result: "FarmResult") -> None:
    """Save the records; a failure is noted for the summary, not raised over the
    job's own outcome (a write failure mid-job hid it, and the summary)."""
    try:
        save_manifest(manifest, result.frames)
        result.unsaved = None
    except OSError as exc:
        result.unsaved = f"{manifest}: {exc.strerror or exc}"


def by_value(function):
    """`function` (of farm_task) as the scheduler and the workers must receive it:
    its code and farm_task's by value, never a reference to this package, which
    they do not have [found: Dask pickles a task with plain pickle first, which
    names a module's function by reference, so the scheduler and every worker
    imported satf_hair, and bpy with it (1-2 s before the first task), and would
    fail where it is not installed; a copy under a module no process has cannot
    be named, so it goes through cloudpickle, which sends farm_task by value]."""
    import types

    copy = types.FunctionType(
        function.__code__, function.__globals__, function.__name__, function.__defaults__, function.__closure__
    )
    copy.__qualname__, copy.__doc__, copy.__module__ = function.__qualname__, function.__doc__, farm_task.BY_VALUE
    return copy


def _client(workers: int | None, scheduler: str | None):
    """A client of the scheduler at `scheduler`, or of a local cluster of `workers`
    processes [choice: Dask's SubprocessCluster, a LocalCluster whose scheduler and
    workers are fresh `python -m dask spec` processes: LocalCluster's workers are
    spawned from this process, inherit the module path bpy set up and fail to
    import; each worker has a nanny that restarts it when it dies]."""
    from distributed import Client

    if scheduler:
        return Client(scheduler), None
    if workers is None or workers < 1:
        raise batch.BatchError(f"--workers {workers}: at least 1 worker process")
    from distributed.deploy.subprocess import SubprocessCluster

    cluster = SubprocessCluster(
        n_workers=workers, threads_per_worker=1, dashboard_address=None, silence_logs=logging.ERROR
    )
    client = Client(cluster)
    client.wait_for_workers(workers, timeout=120)
    return client, cluster


def run(
    blend: str,
    frames: list[int] | None,
    output: str,
    workers: int | None = None,
    scheduler: str | None = None,
    chunk: int = 1,
    resume: bool = False,
    say=print,
    on_progress=None,
) -> FarmResult:
    """Render the frames across a Dask cluster; see the module's docstring.
    `on_progress(done, total, result)` is called after each finished chunk."""
    import cloudpickle
    from distributed import Event

    spec, frames, builds = prepare(blend, frames, output, say)
    manifest = manifest_path(spec)
    kept, skipped, again = _whole_already(spec, frames, manifest, resume)
    whole_already = set(skipped)
    todo = [f for f in frames if f not in whole_already]
    _note_before(spec, todo)
    parts = chunks(todo, chunk)
    if resume:
        why = "".join(f", {len(fs)} {reason}" for reason, fs in sorted(_by_reason(again).items()))
        say(f"resume: {len(skipped)} frame(s) whole already, {len(todo)} to render{why}")
    cloudpickle.register_pickle_by_value(farm_task)  # workers need neither bpy nor this package
    client, cluster = _client(workers, scheduler)
    started = time.perf_counter()
    result = FarmResult(kept, [], [], skipped, {}, {}, 0.0, 0.0, builds, again=again)
    try:
        event = Event(spec.cancel, client=client)
        cpu = _scheduler_cpu(client)
        futures = _submit(client, spec, parts)
        _collect(client, event, futures, spec, manifest, result, _Progress(len(todo), started, say, on_progress))
        now = _scheduler_cpu(client)
        result.scheduler_seconds = None if cpu is None or now is None else now - cpu
    finally:
        result.seconds = time.perf_counter() - started
        _save(manifest, result)
        _close(client, cluster, spec.cancel)
    return result


def _whole_already(spec: JobSpec, frames: list[int], manifest: Path, resume: bool) -> tuple[dict, list, dict]:
    """With --resume, the frames the manifest vouches for (frame -> its record,
    and the frames in order) and why each other frame is rendered again; none
    without it."""
    if not resume:
        return {}, [], {}
    recorded = load_manifest(manifest)
    names = {f: Path(spec.paths[f]).name for f in frames}
    again = {f: why_again(spec.paths[f], recorded.get(names[f]), spec.source) for f in frames}
    skipped = [f for f in frames if again[f] is None]
    kept = {f: recorded[names[f]] for f in skipped}
    return kept, skipped, {f: why for f, why in again.items() if why is not None}


def _note_before(spec: JobSpec, todo: list[int]) -> None:
    """What each path holds now: a task's next try tells its own frames from these."""
    for f in todo:
        with contextlib.suppress(OSError):
            st = os.stat(spec.paths[f])
            spec.before[f] = [st.st_size, st.st_mtime_ns]


def _submit(client, spec: JobSpec, parts: list[list[int]]) -> dict:
    """One task a chunk, each retried once: future -> the chunk's frames."""
    task = spec.as_task()
    futures, render_chunk = {}, by_value(farm_task.render_chunk)
    for n, part in enumerate(parts):
        key = task_key(n, part, spec.cancel)
        futures[client.submit(render_chunk, task, part, key=key, retries=1, pure=False)] = part
    return futures


@dataclasses.dataclass
class _Progress:
    """What a finished chunk tells: a line (frames done of `total`, per worker,
    the ETA since `started`) to `say`, and on_progress(done, total, result)."""

    total: int
    started: float
    say: object
    on_progress: object

    def chunk_done(self, done_frames: int, result: FarmResult) -> None:
        elapsed = time.perf_counter() - self.started
        eta = elapsed / done_frames * (self.total - done_frames)
        workers_said = ", ".join(f"{w.rsplit('/', 1)[-1]}: {n}" for w, n in sorted(result.per_worker.items()))
        self.say(f"[farm] {done_frames}/{self.total} frames ({workers_said}), ETA {eta:.0f} s")
        if self.on_progress is not None:
            self.on_progress(done_frames, self.total, result)


def _collect(client, event, futures: dict, spec: JobSpec, manifest: Path, result: FarmResult, progress) -> None:
    """Take each chunk into `result` as its task ends, saving the manifest and
    telling the progress each time; SIGINT or SIGTERM cancels the job (its tasks
    stop at a frame boundary)."""
    from distributed import as_completed

    with batch.Signals(on_signal=lambda _: _cancel(client, event, spec.cancel)) as cancel:
        pending = as_completed(futures, with_results=False)
        done_frames = 0
        for future in pending:
            part = futures[future]
            try:
                out = future.result()
            except Exception as exc:  # a chunk that failed twice, or whose workers kept dying
                for f in part:
                    if f not in result.frames:
                        result.missing[f] = f"{type(exc).__name__}: {str(exc).strip()[-2000:]}"
                continue
            _take_chunk(result, out, part, spec.source)
            _save(manifest, result)
            done_frames += len(part)
            progress.chunk_done(done_frames, result)
            if cancel.received is not None and not any(not f.done() for f in futures):
                break
        if cancel.received is not None:
            result.interrupted = cancel.received
            client.cancel(list(futures))


def _take_chunk(result: FarmResult, out: dict, part: list[int], source: dict) -> None:
    """A finished task's frames, counts and renderers into the job's result; a
    frame of its chunk it did not write is missing, and why."""
    for entry in out["frames"]:
        result.frames[entry["frame"]] = {**{k: entry[k] for k in ("frame", "path", "size", "sha256")}, "source": source}
    result.rendered += out["rendered"]
    result.reused += out["reused"]
    result.busy_seconds += out["seconds"]
    result.per_worker[out["worker"]] = result.per_worker.get(out["worker"], 0) + len(out["rendered"])
    for pid, done in out["renderers"].items():
        result.renderers.setdefault(out["worker"], {}).setdefault(pid, []).extend(done)
    result.renderer_starts += out["renderer_starts"]
    for f in part:
        if f not in result.frames:
            result.missing[f] = "cancelled" if out["cancelled"] else "not written"


def _close(client, cluster, job: str) -> None:
    """The job's renderers closed (one left idle also exits by itself), then the
    client and the cluster this job started, if it started one."""
    with contextlib.suppress(Exception):
        client.run(by_value(farm_task.release), job)
    client.close()
    if cluster is not None:
        cluster.close()


def _cancel(client, event, job: str) -> None:
    """Cancel the job: its Event set (a task looks at it when it starts), and the
    word pushed to every worker (a running task looks between frames at no cost
    to the scheduler; farm_task.CHECK_EVERY)."""
    event.set()
    with contextlib.suppress(Exception):
        client.run(by_value(farm_task.cancel), job, wait=False)


def _scheduler_cpu(client) -> float | None:
    """The scheduler process's CPU seconds so far (None where it will not run a
    function: a scheduler may refuse pickled code)."""
    try:
        return float(client.run_on_scheduler(time.process_time))
    except Exception:
        return None


def summary(result: FarmResult) -> str:
    """The job's closing lines: what was rendered where, what is missing and why."""
    lines = [
        f"farm: {len(result.rendered) + len(result.reused)} frame(s) rendered, {len(result.skipped)} whole already, "
        f"{len(result.missing)} missing, in {result.seconds:.1f} s; DB builds: {result.db_builds}; "
        f"renderers started: {result.renderer_starts}"
    ]
    for worker, n in sorted(result.per_worker.items()):
        lines.append(f"  {worker}: {n} frame(s), {len(result.renderers.get(worker, {}))} renderer(s)")
    for why, frames in sorted(_by_reason(result.again).items()):
        lines.append(f"  rendered again, {why}: {batch.listed(frames)}")
    for frame, why in sorted(result.missing.items()):
        lines.append(f"  frame {frame} missing: {_cause(why)}")
    if result.unsaved:
        lines.append(f"  the manifest could not be saved ({result.unsaved}): --resume will render these frames again")
    return "\n".join(lines)


def _by_reason(again: dict) -> dict:
    """Why -> the frames rendered again for it."""
    reasons = {}
    for frame, why in sorted(again.items()):
        reasons.setdefault(why, []).append(frame)
    return reasons


def _cause(why: str) -> str:
    """An error's first line and, for a renderer's output, its last (the cause)."""
    lines = [line for line in why.splitlines() if line.strip()]
    return " … ".join(lines[:1] + lines[-1:]) if len(lines) > 1 else "".join(lines)


def serve(blend: str, output: str, db: str) -> int:
    """The renderer a farm worker keeps (operators/jobs/farm_task.py, whose docstring
    has the protocol): the .blend opened and the DB loaded once, then each frame
    it is sent on stdin rendered as `render` renders it (maps refreshed where
    something moved, written under a temporary name and renamed) and answered on
    stdout. Ends on `quit`, on its stdin closing, when its worker is gone, after
    farm_task.IDLE seconds without a frame, or on SIGINT / SIGTERM (after the
    frame it is rendering). Its own output and Blender's go to stderr."""
    replies = os.fdopen(os.dup(sys.stdout.fileno()), "w", buffering=1)
    sys.stdout.flush()
    os.dup2(sys.stderr.fileno(), sys.stdout.fileno())

    def reply(*words):
        replies.write(" ".join([farm_task.PROTOCOL, *map(str, words)]) + "\n")

    try:
        cache.use_db(db)
        scene = batch.open_scene(blend)
        batch.choose_format(scene, output)
        grooms = session.grooms(scene)
    except Exception as exc:
        reply("failed", json.dumps(str(exc) if isinstance(exc, batch.BatchError) else f"{type(exc).__name__}: {exc}"))
        return 1
    commands = queue.Queue()
    threading.Thread(target=_read_commands, args=(commands,), name="satf-farm-commands", daemon=True).start()
    reply("ready", os.getpid())
    with batch.Signals() as signals:
        last = time.monotonic()
        while signals.received is None:
            try:
                line = commands.get(timeout=1.0)
            except queue.Empty:
                if farm_task.orphaned() or time.monotonic() - last > farm_task.IDLE:
                    return 0
                continue
            if line is None or line.strip() == "quit":
                return 0
            try:
                frame, target = _render_command(line)
            except (ValueError, TypeError):
                reply("failed", json.dumps(f"not a command: {line.strip()!r}"))
                return 1
            if not _serve_frame(scene, grooms, frame, target, reply):
                return 1
            last = time.monotonic()
    return 128 + signals.received


def _render_command(line: str) -> tuple[int, Path]:
    """The frame and path of a `render FRAME "PATH"` line; ValueError or
    TypeError for any other line."""
    word, _, rest = line.strip().partition(" ")
    number, _, where = rest.partition(" ")
    if word != "render":
        raise ValueError(word)
    return int(number), Path(json.loads(where))


def _serve_frame(scene, grooms, frame: int, target: Path, reply) -> bool:
    """Render one frame as `render` does and answer it; False once Blender's
    state is not known (a failure other than the frame's own): the renderer
    ends and a fresh one takes the next frame."""
    started = time.perf_counter()
    try:
        batch.check_output_folder(target.parent)
        scene.frame_set(frame)  # the frame handler refreshes the maps where needed
        batch._restored(grooms, frame)
        batch._render_frame(scene, frame, target)
        reply("done", frame, target.stat().st_size, farm_task.checksum(str(target)))
    except batch.BatchError as exc:
        reply("error", frame, json.dumps(str(exc)))
    except Exception as exc:
        reply("failed", json.dumps(f"frame {frame}: {type(exc).__name__}: {exc}"))
        return False
    print(f"frame {frame} -> {target} ({time.perf_counter() - started:.2f} s)", flush=True)
    return True


def _read_commands(commands: queue.Queue) -> None:
    for line in sys.stdin:
        commands.put(line)
    commands.put(None)
