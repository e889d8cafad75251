"""Render farms on Dask (issue 16): a LocalCluster of 2 worker processes renders
the ponytail tail's 8 frames exactly as one process does, each worker on one
renderer kept for the job (issue 31), the scheduler and the workers never
importing bpy or this package; a worker SIGKILLed mid-job, or its renderer,
every frame still rendered exactly once; a renderer opens the .blend again when
it changed or a new job starts; --resume renders only the frames that are
missing or corrupt; a frame that fails twice is reported; the DB is built once,
by the client, and never by a worker."""

import contextlib
import os
import signal
import subprocess
from pathlib import Path

import numpy as np
import pytest

from .test_cli import interrupted, run

pytest.importorskip("distributed")
pytestmark = [pytest.mark.bpy, pytest.mark.slow, pytest.mark.usefixtures("fresh_file")]
FRAMES = list(range(1, 9))


@pytest.fixture
def farm_blend(addon, tmp_path):
    """The ponytail tail, 64², Cycles 1 sample, 8 frames of a camera moving round it."""
    from satf_hair.operators.jobs import demo

    return demo.save_farm_blend(tmp_path / "farm.blend", len(FRAMES))


def pixels(path) -> np.ndarray:
    from OpenImageIO import ImageBuf

    buf = ImageBuf(str(path))
    assert not buf.has_error, buf.geterror()
    return buf.get_pixels()


def farm():
    from satf_hair.operators.jobs import farm as module

    return module


def _imports():
    """Run on the scheduler and the workers (farm.by_value): what they imported of ours."""
    import sys

    return sorted(name for name in ("bpy", "satf_hair") if name in sys.modules)


def test_two_workers_render_what_one_process_does(farm_blend, tmp_path):
    """... each worker on one renderer for its two chunks (each chunk started its
    own: bpy imported, the .blend opened, the DB loaded, and thrown away), and
    neither the scheduler nor a worker imports bpy or satf_hair (Dask pickled the
    task by reference first: both imported the package, and bpy with it)."""
    from distributed import get_client

    single = run(["render", str(farm_blend), "--output", str(tmp_path / "one" / "####.png")], tmp_path)
    assert single.returncode == 0, single.stderr[-3000:]
    lines, imported = [], {}

    def look(done, total, result):
        if not imported:
            client, probe = get_client(), farm().by_value(_imports)
            imported.update(workers=client.run(probe), scheduler=client.run_on_scheduler(probe))
            pid = next(iter(next(iter(result.renderers.values()))))
            with contextlib.suppress(OSError):  # Linux: what the renderer runs under
                environ = Path(f"/proc/{pid}/environ").read_bytes().split(b"\0")
                imported["renderer"] = sorted(e.decode() for e in environ if e.endswith(b"_NUM_THREADS=1"))

    out = tmp_path / "two" / "####.png"
    result = farm().run(str(farm_blend), None, str(out), workers=2, chunk=2, say=lines.append, on_progress=look)
    assert not result.missing and sorted(result.rendered) == FRAMES and not result.reused, farm().summary(result)
    assert result.db_builds <= 1 and len(result.per_worker) == 2  # both workers took chunks
    assert sum(result.per_worker.values()) == len(FRAMES)
    assert result.renderer_starts == 2 and sorted(result.renderers) == sorted(result.per_worker)
    for worker, renderers in result.renderers.items():  # one renderer a worker rendered all its frames
        assert len(renderers) == 1 and len(next(iter(renderers.values()))) == result.per_worker[worker]
    assert imported["scheduler"] == [] and list(imported["workers"].values()) == [[], []], imported
    assert imported.get("renderer", []) == [], imported  # not the OMP_NUM_THREADS=1 Dask sets for its workers
    for worker, n in result.per_worker.items():
        assert f"{worker}: {n} frame(s), 1 renderer(s)" in farm().summary(result)
    assert any(line.startswith("[farm] 8/8 frames") for line in lines)
    for f in FRAMES:
        np.testing.assert_array_equal(
            pixels(tmp_path / "two" / f"{f:04d}.png"), pixels(tmp_path / "one" / f"{f:04d}.png")
        )
    assert not [p for p in (tmp_path / "two").iterdir() if ".partial" in p.name]


