"""study: what accuracy costs in time. Two real grooms, two views x three suns
each; one setting changed at a time from the defaults (DB samples, angle
bins, record length P, grid G, record smoothing, layers L, HSV resolution, κ,
shadow form, global shadows, both sides or the near side only, the CPU
compositor's samples); for each: offline time, on-line time per update and
per CPU compositor frame, memory, and the error against the
exact reference (hrir/reference.py: PSNR, SSIM, FLIP, and PSNR after a 1-pixel
blur of both images, which leaves out strand-sized detail). Then
Cycles with the Principled Hair BSDF and Mitsuba 3's hair BSDF at increasing
samples, each against its own converged image, and their difference to ours.
Writes bench/results/study.json, study.csv and study.png (the Pareto front of
error against on-line time: update plus CPU compositor frame).

`make study` (or `make bench BENCH=study`); several minutes.
"""

import csv
import dataclasses
import math
import statistics
import time
from pathlib import Path

import common
import numpy as np

from hrir import cluster, composite, effects, global_shadow, lighting, reference, satf, shells, synthetic
from hrir import db as hrir_db
from hrir import groom as hrir_groom
from hrir.scene import Camera, Light

DATA = Path(__file__).resolve().parents[2] / "shared" / "data" / "tressfx"
GROOMS = ("ponytail_tail.tfx", "ratboy_mohawk.tfx")
SIZE = 112
UPDATES = 5
SHELLS_DEFAULT = {
    "strands_per_cluster": cluster.STRANDS_PER_CLUSTER,
    "layers": shells.LAYERS,
    "sections": shells.SECTIONS,
    "sectors": shells.SECTORS,
}
MAPS_DEFAULT = {
    "kappa": lighting.Appearance().kappa,
    "shadow_form": "sum",
    "global_shadows": "auto",
    "two_sided": True,
    "tangent_spread": True,
    "compositor_samples": composite.SAMPLES,  # the CPU compositor's sub-samples per pixel side
    "lod": False,  # the update's level of detail by the clusters' size on screen (hrir.satf.lod_levels)
}


def setting(name, db=None, **changes):
    s = {"name": name, "db": db or hrir_db.DBParams(), **SHELLS_DEFAULT, **MAPS_DEFAULT}
    s.update(changes)
    return s


D = hrir_db.DBParams()
SETTINGS = [
    setting("default"),
    setting("db draft preset", hrir_db.PRESETS["draft"]),
    setting("db high preset", hrir_db.PRESETS["high"]),
    setting("db samples 300", D.replace(samples=300)),
    setting("db samples 3000", D.replace(samples=3000)),
    setting("db angle bins 8", D.replace(view_bins=8, light_bins=8)),
    setting("db angle bins 24", D.replace(view_bins=24, light_bins=24)),
    setting("db record P 8", D.replace(pixels=8)),
    setting("db record P 32", D.replace(pixels=32)),
    setting("db grid G 8", D.replace(grid=8)),
    setting("db grid G 24", D.replace(grid=24)),
    setting("db smoothing 1.5 (paper)", D.replace(smooth_ratio=1.5)),
    setting("db smoothing 3", D.replace(smooth_ratio=3.0)),
    setting("db smoothing 10", D.replace(smooth_ratio=10.0)),
    setting("strands per cluster 12", strands_per_cluster=12),
    setting("strands per cluster 50", strands_per_cluster=50),
    setting("strands per cluster 100", strands_per_cluster=100),
    setting("layers 2", layers=2),
    setting("layers 6", layers=6),
    setting("layers 8", layers=8),
    setting("hsv coarse 16x6", sections=16, sectors=6),
    setting("hsv 32x8", sections=32),
    setting("hsv fine 48x12", sections=48, sectors=12),
    setting("kappa 0", kappa=0.0),
    setting("kappa 0.2", kappa=0.2),
    setting("kappa huge", kappa=1e9),
    setting("shadow product", shadow_form="product"),
    setting("global shadows on", global_shadows="on"),
    setting("global shadows off", global_shadows="off"),
    setting("no tangent spread", tangent_spread=False),
    setting("near side only", two_sided=False),
    setting("compositor 1 sample a pixel", compositor_samples=1),
    setting("compositor 3x3 samples", compositor_samples=3),
    setting("level of detail", lod=True),
    setting(
        "paper: near side, eq. 12, smoothing 1.5, no spread",
        D.replace(smooth_ratio=1.5),
        two_sided=False,
        global_shadows="off",
        tangent_spread=False,
    ),
]


