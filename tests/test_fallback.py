"""Without the native library: hrir/fallback.py gives the same DB, file and
look-ups as the native one (side by side here), and the whole pipeline runs on
it (SATF_HAIR_NATIVE=off, the main job end to end)."""

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from hrir import cluster, composite, fallback, native, satf, shells, synthetic
from hrir import db as hrir_db
from hrir.scene import Camera, Light

ROOT = Path(__file__).resolve().parent.parent
needs_native = pytest.mark.skipif(not native.AVAILABLE, reason="compares with the native library")
SMALL = {"samples": 40, "view_bins": 6, "light_bins": 5, "pixels": 12, "grid": 10}


def test_defaults_and_checks_are_the_native_ones():
    if native.AVAILABLE:
        assert fallback.default_params() == native.ext.default_params()
    for bad in ({"grid": 1}, {"samples": 0}, {"sigma_min": 0.0}, {"epsilon": 0.5000001}, {"smooth_ratio": np.nan},
                {"sigma_min": 0.2, "sigma_max": 0.1}, {"samples": 1 << 20, "view_bins": 720}, {"colour": 1},
                {"grid": 2.5}, {"seed": -1}):  # fmt: skip
        with pytest.raises(ValueError) as ours:
            fallback.check_params(bad)
        if native.AVAILABLE:
            with pytest.raises(ValueError) as theirs:
                native.ext.check_params(bad)
            assert str(ours.value) == str(theirs.value)


@needs_native
@pytest.mark.parametrize("params", [SMALL, {"samples": 3, "view_bins": 1, "light_bins": 1}, "draft"])
def test_the_db_is_the_native_one_bit_for_bit(params):
    p = hrir_db.PRESETS[params].as_dict() if params == "draft" else params
    assert fallback.build(p).info()["checksum"] == native.ext.build(p).info()["checksum"]


@needs_native
def test_files_cross_both_ways_and_bad_ones_are_refused_alike(tmp_path):
    ours, theirs = fallback.build(SMALL), native.ext.build(SMALL)
    ours.save(tmp_path / "ours.hrirdb")
    theirs.save(tmp_path / "theirs.hrirdb")
    assert (tmp_path / "ours.hrirdb").read_bytes() == (tmp_path / "theirs.hrirdb").read_bytes()
    assert native.ext.load(tmp_path / "ours.hrirdb").info() == {**ours.info(), "build_steps": 0}
    good = (tmp_path / "theirs.hrirdb").read_bytes()
    cases = {
        "truncated": good[:-1],
        "header": good[:100],
        "empty": b"",
        "extra": good + bytes(16),
        "payload": good[:-5] + bytes([good[-5] ^ 0x40]) + good[-4:],
        "magic": b"X" + good[1:],
        "version": good[:8] + b"\x02" + good[9:],
        "endian": good[:12] + good[12:16][::-1] + good[16:],
        "parameter": good[:40] + bytes([good[40] ^ 1]) + good[41:],
    }
    for name, data in cases.items():
        path = tmp_path / f"{name}.hrirdb"
        path.write_bytes(data)
        with pytest.raises(ValueError) as a:
            fallback.load(path)
        with pytest.raises(ValueError) as b:
            native.ext.load(path)
        assert a.value.args == b.value.args, name
    with pytest.raises(OSError, match="cannot open"):
        fallback.load(tmp_path / "missing.hrirdb")
    with pytest.raises(OSError, match="not a regular file"):
        fallback.load(tmp_path)


