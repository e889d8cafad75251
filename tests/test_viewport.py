"""bpy tier: the maps follow a viewport's view (operators/live/viewport.py), driven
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
    from satf_hair.operators.adapters.curves import object_from_groom

    obj = object_from_groom(bpy.context, synthetic.scalp_groom(150, 10, seed=4))
    scene = bpy.context.scene
    scene.camera.location = (0.0, -1.2, 0.1)
    scene.camera.rotation_euler = (1.5, 0.0, 0.0)
    bpy.context.view_layer.update()
    assert bpy.ops.satf.build_clusters() == {"FINISHED"}
    return obj


def test_a_view_is_read_from_its_matrices():
    from satf_hair.operators.adapters import scene_read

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
    from satf_hair.operators.live import online, session, viewport

    scene = bpy.context.scene
    st = session.state_of(groom)
    made = st.updates
    side = view_matrix((1.3, 0.0, 0.1), (0.0, 0.0, 0.05))
    assert viewport.follow(scene, side, perspective(math.radians(40)), 80, 60) == 1
    assert st.updates == made + 1
    assert not online.refresh(scene, groom)  # nothing changed since: the view is kept
    assert viewport.follow(scene, side, perspective(math.radians(40)), 80, 60) == 0  # the same view: no work
    addon.operators.live.handlers.on_render_pre(scene)  # a render: the camera's maps
    assert session.rendering() and st.updates == made + 2
    addon.operators.live.handlers.on_render_done(scene)
    assert viewport.follow(scene, side, perspective(math.radians(40)), 80, 60) == 1  # the view's maps again
    assert viewport.follow(scene, None, None, 0, 0) == 1  # looking through the camera: its maps
    assert st.updates == made + 4


def test_odd_views_give_finite_maps(addon, groom):
    """A view inside the hair and one along a cluster's axis: finite maps, no error."""
    from satf_hair.operators.live import session, viewport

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
    from satf_hair.operators.live import session, viewport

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


def _opacity_pixels(groom) -> np.ndarray:
    from satf_hair.operators.live import session

    img = bpy.data.images[session.image_names(groom.satf.groom_key)[1]]
    px = np.empty(len(img.pixels), np.float32)
    img.pixels.foreach_get(px)
    return px


def test_the_timers_maps_are_made_off_the_ui_thread_and_written_when_settled(addon, groom):
    """The timer's follow(background=True) makes the maps on a worker thread; they reach the
    images only when settled (on the main thread), the same maps a synchronous follow makes."""
    from satf_hair.operators.live import background_update, session, viewport

    scene = bpy.context.scene
    st = session.state_of(groom)
    proj = perspective(math.radians(40))
    side, other = (view_matrix(eye, (0.0, 0.0, 0.05)) for eye in ((1.3, 0.0, 0.1), (0.9, -0.9, 0.3)))
    assert viewport.follow(scene, side, proj, 80, 60) == 1
    synchronous = _opacity_pixels(groom)
    viewport.follow(scene, other, proj, 80, 60)
    made, before = st.updates, _opacity_pixels(groom)
    assert viewport.follow(scene, side, proj, 80, 60, background=True) == 1
    background_update.wait()  # made, not yet written
    assert st.updates == made and np.array_equal(_opacity_pixels(groom), before)
    background_update.settle()
    assert st.updates == made + 1 and not background_update.busy()
    np.testing.assert_array_equal(_opacity_pixels(groom), synchronous)
    assert viewport.follow(scene, side, proj, 80, 60, background=True) == 0  # the same view: no work
    viewport.follow(scene, None, None, 0, 0)