def ssim(a: np.ndarray, b: np.ndarray) -> float:
    """Mean SSIM (Wang et al. 2004) of two luminance images in [0, 1], Gaussian window σ 1.5."""
    x = np.arange(-5, 6)
    k = np.exp(-(x**2) / (2 * 1.5**2))
    k /= k.sum()

    def blur(img):
        out = np.apply_along_axis(lambda r: np.convolve(np.pad(r, 5, mode="edge"), k, "valid"), 1, img)
        return np.apply_along_axis(lambda c: np.convolve(np.pad(c, 5, mode="edge"), k, "valid"), 0, out)

    c1, c2 = 0.01**2, 0.03**2
    mu_a, mu_b = blur(a), blur(b)
    va, vb, cov = blur(a * a) - mu_a**2, blur(b * b) - mu_b**2, blur(a * b) - mu_a * mu_b
    s = ((2 * mu_a * mu_b + c1) * (2 * cov + c2)) / ((mu_a**2 + mu_b**2 + c1) * (va + vb + c2))
    return float(s.mean())


def display(img: np.ndarray, peak: float) -> np.ndarray:
    """Linear RGB to a [0, 1] display image (scaled by the reference's peak, gamma 2.2)."""
    return np.clip(img[..., :3] / peak, 0.0, 1.0) ** (1 / 2.2)


def blur(img: np.ndarray, sigma: float = 1.0) -> np.ndarray:
    """A separable Gaussian blur of an H x W x C image (edges replicated)."""
    r = int(np.ceil(3 * sigma))
    k = np.exp(-(np.arange(-r, r + 1) ** 2) / (2 * sigma**2))
    k /= k.sum()
    out = np.pad(img, ((r, r), (0, 0), (0, 0)), mode="edge")
    out = sum(w * out[i : i + img.shape[0]] for i, w in enumerate(k))
    out = np.pad(out, ((0, 0), (r, r), (0, 0)), mode="edge")
    return sum(w * out[:, i : i + img.shape[1]] for i, w in enumerate(k))


def errors(ours: np.ndarray, ref: np.ndarray) -> dict:
    peak = float(ref[..., :3].max()) or 1.0
    a, b = display(ours, peak), display(ref, peak)
    lum = np.array([0.2126, 0.7152, 0.0722])
    out = {
        "psnr_db": reference.psnr(ours[..., :3] / peak, ref[..., :3] / peak, 1.0),
        "psnr_db_blurred": reference.psnr(blur(ours[..., :3]) / peak, blur(ref[..., :3]) / peak, 1.0),
        "ssim": ssim(a @ lum, b @ lum),
    }
    try:
        import flip_evaluator

        out["flip"] = float(flip_evaluator.evaluate(b.astype(np.float32), a.astype(np.float32), "LDR")[1])
    except ImportError:
        pass
    return out


def scene(name: str):
    """A groom from ../shared/data (a synthetic one where it is absent), two views, three suns."""
    path = DATA / name
    g = hrir_groom.load(path) if path.exists() else synthetic.scalp_groom(600, 16)
    lo, hi = g.bounds()
    c, r = (lo + hi) / 2, float(np.linalg.norm(hi - lo))
    views = {
        "side": Camera.look_at(c + np.array([0.0, -1.6 * r, 0.2 * r]), c, width=SIZE, height=SIZE),
        "three-quarter": Camera.look_at(c + np.array([1.1 * r, -1.1 * r, 0.4 * r]), c, width=SIZE, height=SIZE),
    }
    lights = {  # a sun's direction is the way its light travels; the views look along +y
        "key": Light("SUN", direction=[-0.3, 0.5, -1.0], strength=3.0, name="key"),  # above, in front
        "front": Light("SUN", direction=[0.4, 0.8, -0.4], strength=3.0, name="front"),  # from the eyes' side
        "back": Light("SUN", direction=[0.3, -0.8, -0.5], strength=3.0, name="back"),  # from behind the hair
    }
    return g, views, lights