@needs_native
@pytest.mark.parametrize("params", [SMALL, {"samples": 3, "view_bins": 1, "light_bins": 4, "pixels": 5}])
def test_look_ups_are_the_native_ones(params, tmp_path):
    theirs = native.ext.build(params)
    theirs.save(tmp_path / "db.hrirdb")
    ours = fallback.load(tmp_path / "db.hrirdb")
    pixels = native.ext.check_params(params)["pixels"]
    rng = np.random.default_rng(3)
    n = 2000
    tau = np.column_stack([rng.uniform(0, 1, n), rng.random(n), rng.random(n)]).astype(np.float32)
    tau[:10] = tau[10]  # ties
    pv = rng.uniform(-40, 40, n).astype(np.float32)
    pl = np.concatenate([[0.0, 2 * np.pi, -2 * np.pi, 1e6], rng.uniform(0, 7, n - 4)]).astype(np.float32)
    for mode in (native.ext.LOOKUP_NEAREST, native.ext.LOOKUP_BLEND):
        got = [np.empty((n, pixels), np.float32) for _ in range(4)]
        ours.lookup(tau, pv, pl, got[0], got[1], mode)
        theirs.lookup(tau, pv, pl, got[2], got[3], mode)
        assert np.array_equal(got[0], got[2]) and np.array_equal(got[1], got[3]), mode
    ids = [np.empty((n, 4), np.int64) for _ in range(2)]
    w = [np.empty((n, 4)) for _ in range(2)]
    ours.neighbours(tau, ids[0], w[0])
    theirs.neighbours(tau, ids[1], w[1])
    assert np.array_equal(ids[0], ids[1]) and np.array_equal(w[0], w[1])
    near = [np.empty(n, np.int64) for _ in range(2)]
    ours.nearest(tau, near[0])
    theirs.nearest(tau, near[1])
    assert np.array_equal(*near)


def test_bad_queries_and_neighbours_are_refused_by_name():
    d = fallback.build({"samples": 5, "view_bins": 2, "light_bins": 2})
    e = np.empty((1, 16), np.float32)
    with pytest.raises(ValueError, match="tau holds NaN"):
        d.nearest(np.array([[np.nan, 0, 0]], np.float32), np.empty(1, np.int64))
    good = np.array([[0, 1, -1, -1]]), np.array([[0.5, 0.5, 0, 0]])
    one = np.zeros(1, np.float32)
    for ids, w, message in [
        (np.array([[7, -1, -1, -1]]), good[1], "neighbour 0 of query 0 is 7"),
        (np.array([[-1, 0, -1, -1]]), np.array([[0.0, 1, 0, 0]]), "neighbour 1"),
        (good[0], np.array([[1.5, 0, 0, 0]]), "weight 0 of query 0"),
        (np.array([[-1, -1, -1, -1]]), np.zeros((1, 4)), "no neighbour"),
    ]:
        with pytest.raises(ValueError, match=message):
            d.blend(ids, w, one, one, e, e.copy())


def test_a_cancelled_build_stops_and_a_raising_callback_propagates():
    with pytest.raises(fallback.Cancelled):
        fallback.build(SMALL, progress=lambda done, total: done >= 3)

    class Stop(Exception):
        pass

    def boom(done, total):
        raise Stop

    with pytest.raises(Stop):
        fallback.build(SMALL, progress=boom)


@needs_native
def test_the_numpy_update_on_the_fallback_db_is_the_native_update():
    g = synthetic.scalp_groom(300, 12)
    out = shells.build(cluster.build(g, clusters=6), layers=3, sections=9, sectors=6)
    params = hrir_db.PRESETS["draft"].as_dict()
    fast = satf.MapBuilder(out, hrir_db.HRIRDB(native.ext.build(params)), backend="native")
    slow = satf.MapBuilder(out, hrir_db.HRIRDB(fallback.build(params)), backend="numpy")
    lo, hi = g.bounds()
    camera = Camera.look_at((lo + hi) / 2 + np.array([0.5, -1.5, 0.3]), (lo + hi) / 2, width=64, height=64)
    sun = Light("SUN", direction=[-0.3, 0.5, -1.0])
    a, b = fast.update(camera, [sun]), slow.update(camera, [sun])
    assert np.array_equal(a.alpha, b.alpha) and np.array_equal(a.reflectance[0], b.reflectance[0])
    assert np.array_equal(a.shadow, b.shadow)


