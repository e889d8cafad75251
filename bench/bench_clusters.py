"""clusters: curves to shell arrays (cluster fit, shells, sector τ) for the real
grooms in ../shared/data and a 20 K-strand x 32-point synthetic groom; time and
peak memory per stage. Side by side in the same run: the batched cylinder fit
against fitting the clusters one at a time."""

import statistics
import tracemalloc
from pathlib import Path

import common
import numpy as np

from hrir import cluster, groom, shells, synthetic

RUNS = 3
DATA = Path(__file__).resolve().parents[2] / "shared" / "data" / "tressfx"


def peak_mib(fn) -> float:
    """Peak traced allocation of fn (numpy reports its buffers to tracemalloc)."""
    tracemalloc.start()
    try:
        fn()
        return tracemalloc.get_traced_memory()[1] / 2**20
    finally:
        tracemalloc.stop()


def stages(g: groom.Groom, runs: int = RUNS, **build) -> dict:
    """Median seconds and peak MiB of cluster.build and shells.build on one groom."""
    fit = cluster.build(g, **build)
    out = shells.build(fit)
    times = common.interleaved(runs, cluster=lambda: cluster.build(g, **build), shells=lambda: shells.build(fit))
    return {
        "strands": g.strand_count,
        "points": len(g.points),
        "clusters": fit.count,
        "macro_clusters": int((fit.macro == np.arange(fit.count)).sum()),
        "hsvs": out.hsv_count,
        "cluster_seconds": times["cluster"],
        "shells_seconds": times["shells"],
        "total_seconds": times["cluster"] + times["shells"],
        "cluster_peak_mib": peak_mib(lambda: cluster.build(g, **build)),
        "shells_peak_mib": peak_mib(lambda: shells.build(fit)),
    }


def main():
    rows = {}
    for path in sorted(DATA.glob("*.tfx")):
        g = groom.load(path)
        rows[path.stem] = {
            "load_seconds": statistics.median(common.seconds(lambda p=path: groom.load(p)) for _ in range(RUNS))
        }
        rows[path.stem].update(stages(g))
    big = synthetic.scalp_groom(20000, 32)
    rows["synthetic20k"] = stages(big)
    # issue 13: 100 K strands at the default strands a cluster, the cap lifted (~4 000 clusters)
    rows["synthetic100k"] = stages(synthetic.scalp_groom(100000, 32), max_clusters=None)
    # the batched fit against one cluster at a time, on the same clusters
    fit = cluster.build(big)
    groups = [fit.resampled[fit.labels == c] for c in range(fit.count)]
    floor = 1e-3 * float(np.median(big.lengths()))
    fits = common.interleaved(
        RUNS,
        batched=lambda: cluster.fit_cylinders(fit.resampled, fit.labels, floor),
        one_by_one=lambda: [cluster.fit_cylinder(g, floor) for g in groups],
    )
    figures = {
        "synthetic20k_seconds": rows["synthetic20k"]["total_seconds"],
        "synthetic20k_cluster_seconds": rows["synthetic20k"]["cluster_seconds"],
        "synthetic20k_shells_seconds": rows["synthetic20k"]["shells_seconds"],
        "synthetic20k_peak_mib": max(rows["synthetic20k"]["cluster_peak_mib"], rows["synthetic20k"]["shells_peak_mib"]),
        "batched_fit_speedup": fits["one_by_one"] / fits["batched"],
        "synthetic100k_seconds": rows["synthetic100k"]["total_seconds"],
        "synthetic100k_clusters": rows["synthetic100k"]["clusters"],
        "synthetic100k_hsvs": rows["synthetic100k"]["hsvs"],
        "synthetic100k_peak_mib": max(
            rows["synthetic100k"]["cluster_peak_mib"], rows["synthetic100k"]["shells_peak_mib"]
        ),
    }
    for name, row in rows.items():
        if not name.startswith("synthetic"):
            figures[f"{name}_seconds"] = row["total_seconds"]
    settings = {
        "runs": RUNS,
        "strands_per_cluster": cluster.STRANDS_PER_CLUSTER,
        "max_clusters": f"{cluster.MAX_CLUSTERS} (synthetic100k: none)",
        "layers": shells.LAYERS,
        "sections": shells.SECTIONS,
        "sectors": shells.SECTORS,
        "synthetic": "hrir.synthetic.scalp_groom(20000, 32)",
        "seconds": "medians; curves -> shell arrays = cluster.build + shells.build",
    }
    targets = {"synthetic20k_seconds": "< 2", "synthetic100k_seconds": "< 5"}
    common.write("clusters", settings, figures, {"grooms": rows, "targets": targets})
