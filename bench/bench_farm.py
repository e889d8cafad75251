"""farm: an animation's frames on Dask (issues 16 and 31): the ponytail tail, 64²,
Cycles 1 sample, a moving camera, rendered by one process and by a local cluster
of 1 and of 2 worker processes (each keeping one renderer for the job), side by
side: ROUNDS rounds of the three, interleaved, medians taken (the machine is
shared). Jobs of FRAMES frames (as issue 31 measured) and of LONG frames (a
renderer's start, ~2 s, spread over more frames). Figures: the frames per second
of each, 1 worker over one process, 2 workers over 1, the DB builds of a job on a
fresh cache (then on a warm one), the client's and scheduler's overhead per
frame; then a simulated large farm: LARGE_WORKERS workers on this machine
(over-subscribed) rendering LARGE_FRAMES tiny frames one a task, every frame once,
and the scheduler's own CPU time per frame."""

import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import common

FRAMES = 8
LONG = 32
CHUNK = 4
ROUNDS = 3
LARGE_WORKERS = 16
LARGE_FRAMES = 64
TINY = 16  # pixels a side of the large farm's frames


def make_blends(folder: Path) -> tuple[Path, Path]:
    """The farm scene of LONG frames, and a tiny one of LARGE_FRAMES."""
    import bpy
    from satf_hair.operators.jobs.demo import save_farm_blend  # the scene tests/test_farm.py renders

    bpy.ops.wm.read_homefile(app_template="")
    blend = save_farm_blend(folder / "farm.blend", LONG)
    bpy.ops.wm.read_homefile(app_template="")
    tiny = save_farm_blend(folder / "tiny.blend", LARGE_FRAMES)
    bpy.context.scene.render.resolution_x = bpy.context.scene.render.resolution_y = TINY
    bpy.ops.wm.save_mainfile()
    return blend, tiny


def single_process(blend: Path, frames: int, out: Path) -> float:
    """`python -m satf_hair render` without a farm: seconds for the frames."""
    from satf_hair.operators.jobs import farm

    argv, env = farm.child_command()
    started = time.perf_counter()
    done = subprocess.run(
        [*argv, "render", str(blend), "--frames", f"1-{frames}", "--output", str(out / "####.png")],
        env={**os.environ, **env},
        capture_output=True,
        text=True,
    )
    if done.returncode:
        raise RuntimeError(done.stderr[-2000:])
    return time.perf_counter() - started


def checked(result, frames: int):
    from satf_hair.operators.jobs import farm

    if result.missing or sorted(result.rendered) != list(range(1, frames + 1)) or result.reused:
        raise RuntimeError(farm.summary(result))
    return result


def compare(blend: Path, frames: int, folder: Path) -> dict:
    """ROUNDS interleaved rounds of one process, 1 worker and 2 workers: medians."""
    from satf_hair.operators.jobs import farm

    quiet = {"say": lambda _: None}
    one, jobs, walls = [], {1: [], 2: []}, {1: [], 2: []}
    for n in range(ROUNDS):
        one.append(single_process(blend, frames, folder / f"single-{frames}-{n}"))
        for workers in (1, 2):
            out = folder / f"w{workers}-{frames}-{n}" / "####.png"
            started = time.perf_counter()
            job = farm.run(str(blend), list(range(1, frames + 1)), str(out), workers=workers, chunk=CHUNK, **quiet)
            walls[workers].append(time.perf_counter() - started)
            jobs[workers].append(checked(job, frames))
    med = statistics.median
    w1 = med(j.seconds for j in jobs[1])
    w2 = med(j.seconds for j in jobs[2])
    return {
        "frames_per_second_single_process": frames / med(one),
        "frames_per_second_1_worker": frames / w1,
        "frames_per_second_2_workers": frames / w2,
        "frames_per_second_1_worker_vs_single_process": med(one) / w1,
        "frames_per_second_2_workers_vs_1": w1 / w2,
        # (job seconds - the tasks' own seconds / workers) / frames: the client's and
        # scheduler's share, and a worker idle while the other ends (issue 31's figure)
        "scheduling_overhead_ms_per_frame": med(1e3 * (j.seconds - j.busy_seconds / 2) / frames for j in jobs[2]),
        # one worker: the job's seconds less its tasks' own, a frame (no imbalance in it)
        "scheduling_overhead_ms_per_frame_1_worker": med(1e3 * (j.seconds - j.busy_seconds) / frames for j in jobs[1]),
        "renderer_starts_1_worker": med(j.renderer_starts for j in jobs[1]),
        "renderer_starts_2_workers": med(j.renderer_starts for j in jobs[2]),
        "cluster_start_and_close_seconds_2_workers": med(w - j.seconds for w, j in zip(walls[2], jobs[2], strict=True)),
        "single_process_seconds": sorted(one),
        "job_seconds_1_worker": sorted(j.seconds for j in jobs[1]),
        "job_seconds_2_workers": sorted(j.seconds for j in jobs[2]),
    }


IDLE_SECONDS = 10.0
NO_OPS = 2000


