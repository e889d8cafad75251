"""bpy tier: the batch renderer's checks of its frames and output folder
(operators/jobs/batch.py), made before any frame renders (issue 31)."""

import pytest

pytest.importorskip("bpy")
pytestmark = [pytest.mark.bpy, pytest.mark.usefixtures("fresh_file")]


def batch():
    from satf_hair.operators.jobs import batch as module  # the package the addon fixture imported

    return module


@pytest.fixture
def camera_blend(tmp_path):
    """The factory scene (a cube, a camera), saved: enough to reach the output checks."""
    import bpy

    path = tmp_path / "cube.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    return path


def test_repeated_frames_are_rendered_once_and_said(addon):
    said = []
    assert batch().checked_frames([1, 2, 3, 1, 5, 3], said.append) == [1, 2, 3, 5]
    assert said == ["frame(s) 1, 3 asked more than once: each is rendered once (4 frame(s))"]
    said.clear()
    assert batch().checked_frames([-3, 0, 7], said.append) == [-3, 0, 7] and not said  # negative frames hold


def test_frames_outside_blenders_range_are_refused_by_name(addon, tmp_path):
    """--frames 2000000 rendered Blender's clamped frame 1 048 574 as 2000000.png."""
    import bpy

    frame = bpy.types.Scene.bl_rna.properties["frame_current"]
    assert batch().FRAME_RANGE == (frame.hard_min, frame.hard_max) == (-1_048_574, 1_048_574)
    assert batch().checked_frames([-1_048_574, 1_048_574]) == [-1_048_574, 1_048_574]
    for frames in ([2_000_000], [1, 1_048_575], [-1_048_575]):
        with pytest.raises(batch().BatchError, match=f"frame {frames[-1]} is outside Blender's frame range"):
            batch().render(str(tmp_path / "any.blend"), frames, str(tmp_path / "out" / "####.png"))


def test_an_output_folder_that_cannot_be_written_is_named_before_any_render(addon, camera_blend, tmp_path):
    (tmp_path / "taken").write_text("a file where the output folder would go")
    with pytest.raises(batch().BatchError, match=r"cannot write frames in .*taken: it is not a folder"):
        batch().render(str(camera_blend), [1], str(tmp_path / "taken" / "####.png"))
    with pytest.raises(batch().BatchError, match=r"cannot write frames in .*taken/deeper: "):
        batch().render(str(camera_blend), [1], str(tmp_path / "taken" / "deeper" / "####.png"))
    assert not list(tmp_path.glob("*.png"))
