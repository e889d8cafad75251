"""Second tier: the extension in the PyPI bpy module, driven as a user would."""

import importlib
import importlib.util
import json
import subprocess
import sys
from pathlib import Path

import pytest

bpy = pytest.importorskip("bpy")

from hrir import db as hrir_db  # noqa: E402

pytestmark = [pytest.mark.bpy, pytest.mark.usefixtures("fresh_file")]
ROOT = Path(__file__).resolve().parent.parent


def test_register_adds_and_unregister_removes_everything(addon):
    assert hasattr(bpy.types.Scene, "satf") and hasattr(bpy.ops.satf, "build_database")
    addon.unregister()
    assert not hasattr(bpy.types.Scene, "satf")
    assert "SATF_PT_database" not in dir(bpy.types)
    addon.register()  # registering again works: nothing was left behind
    assert bpy.context.scene.satf.db_samples == hrir_db.DBParams().samples


def test_build_operator_equals_the_direct_api(addon, tmp_path):
    scene = bpy.context.scene
    scene.satf.db_samples = 24
    scene.satf.db_angle_bins = 4
    assert bpy.ops.satf.build_database() == {"FINISHED"}
    made = hrir_db.load(scene.satf.db_path)
    direct = hrir_db.build(hrir_db.DBParams(samples=24, view_bins=4, light_bins=4))
    assert made.checksum == direct.checksum
    assert bpy.ops.satf.clear_cache() == {"FINISHED"}
    assert not Path(made.path).exists() and scene.satf.db_path == ""


def test_settings_survive_save_and_reload(addon, tmp_path):
    bpy.context.scene.satf.db_samples = 77
    bpy.context.scene.satf.db_pixels = 9
    path = tmp_path / "s.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    bpy.ops.wm.read_homefile(app_template="")
    assert bpy.context.scene.satf.db_samples != 77
    bpy.ops.wm.open_mainfile(filepath=str(path))
    assert bpy.context.scene.satf.db_samples == 77 and bpy.context.scene.satf.db_pixels == 9


INSTALL = """
import bpy, json, sys
zip_path, = sys.argv[1:]
result = bpy.ops.extensions.package_install_files(filepath=zip_path, repo="user_default", enable_on_install=True)
enabled = "bl_ext.user_default.satf_hair" in bpy.context.preferences.addons
bpy.context.scene.satf.db_samples = 16
built = bpy.ops.satf.build_database()
db_path = bpy.context.scene.satf.db_path
import glob, os
wheel_so = glob.glob(os.path.join(os.environ["BLENDER_USER_RESOURCES"],
                     "extensions/.local/lib/python3.*/site-packages/satf_hair_native/_hrirdb*.so"))
import addon_utils
addon_utils.disable("bl_ext.user_default.satf_hair", default_set=True, handle_error=None)
print("RESULT", json.dumps({"install": sorted(result), "enabled": enabled, "built": sorted(built),
      "db": db_path, "wheel_so": wheel_so,
      "disabled": "bl_ext.user_default.satf_hair" not in bpy.context.preferences.addons}))
"""


@pytest.mark.slow
def test_zip_from_blenders_extension_tool_installs_and_enables(tmp_path):
    tool = next(
        Path(importlib.util.find_spec("bpy").origin).parent.glob("*/scripts/addons_core/bl_pkg/cli/blender_ext.py")
    )
    run = [sys.executable, str(tool)]
    subprocess.run([*run, "validate", str(ROOT)], check=True, capture_output=True)
    out = tmp_path / "zip"
    out.mkdir()
    subprocess.run(
        [*run, "build", "--source-dir", str(ROOT), "--output-dir", str(out)], check=True, capture_output=True
    )
    (zip_path,) = out.glob("satf_hair-*.zip")
    user = tmp_path / "user"
    proc = subprocess.run(
        [sys.executable, "-c", INSTALL, str(zip_path)],
        capture_output=True,
        text=True,
        env={"BLENDER_USER_RESOURCES": str(user), "PATH": "/usr/bin:/bin"},
        timeout=300,
    )
    line = next((x for x in proc.stdout.splitlines() if x.startswith("RESULT ")), None)
    assert line, proc.stdout + proc.stderr
    result = json.loads(line[7:])
    assert result == {**result, "install": ["FINISHED"], "enabled": True, "built": ["FINISHED"], "disabled": True}
    assert result["db"].startswith(str(user))
    # Blender installed the native wheel shipped inside the zip
    assert len(result["wheel_so"]) == 1