def test_a_killed_worker_loses_no_frame_and_renders_none_twice(farm_blend, tmp_path):
    """SIGKILL one worker after the first chunk: its task runs again elsewhere, every
    frame is whole and was rendered exactly once (a frame renamed into place before
    the kill is not rendered again)."""
    from distributed import get_client

    killed = []

    def kill_one(done, total, result):
        if not killed:
            pids = get_client().run(os.getpid)
            victim = sorted(pids.values())[0]
            os.kill(victim, signal.SIGKILL)
            killed.append(victim)

    out = tmp_path / "killed" / "####.png"
    result = farm().run(str(farm_blend), None, str(out), workers=2, chunk=2, say=lambda _: None, on_progress=kill_one)
    assert killed and not result.missing, farm().summary(result)
    # each once: a frame the killed worker finished is found whole by the retry, not rendered again
    assert sorted(result.rendered + result.reused) == FRAMES and sorted(result.frames) == FRAMES
    for f in FRAMES:
        assert pixels(out.parent / f"{f:04d}.png").size


def test_a_killed_renderer_is_replaced_and_no_frame_is_lost(farm_blend, tmp_path):
    """SIGKILL the worker's kept renderer after the first chunk (idle, or mid-frame
    on the next): the next frame goes to a new one, every frame is whole and was
    rendered exactly once, no temporary is left."""
    killed = []

    def kill_renderer(done, total, result):
        if not killed:
            for renderers in result.renderers.values():
                for pid in renderers:
                    os.kill(pid, signal.SIGKILL)
                    killed.append(pid)

    out = tmp_path / "renderer" / "####.png"
    quiet = {"workers": 1, "chunk": 2, "say": lambda _: None}
    result = farm().run(str(farm_blend), None, str(out), on_progress=kill_renderer, **quiet)
    assert killed and not result.missing, farm().summary(result)
    assert sorted(result.rendered + result.reused) == FRAMES and sorted(result.frames) == FRAMES
    assert len(result.renderers) == 1  # one worker
    renderers = next(iter(result.renderers.values()))
    assert len(renderers) == 2 and set(killed) < set(renderers) and result.renderer_starts == 2, renderers
    assert sorted(f for frames in renderers.values() for f in frames) == sorted(result.rendered)
    assert not [p for p in out.parent.iterdir() if ".partial" in p.name]
    for f in FRAMES:
        assert pixels(out.parent / f"{f:04d}.png").size


def _gone(pid, seconds=30.0) -> bool:
    import time

    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return True
        time.sleep(0.1)
    return False


def test_a_renderer_is_kept_opened_again_for_a_changed_blend_or_a_new_job_and_replaced_when_killed(
    farm_blend, tmp_path
):
    """A task as a worker runs it (farm_task.render_chunk, here in this process):
    the renderer that rendered frame 1 renders frame 2 (bpy, the .blend and the DB
    loaded once); killed while idle, a new one renders frame 3; the .blend saved
    again (its mtime), frame 4 opens it again and the old renderer exits; a new
    job's frame 5 opens its own; a job's end closes its renderers."""
    from satf_hair.operators.jobs import farm_task

    out = tmp_path / "kept" / "####.png"
    jobs = [farm().prepare(str(farm_blend), FRAMES, str(out), say=lambda _: None)[0].as_task() for _ in range(2)]

    def rendered_by(frames, job=jobs[0]):
        done = farm_task.render_chunk(job, frames)
        assert done["rendered"] == frames and not done["reused"], done
        ((pid, by_it),) = done["renderers"].items()
        assert by_it == frames
        return pid, done["renderer_starts"]

    try:
        first, starts = rendered_by([1])
        assert starts == 1 and rendered_by([2]) == (first, 0)
        os.kill(first, signal.SIGKILL)
        second, starts = rendered_by([3])
        assert second != first and starts == 1
        st = os.stat(farm_blend)
        os.utime(farm_blend, ns=(st.st_atime_ns, st.st_mtime_ns + 10**9))  # saved again
        third, starts = rendered_by([4])
        assert third != second and starts == 1 and _gone(second)
        fourth, starts = rendered_by([5], jobs[1])
        assert fourth != third and starts == 1 and _gone(third)
    finally:
        for job in jobs:
            farm_task.release(job["cancel"])
    assert _gone(fourth)
    for f in (1, 2, 3, 4, 5):
        assert pixels(out.parent / f"{f:04d}.png").size