def test_anything_that_needs_the_state_settles_the_update_in_flight(addon, groom):
    """A refresh by the handlers (here a render's) waits for the update in flight and writes it
    first, then makes its own: the two never share the builder at once."""
    from satf_hair.operators.live import background_update, session, viewport

    scene = bpy.context.scene
    st = session.state_of(groom)
    side = view_matrix((1.3, 0.0, 0.1), (0.0, 0.0, 0.05))
    made = st.updates
    assert viewport.follow(scene, side, perspective(math.radians(40)), 80, 60, background=True) == 1
    addon.operators.live.handlers.on_render_pre(scene)  # the render camera's maps, after the view's
    assert st.updates == made + 2 and background_update._JOB[0] is None
    addon.operators.live.handlers.on_render_done(scene)
    viewport.follow(scene, None, None, 0, 0)


def test_an_update_whose_state_went_away_is_dropped_and_faults_are_raised(addon, groom, monkeypatch, capsys):
    """Maps made for a state that was replaced meanwhile (a refit, a new file) are not written;
    a refusal in the worker is said like the synchronous path's; a fault is raised at settle."""
    from satf_hair.operators.live import background_update, online, session, viewport

    scene = bpy.context.scene
    st = session.state_of(groom)
    proj = perspective(math.radians(40))
    views = [view_matrix(eye, (0.0, 0.0, 0.05)) for eye in ((1.3, 0.0, 0.1), (0.9, -0.9, 0.3), (0.0, 1.3, 0.2))]
    made, before = st.updates, _opacity_pixels(groom)
    assert viewport.follow(scene, views[0], proj, 80, 60, background=True) == 1
    key = groom.satf.groom_key
    again = session.keep(key, st.clusters, st.shells, st.builder, st.hair, st.matrix)  # replaced meanwhile
    background_update.settle()
    assert st.updates == made and again.updates == 0 and again.last is None  # not written
    np.testing.assert_array_equal(_opacity_pixels(groom), before)

    def refused(pending):
        raise ValueError("a refusal")

    monkeypatch.setattr(online, "make", refused)
    assert viewport.follow(scene, views[1], proj, 80, 60, background=True) == 1
    background_update.settle()
    assert "not refreshed for the view: a refusal" in capsys.readouterr().out

    def fault(pending):
        raise RuntimeError("a fault")

    monkeypatch.setattr(online, "make", fault)
    assert viewport.follow(scene, views[2], proj, 80, 60, background=True) == 1
    with pytest.raises(RuntimeError, match="a fault"):
        background_update.settle()
    assert not background_update.busy() and background_update._JOB[0] is None
    monkeypatch.undo()
    viewport.follow(scene, None, None, 0, 0)


def test_a_view_change_keeps_the_occluders_last_read(addon, groom, monkeypatch):
    """A view change moves no mesh: follow() takes the scene's occluders as last read, and reads
    them again once they were forgotten (a new file, an undo)."""
    from satf_hair.operators.adapters import scene_read
    from satf_hair.operators.live import viewport

    scene = bpy.context.scene
    proj = perspective(math.radians(40))
    viewport.follow(scene, view_matrix((1.3, 0.0, 0.1), (0.0, 0.0, 0.05)), proj, 80, 60)
    kept = scene_read.last_occluders(scene)
    assert kept is not None
    reads = []
    real = scene_read.occluders_of
    monkeypatch.setattr(scene_read, "occluders_of", lambda *a, **k: reads.append(1) or real(*a, **k))
    assert viewport.follow(scene, view_matrix((0.9, -0.9, 0.3), (0.0, 0.0, 0.05)), proj, 80, 60) == 1
    assert not reads and scene_read.last_occluders(scene) is kept
    addon.operators.live.handlers.on_undo()
    assert scene_read.last_occluders(scene) is None
    assert viewport.follow(scene, view_matrix((0.0, 1.3, 0.2), (0.0, 0.0, 0.05)), proj, 80, 60) == 1
    assert reads == [1] and scene_read.last_occluders(scene) is not None
    viewport.follow(scene, None, None, 0, 0)


