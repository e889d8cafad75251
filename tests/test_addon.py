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
from hrir import shading_settings  # noqa: E402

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


def test_the_groom_settings_are_the_declared_ones(addon):
    """Each declared shading setting (hrir/shading_settings.py) is a property
    of Object.satf with its label, description, default, range and choices."""
    props = bpy.types.Object.bl_rna.properties["satf"].fixed_type.properties
    for s in shading_settings.SETTINGS:
        p = props[s.name]
        assert (p.name, p.description) == (s.label, s.description)
        if s.choices:
            assert p.default == s.default
            assert [(i.identifier, i.name, i.description) for i in p.enum_items] == list(s.choices)
        else:
            assert p.default == pytest.approx(s.default) and p.soft_max == pytest.approx(s.soft_max)
            assert p.hard_min == s.minimum and p.unit == "NONE"


def test_the_effect_toggles_are_the_declared_ones(addon):
    """Each declared toggle (hrir.shading_settings.TOGGLES) is a property of
    Object.satf with its label, description, default and choices, and
    hrir.effects.Toggles is read from them with the same defaults."""
    import dataclasses

    from hrir import effects

    props = bpy.types.Object.bl_rna.properties["satf"].fixed_type.properties
    for t in shading_settings.TOGGLES:
        p = props[t.prop_name]
        assert (p.name, p.description, p.default) == (t.label, t.description, t.default)
        if t.choices:
            assert [(i.identifier, i.name, i.description) for i in p.enum_items] == list(t.choices)
    fields = dataclasses.fields(effects.Toggles)
    assert [(f.name, f.default) for f in fields] == [(t.name, t.default) for t in shading_settings.TOGGLES]
    obj = bpy.data.objects.new("Toggled", bpy.data.hair_curves.new("Toggled"))
    obj.satf.use_shadows, obj.satf.global_shadows = False, "off"
    assert effects.Toggles.of(obj.satf) == effects.Toggles(shadows=False, global_shadows="off")


INSTALL = """
import bpy, json, sys
zip_path, = sys.argv[1:]
result = bpy.ops.extensions.package_install_files(filepath=zip_path, repo="user_default", enable_on_install=True)
enabled = "bl_ext.user_default.satf_hair" in bpy.context.preferences.addons
bpy.context.scene.satf.db_samples = 16
built = bpy.ops.satf.build_database()
db_path = bpy.context.scene.satf.db_path
import importlib
native = importlib.import_module("bl_ext.user_default.satf_hair.hrir.native")
# shells on a small groom: this Blender's mesh attributes (corners, UV map, custom normals) as written
synthetic = importlib.import_module("bl_ext.user_default.satf_hair.hrir.synthetic")
curves = importlib.import_module("bl_ext.user_default.satf_hair.operators.adapters.curves")
hair = curves.object_from_groom(bpy.context, synthetic.scalp_groom(60, 8, seed=3))
shells = sorted(bpy.ops.satf.build_clusters())
meshes = [o.data for o in hair.satf.shells_collection.objects]
def shells_ok(meshes):
    return bool(meshes) and all(m.has_custom_normals and m.uv_layers.get("UVMap") is not None
                                and len(m.loops) == 4 * len(m.polygons) for m in meshes)
meshes_ok = shells_ok(meshes)
# built again with fewer layers: the same meshes filled again (clear_geometry, the attributes anew)
faces = {m.name: len(m.polygons) for m in meshes}
hair.satf.layers = 2
bpy.context.view_layer.objects.active = hair
shells += sorted(bpy.ops.satf.build_clusters())
again = {o.data.name: o.data for o in hair.satf.shells_collection.objects}
meshes_ok = meshes_ok and shells_ok(list(again.values())) and set(again) == set(faces)
meshes_ok = meshes_ok and all(len(m.polygons) < faces[name] for name, m in again.items())
import glob, os
wheel_lib = glob.glob(os.path.join(os.environ["BLENDER_USER_RESOURCES"],
                      "extensions/.local/lib/python3.*/site-packages/satf_hair_native/libsatf_hrirdb.so"))
import addon_utils
addon_utils.disable("bl_ext.user_default.satf_hair", default_set=True, handle_error=None)
print("RESULT", json.dumps({"install": sorted(result), "enabled": enabled, "built": sorted(built),
      "shells": shells, "meshes_ok": meshes_ok, "db": db_path, "wheel_lib": wheel_lib, "native": native.AVAILABLE,
      "python": sys.version[:4],
      "blender": bpy.app.version_string,
      "disabled": "bl_ext.user_default.satf_hair" not in bpy.context.preferences.addons}))
"""

PLATFORM_WHEELS = {
    "linux_x64": "manylinux_2_17_x86_64",
    "linux_arm64": "manylinux_2_17_aarch64",
    "windows_x64": "win_amd64",
    "macos_arm64": "macosx_11_0_arm64",
    "macos_x64": "macosx_10_13_x86_64",
}


