"""frame: the CPU compositor's frame, native (native/src/frame.c, all cores and
one thread) against the numpy path of the same arithmetic, interleaved in one
process, at 1 and 2 x 2 samples a pixel: the study's two grooms and views with
its key sun (bench_study.scene), at its size (112²) and at 512², default
shells and maps."""

import dataclasses

import bench_study
import common
import numpy as np

from hrir import cluster, composite, effects, global_shadow, lighting, satf, shells
from hrir import db as hrir_db

RUNS = 5
SIZES = (112, 512)


def cases():
    """(name, shells, maps, camera, light) for every groom, view and size."""
    db = hrir_db.build()
    look = lighting.Appearance()
    for name in bench_study.GROOMS:
        g, views, lights = bench_study.scene(name)
        sun = lights["key"]
        out = shells.build(cluster.build(g))
        builder = satf.MapBuilder(out, db)
        through = global_shadow.GlobalShadow(out, db.params, axes=builder.axes)
        lo, hi = g.bounds()
        centre, radius = (lo + hi) / 2, float(np.linalg.norm(hi - lo)) / 2
        for view, at_study_size in views.items():
            for size in SIZES:
                cam = dataclasses.replace(at_study_size, width=size, height=size)
                plan = effects.plan([sun], centre, radius, look, effects.Toggles(), eye=cam.position)
                yield f"{name.split('.')[0]}/{view}/{size}", out, builder.update_planned(cam, plan, through), cam, sun


def main():
    rows = {}
    for name, out, maps, cam, sun in cases():
        for samples in (1, 2):

            def frame(native, threads=0, out=out, maps=maps, cam=cam, sun=sun, samples=samples):
                return composite.render(out, maps, cam, [sun], samples=samples, native=native, threads=threads)

            times = common.interleaved(
                RUNS,
                native=lambda f=frame: f(True),
                native_1_thread=lambda f=frame: f(True, 1),
                numpy=lambda f=frame: f(False),
            )
            gap = float(np.abs(frame(True) - frame(False)).max())
            rows[f"{name}/{samples}x{samples}"] = {
                **{f"{k}_ms": 1e3 * v for k, v in times.items()},
                "speedup": times["numpy"] / times["native"],
                "speedup_1_thread": times["numpy"] / times["native_1_thread"],
                "max_difference": gap,
            }
            print(name, samples, {k: round(v, 3) for k, v in rows[f"{name}/{samples}x{samples}"].items()}, flush=True)
    at = [r for k, r in rows.items() if k.endswith("/112/2x2")]
    figures = {
        "study_size_2x2_native_ms": float(np.mean([r["native_ms"] for r in at])),
        "study_size_2x2_numpy_ms": float(np.mean([r["numpy_ms"] for r in at])),
        "study_size_2x2_speedup": float(np.mean([r["speedup"] for r in at])),
        "speedup_1_thread_min": float(min(r["speedup_1_thread"] for r in rows.values())),
        "max_difference": float(max(r["max_difference"] for r in rows.values())),
    }
    settings = {
        "grooms": list(bench_study.GROOMS),
        "sizes": list(SIZES),
        "runs": RUNS,
        "shells": "defaults",
        "light": "one sun, the study's key",
    }
    common.write("frame", settings, figures, {"rows": rows})