def run_setting(s, cases, dbs):
    """One setting over every groom, view and light: times, memory, errors."""
    params = s["db"]
    key = params.content_hash()
    started = time.perf_counter()
    if key not in dbs:
        dbs[key] = hrir_db.build(params)
    db_seconds = time.perf_counter() - started
    look = dataclasses.replace(lighting.Appearance(), kappa=s["kappa"], shadow_form=s["shadow_form"])
    online, frames, errs, names, fits, maps_bytes, shell_bytes, hsvs = [], [], [], [], [], 0, 0, 0
    for case in cases:
        g, views, lights = case["scene"]
        started = time.perf_counter()
        fit = cluster.build(g, strands_per_cluster=s["strands_per_cluster"])
        out = shells.build(fit, layers=s["layers"], sections=s["sections"], sectors=s["sectors"], db_params=params)
        if not s["tangent_spread"]:
            out = dataclasses.replace(out, tangent_spread=None)
        builder = satf.MapBuilder(out, dbs[key])
        through = global_shadow.GlobalShadow(out, params, axes=builder.axes)
        fits.append(time.perf_counter() - started)
        lo, hi = g.bounds()
        centre, radius = (lo + hi) / 2.0, float(np.linalg.norm(hi - lo)) / 2.0
        toggles = effects.Toggles(global_shadows=s["global_shadows"], see_through=s["two_sided"])
        for (vname, cam), (lname, light) in ((v, li) for v in views.items() for li in lights.items()):
            plan = effects.plan([light], centre, radius, look, toggles, eye=cam.position)

            def update(c=cam, plan=plan, builder=builder, through=through):
                return builder.update_planned(c, plan, through, lod=s["lod"])

            online.append(statistics.median(1e3 * common.seconds(update) for _ in range(UPDATES)))
            maps = update()
            maps_bytes = max(maps_bytes, maps.alpha.nbytes * (2 + len(maps.reflectance)))
            started = time.perf_counter()
            img = composite.render(
                out, maps, cam, [light], look, two_sided=s["two_sided"], samples=s["compositor_samples"]
            )
            frames.append(time.perf_counter() - started)
            errs.append(errors(img, case["refs"][(vname, lname)][0]))
            names.append(f"{case['name']}/{vname}/{lname}")
        shell_bytes = max(
            shell_bytes, sum(getattr(out, f).nbytes for f in ("positions", "tangents", "normals", "uv", "faces", "tau"))
        )
        hsvs += out.hsv_count
    row = {
        "name": s["name"],
        "samples": params.samples,
        "angle_bins": params.view_bins,
        "pixels": params.pixels,
        "grid": params.grid,
        "smooth_ratio": params.smooth_ratio,
        "strands_per_cluster": s["strands_per_cluster"],
        "layers": s["layers"],
        "sections": s["sections"],
        "sectors": s["sectors"],
        "kappa": s["kappa"],
        "shadow_form": s["shadow_form"],
        "global_shadows": s["global_shadows"],
        "two_sided": s["two_sided"],
        "tangent_spread": s["tangent_spread"],
        "compositor_samples": s["compositor_samples"],
        "lod": s["lod"],
        "hsvs": hsvs,
        "db_build_seconds": db_seconds if db_seconds > 1e-3 else None,
        "fit_seconds": statistics.mean(fits),
        "online_ms": statistics.mean(online),
        "compositor_seconds": statistics.mean(frames),
        "frame_ms": statistics.mean(online) + 1e3 * statistics.mean(frames),
        "memory_mib": (params.record_bytes() + maps_bytes + shell_bytes) / 2**20,
        "db_mib": params.record_bytes() / 2**20,
    }
    for metric in errs[0]:
        row[metric] = statistics.mean(e[metric] for e in errs)
    row["psnr_db_min"] = min(e["psnr_db"] for e in errs)
    row["psnr_db_by_case"] = {n: e["psnr_db"] for n, e in zip(names, errs, strict=True)}
    return row