def test_resume_renders_only_what_is_missing_or_corrupt(farm_blend, tmp_path):
    out = tmp_path / "resume" / "####.png"
    first = farm().run(str(farm_blend), None, str(out), workers=2, chunk=4, say=lambda _: None)
    assert not first.missing
    (out.parent / "0003.png").unlink()
    (out.parent / "0006.png").write_bytes(b"not a png")  # corrupt: its checksum no longer matches
    again = farm().run(str(farm_blend), None, str(out), workers=2, chunk=4, resume=True, say=lambda _: None)
    assert sorted(again.rendered) == [3, 6] and sorted(again.skipped) == [1, 2, 4, 5, 7, 8]
    assert not again.missing and again.db_builds == 0  # cached by the first job
    for f in FRAMES:
        assert pixels(out.parent / f"{f:04d}.png").size


def test_a_frame_that_fails_twice_is_reported_and_the_job_fails(farm_blend, tmp_path):
    out = tmp_path / "fails"
    (out / "0005.png").mkdir(parents=True)  # frame 5's file cannot be written: a folder holds its name
    proc = run(["render", str(farm_blend), "--output", str(out / "####.png"), "--workers", "2"], tmp_path)
    assert proc.returncode == 1, proc.stderr[-3000:]
    assert "frame(s) missing: [5]" in proc.stderr and "frame 5 missing" in proc.stdout
    assert sorted(p.name for p in out.iterdir() if p.suffix == ".png" and p.is_file()) == [
        f"{f:04d}.png" for f in FRAMES if f != 5
    ]


def test_sigint_cancels_the_job_at_a_frame_boundary(farm_blend, tmp_path):
    out = tmp_path / "sigint"
    args = ["render", str(farm_blend), "--output", str(out / "####.png"), "--workers", "2"]
    returncode, stderr = interrupted(args, tmp_path, "[farm] ")
    assert returncode == 130, stderr[-3000:]
    frames = [p for p in out.iterdir() if p.suffix == ".png"]
    assert 1 <= len(frames) < len(FRAMES)
    for p in frames:  # whole, none half-written under its final name
        assert pixels(p).size and ".partial" not in p.name


