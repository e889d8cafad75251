"""fallback: what running without the native library costs (hrir/fallback.py,
the numpy paths), side by side with the native library in one process: a DB
build of the draft and default presets, one update at paper scale (bench
online's), one compositor frame, and a DB file's load; and that each gives the
same result."""

import common
import numpy as np

from hrir import cluster, composite, fallback, satf, shells, synthetic
from hrir import db as hrir_db
from hrir.native import ext as native_ext
from hrir.scene import Camera, Light

RUNS = 5


def main():
    draft = hrir_db.PRESETS["draft"].as_dict()
    default = hrir_db.DBParams().as_dict()
    builds = common.interleaved(
        3,
        native_draft=lambda: native_ext.build(draft),
        fallback_draft=lambda: fallback.build(draft),
    )
    builds |= common.interleaved(
        1,
        native_default=lambda: native_ext.build(default),
        fallback_default=lambda: fallback.build(default),
    )
    same_db = native_ext.build(default).info()["checksum"] == fallback.build(default).info()["checksum"]

    groom = synthetic.scalp_groom(21000, 32)
    out = shells.build(cluster.build(groom, clusters=40), sections=32)
    dbs = {"native": hrir_db.HRIRDB(native_ext.build(default)), "fallback": hrir_db.HRIRDB(fallback.build(default))}
    fast = satf.MapBuilder(out, dbs["native"], backend="native")
    slow = satf.MapBuilder(out, dbs["fallback"], backend="numpy")
    camera = Camera.look_at([0.6, -0.6, 0.2], [0.0, 0.0, 0.0])
    key = Light("SUN", direction=[-0.3, 0.5, -1.0], name="Key")
    fast.update(camera, [key])
    slow.update(camera, [key])
    small = Camera.look_at([0.6, -0.6, 0.2], [0.0, 0.0, 0.0], width=112, height=112)
    maps = fast.update(camera, [key])
    path = common.RESULTS.parent.parent / "build" / "bench-fallback.hrirdb"
    path.parent.mkdir(parents=True, exist_ok=True)
    dbs["native"].save(path)
    t = common.interleaved(
        RUNS,
        native_update=lambda: fast.update(camera, [key]),
        fallback_update=lambda: slow.update(camera, [key]),
        native_frame=lambda: composite.render(out, maps, small, [key], native=True),
        fallback_frame=lambda: composite.render(out, maps, small, [key], native=False),
        native_load=lambda: native_ext.load(str(path)),
        fallback_load=lambda: fallback.load(str(path)),
    )
    a, b = fast.update(camera, [key]), slow.update(camera, [key])
    same_maps = bool(np.array_equal(a.alpha, b.alpha) and np.array_equal(a.reflectance[0], b.reflectance[0]))
    figures = {
        "fallback_vs_native_db_build_draft": builds["fallback_draft"] / builds["native_draft"],
        "db_build_draft_s_native": builds["native_draft"],
        "db_build_draft_s_fallback": builds["fallback_draft"],
        "fallback_vs_native_db_build_default": builds["fallback_default"] / builds["native_default"],
        "db_build_default_s_native": builds["native_default"],
        "db_build_default_s_fallback": builds["fallback_default"],
        "same_db_default": same_db,
        "fallback_vs_native_update_paper_scale": t["fallback_update"] / t["native_update"],
        "update_paper_ms_native": t["native_update"] * 1e3,
        "update_paper_ms_fallback": t["fallback_update"] * 1e3,
        "same_maps": same_maps,
        "fallback_vs_native_frame_112": t["fallback_frame"] / t["native_frame"],
        "frame_112_ms_native": t["native_frame"] * 1e3,
        "frame_112_ms_fallback": t["fallback_frame"] * 1e3,
        "fallback_vs_native_db_load": t["fallback_load"] / t["native_load"],
        "db_load_ms_native": t["native_load"] * 1e3,
        "db_load_ms_fallback": t["fallback_load"] * 1e3,
    }
    common.write(
        "fallback",
        {
            "draft": draft,
            "default": "DBParams()",
            "update": "bench online's paper scale: scalp_groom(21000, 32), 40 clusters, 32 sections, one sun; "
            "native backend on the native DB vs numpy backend on the fallback DB",
            "frame": "that groom at 112², 1 sample, one sun, the native maps",
            "runs": RUNS,
        },
        figures,
    )


if __name__ == "__main__":
    main()