def blender_pythons():
    """This venv's Python (bpy 5.0.1), the 3.13 venv's (bpy 5.2.3) and the 4.2 venv's (bpy 4.2.0,
    the manifest's blender_version_min) where `make` made them."""
    found = [pytest.param(sys.executable, id="bpy-5.0.1")]
    for venv, version in ((".venv313", "5.2.3"), (".venv42", "4.2.0")):
        other = ROOT / venv / "bin" / "python"
        marks = [] if other.is_file() else [pytest.mark.skip(reason=f"no {venv} (make {venv}/.stamp)")]
        found.append(pytest.param(str(other), id=f"bpy-{version}", marks=marks))
    return found


@pytest.fixture(scope="module")
def platform_zips(tmp_path_factory):
    """Blender's tool validates the source and builds one zip a platform."""
    tool = next(
        Path(importlib.util.find_spec("bpy").origin).parent.glob("*/scripts/addons_core/bl_pkg/cli/blender_ext.py")
    )
    run = [sys.executable, str(tool)]
    subprocess.run([*run, "validate", str(ROOT)], check=True, capture_output=True)
    out = tmp_path_factory.mktemp("zip")
    subprocess.run(
        [*run, "build", "--source-dir", str(ROOT), "--output-dir", str(out), "--split-platforms"],
        check=True,
        capture_output=True,
    )
    zips = {z.stem.split("-")[-1]: z for z in out.glob("satf_hair-*.zip")}
    for z in zips.values():
        subprocess.run([*run, "validate", str(z)], check=True, capture_output=True)
    return zips


@pytest.mark.slow
def test_one_zip_a_platform_each_with_its_own_wheel(platform_zips):
    import zipfile

    assert sorted(platform_zips) == sorted(PLATFORM_WHEELS)
    for platform, z in platform_zips.items():
        wheels = [n for n in zipfile.ZipFile(z).namelist() if n.endswith(".whl")]
        assert len(wheels) == 1 and wheels[0].endswith(f"-py3-none-{PLATFORM_WHEELS[platform]}.whl"), (z, wheels)


@pytest.mark.slow
@pytest.mark.parametrize("python", blender_pythons())
def test_linux_zip_installs_and_enables(platform_zips, tmp_path, python):
    user = tmp_path / "user"
    proc = subprocess.run(
        [python, "-c", INSTALL, str(platform_zips["linux_x64"])],
        capture_output=True,
        text=True,
        env={"BLENDER_USER_RESOURCES": str(user), "PATH": "/usr/bin:/bin"},
        timeout=300,
    )
    line = next((x for x in proc.stdout.splitlines() if x.startswith("RESULT ")), None)
    assert line, proc.stdout + proc.stderr
    result = json.loads(line[7:])
    assert result == {
        **result,
        "install": ["FINISHED"],
        "enabled": True,
        "built": ["FINISHED"],
        "shells": ["FINISHED", "FINISHED"],  # built and built again, its meshes as this Blender takes them
        "meshes_ok": True,
        "disabled": True,
    }
    assert result["db"].startswith(str(user))
    # Blender installed the native wheel shipped inside the zip, and the add-on runs on it
    assert len(result["wheel_lib"]) == 1 and result["native"] is True


BLOCKED = """
import bpy, json, sys, addon_utils, importlib
addon_utils.enable("bl_ext.user_default.satf_hair", default_set=True, handle_error=None)
enabled = "bl_ext.user_default.satf_hair" in bpy.context.preferences.addons
native = importlib.import_module("bl_ext.user_default.satf_hair.hrir.native")
bpy.context.scene.satf.db_samples = 16
built = bpy.ops.satf.build_database()
print("RESULT", json.dumps({"enabled": enabled, "native": native.AVAILABLE, "problem": native.PROBLEM,
      "built": sorted(built), "db": bpy.context.scene.satf.db_path}))
"""


@pytest.mark.slow
def test_an_installed_library_that_cannot_load_leaves_the_numpy_fallback(platform_zips, tmp_path):
    """A blocked or damaged binary (a virus scanner's quarantine, a truncated download): the
    extension still enables, says why, and builds its DB on numpy."""
    user = tmp_path / "user"
    env = {"BLENDER_USER_RESOURCES": str(user), "PATH": "/usr/bin:/bin"}
    subprocess.run([sys.executable, "-c", INSTALL, str(platform_zips["linux_x64"])], env=env, check=True,
                   capture_output=True, timeout=300)  # fmt: skip
    # the installed extension's own wheel, its library damaged: Blender unpacks it again on enable
    import zipfile

    (wheel,) = user.glob("extensions/user_default/satf_hair/wheels/*.whl")
    with zipfile.ZipFile(wheel) as z:
        members = {n: z.read(n) for n in z.namelist()}
    with zipfile.ZipFile(wheel, "w") as z:
        for name, data in members.items():
            z.writestr(name, b"\x7fELF damaged" if name.endswith("libsatf_hrirdb.so") else data)
    proc = subprocess.run([sys.executable, "-c", BLOCKED], capture_output=True, text=True, env=env, timeout=300)
    line = next((x for x in proc.stdout.splitlines() if x.startswith("RESULT ")), None)
    assert line, proc.stdout + proc.stderr
    result = json.loads(line[7:])
    assert result["enabled"] and result["native"] is False and result["built"] == ["FINISHED"], result
    assert "libsatf_hrirdb.so" in result["problem"] and "cannot be opened" in result["problem"]
    assert proc.stdout.count("native library not available") == 1
    assert Path(result["db"]).is_file()