def pareto(rows):
    """Rows not dominated in (lower on-line time, higher PSNR). The on-line time
    is the update plus the CPU compositor's frame (`frame_ms`, what the speedup
    figure divides by): the compositor's samples cost nothing in the update."""
    front = []
    for r in rows:
        if not any(
            o["frame_ms"] <= r["frame_ms"]
            and o["psnr_db"] >= r["psnr_db"]
            and (o["frame_ms"], o["psnr_db"]) != (r["frame_ms"], r["psnr_db"])
            for o in rows
        ):
            front.append(r["name"])
    return front


def convergence(images: dict, seconds: dict, ours: np.ndarray, renderer: str) -> dict:
    """Each sample count's time and error against the image of the most samples,
    and ours against that image (keys as strings, for JSON)."""
    top = max(images)
    out = {n: {"seconds": seconds[n]} for n in sorted(images)}
    for n in images:
        if n != top:
            out[n].update(errors(images[n], images[top]))
    out[f"ours_vs_{renderer}"] = errors(ours, images[top])
    out[f"brightness_ratio_{renderer}_over_ours"] = float(
        images[top][..., :3].mean() / max(ours[..., :3].mean(), 1e-12)
    )
    return {str(k): v for k, v in out.items()}


def cycles_study(g, camera, light, ours_default):
    """Cycles (Principled Hair on the curves) at increasing samples vs its own 512-sample image."""
    try:
        import bpy
    except ImportError:
        return {"skipped": "bpy is not importable"}
    import importlib
    import tempfile

    import OpenImageIO as oiio
    from mathutils import Vector

    parent = Path(tempfile.mkdtemp(prefix="satf-study-"))
    with common.registered_addon():
        demo = importlib.import_module("satf_hair.operators.jobs.demo")
        sc, obj = demo.build_scene(g, SIZE)
        demo.principled_hair_material(obj)
        cam = sc.camera
        cam.location = Vector(camera.position)
        cam.rotation_euler = Vector(camera.forward).to_track_quat("-Z", "Y").to_euler()
        cam.data.angle = 2 * math.atan(math.tan(0.5 * camera.fov))  # square image: vertical = horizontal
        sun = next(o for o in sc.objects if o.type == "LIGHT")
        sun.rotation_euler = Vector(light.direction).to_track_quat("-Z", "Y").to_euler()
        sun.data.energy = light.strength
        sc.render.film_transparent = True  # over black, as ours (the world's background node is grey)
        sc.render.image_settings.file_format = "OPEN_EXR"
        sc.render.engine = "CYCLES"
        sc.cycles.device = "CPU"
        out = {}
        images = {}
        for samples in (4, 16, 64, 512):
            sc.cycles.samples = samples
            sc.render.filepath = str(parent / f"cycles-{samples}.exr")
            out[samples] = common.seconds(lambda: bpy.ops.render.render(write_still=True))
            images[samples] = oiio.ImageBuf(sc.render.filepath).get_pixels(oiio.FLOAT)
        return convergence(images, out, ours_default, "cycles")


PRESET_ROWS = {"draft": "db draft preset", "default": "default", "high": "db high preset"}
PRESETS_FILE = Path(__file__).resolve().parents[1] / "hrir" / "accuracy_presets.json"