def scheduler_cpu(workers: int) -> tuple[float, float]:
    """On a cluster like the job's: the scheduler's CPU seconds a second with
    `workers` idle workers (their heartbeats and its own clock), and its CPU
    seconds a task for NO_OPS tasks that do nothing (Dask's own cost, the idle
    share taken off)."""
    from distributed import wait
    from satf_hair.operators.jobs import farm

    client, cluster = farm._client(workers, None)
    try:
        before = farm._scheduler_cpu(client)
        time.sleep(IDLE_SECONDS)
        idle = (farm._scheduler_cpu(client) - before) / IDLE_SECONDS
        before, started = farm._scheduler_cpu(client), time.perf_counter()
        wait(client.map(abs, range(NO_OPS), pure=False))
        busy = farm._scheduler_cpu(client) - before - idle * (time.perf_counter() - started)
        return idle, busy / NO_OPS
    finally:
        client.close()
        cluster.close()


def large_farm(tiny: Path, folder: Path) -> dict:
    """LARGE_WORKERS workers, LARGE_FRAMES tiny frames, one a task: each frame once."""
    from satf_hair.operators.jobs import farm

    idle, per_task = scheduler_cpu(LARGE_WORKERS)
    started = time.perf_counter()
    job = farm.run(
        str(tiny), None, str(folder / "large" / "####.png"), workers=LARGE_WORKERS, chunk=1, say=lambda _: None
    )
    wall = time.perf_counter() - started
    checked(job, LARGE_FRAMES)
    once = sorted(f["frame"] for f in job.frames.values()) == list(range(1, LARGE_FRAMES + 1))
    return {
        "large_farm_workers": LARGE_WORKERS,
        "large_farm_frames": LARGE_FRAMES,
        "large_farm_every_frame_once": once and sum(job.per_worker.values()) == LARGE_FRAMES,
        "large_farm_workers_that_rendered": len(job.per_worker),
        "large_farm_renderer_starts": job.renderer_starts,
        "large_farm_job_seconds": job.seconds,
        "large_farm_wall_seconds_with_cluster": wall,
        "large_farm_scheduler_cpu_ms_per_frame": 1e3 * job.scheduler_seconds / LARGE_FRAMES,
        # less what it spends with the workers idle over as long (heartbeats): the frames' own share
        "large_farm_scheduler_cpu_ms_per_frame_less_idle": 1e3
        * (job.scheduler_seconds - idle * job.seconds)
        / LARGE_FRAMES,
        "large_farm_scheduler_idle_cpu_ms_per_second": 1e3 * idle,
        "scheduler_cpu_ms_per_no_op_task_16_workers": 1e3 * per_task,
        "large_farm_frames_per_worker_min_max": [min(job.per_worker.values()), max(job.per_worker.values())],
    }


def main():
    load_at_start = os.getloadavg()
    os.environ["BLENDER_USER_RESOURCES"] = tempfile.mkdtemp(prefix="satf-farm-cache-")  # a fresh DB cache
    folder = Path(tempfile.mkdtemp(prefix="satf-farm-"))
    with common.registered_addon():
        from satf_hair.hrir import db_cache
        from satf_hair.operators.adapters import cache
        from satf_hair.operators.jobs import farm

        blend, tiny = make_blends(folder)
        db_cache.clear_cache(cache.cache_folder())  # building the shells cached a DB: the first job builds it again
        started = time.perf_counter()
        first = checked(farm.run(str(blend), None, str(folder / "first" / "####.png"), workers=2, chunk=CHUNK), LONG)
        first_wall = time.perf_counter() - started
        warm = checked(farm.run(str(blend), [1], str(folder / "warm" / "####.png"), workers=1), 1)
        short = compare(blend, FRAMES, folder)
        long = compare(blend, LONG, folder)
        large = large_farm(tiny, folder)
    figures = {
        **short,
        "db_builds": first.db_builds,
        "db_builds_warm_cache": warm.db_builds,
        "first_job_wall_seconds": first_wall,
        **{f"{k}_{LONG}_frames": v for k, v in long.items()},
        **large,
    }
    settings = {
        "scene": f"TressFX ponytail tail, 64², Cycles 1 sample, {FRAMES} (and {LONG}) frames of a moving camera",
        "chunk": CHUNK,
        "rounds": f"{ROUNDS}, one process / 1 worker / 2 workers interleaved; medians",
        "cluster": "Dask SubprocessCluster, 1 thread a worker, one kept renderer a worker; a job's seconds from "
        "submission to its last chunk (the cluster's start and close apart)",
        "single_process": "python -m satf_hair render: bpy imported, the .blend opened, the DB loaded, the frames",
        "large_farm": f"{LARGE_WORKERS} workers on this machine's {os.cpu_count()} cores, {LARGE_FRAMES} frames "
        f"{TINY}² one a task; scheduler CPU: time.process_time on the scheduler before and after the job, and "
        f"over {IDLE_SECONDS:.0f} s of a cluster as large left idle, then {NO_OPS} tasks doing nothing on it",
        "python": sys.version.split()[0],
        "load_average_at_start_and_end": [load_at_start, os.getloadavg()],
    }
    targets = {
        "frames_per_second_1_worker_vs_single_process": ">= 0.9 (issue 31)",
        "scheduling_overhead_ms_per_frame": "< 20 (issue 31)",
        "frames_per_second_2_workers_vs_1": ">= 1.6 (issue 31)",
        "large_farm_every_frame_once": "true",
        "db_builds": "1",
    }
    common.write("farm", settings, figures, {"targets": targets})