@needs_native
def test_without_the_library_the_session_renders_the_native_frame():
    """Issue 31 (8): what runs without the native library (the fallback's DB, the numpy update, the
    numpy compositor) renders the native path's frame at the session's settings: its maps into its
    images with culling and the level of detail on, bit for bit, at the default 64² view (every
    cluster at level 2) and nearer ones (levels 1 and 2, 0 and 1), and while the view moves
    (coarser records on the meshes shown); the frames within the compositors' own rounding."""
    g = synthetic.scalp_groom(300, 12, radius=4e-4)  # strands thick enough that the shells are seen
    out = shells.build(cluster.build(g, clusters=6), layers=3, sections=9, sectors=6)
    params = hrir_db.PRESETS["draft"].as_dict()
    fast = satf.MapBuilder(out, hrir_db.HRIRDB(native.ext.build(params)), backend="native")
    slow = satf.MapBuilder(out, hrir_db.HRIRDB(fallback.build(params)), backend="numpy")
    lo, hi = g.bounds()
    sun = Light("SUN", direction=[-0.3, 0.5, -1.0])
    images = [satf.Images.new(fast.height, fast.width) for _ in range(2)]
    seen = set()
    for distance, coarser in ((1.0, 0), (0.8, 0), (0.4, 0), (0.4, satf.MOVING_COARSER)):
        offset = distance * np.array([0.5, -1.5, 0.3])
        camera = Camera.look_at((lo + hi) / 2 + offset, (lo + hi) / 2, width=64, height=64)
        shown = fast.update(camera, [sun], lod=True).cluster_levels if coarser else None
        views = {"cull": True, "lod": True, "coarser": coarser, "shown": shown}
        a, b = (m.update(camera, [sun], into=i, **views) for m, i in zip((fast, slow), images, strict=True))
        assert (a.levels, a.lookups, a.uniform) == (b.levels, b.lookups, b.uniform)
        np.testing.assert_array_equal(a.cluster_levels, b.cluster_levels)
        assert np.array_equal(images[0].opacity, images[1].opacity)
        seen |= {int(n) for n in a.cluster_levels}
        theirs = composite.render(out, a, camera, [sun], native=True)
        ours = composite.render(out, b, camera, [sun], native=False)
        assert theirs[..., 3].max() > 0.1  # the groom is seen
        np.testing.assert_allclose(ours, theirs, rtol=0, atol=1e-5 * float(np.abs(theirs).max()))
    assert seen == {0, 1, 2}


@pytest.mark.slow
@pytest.mark.bpy
def test_the_main_job_runs_end_to_end_without_the_native_library(tmp_path):
    """`python -m satf_hair demo` with the native library off: registered, said once, rendered."""
    pytest.importorskip("bpy")
    env = dict(os.environ, SATF_HAIR_NATIVE="off", BLENDER_USER_RESOURCES=str(tmp_path / "user"))
    run = subprocess.run(
        [sys.executable, "-m", "satf_hair", "demo", "--output", str(tmp_path / "out")],
        capture_output=True,
        text=True,
        env=env,
        timeout=600,
        cwd=tmp_path,
    )
    log = run.stdout + run.stderr
    assert run.returncode == 0, log[-3000:]
    assert log.count("native library not available") == 1 and "running on numpy" in log
    import OpenImageIO as oiio

    image = oiio.ImageBuf(str(tmp_path / "out" / "demo-satf.png")).get_pixels(oiio.FLOAT)
    assert image is not None and np.isfinite(image).all() and image[..., :3].max() > 0.2
    (made,) = (tmp_path / "user").rglob("hrir-*.hrirdb")
    if native.AVAILABLE:  # the fallback's cache file is the one the native library would have built
        loaded = native.ext.load(made)
        assert loaded.info()["checksum"] == native.ext.build(loaded.params()).info()["checksum"]


@needs_native
def test_its_constants_are_the_native_headers():
    """The fallback repeats the headers' constants (it runs where the library is not): held equal here."""
    names = ["FORMAT_VERSION", "KMAX", "MAX_LIGHTS", "LOOKUP_NEAREST", "LOOKUP_BLEND", "PARAM_FIELDS"]
    names += [n for n in dir(native.ext) if n.startswith("STATUS_")]
    assert {n: getattr(fallback, n) for n in names} == {n: getattr(native.ext, n) for n in names}


def test_the_k_nearest_are_a_stable_sorts_first_k():
    rng = np.random.default_rng(5)
    d = rng.integers(0, 6, (500, 40)).astype(np.float64)  # many ties
    for k in (1, 3, 4, 40):
        assert np.array_equal(fallback._k_smallest(d, k), np.argsort(d, axis=1, kind="stable")[:, :k])