def test_the_cluster_objects_are_walked_only_when_their_levels_change(addon, groom, monkeypatch):
    """An update at the levels the objects show already points no object at another mesh and
    walks none; other levels, an undo, or objects that came or went walk them again."""
    from satf_hair.operators.adapters import shell_mesh
    from satf_hair.operators.live import viewport

    scene = bpy.context.scene
    proj = perspective(math.radians(40))
    near, far = ((1.3, 0.0, 0.1), (0.9, -0.9, 0.3)), view_matrix((40.0, 0.0, 0.1), (0.0, 0.0, 0.05))
    viewport.follow(scene, view_matrix(near[0], (0.0, 0.0, 0.05)), proj, 800, 600)
    walks = []
    real = shell_mesh.show_levels
    monkeypatch.setattr(shell_mesh, "show_levels", lambda *a: walks.append(1) or real(*a))
    assert viewport.follow(scene, view_matrix(near[1], (0.0, 0.0, 0.05)), proj, 800, 600) == 1
    assert walks == []  # the same levels: nothing to point anew
    assert viewport.follow(scene, far, proj, 80, 60) == 1 and walks == [1]  # every cluster coarser
    addon.operators.live.handlers.on_undo()
    assert viewport.follow(scene, far, proj, 80, 60) == 0 and walks == [1, 1]  # the meshes set again
    viewport.follow(scene, None, None, 0, 0)


def test_the_panel_says_while_the_views_maps_are_being_made(addon, groom, monkeypatch):
    """While the update is in flight the panel says so; once written, it says the last update."""
    import threading

    from satf_hair.operators.live import background_update, online, viewport

    class Layout:
        def __init__(self):
            self.labels = []

        def __getattr__(self, _):
            return lambda *a, **k: self

        def label(self, text="", **_):
            self.labels.append(text)

    def panel_lines():
        layout = Layout()
        addon.panels.shells.draw_cost(layout, groom)
        return layout.labels

    go, real = threading.Event(), online.make
    monkeypatch.setattr(online, "make", lambda p: go.wait(30) and real(p))
    side = view_matrix((1.3, 0.0, 0.1), (0.0, 0.0, 0.05))
    assert viewport.follow(bpy.context.scene, side, perspective(math.radians(40)), 80, 60, background=True) == 1
    assert background_update.busy() and "Making the maps…" in panel_lines()
    go.set()
    background_update.wait()
    background_update.settle()
    assert "Making the maps…" not in panel_lines()
    assert any(t.startswith("Last update") for t in panel_lines())
    monkeypatch.undo()
    viewport.follow(bpy.context.scene, None, None, 0, 0)


def test_a_view_change_in_the_middle_of_an_update(addon, groom, monkeypatch):
    """The view changes while its update is in flight: that update is written first (its maps
    are its view's, recorded as such), then the new view's is made; the images end with the new
    view's maps, bit for bit the synchronous path's, and no update is lost or shown for another."""
    import threading

    from satf_hair.operators.live import background_update, online, session, viewport

    scene = bpy.context.scene
    st = session.state_of(groom)
    proj = perspective(math.radians(40))
    first, second = (view_matrix(eye, (0.0, 0.0, 0.05)) for eye in ((1.3, 0.0, 0.1), (0.9, -0.9, 0.3)))
    viewport.follow(scene, second, proj, 80, 60)
    want = _opacity_pixels(groom)
    viewport.follow(scene, None, None, 0, 0)
    made = st.updates
    go, real, keys = threading.Event(), online.make, []
    monkeypatch.setattr(online, "make", lambda p: keys.append(p.key) or (go.wait(30) and real(p)))
    assert viewport.follow(scene, first, proj, 80, 60, background=True) == 1
    assert background_update.busy()
    threading.Timer(0.2, go.set).start()  # the first update finishes while the second view waits for it
    assert viewport.follow(scene, second, proj, 80, 60, background=True) == 1
    assert st.updates == made + 1 and st.last == keys[0]  # the first written, for its own view
    background_update.wait()
    background_update.settle()
    assert st.updates == made + 2 and st.last == keys[1] and keys[0] != keys[1]
    np.testing.assert_array_equal(_opacity_pixels(groom), want)
    monkeypatch.undo()
    viewport.follow(scene, None, None, 0, 0)