def test_a_scheduler_address_renders_on_an_existing_cluster(farm_blend, tmp_path):
    """`dask scheduler` and `dask worker` started as a farm's machines would start
    them; render --scheduler ADDRESS uses them and builds nothing there."""
    import json
    import sys
    import time

    file = tmp_path / "scheduler.json"
    started = [
        subprocess.Popen(
            [
                sys.executable,
                "-m",
                "distributed.cli.dask_scheduler",
                "--port",
                "0",
                "--no-dashboard",
                "--scheduler-file",
                str(file),
            ],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
    ]
    try:
        for _ in range(300):
            if file.exists() and file.stat().st_size:
                break
            time.sleep(0.1)
        address = json.loads(file.read_text())["address"]
        started.append(
            subprocess.Popen(
                [
                    sys.executable,
                    "-m",
                    "distributed.cli.dask_worker",
                    address,
                    "--nworkers",
                    "2",
                    "--nthreads",
                    "1",
                    "--no-dashboard",
                ],
                stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL,
            )
        )
        out = tmp_path / "remote"
        proc = run(
            ["render", str(farm_blend), "--output", str(out / "####.png"), "--scheduler", address, "--chunk", "4"],
            tmp_path,
        )
        assert proc.returncode == 0, proc.stderr[-3000:]
        assert "8 frame(s) rendered" in proc.stdout and "DB builds: 0" in proc.stdout  # the fixture cached it
        assert sorted(p.name for p in out.glob("*.png")) == [f"{f:04d}.png" for f in FRAMES]
    finally:
        for p in reversed(started):
            p.terminate()
            p.wait(timeout=60)


def test_chunks_and_arguments_are_checked(addon, tmp_path):
    from satf_hair.operators.jobs import batch

    assert farm().chunks([1, 2, 3, 4, 5], 2) == [[1, 2], [3, 4], [5]]
    with pytest.raises(batch.BatchError, match="--chunk 0"):
        farm().chunks([1, 2], 0)
    proc = run(["render", str(tmp_path / "none.blend"), "--output", str(tmp_path / "x.png"), "--resume"], tmp_path)
    assert proc.returncode == 1 and "--resume is for farm jobs" in proc.stderr


def manifest_of(folder):
    return farm().load_manifest(folder / farm().MANIFEST)


def test_repeated_frames_are_rendered_once_each_under_unique_task_keys(farm_blend, tmp_path):
    """--frames 1,2,3,1,5,3 --chunk 3: the chunks [1,2,3] and [1,5,3] had one task
    key (first and last frame), one was dropped and frame 5 never rendered."""
    assert len({farm().task_key(n, part, "job") for n, part in enumerate([[1, 2, 3], [1, 5, 3]])}) == 2
    lines, out = [], tmp_path / "repeats" / "####.png"
    result = farm().run(str(farm_blend), [1, 2, 3, 1, 5, 3], str(out), workers=1, chunk=3, say=lines.append)
    assert sorted(result.rendered) == [1, 2, 3, 5] and not result.missing, farm().summary(result)
    assert any("frame(s) 1, 3 asked more than once" in line for line in lines), lines
    assert farm().summary(result).startswith("farm: 4 frame(s) rendered")
    assert sorted(manifest_of(out.parent)) == ["0001.png", "0002.png", "0003.png", "0005.png"]


def test_frames_outside_blenders_range_are_refused_before_the_farm_starts(farm_blend, tmp_path):
    from satf_hair.operators.jobs import batch

    for frame in (2_000_000, -1_048_575):
        with pytest.raises(batch.BatchError, match=f"frame {frame} is outside Blender's frame range"):
            farm().run(str(farm_blend), [1, frame], str(tmp_path / "range" / "####.png"), workers=1)
    assert not (tmp_path / "range").exists()


def test_jobs_into_one_folder_keep_each_others_records(farm_blend, tmp_path):
    """A second job into the folder (no --resume) rewrote the manifest with its own
    frames; --resume then checked the first job's only by opening them, and a PNG
    cut short (its IEND chunk gone) passed as whole. Now merged, and every frame
    kept is checked against its record."""
    out = tmp_path / "shared" / "####.png"
    quiet = {"workers": 1, "chunk": 2, "say": lambda _: None}
    assert not farm().run(str(farm_blend), [1], str(out), **quiet).missing
    assert not farm().run(str(farm_blend), [2], str(out), **quiet).missing
    assert sorted(manifest_of(out.parent)) == ["0001.png", "0002.png"]
    first = out.parent / "0001.png"
    first.write_bytes(first.read_bytes()[:-12])  # the IEND chunk cut off
    again = farm().run(str(farm_blend), [1, 2], str(out), resume=True, **quiet)
    assert again.rendered == [1] and again.skipped == [2], farm().summary(again)
    assert again.again == {1: "unlike its record (size or checksum)"}
    assert "rendered again, unlike its record (size or checksum): 1" in farm().summary(again)


def test_manifest_records_are_merged_under_a_lock(addon, tmp_path):
    """Jobs saving into one manifest at once (threads here: each save opens the lock
    file afresh, so they exclude each other as processes do) lose no record."""
    import threading

    path = tmp_path / farm().MANIFEST

    def job(k):
        for i in range(20):
            f = 100 * k + i
            farm().save_manifest(path, {f: {"frame": f, "path": str(tmp_path / f"{f:04d}.png"), "size": f}})

    threads = [threading.Thread(target=job, args=(k,)) for k in range(6)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert len(farm().load_manifest(path)) == 6 * 20


def test_resume_renders_frames_of_another_version_of_the_blend_again(farm_blend, tmp_path):
    """Frames 1-2 at 64², the .blend saved at 48², --resume 1-3: all three at 48²
    (1-2 were kept at 64² beside a 48² frame 3, exit 0, no word)."""
    import bpy

    out = tmp_path / "versions" / "####.png"
    quiet = {"workers": 1, "chunk": 3, "say": lambda _: None}
    assert not farm().run(str(farm_blend), [1, 2], str(out), **quiet).missing
    bpy.ops.wm.open_mainfile(filepath=str(farm_blend))
    bpy.context.scene.render.resolution_x = bpy.context.scene.render.resolution_y = 48
    bpy.ops.wm.save_mainfile()
    lines = []
    again = farm().run(str(farm_blend), [1, 2, 3], str(out), resume=True, **{**quiet, "say": lines.append})
    assert sorted(again.rendered) == [1, 2, 3] and not again.skipped, farm().summary(again)
    changed = "made from another version of the .blend and other output settings"  # 64² -> 48²
    assert again.again == {1: changed, 2: changed, 3: "missing"}
    assert any(f"2 {changed}, 1 missing" in line for line in lines), lines
    assert f"rendered again, {changed}: 1, 2" in farm().summary(again)
    for f in (1, 2, 3):
        assert pixels(out.parent / f"{f:04d}.png").shape[:2] == (48, 48)


def test_an_output_folder_that_cannot_be_written_is_refused_before_any_render(farm_blend, tmp_path):
    """Every chunk was tried twice, then the job ended on the manifest's
    PermissionError, raised in a `finally` (no summary, the cluster left open)."""
    from satf_hair.operators.jobs import batch

    (tmp_path / "taken").write_text("a file where the output folder would go")
    with pytest.raises(batch.BatchError, match=r"cannot write frames in .*taken: it is not a folder"):
        farm().run(str(farm_blend), [1], str(tmp_path / "taken" / "####.png"), workers=1)
    if os.getuid() != 0:  # root writes a read-only folder all the same
        locked = tmp_path / "locked"
        locked.mkdir(mode=0o555)
        with pytest.raises(batch.BatchError, match=r"cannot write frames in .*locked: Permission denied"):
            farm().run(str(farm_blend), [1], str(locked / "####.png"), workers=1)


def test_an_output_folder_lost_mid_job_still_ends_on_the_summary(farm_blend, tmp_path):
    """The folder replaced by a file after the first chunk: frame 2 is reported
    missing with its cause, the manifest's failure is said, the cluster closes."""
    out = tmp_path / "lost"

    def lose_folder(done, total, result):
        if done == 1:
            out.rename(tmp_path / "moved")
            out.write_text("a file where the output folder was")

    result = farm().run(
        str(farm_blend), [1, 2], str(out / "####.png"), workers=1, say=lambda _: None, on_progress=lose_folder
    )
    said = farm().summary(result)
    assert sorted(result.frames) == [1] and sorted(result.missing) == [2], said
    assert "frame 2 missing: FarmTaskError" in said and f"cannot write frames in {out}: it is not a folder" in said
    assert "the manifest could not be saved" in said and result.unsaved
    assert (tmp_path / "moved" / "0001.png").is_file()


def test_a_rebuilt_db_is_not_said_to_be_cached(farm_blend, tmp_path):
    """A cached DB replaced by random bytes is rebuilt; the first line said "(cached)"."""
    import bpy
    from satf_hair.hrir import db_cache
    from satf_hair.operators.adapters import cache

    bpy.ops.wm.open_mainfile(filepath=str(farm_blend))
    db = db_cache.cache_path(cache.cache_folder(), cache.scene_params(bpy.context.scene))
    db.parent.mkdir(parents=True, exist_ok=True)
    db.write_bytes(os.urandom(4096))
    for said, builds in (("built", 1), ("cached", 0)):
        lines = []
        _, _, built = farm().prepare(str(farm_blend), [1], str(tmp_path / "db" / "####.png"), say=lines.append)
        assert lines[-1].endswith(f"({said})") and built == builds, lines
