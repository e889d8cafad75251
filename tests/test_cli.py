"""bpy tier: the command line (`python -m satf_hair`) in a subprocess on a small
.blend made here: frames written, progress printed, exit codes, the .blend
left as it was."""

import hashlib
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

bpy = pytest.importorskip("bpy")

from hrir import synthetic  # noqa: E402


def object_from_groom(context, g):
    """The extension's own Curves writer (the addon fixture made `satf_hair` importable)."""
    from satf_hair.operators.adapters.curves import object_from_groom as make

    return make(context, g)


pytestmark = [pytest.mark.bpy, pytest.mark.slow, pytest.mark.usefixtures("fresh_file")]
ROOT = Path(__file__).resolve().parent.parent


def command(args, tmp_path, **env):
    """argv, environment and folder of `python -m satf_hair ARGS` on the repository."""
    pkg = tmp_path / "pkg"
    if not pkg.exists():
        pkg.mkdir()
        (pkg / "satf_hair").symlink_to(ROOT, target_is_directory=True)
    env = {
        **os.environ,
        "PYTHONPATH": str(pkg),
        "BLENDER_USER_RESOURCES": os.environ["BLENDER_USER_RESOURCES"],
        **env,
    }
    return {"args": [sys.executable, "-m", "satf_hair", *args], "env": env, "cwd": tmp_path}


def run(args, tmp_path, timeout=600, **env):
    return subprocess.run(**command(args, tmp_path, **env), capture_output=True, text=True, timeout=timeout)


def interrupted(args, tmp_path, after: str, sig=signal.SIGINT):
    """`python -m satf_hair ARGS` sent `sig` once a line starting with `after` is
    printed: (exit status, stderr)."""
    proc = subprocess.Popen(**command(args, tmp_path), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    for line in proc.stdout:
        if line.startswith(after):
            break
    proc.send_signal(sig)
    _, stderr = proc.communicate(timeout=300)
    return proc.returncode, stderr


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


def test_frames_and_output_patterns(tmp_path):
    from satf_hair.operators.jobs import batch  # the package the addon fixture imported

    assert batch.parse_frames("1-3,7,9-10") == [1, 2, 3, 7, 9, 10]
    assert str(batch.output_path("out/####.png", 7)) == "out/0007.png"
    assert str(batch.output_path("out/shot.png", 12)) == "out/shot0012.png"
    # a '#' in a folder name is part of the name; the file name's last run is the frame
    assert str(batch.output_path("take#2/f_##.png", 7)) == "take#2/f_07.png"
    assert str(batch.output_path("take#2/f.png", 7)) == "take#2/f0007.png"
    # a folder gets the frame as its file name, not DIR0001.png beside it
    assert batch.output_path(str(tmp_path), 3) == tmp_path / "0003.png"
    assert str(batch.output_path("frames/", 3, ".exr")) == "frames/0003.exr"
    assert str(batch.output_path("frames/f_####", 3, ".exr")) == "frames/f_0003.exr"
    with pytest.raises(batch.BatchError, match="expected a frame"):
        batch.parse_frames("a-b")
    with pytest.raises(batch.BatchError, match="more than 1,000,000 frames"):
        batch.parse_frames("1-1000001")
    with pytest.raises(batch.BatchError, match="more than 1,000,000 frames"):
        batch.parse_frames("1-600000,700000-1300000")
    assert len(batch.parse_frames("1-1000000")) == 1_000_000


def test_output_format_follows_the_extension_and_relative_paths_resolve(small_blend, tmp_path):
    """.jpg and .exr are written as JPEG and EXR (they were PNG data, then reported
    missing); '//' is the .blend's folder; no partial frame is left behind."""
    from OpenImageIO import ImageInput

    (tmp_path / "elsewhere").mkdir()  # the command runs away from the .blend
    proc = run(["render", str(small_blend), "--frames", "1", "--output", "//rel/f_####.jpg"], tmp_path / "elsewhere")
    assert proc.returncode == 0, proc.stderr[-2000:]
    jpg = small_blend.parent / "rel" / "f_0001.jpg"
    assert jpg.read_bytes()[:3] == b"\xff\xd8\xff" and "JPEG (from the .jpg extension)" in proc.stdout
    proc = run(["render", str(small_blend), "--frames", "2", "--output", str(tmp_path / "take#1" / "x.exr")], tmp_path)
    assert proc.returncode == 0, proc.stderr[-2000:]
    exr = tmp_path / "take#1" / "x0002.exr"
    image = ImageInput.open(str(exr))
    assert image is not None and image.format_name() == "openexr"
    image.close()
    assert not list(tmp_path.rglob(".*partial*")) and not list(small_blend.parent.rglob(".*partial*"))
    proc = run(["render", str(small_blend), "--frames", "1", "--output", str(tmp_path / "x.mov")], tmp_path)
    assert proc.returncode == 1 and "'.mov' is not an image format" in proc.stderr


@pytest.fixture
def slow_blend(small_blend, tmp_path):
    """The small scene with enough frames and samples to be interrupted mid-job."""
    bpy.ops.wm.open_mainfile(filepath=str(small_blend))
    scene = bpy.context.scene
    scene.frame_end = 40
    scene.cycles.samples = 64
    scene.render.resolution_x = scene.render.resolution_y = 96
    path = tmp_path / "slow.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    return path


@pytest.mark.parametrize(("sig", "code"), [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_a_signal_stops_the_render_at_a_frame_boundary(slow_blend, tmp_path, sig, code):
    """SIGINT / SIGTERM after the first frame: exit 128 + signal, every frame under its
    final name whole, no temporary left (before: every frame rendered, exit 0)."""
    out = tmp_path / "sig"
    args = ["render", str(slow_blend), "--output", str(out / "####.png")]
    returncode, stderr = interrupted(args, tmp_path, "[1/40]", sig)
    assert returncode == code, stderr[-2000:]
    assert f"{signal.Signals(sig).name}: stopped after" in stderr
    frames = sorted(out.iterdir())
    assert 1 <= len(frames) < 40 and all(f.name.endswith(".png") and not f.name.startswith(".") for f in frames)
    from OpenImageIO import ImageBuf

    for f in frames:  # whole images, not partial writes
        assert not ImageBuf(str(f)).has_error


def test_a_cache_that_cannot_be_written_is_named_and_the_render_goes_on(small_blend, tmp_path):
    """A cache folder that cannot hold the DB (read-only, a file in its way): the
    render says where and why once, keeps the DB in memory and renders; the
    output path, relative, is the working folder's."""
    blocked = tmp_path / "blocked"
    blocked.mkdir()
    (blocked / "satf_hair").write_text("a file where the cache folder would go")
    proc = run(
        ["render", str(small_blend), "--frames", "1", "--output", "x.png"],
        tmp_path,
        BLENDER_USER_RESOURCES=str(blocked),
    )
    assert proc.returncode == 0, proc.stderr
    said = [line for line in proc.stdout.splitlines() if "cannot write the HRIR-DB cache in" in line]
    assert len(said) == 1 and str(blocked / "satf_hair") in said[0] and "kept in memory" in said[0]
    assert (tmp_path / "x0001.png").is_file()
