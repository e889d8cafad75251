"""Shared fixtures. The numpy tier needs only numpy and the native wheel; tests
marked `bpy` import Blender's module."""

import atexit
import importlib
import os
import shutil
import sys
import tempfile
from pathlib import Path

import pytest
from hypothesis import settings

# CI runs the property tests on a fixed sequence of examples (no flaky landings);
# elsewhere hypothesis explores new ones each run and remembers what failed.
settings.register_profile("ci", derandomize=True, database=None)
if os.environ.get("CI"):
    settings.load_profile("ci")

# Before bpy is first imported: nothing a test does reaches the user's Blender config.
if "BLENDER_USER_RESOURCES" not in os.environ:
    os.environ["BLENDER_USER_RESOURCES"] = tempfile.mkdtemp(prefix="satf-blender-user-")
    atexit.register(shutil.rmtree, os.environ["BLENDER_USER_RESOURCES"], ignore_errors=True)

ROOT = Path(__file__).resolve().parent.parent
SHARED_DATA = ROOT.parent / "shared" / "data"


@pytest.fixture(scope="session")
def small_params():
    from hrir import db

    return db.DBParams(samples=40, view_bins=6, light_bins=5, pixels=12, grid=10)


@pytest.fixture(scope="session")
def small_db(small_params):
    from hrir import db

    return db.build(small_params, threads=2)


@pytest.fixture(scope="session")
def online_db():
    """The DB those tests look up (8 x 8 angle bins, 6 pixels)."""
    from hrir import db

    return db.build(db.DBParams(samples=120, view_bins=8, light_bins=8, pixels=6, grid=8))


@pytest.fixture(scope="session")
def frame_groom():
    """A small groom's shells and the draft DB, the native frame's tests' common
    scene: (groom, shells, db, centre, size, a three-quarter camera). Its 80
    strands stand in for a head's thousands: ten times a hair's width, so that
    the shells, as opaque as their strands (hrir.coverage), are seen."""
    import numpy as np

    from hrir import cluster, db, shells, synthetic
    from hrir.scene import Camera

    g = synthetic.scalp_groom(80, 12, radius=4e-4)
    out = shells.build(cluster.build(g, clusters=4), layers=3, sections=9, sectors=6)
    lo, hi = g.bounds()
    centre, size = (lo + hi) / 2, float(np.linalg.norm(hi - lo))
    camera = Camera.look_at(centre + np.array([0.3 * size, -2.0 * size, 0.4 * size]), centre, width=36, height=30)
    return g, out, db.build(db.PRESETS["draft"]), centre, size, camera


@pytest.fixture(scope="module")
def addon(tmp_path_factory):
    """The repository imported as the package `satf_hair` and registered (bpy tier)."""
    pytest.importorskip("bpy")
    parent = tmp_path_factory.mktemp("addon")
    (parent / "satf_hair").symlink_to(ROOT, target_is_directory=True)
    sys.path.insert(0, str(parent))
    module = importlib.import_module("satf_hair")
    module.register()
    yield module
    module.unregister()
    sys.path.remove(str(parent))


@pytest.fixture
def fresh_file(addon):
    """An empty factory-startup file for every bpy test."""
    import bpy

    bpy.ops.wm.read_homefile(app_template="")
    yield
