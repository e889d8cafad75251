"""study_scene: what the real-scene approximations cost (issue 12's design ask),
against the exact reference (hrir/reference.py) given the same world and
occluders. The TressFX ponytail tail (a synthetic groom where ../shared/data is
absent), the study's side view, 112².

Rows:
- `world`: a sky (degree-2 SH radiance, brighter above) and no lamp. Ours: the
  Funk–Hecke lobes, the records' mean reflectance, shadows over 16 world
  directions; the reference: 64 suns, each shadowed and traced exactly.
- `world_unshadowed`: ours without the world's global shadows (the planner's
  "off"), the same reference: what those shadows are worth.
- `occluded_key`: the study's key sun and a sphere between it and half the
  hair. Ours: the per-sector depth-map shadow; the reference: per crossing.
- `occluder_ignored`: ours without the occluder, the same reference.
"""

import time

import bench_study
import common
import numpy as np

from hrir import cluster, composite, global_shadow, lighting, occluders, reference, satf, shells
from hrir import db as hrir_db
from hrir import world as hrir_world

GROOM = "ponytail_tail.tfx"


def _sky():
    d, _ = hrir_world.equirect_directions(64, 128)
    return hrir_world.from_equirect(np.clip(0.25 + 0.75 * d[..., 2:3], 0.05, None) * np.array([0.7, 0.8, 1.0]))


def _ball(centre, radius, rings=12, segments=24):
    theta = np.linspace(0, np.pi, rings + 1)[:, None]
    phi = np.linspace(0, 2 * np.pi, segments + 1)[None, :]
    p = np.stack([np.sin(theta) * np.cos(phi), np.sin(theta) * np.sin(phi), np.cos(theta) + 0 * phi], -1)
    p = p * radius + centre
    a, b, c, e = p[:-1, :-1], p[1:, :-1], p[1:, 1:], p[:-1, 1:]
    tri = np.concatenate([np.stack([a, b, c], -2).reshape(-1, 3, 3), np.stack([a, c, e], -2).reshape(-1, 3, 3)])
    return occluders.Occluders(tri, ("Ball",))


def main():
    g, views, lights = bench_study.scene(GROOM)
    cam, key = views["side"], lights["key"]
    fit = cluster.build(g)
    out = shells.build(fit)
    db = hrir_db.build()
    look = lighting.Appearance()
    builder = satf.MapBuilder(out, db)
    through = global_shadow.GlobalShadow(out, db.params, axes=builder.axes)
    lo, hi = (np.asarray(b, np.float64) for b in g.bounds())
    centre, size = (lo + hi) / 2, float(np.linalg.norm(hi - lo))
    # a ball toward the key sun from the hair, off to one side: it shadows part of the hair
    ball = _ball(centre - key.direction * 0.9 * size + np.array([0.15 * size, 0, 0]), 0.25 * size)
    sky = _sky()
    rows, seconds = {}, {}

    def ours(lamps, **kw):
        started = time.perf_counter()
        maps = builder.update(cam, lamps, shadow=True, through=through, **kw)
        img = composite.render(out, maps, cam, lamps, look, world=kw.get("world"))
        return img, time.perf_counter() - started

    def exact(lamps, **kw):
        img, info = reference.render(fit, out, db.params, cam, lamps, look, tolerance_db=30.0, limit=2, say=print, **kw)
        return img, info["final_seconds"]

    ref_world, seconds["reference_world_s"] = exact([], world=sky)
    ref_occluded, seconds["reference_occluded_s"] = exact([key], occluders=ball)
    cases = {
        "world": (ours([], world=sky, world_through=True), ref_world),
        "world_unshadowed": (ours([], world=sky, world_through=False), ref_world),
        "occluded_key": (ours([key], occluders=ball, occluded_lights=frozenset({0})), ref_occluded),
        "occluder_ignored": (ours([key]), ref_occluded),
    }
    figures = {}
    for name, ((img, sec), ref) in cases.items():
        err = bench_study.errors(img, ref)
        rows[name] = {**err, "ours_ms": 1e3 * sec}
        figures[f"{name}_psnr_db"] = err["psnr_db"]
        figures[f"{name}_ssim"] = err["ssim"]
        lum = np.array([0.2126, 0.7152, 0.0722])
        figures[f"{name}_luminance_ratio"] = float((img[..., :3] @ lum).sum() / max((ref[..., :3] @ lum).sum(), 1e-12))
    figures.update(seconds)
    settings = {
        "groom": GROOM,
        "view": "side",
        "size": bench_study.SIZE,
        "reference": "hrir.reference.render, tolerance 30 dB, at most 2 doublings; the world as "
        f"{reference.WORLD_DIRECTIONS} suns",
        "ours": "MapBuilder.update + the CPU compositor, defaults",
    }
    common.write("study_scene", settings, figures, {"rows": rows})