def write_presets(rows) -> None:
    """The panel's accuracy presets with their measured cost and error (hrir.accuracy reads it)."""
    import json

    by_name = {r["name"]: r for r in rows}
    table = {
        preset: {
            k: by_name[name][k]
            for k in ("online_ms", "psnr_db", "ssim", "db_mib", "samples", "angle_bins", "pixels", "grid")
        }
        | {"db_build_seconds_estimate": hrir_db.estimate_seconds(hrir_db.PRESETS[preset])}
        for preset, name in PRESET_ROWS.items()
    }
    PRESETS_FILE.write_text(
        json.dumps({"source": "bench/bench_study.py", "machine": common.machine(), "presets": table}, indent=2) + "\n"
    )


def mitsuba_study(g, camera, light, ours_default):
    """Mitsuba 3 (scalar_rgb, `hair` BSDF on `bsplinecurve`) at increasing samples vs its own 256."""
    try:
        import mitsuba as mi
    except ImportError:
        return {"skipped": "mitsuba is not importable"}
    import tempfile

    mi.set_variant("scalar_rgb")
    lo, hi = g.bounds()
    radius = 1.5e-3 * float(np.linalg.norm(hi - lo))  # as the Cycles and demo curves
    path = Path(tempfile.mkdtemp(prefix="satf-mitsuba-")) / "strands.txt"
    with open(path, "w") as f:
        for i in range(g.strand_count):
            for p in g.strand(i):
                f.write(f"{p[0]:.6g} {p[1]:.6g} {p[2]:.6g} {radius:.6g}\n")
            f.write("\n")
    target = camera.position + camera.forward
    out, images = {}, {}
    for spp in (4, 16, 64, 256):
        scene = mi.load_dict(
            {
                "type": "scene",
                "integrator": {"type": "path", "max_depth": 8},
                "sensor": {
                    "type": "perspective",
                    "fov": math.degrees(camera.fov),
                    "fov_axis": "y",
                    "to_world": mi.ScalarTransform4f().look_at(
                        origin=camera.position.tolist(), target=target.tolist(), up=camera.up.tolist()
                    ),
                    "film": {"type": "hdrfilm", "width": SIZE, "height": SIZE, "pixel_format": "rgba"},
                    "sampler": {"type": "independent", "sample_count": spp},
                },
                "hair": {
                    "type": "bsplinecurve",
                    "filename": str(path),
                    "bsdf": {
                        "type": "hair",
                        "sigma_a": {
                            "type": "rgb",
                            "value": list(lighting.Appearance().fibre.sigma_a),
                        },
                    },
                },
                "sun": {
                    "type": "directional",
                    "direction": light.direction.tolist(),
                    "irradiance": float(light.strength),
                },
            }
        )
        started = time.perf_counter()
        images[spp] = np.array(mi.render(scene, spp=spp), dtype=np.float32)
        out[spp] = time.perf_counter() - started
    return convergence(images, out, ours_default, "mitsuba")


def plot(rows, front, path):
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return False
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    for ax, metric, label in ((axes[0], "psnr_db", "PSNR vs exact (dB)"), (axes[1], "ssim", "SSIM vs exact")):
        for r in rows:
            on = r["name"] in front
            ax.scatter(r["frame_ms"], r[metric], c="C3" if on else "C0", s=30 if on else 14)
            ax.annotate(r["name"], (r["frame_ms"], r[metric]), fontsize=6, alpha=0.8)
        pts = sorted((r["frame_ms"], r[metric]) for r in rows if r["name"] in front)
        if metric == "psnr_db":
            ax.plot(*zip(*pts, strict=True), c="C3", lw=1)
        ax.set_xlabel("on-line update + CPU compositor frame (ms)")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    fig.suptitle("SATF Hair: accuracy against on-line time (red: the Pareto front)")
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    return True


def references(name: str) -> dict:
    """A groom's scene and its exact reference images, converged to 35 dB."""
    g, views, lights = scene(name)
    fit = cluster.build(g)
    ref_shells = shells.build(fit)
    refs = {}
    for vname, cam in views.items():
        for lname, light in lights.items():
            img, info = reference.render(
                fit, ref_shells, hrir_db.DBParams(), cam, [light], tolerance_db=35.0, limit=3, say=lambda *_: None
            )
            refs[(vname, lname)] = (img, info)
            print(
                f"reference {name} {vname}/{lname}: {info['final_seconds']:.1f} s, converged {info['converged']}",
                flush=True,
            )
    return {"name": name.split(".")[0], "scene": (g, views, lights), "refs": refs, "shells": ref_shells}


