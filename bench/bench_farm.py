"""farm: an animation's frames on Dask (issue 16): the ponytail tail, 64², Cycles
1 sample, 8 frames of a moving camera, rendered by one process and by a local
cluster of 1 and of 2 worker processes, side by side in one run. Figures: the
frames per second of each, 2 workers over 1, the DB builds of a job on a fresh
cache (then on a warm one), and the client's scheduling overhead per frame."""

import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import common

FRAMES = 8
CHUNK = 4


def make_blend(folder: Path) -> Path:
    import bpy

    from tests.farm_scene import save_farm_blend  # the scene tests/test_farm.py renders

    bpy.ops.wm.read_homefile(app_template="")
    return save_farm_blend(folder / "farm.blend", FRAMES)


def single_process(blend: Path, out: Path, addon) -> float:
    """`python -m satf_hair render` without a farm: seconds for the frames."""
    from satf_hair.operators import farm

    argv, env = farm.child_command()
    started = time.perf_counter()
    done = subprocess.run(
        [*argv, "render", str(blend), "--output", str(out / "####.png")],
        env={**os.environ, **env},
        capture_output=True,
        text=True,
    )
    if done.returncode:
        raise RuntimeError(done.stderr[-2000:])
    return time.perf_counter() - started


def main():
    os.environ["BLENDER_USER_RESOURCES"] = tempfile.mkdtemp(prefix="satf-farm-cache-")  # a fresh DB cache
    folder = Path(tempfile.mkdtemp(prefix="satf-farm-"))
    with common.registered_addon() as addon:
        from satf_hair.operators import farm

        blend = make_blend(folder)
        from satf_hair.hrir import db as hrir_db
        from satf_hair.operators import cache

        hrir_db.clear_cache(cache.cache_folder())  # building the shells cached a DB: the first job builds it again
        quiet = {"say": lambda _: None}
        jobs = {}
        started = time.perf_counter()
        jobs["first"] = farm.run(str(blend), None, str(folder / "first" / "####.png"), workers=2, chunk=CHUNK, **quiet)
        first_wall = time.perf_counter() - started
        one = single_process(blend, folder / "single", addon)
        for workers in (1, 2):
            started = time.perf_counter()
            jobs[workers] = farm.run(
                str(blend), None, str(folder / f"w{workers}" / "####.png"), workers=workers, chunk=CHUNK, **quiet
            )
            jobs[f"{workers}_wall"] = time.perf_counter() - started
    for key in ("first", 1, 2):
        if jobs[key].missing:
            raise RuntimeError(farm.summary(jobs[key]))
    w1, w2 = jobs[1], jobs[2]
    figures = {
        "frames_per_second_single_process": FRAMES / one,
        "frames_per_second_1_worker": FRAMES / w1.seconds,
        "frames_per_second_2_workers": FRAMES / w2.seconds,
        "frames_per_second_2_workers_vs_1": w1.seconds / w2.seconds,
        "db_builds": jobs["first"].db_builds,
        "db_builds_warm_cache": w2.db_builds,
        "scheduling_overhead_ms_per_frame": 1e3 * (w2.seconds - w2.busy_seconds / 2) / FRAMES,
        "cluster_start_and_close_seconds_2_workers": jobs["2_wall"] - w2.seconds,
        "first_job_wall_seconds": first_wall,
    }
    settings = {
        "scene": "TressFX ponytail tail, 64², Cycles 1 sample, 8 frames of a moving camera",
        "chunk": CHUNK,
        "cluster": "Dask SubprocessCluster, 1 thread a worker; a job's seconds from submission to its last chunk",
        "python": sys.version.split()[0],
        "overhead": "(job seconds - the tasks' own seconds / workers) / frames: the client and scheduler's share",
    }
    common.write(
        "farm", settings, figures, {"targets": {"db_builds": "1", "frames_per_second_2_workers_vs_1": "report"}}
    )