def _lamp_maps(groom, z: float) -> np.ndarray:
    """The opacity image after the scene's lamp is put at height z, refreshed in step."""
    light = next(o for o in bpy.context.scene.objects if o.type == "LIGHT")
    light.location.z = z
    bpy.context.view_layer.update()
    return _opacity_pixels(groom)


def test_a_lamp_moved_in_the_ui_gets_its_maps_off_the_ui_thread(addon, groom, monkeypatch):
    """In the UI a depsgraph update's maps (a lamp moved) are made on the worker thread and
    written when settled: the same maps, bit for bit, as the handler makes in step."""
    from satf_hair.operators.live import background_update, handlers, session

    st = session.state_of(groom)
    light = next(o for o in bpy.context.scene.objects if o.type == "LIGHT")
    z = light.location.z
    want = _lamp_maps(groom, z + 0.4)
    before = _lamp_maps(groom, z)
    assert not np.array_equal(want, before)  # the lamp's height shows in the maps
    monkeypatch.setattr(handlers, "in_ui", lambda: True)
    made = st.updates
    light.location.z = z + 0.4
    bpy.context.view_layer.update()
    background_update.wait()  # made, not yet written
    assert st.updates == made and np.array_equal(_opacity_pixels(groom), before)
    background_update.settle()
    assert st.updates == made + 1 and session.problem_of(groom) is None
    np.testing.assert_array_equal(_opacity_pixels(groom), want)


def test_shells_built_from_the_ui_get_their_first_maps_off_the_ui_thread(addon, monkeypatch, capfd):
    """Build Hair Shells run modal in the UI hands its first maps to the worker thread (at
    100 K strands they froze the UI ~6 s): the operator ends before they are written, says
    so, and once settled they are the maps the build makes in step, bit for bit."""
    from satf_hair.operators import build_clusters
    from satf_hair.operators.adapters import curves
    from satf_hair.operators.live import background_update, handlers, session

    obj = curves.object_from_groom(bpy.context, synthetic.scalp_groom(150, 10, seed=4))
    scene = bpy.context.scene
    scene.camera.location = (0.0, -1.2, 0.1)
    scene.camera.rotation_euler = (1.5, 0.0, 0.0)
    bpy.context.view_layer.update()
    assert bpy.ops.satf.build_clusters() == {"FINISHED"}  # in step (a script's run)
    want = _opacity_pixels(obj)
    assert session.state_of(obj).updates == 1
    op = build_clusters.SATF_OT_build_clusters
    monkeypatch.setattr(handlers, "in_ui", lambda: True)
    monkeypatch.setattr(op, "_thread", object(), raising=False)  # as invoke leaves it: run modal
    capfd.readouterr()
    bpy.context.view_layer.objects.active = obj
    assert bpy.ops.satf.build_clusters() == {"FINISHED"}
    state = session.state_of(obj)
    assert state.updates == 0 and "its maps are being made" in capfd.readouterr().out
    background_update.wait()  # made, not yet written
    assert state.updates == 0
    background_update.settle()
    assert state.updates == 1 and session.problem_of(obj) is None
    np.testing.assert_array_equal(_opacity_pixels(obj), want)


def test_a_lamp_dragged_while_maps_are_in_flight_gets_one_refresh_for_its_last_place(addon, groom, monkeypatch):
    """A drag is many depsgraph updates: those that come while maps are in flight do not wait
    for them; they merge into one refresh, made once those maps are written, for the lamp's
    last place (bit for bit the maps made in step there)."""
    import threading

    from satf_hair.operators.live import background_update, handlers, online, session

    st = session.state_of(groom)
    light = next(o for o in bpy.context.scene.objects if o.type == "LIGHT")
    z = light.location.z
    want = _lamp_maps(groom, z + 0.6)
    _lamp_maps(groom, z)
    monkeypatch.setattr(handlers, "in_ui", lambda: True)
    go, real, made_for = threading.Event(), online.make, []
    monkeypatch.setattr(online, "make", lambda p: made_for.append(p.key) or (go.wait(30) and real(p)))
    made = st.updates
    for step in (0.2, 0.4, 0.6):
        light.location.z = z + step
        bpy.context.view_layer.update()  # returns while the first step's maps are held in flight
        assert background_update.busy()
    assert len(made_for) == 1 and bpy.context.scene.name in handlers._WANTED
    assert handlers.refresh_wanted() == handlers.POLL  # still in flight: asked again later
    go.set()
    background_update.wait()
    assert handlers.refresh_wanted() is None and not handlers._WANTED  # the first written, the last started
    assert st.updates == made + 1 and len(made_for) == 2
    background_update.wait()
    background_update.settle()
    assert st.updates == made + 2
    np.testing.assert_array_equal(_opacity_pixels(groom), want)


