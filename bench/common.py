"""The benchmark contract of DESIGN.md: JSON with bench, machine, settings, figures."""

from __future__ import annotations

import contextlib
import json
import os
import platform
import statistics
import sys
import time
from pathlib import Path

RESULTS = Path(__file__).resolve().parent / "results"


def machine() -> dict:
    cpu = platform.processor()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    import numpy

    return {
        "cpu": cpu,
        "cores": os.cpu_count(),
        "platform": platform.platform(),
        "python": sys.version.split()[0],
        "numpy": numpy.__version__,
    }


def seconds(fn) -> float:
    start = time.perf_counter()
    fn()
    return time.perf_counter() - start


def interleaved(runs: int, **variants) -> dict[str, float]:
    """Median seconds of each variant, run A B A B ... in one process."""
    times = {name: [] for name in variants}
    for _ in range(runs):
        for name, fn in variants.items():
            times[name].append(seconds(fn))
    return {name: statistics.median(t) for name, t in times.items()}


def write(name: str, settings: dict, figures: dict, extra: dict | None = None) -> Path:
    RESULTS.mkdir(parents=True, exist_ok=True)
    path = RESULTS / f"{name}.json"
    doc = {"bench": name, "machine": machine(), "settings": settings, "figures": figures, **(extra or {})}
    path.write_text(json.dumps(doc, indent=2) + "\n")
    print(json.dumps({"bench": name, "figures": figures}, indent=2))
    return path


@contextlib.contextmanager
def registered_addon():
    """The repository imported as the package `satf_hair` (through a link in a
    temporary folder) and registered for the block, unregistered after."""
    import importlib
    import tempfile

    parent = Path(tempfile.mkdtemp(prefix="satf-bench-"))
    (parent / "satf_hair").symlink_to(Path(__file__).resolve().parents[1], target_is_directory=True)
    sys.path.insert(0, str(parent))
    addon = importlib.import_module("satf_hair")
    addon.register()
    try:
        yield addon
    finally:
        addon.unregister()
        sys.path.remove(str(parent))
