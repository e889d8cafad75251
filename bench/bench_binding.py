"""binding: today's ctypes binding of the Zig-built library against the CPython
(abi3) binding it replaced, gcc-built from the commit before the change, in
one process on the same inputs: per-call overhead (one-element look-ups),
the `lookup`, `db_build`, `online` (paper scale) and `frame` work through
each, and the DB file's save and load (the new platform layer)."""

import importlib.machinery
import importlib.util
import subprocess
import sys
import sysconfig
import tempfile
from pathlib import Path

import common
import numpy as np

from hrir import cluster, composite, lighting, native, satf, shells, synthetic
from hrir import db as hrir_db
from hrir.scene import Camera, Light

BASELINE = "abed3b3"  # the last commit with native/binding/_hrirdb.c
ROOT = Path(__file__).resolve().parent.parent
RUNS = 7


def baseline_module():
    """The old CPython binding, built from git as its setup.py built it."""
    out = ROOT / "build" / "baseline" / BASELINE
    so = out / "_hrirdb.abi3.so"
    if not so.is_file():
        src = out / "src"
        src.mkdir(parents=True, exist_ok=True)
        git = ["git", "-C", str(ROOT), "archive", BASELINE, "native"]
        archive = subprocess.run(git, capture_output=True, check=True)
        subprocess.run(["tar", "-x", "-C", str(src)], input=archive.stdout, check=True)
        n = src / "native"
        sources = [str(n / "binding" / "_hrirdb.c"), *map(str, sorted((n / "src").glob("*.c")))]
        cmd = ["cc", "-shared", "-fPIC", "-std=c11", "-O3", "-fno-math-errno", "-DPy_LIMITED_API=0x030B0000"]
        cmd += [f"-I{sysconfig.get_paths()['include']}", f"-I{n / 'src'}", *sources, "-lm", "-lpthread", "-o", str(so)]
        subprocess.run(cmd, check=True)
    loader = importlib.machinery.ExtensionFileLoader("baseline._hrirdb", str(so))
    spec = importlib.util.spec_from_file_location("baseline._hrirdb", so, loader=loader)
    module = importlib.util.module_from_spec(spec)
    loader.exec_module(module)
    return module


def captured(fn_name, call):
    """The arguments hrir.native.<fn_name> got during call()."""
    got = {}
    real = getattr(native, fn_name)

    def record(*args, **named):
        got.setdefault("args", (args, named))
        return real(*args, **named)

    setattr(native, fn_name, record)
    try:
        call()
    finally:
        setattr(native, fn_name, real)
    return got["args"]


def main():
    old = baseline_module()
    new = native.ext
    params = hrir_db.DBParams().as_dict()
    dbs = {"ctypes": new.build(params), "abi3": old.build(params)}
    assert dbs["ctypes"].info()["checksum"] == dbs["abi3"].info()["checksum"]
    mods = {"ctypes": new, "abi3": old}
    pixels = params["pixels"]
    rng = np.random.default_rng(0)

    def lookup_args(n):
        tau = np.column_stack([rng.uniform(0, 1, n), rng.random(n), rng.random(n)]).astype(np.float32)
        phi = rng.uniform(0, 2 * np.pi, (2, n)).astype(np.float32)
        return tau, phi[0].copy(), phi[1].copy(), np.empty((n, pixels), np.float32), np.empty((n, pixels), np.float32)

    one, many = lookup_args(1), lookup_args(100_000)
    ids, w = np.empty((1, 4), np.int64), np.empty((1, 4), np.float64)

    # the paper-scale update (bench online's) and a study frame, their arguments captured once
    groom = synthetic.scalp_groom(21000, 32)
    out = shells.build(cluster.build(groom, clusters=40), sections=32)
    wrapped = hrir_db.HRIRDB(dbs["ctypes"])
    builder = satf.MapBuilder(out, wrapped)
    camera = Camera.look_at([0.6, -0.6, 0.2], [0.0, 0.0, 0.0])
    key = Light("SUN", direction=[-0.3, 0.5, -1.0], name="Key")
    (_db_arg,), named = captured("update", lambda: builder.update(camera, [key]))
    maps = builder.update(camera, [key])
    small = Camera.look_at([0.6, -0.6, 0.2], [0.0, 0.0, 0.0], width=112, height=112)
    fargs, fnamed = captured("frame", lambda: composite.render(out, maps, small, [key], look=lighting.Appearance()))

    def frame_through(m):
        camera_, sizes, look, mesh, maps_, lights, out_ = fargs[:7]
        m.frame(camera_, sizes, look, *mesh, *maps_, lights, out_, *fargs[7:], *fnamed.values())

    tmp = Path(tempfile.mkdtemp())
    variants = {}
    for name in ("ctypes", "abi3"):
        d, m = dbs[name], mods[name]
        variants |= {
            f"{name}_nearest_1": lambda d=d: [d.nearest(one[0], ids[:, 0].copy()) for _ in range(1000)],
            f"{name}_neighbours_1": lambda d=d: [d.neighbours(one[0], ids, w) for _ in range(1000)],
            f"{name}_lookup_blend_100k": lambda d=d: d.lookup(*many, 1, 0),
            f"{name}_db_build": lambda m=m: m.build(params),
            f"{name}_update_paper": lambda d=d: d.update(**named),
            f"{name}_frame_112": lambda m=m: frame_through(m),
            f"{name}_save_load": lambda d=d, m=m: (d.save(str(tmp / "x.hrirdb")), m.load(str(tmp / "x.hrirdb"))),
        }
    t = common.interleaved(RUNS, **variants)
    figures = {}
    for what in ("nearest_1", "neighbours_1"):
        for name in ("ctypes", "abi3"):
            figures[f"{what}_us_{name}"] = t[f"{name}_{what}"] * 1e3  # 1000 calls: ms -> us a call
        figures[f"{what}_overhead_us"] = figures[f"{what}_us_ctypes"] - figures[f"{what}_us_abi3"]
    for what in ("lookup_blend_100k", "db_build", "update_paper", "frame_112", "save_load"):
        for name in ("ctypes", "abi3"):
            figures[f"{what}_ms_{name}"] = t[f"{name}_{what}"] * 1e3
        figures[f"{what}_ratio"] = t[f"ctypes_{what}"] / t[f"abi3_{what}"]
    common.write(
        "binding",
        {
            "baseline": f"{BASELINE}: native/binding/_hrirdb.c, cc -O3 (gcc)",
            "now": "satf_hair_native/_hrirdb.py (ctypes) over native/build.py's linux-x64 library (zig cc -O3)",
            "runs": RUNS,
            "calls_per_run_of_the_one_element_calls": 1000,
            "db": "default DBParams",
            "update": "bench online's paper scale: scalp_groom(21000, 32), 40 clusters, 32 sections, one sun",
            "frame": "that groom at 112², 1 sample, one sun",
            "python": sys.version.split()[0],
        },
        figures,
        {"targets": {"*_ratio": "within 0.9..1.1 (issue 15: every figure within ±10 % of today's)"}},
    )


if __name__ == "__main__":
    main()
