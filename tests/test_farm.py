"""Render farms on Dask (issue 16): a LocalCluster of 2 worker processes renders
the ponytail tail's 8 frames exactly as one process does; a worker SIGKILLed
mid-job, every frame still rendered exactly once; --resume renders only the
frames that are missing or corrupt; a frame that fails twice is reported; the
DB is built once, by the client, and never by a worker."""

import os
import signal
import subprocess

import numpy as np
import pytest

from .farm_scene import save_farm_blend
from .test_cli import interrupted, run

pytest.importorskip("distributed")
pytestmark = [pytest.mark.bpy, pytest.mark.slow, pytest.mark.usefixtures("fresh_file")]
FRAMES = list(range(1, 9))


@pytest.fixture
def farm_blend(addon, tmp_path):
    """The ponytail tail, 64², Cycles 1 sample, 8 frames of a camera moving round it."""
    return save_farm_blend(tmp_path / "farm.blend", len(FRAMES))


def pixels(path) -> np.ndarray:
    from OpenImageIO import ImageBuf

    buf = ImageBuf(str(path))
    assert not buf.has_error, buf.geterror()
    return buf.get_pixels()


def farm():
    from satf_hair.operators import farm as module

    return module


def test_two_workers_render_what_one_process_does(farm_blend, tmp_path):
    single = run(["render", str(farm_blend), "--output", str(tmp_path / "one" / "####.png")], tmp_path)
    assert single.returncode == 0, single.stderr[-3000:]
    lines = []
    result = farm().run(str(farm_blend), None, str(tmp_path / "two" / "####.png"), workers=2, chunk=2, say=lines.append)
    assert not result.missing and sorted(result.rendered) == FRAMES and not result.reused, farm().summary(result)
    assert result.db_builds <= 1 and len(result.per_worker) == 2  # both workers took chunks
    assert sum(result.per_worker.values()) == len(FRAMES)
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
    from satf_hair.operators import batch

    assert farm().chunks([1, 2, 3, 4, 5], 2) == [[1, 2], [3, 4], [5]]
    with pytest.raises(batch.BatchError, match="--chunk 0"):
        farm().chunks([1, 2], 0)
    proc = run(["render", str(tmp_path / "none.blend"), "--output", str(tmp_path / "x.png"), "--resume"], tmp_path)
    assert proc.returncode == 1 and "--resume is for farm jobs" in proc.stderr