def main():
    cases = [references(name) for name in GROOMS]
    default_db = hrir_db.DBParams()
    dbs = {}
    rows = []
    run_setting(SETTINGS[0], cases, dbs)  # a warm-up, not recorded: the first pass ran ~25 % slower
    for s in SETTINGS:
        row = run_setting(s, cases, dbs)
        rows.append(row)
        print(
            f"{row['name']:>30}: {row['online_ms']:6.1f} ms, PSNR {row['psnr_db']:5.1f} dB "
            f"(blurred {row['psnr_db_blurred']:5.1f}), SSIM {row['ssim']:.3f}",
            flush=True,
        )
    front = pareto(rows)
    default = rows[0]
    ref_seconds = statistics.mean(info["final_seconds"] for c in cases for _, info in c["refs"].values())
    ours_seconds = default["frame_ms"] / 1e3  # the update plus the CPU compositor's frame
    figures = {
        "default_psnr_vs_exact_db": default["psnr_db"],
        "default_ssim_vs_exact": default["ssim"],
        "default_speedup_vs_exact": ref_seconds / ours_seconds,
        "default_online_ms": default["online_ms"],
        "default_compositor_seconds": default["compositor_seconds"],
        "exact_reference_seconds": ref_seconds,
    }
    figures["default_psnr_vs_exact_db_blurred"] = default["psnr_db_blurred"]
    if "flip" in default:
        figures["default_flip_vs_exact"] = default["flip"]
    # production renderers on the first groom, first view, first light
    g, views, lights = cases[0]["scene"]
    ref_shells = cases[0]["shells"]
    cam0, light0 = next(iter(views.values())), next(iter(lights.values()))
    ours0 = composite.render(
        ref_shells, satf.maps(ref_shells, dbs[default_db.content_hash()], cam0, [light0]), cam0, [light0]
    )
    cyc = cycles_study(g, cam0, light0, ours0)
    mts = mitsuba_study(g, cam0, light0, ours0)
    results = common.RESULTS
    with open(results / "study.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=[k for k in rows[0] if k != "psnr_db_by_case"], extrasaction="ignore")
        w.writeheader()
        w.writerows(rows)
    write_presets(rows)
    plotted = plot(rows, front, results / "study.png")
    settings = {
        "grooms": {c["name"]: c["scene"][0].strand_count for c in cases},
        "image": [SIZE, SIZE],
        "views": list(views),
        "lights": {n: {"direction": li.direction.tolist(), "strength": li.strength} for n, li in lights.items()},
        "reference": {f"{c['name']}/{v}/{li}": info for c in cases for (v, li), (_, info) in c["refs"].items()},
        "updates": UPDATES,
        "errors": "RGB scaled by the reference's peak; SSIM on display luminance (gamma 2.2); "
        "FLIP (LDR) from flip-evaluator; psnr_db_blurred after a Gaussian blur (σ 1 pixel) of both images; "
        "each a mean over every groom, view and light",
        "speedup": "exact reference's converged image time over (default on-line update + CPU compositor frame)",
        "mitsuba": "scalar_rgb, path tracer (max depth 8), hair BSDF (σ_a from the hair colour), B-spline strands",
        "plot": "study.png" if plotted else "matplotlib missing",
    }
    common.write(
        "study",
        settings,
        figures,
        {
            "table": rows,
            "pareto_front": front,
            "cycles": cyc,
            "mitsuba": mts,
            "targets": {
                "default_psnr_vs_exact_db": ">= 30",
                "default_ssim_vs_exact": ">= 0.9",
                "default_speedup_vs_exact": ">= 100",
            },
        },
    )
