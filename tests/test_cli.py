"""bpy tier: the command line (`python -m satf_hair`) in a subprocess on a small
.blend made here: frames written, progress printed, exit codes, the .blend
left as it was."""

import hashlib
import os
import subprocess
import sys
from pathlib import Path

import pytest

bpy = pytest.importorskip("bpy")

from hrir import synthetic  # noqa: E402


def object_from_groom(context, g):
    """The extension's own Curves writer (the addon fixture made `satf_hair` importable)."""
    from satf_hair.operators.curves import object_from_groom as make

    return make(context, g)


pytestmark = [pytest.mark.bpy, pytest.mark.slow, pytest.mark.usefixtures("fresh_file")]
ROOT = Path(__file__).resolve().parent.parent


def run(args, tmp_path, timeout=600):
    pkg = tmp_path / "pkg"
    if not pkg.exists():
        pkg.mkdir()
        (pkg / "satf_hair").symlink_to(ROOT, target_is_directory=True)
    env = {**os.environ, "PYTHONPATH": str(pkg), "BLENDER_USER_RESOURCES": os.environ["BLENDER_USER_RESOURCES"]}
    return subprocess.run(
        [sys.executable, "-m", "satf_hair", *args],
        capture_output=True,
        text=True,
        env=env,
        timeout=timeout,
        cwd=tmp_path,
    )


@pytest.fixture
def small_blend(addon, tmp_path):
    g = synthetic.scalp_groom(120, 8, seed=5)
    object_from_groom(bpy.context, g)
    scene = bpy.context.scene
    scene.camera.location = (0.0, -1.2, 0.1)
    scene.camera.rotation_euler = (1.5, 0.0, 0.0)
    scene.render.engine = "CYCLES"  # seconds a frame on the CPU; EEVEE is tested in test_render
    scene.cycles.samples = 2
    scene.render.resolution_x = scene.render.resolution_y = 32
    scene.frame_start, scene.frame_end = 1, 2
    assert bpy.ops.satf.build_clusters() == {"FINISHED"}
    path = tmp_path / "scene.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    return path


def digest(path):
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def test_render_writes_every_frame_and_leaves_the_blend_alone(small_blend, tmp_path):
    before = digest(small_blend)
    proc = run(
        ["render", str(small_blend), "--frames", "1-2", "--output", str(tmp_path / "out" / "f_####.png")], tmp_path
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert (tmp_path / "out" / "f_0001.png").exists() and (tmp_path / "out" / "f_0002.png").exists()
    assert "[1/2] frame 1 ->" in proc.stdout and "[2/2] frame 2 ->" in proc.stdout
    assert "maps kept (nothing moved)" in proc.stdout  # frame 2 of a static scene
    assert digest(small_blend) == before


def test_render_fails_with_a_message(small_blend, tmp_path):
    proc = run(["render", str(tmp_path / "missing.blend"), "--output", "x.png"], tmp_path)
    assert proc.returncode == 1 and "no such .blend file" in proc.stderr
    proc = run(["render", str(small_blend), "--frames", "5-1", "--output", "x.png"], tmp_path)
    assert proc.returncode == 1 and "runs backwards" in proc.stderr


def test_bake_db_caches_a_preset(tmp_path):
    proc = run(["bake-db", "--preset", "draft"], tmp_path)
    assert proc.returncode == 0, proc.stderr[-2000:]
    line = proc.stdout.strip().splitlines()[-1]
    assert line.startswith("preset 'draft': ") and Path(line.split(": ", 1)[1].split(" (")[0]).exists()
    proc = run(["bake-db", "--preset", "ultra"], tmp_path)
    assert proc.returncode == 1 and "unknown DB preset 'ultra'" in proc.stderr


def test_frames_and_output_patterns():
    from satf_hair.operators import batch  # the package the addon fixture imported

    assert batch.parse_frames("1-3,7,9-10") == [1, 2, 3, 7, 9, 10]
    assert str(batch.output_path("out/####.png", 7)) == "out/0007.png"
    assert str(batch.output_path("out/shot.png", 12)) == "out/shot0012.png"
    with pytest.raises(batch.BatchError, match="expected a frame"):
        batch.parse_frames("a-b")
