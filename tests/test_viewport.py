"""bpy tier: the maps follow a viewport's view (operators/viewport.py), driven
headless through its entry point with view and projection matrices: a view
that is not the camera's remakes the maps for it, renders use the render
camera, and odd views (1-pixel regions, a view inside the hair) stay finite."""

import math

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

from hrir import synthetic  # noqa: E402

pytestmark = [pytest.mark.bpy, pytest.mark.usefixtures("fresh_file")]


def perspective(fov: float, aspect: float = 1.0, near: float = 0.01, far: float = 100.0) -> np.ndarray:
    f = 1.0 / math.tan(0.5 * fov)
    return np.array(
        [
            [f / aspect, 0, 0, 0],
            [0, f, 0, 0],
            [0, 0, (far + near) / (near - far), 2 * far * near / (near - far)],
            [0, 0, -1, 0],
        ]
    )


def view_matrix(eye, target):
    from mathutils import Matrix, Vector

    eye, target = Vector(eye), Vector(target)
    pose = Matrix.Translation(eye) @ (target - eye).to_track_quat("-Z", "Y").to_matrix().to_4x4()
    return np.array(pose.inverted())


@pytest.fixture
def groom(addon):
    from satf_hair.operators.curves import object_from_groom

    obj = object_from_groom(bpy.context, synthetic.scalp_groom(150, 10, seed=4))
    scene = bpy.context.scene
    scene.camera.location = (0.0, -1.2, 0.1)
    scene.camera.rotation_euler = (1.5, 0.0, 0.0)
    bpy.context.view_layer.update()
    assert bpy.ops.satf.build_clusters() == {"FINISHED"}
    return obj


def test_a_view_is_read_from_its_matrices():
    from satf_hair.operators import scene_read

    cam = scene_read.camera_of_view(view_matrix((1.0, 2.0, 3.0), (0, 0, 0)), perspective(math.radians(50)), 64, 48)
    np.testing.assert_allclose(cam.position, [1.0, 2.0, 3.0], atol=1e-5)
    np.testing.assert_allclose(cam.forward, -np.array([1.0, 2.0, 3.0]) / math.sqrt(14), atol=1e-5)
    assert cam.fov == pytest.approx(math.radians(50)) and (cam.width, cam.height) == (64, 48)
    ortho = np.diag([0.5, 0.5, -0.1, 1.0])
    cam = scene_read.camera_of_view(view_matrix((0, -5, 0), (0, 0, 0)), ortho, 1, 1)  # a 1-pixel region
    assert cam.ortho_scale == pytest.approx(4.0) and cam.width == cam.height == 1
    with pytest.raises(ValueError, match="not usable"):
        scene_read.camera_of_view(np.zeros((4, 4)), ortho, 10, 10)


def test_the_maps_follow_the_view_and_renders_use_the_camera(addon, groom):
    from satf_hair.operators import online, session, viewport

    scene = bpy.context.scene
    st = session.state_of(groom)
    made = st.updates
    side = view_matrix((1.3, 0.0, 0.1), (0.0, 0.0, 0.05))
    assert viewport.follow(scene, side, perspective(math.radians(40)), 80, 60) == 1
    assert st.updates == made + 1
    assert not online.refresh(scene, groom)  # nothing changed since: the view is kept
    assert viewport.follow(scene, side, perspective(math.radians(40)), 80, 60) == 0  # the same view: no work
    addon.operators.handlers.on_render_pre(scene)  # a render: the camera's maps
    assert session.rendering() and st.updates == made + 2
    addon.operators.handlers.on_render_done(scene)
    assert viewport.follow(scene, side, perspective(math.radians(40)), 80, 60) == 1  # the view's maps again
    assert viewport.follow(scene, None, None, 0, 0) == 1  # looking through the camera: its maps
    assert st.updates == made + 4


def test_odd_views_give_finite_maps(addon, groom):
    """A view inside the hair and one along a cluster's axis: finite maps, no error."""
    from satf_hair.operators import session, viewport

    scene = bpy.context.scene
    st = session.state_of(groom)
    for eye, target in (((0.0, 0.0, 0.05), (0.0, 1.0, 0.05)), ((0.0, 0.0, 2.0), (0.0, 0.0, 0.0))):
        viewport.follow(scene, view_matrix(eye, target), perspective(math.radians(60)), 1, 1)
        img = bpy.data.images[session.image_names(groom.satf.groom_key)[1]]
        px = np.empty(len(img.pixels), np.float32)
        img.pixels.foreach_get(px)
        assert np.isfinite(px).all() and session.problem_of(groom) is None
    assert st.updates >= 2
    viewport.follow(scene, None, None, 0, 0)


def test_a_moving_view_gets_coarser_maps_made_finer_at_rest(addon, groom):
    """While the view moves (it differs from the last look's) every cluster's records are at the
    coarsest level, filling the rows of the meshes shown (none changes); the first look at rest
    makes the maps at their own levels."""
    from satf_hair.hrir import satf
    from satf_hair.operators import session, viewport

    scene = bpy.context.scene
    st = session.state_of(groom)
    proj = perspective(math.radians(40))
    here, there = (view_matrix(eye, (0.0, 0.0, 0.05)) for eye in ((1.3, 0.0, 0.1), (1.2, 0.4, 0.2)))
    viewport._LAST_LOOK[0] = None
    assert not viewport.moved((here, proj, 800, 600))  # the first look: at rest
    assert viewport.moved((there, proj, 800, 600)) and not viewport.moved((there, proj, 800, 600))
    assert viewport.moved((there, proj, 640, 600)) and not viewport.moved(None)  # resized; the camera again
    far = view_matrix((40.0, 0.0, 0.1), (0.0, 0.0, 0.05))  # every cluster small: its coarsest level
    assert viewport.follow(scene, far, proj, 80, 60) == 1
    assert (st.levels == satf.LEVELS - 1).all()
    meshes = {o.name: o.data.name for o in groom.satf.shells_collection.objects}
    assert viewport.follow(scene, there, proj, 800, 600, moving=True) == 1
    assert st.coarse and (st.levels == satf.LEVELS - 1).all()  # the meshes shown, kept
    assert {o.name: o.data.name for o in groom.satf.shells_collection.objects} == meshes
    assert viewport.follow(scene, there, proj, 800, 600) == 1  # at rest: made again at its own levels
    assert not st.coarse and (st.levels < satf.LEVELS - 1).any()
    at_rest = st.levels.copy()
    meshes = {o.name: o.data.name for o in groom.satf.shells_collection.objects}
    assert viewport.follow(scene, here, proj, 800, 600, moving=True) == 1  # moving from there: its meshes
    assert st.coarse and (st.levels < satf.LEVELS - 1).any() and (st.levels == at_rest).all()
    assert {o.name: o.data.name for o in groom.satf.shells_collection.objects} == meshes
    assert viewport.follow(scene, here, proj, 800, 600) == 1 and not st.coarse
    assert viewport.follow(scene, here, proj, 800, 600) == 0  # nothing changed since
    groom.satf.coarse_while_moving = False  # the artist's choice: full maps while moving too
    assert viewport.follow(scene, there, proj, 800, 600, moving=True) == 1 and not st.coarse
    viewport.follow(scene, None, None, 0, 0)
