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
