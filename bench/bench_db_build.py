"""db_build: ray-steps/s of the native tracer against the numpy reference on the
same sectors, thread scaling, and the default DB's build time, size and load time.

Ray steps are counted per record on both sides (the native tracer marches a view
once for all its light bins, and counts it once per record)."""

import math
import statistics
import tempfile
import time
from pathlib import Path

import common

from hrir import db, tracer

REFERENCE_SAMPLES = 2  # the numpy reference is slow: a few sectors are enough
RUNS = 5


def numpy_rate(params) -> float:
    steps = 0
    start = time.perf_counter()
    for index in range(REFERENCE_SAMPLES):
        density, sigma = tracer.sample_sector(params, index)
        for bv in range(params.view_bins):
            for bl in range(params.light_bins):
                phi_v = 2 * math.pi * bv / params.view_bins
                phi_l = 2 * math.pi * bl / params.light_bins
                steps += tracer.trace_counted(params, density, sigma, phi_v, phi_l)[2]
    return steps / (time.perf_counter() - start)


def native_rate(params, threads) -> tuple[float, float]:
    start = time.perf_counter()
    built = db.build(params, threads=threads)
    took = time.perf_counter() - start
    return built.build_steps / took, took


def main():
    default = db.DBParams()
    same = default.replace(samples=64)  # samples 0..63 of the default DB: the same sectors
    numpy_rates, native_rates, one, two, full = [], [], [], [], []
    for _ in range(RUNS):  # interleaved: numpy, native 1 thread, native 2 threads, default
        numpy_rates.append(numpy_rate(default))
        native_rates.append(native_rate(same, 1)[0])
        one.append(native_rate(default, 1)[1])
        two.append(native_rate(default, 2)[1])
        full.append(native_rate(default, 0)[1])
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "default.hrirdb"
        db.build(default).save(path)
        size = path.stat().st_size
        loads = []
        for _ in range(7):
            start = time.perf_counter()
            db.load(path)
            loads.append(time.perf_counter() - start)
    med = statistics.median
    figures = {
        "native_vs_numpy_per_core": med(native_rates) / med(numpy_rates),
        "threads2_vs_1": med(one) / med(two),
        "default_seconds": med(full),
        "default_mib": size / 2**20,
        "load_ms": med(loads[1:]) * 1e3,
        "native_steps_per_s_1thread": med(native_rates),
        "numpy_steps_per_s": med(numpy_rates),
    }
    settings = {"params": default.as_dict(), "reference_samples": REFERENCE_SAMPLES, "runs": RUNS}
    common.write(
        "db_build",
        settings,
        figures,
        {
            "targets": {
                "native_vs_numpy_per_core": ">= 50",
                "threads2_vs_1": ">= 1.8",
                "default_seconds": "< 10",
                "default_mib": "<= 32",
                "load_ms": "< 20",
            }
        },
    )