def test_a_refusal_in_the_handlers_worker_is_said_on_the_groom(addon, groom, monkeypatch, capsys):
    """A refresh refused on the worker thread names its reason on the groom (its panel), as in step."""
    from satf_hair.operators.live import background_update, handlers, online, session

    def refused(pending):
        raise ValueError("a refusal")

    monkeypatch.setattr(handlers, "in_ui", lambda: True)
    monkeypatch.setattr(online, "make", refused)
    light = next(o for o in bpy.context.scene.objects if o.type == "LIGHT")
    light.location.z += 0.3
    bpy.context.view_layer.update()
    background_update.settle()
    assert session.problem_of(groom) == "a refusal"
    assert "not refreshed: a refusal" in capsys.readouterr().out
    monkeypatch.undo()
    light.location.z -= 0.3
    bpy.context.view_layer.update()
    assert session.problem_of(groom) is None


def test_a_new_frame_in_the_ui_gets_its_maps_off_the_ui_thread(addon, groom, monkeypatch):
    """Playback in the UI: an animated camera's new frame has its maps made on the worker
    thread and written when settled, the same as the frame's maps made in step; and those are
    the frame's own camera's (the handler runs once the frame is evaluated: before it, as
    frame_change_pre, it read the camera where the last frame left it and the maps lagged one)."""
    from satf_hair.operators.live import background_update, handlers, session

    scene = bpy.context.scene
    cam = scene.camera
    cam.keyframe_insert("location", frame=1)
    cam.location.x += 0.3
    cam.keyframe_insert("location", frame=10)
    scene.frame_set(10)
    want = _opacity_pixels(groom)
    scene.frame_set(1)
    before = _opacity_pixels(groom)
    assert not np.array_equal(want, before)
    st = session.state_of(groom)
    monkeypatch.setattr(handlers, "in_ui", lambda: True)
    made = st.updates
    scene.frame_set(10)
    background_update.wait()
    assert st.updates == made and np.array_equal(_opacity_pixels(groom), before)
    background_update.settle()
    assert st.updates == made + 1
    np.testing.assert_array_equal(_opacity_pixels(groom), want)


def test_refreshes_kept_for_later_wait_while_a_render_runs(addon, groom, monkeypatch):
    """A refresh kept while maps were in flight is not made during a render (its render_pre made
    the render's maps in step): the timer asks again, and makes it once the render is done."""
    from satf_hair.operators.live import handlers

    scene = bpy.context.scene
    made = []
    handlers.on_render_pre(scene)
    monkeypatch.setattr(handlers, "_refresh_all", lambda *args, **kw: made.append(args[0].name))
    handlers._WANTED[scene.name] = [set(), {"Light"}]  # as a drag's update kept while maps were in flight
    assert handlers.refresh_wanted() == handlers.POLL and scene.name in handlers._WANTED and not made
    handlers.on_render_done(scene)
    assert handlers.refresh_wanted() is None and not handlers._WANTED and made == [scene.name]


def test_an_idle_viewport_skips_the_scenes_walk_until_something_changes(addon, groom, monkeypatch):
    """The timer's look at a view at rest, as the last look found it, with nothing changed since
    the last full look, does not walk the scene (follow is not called); a depsgraph update, a
    render's end, an undo, a view that moved and came to rest, or FULL_LOOK seconds make the next
    look a full one again. The maps a change calls for are made at that look."""
    from satf_hair.operators.live import background_update, handlers, session, viewport

    scene = bpy.context.scene
    looks = []
    real = viewport.follow
    monkeypatch.setattr(viewport, "follow", lambda *a, **kw: looks.append(1) or real(*a, **kw))
    clock = [1000.0]
    monkeypatch.setattr(viewport.time, "monotonic", lambda: clock[0])

    def tick():
        viewport._tick()
        background_update.wait()
        background_update.settle()
        clock[0] += viewport.THROTTLE
        return len(looks)

    def after_change():
        """The looks of the next four ticks: a full one first, idle again by the last two."""
        before = len(looks)
        counts = [tick() - before for _ in range(4)]
        assert counts[0] == 1 and counts[-1] == counts[-2], counts
        return counts

    after_change()  # the first look is a full one
    looks.clear()
    assert [tick() for _ in range(3)] == [0, 0, 0]  # idle: no walk
    light = next(o for o in scene.objects if o.type == "LIGHT")
    light.location.z += 0.3
    bpy.context.view_layer.update()  # a depsgraph update (its handler remade the maps in step)
    after_change()
    handlers.on_render_pre(scene)
    handlers.on_render_done(scene)
    after_change()  # the render's end
    handlers.on_undo()
    after_change()
    assert not viewport.idle(True) and not viewport.idle(False)  # moving, then the first look at rest
    assert viewport.idle(False)
    side = (view_matrix((1.3, 0.0, 0.1), (0.0, 0.0, 0.05)), perspective(math.radians(40)), 80, 60)
    monkeypatch.setattr(viewport, "first_view", lambda context: side)  # a viewport turned to Material Preview
    after_change()  # a view where the camera's was: a full look (its maps), though nothing moved
    monkeypatch.setattr(viewport, "first_view", lambda context: None)  # back to the camera (or Solid)
    after_change()
    clock[0] += viewport.FULL_LOOK
    after_change()  # a full look at least every FULL_LOOK seconds
    st = session.state_of(groom)
    made = st.updates
    st.last = None  # as if something changed that no handler saw: the next full look makes the maps
    clock[0] += viewport.FULL_LOOK
    after_change()
    assert st.updates == made + 1


def test_one_walk_shares_the_objects_and_ends_where_objects_come_or_go(addon, groom):
    """Inside one_walk every ask reads the objects of one walk, in scene.objects' order (the same
    as a walk of its own); shells replaced inside it (a refit deletes and makes the cluster
    objects) end what it holds, so nothing deleted is handed out."""
    from satf_hair.operators.adapters import scene_walk, shell_mesh
    from satf_hair.operators.live import online

    scene = bpy.context.scene

    def walked(kind):
        return [o.name for o in scene.objects if o.type == kind]

    with scene_walk.one_walk():
        for kind in ("LIGHT", "CURVES", "MESH", "CAMERA"):
            assert [o.name for o in scene_walk.objects(scene, kind)] == walked(kind)
        lamp = bpy.data.objects.new("Second lamp", bpy.data.lights.new("Second lamp", "POINT"))
        scene.collection.objects.link(lamp)
        assert "Second lamp" not in [o.name for o in scene_walk.objects(scene, "LIGHT")]  # held
        before = {o.name for o in scene_walk.objects(scene, "MESH") if shell_mesh.is_generated(o)}
        online.refit(scene, groom)  # the cluster objects deleted and made again
        held = scene_walk.objects(scene, "MESH")
        assert all(o.name in scene.objects for o in held)  # none of the deleted ones
        assert {o.name for o in held if shell_mesh.is_generated(o)} == before  # the new ones, same names
        assert "Second lamp" in [o.name for o in scene_walk.objects(scene, "LIGHT")]
    assert [o.name for o in scene_walk.objects(scene, "LIGHT")] == walked("LIGHT")  # outside: a walk
