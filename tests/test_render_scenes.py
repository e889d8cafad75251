"""bpy tier: a scene rendered from another scene's context gets the maps it gets as
the context's scene (issue 31 §9: a script or a compositor rendering several
scenes), before and after a script moves its camera."""

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

from hrir import synthetic  # noqa: E402

pytestmark = [pytest.mark.bpy, pytest.mark.usefixtures("fresh_file")]


@pytest.fixture
def scene_b(addon):
    """Scene B (a groom, its camera, a sun, a plate shading part of it) beside the
    startup scene A, which stays the context's. Returns B's groom."""
    from mathutils import Vector
    from satf_hair.operators.adapters.curves import object_from_groom

    window, a = bpy.context.window, bpy.context.scene
    b = bpy.data.scenes.new("B")
    window.scene = b
    b.render.engine = "BLENDER_WORKBENCH"  # the maps are made in the handlers, whatever the engine
    b.render.resolution_x = b.render.resolution_y = 16
    b.render.resolution_percentage = 100
    camera = bpy.data.objects.new("Camera B", bpy.data.cameras.new("Camera B"))
    b.collection.objects.link(camera)
    b.camera = camera
    camera.location = (0.0, -1.2, 0.1)
    camera.rotation_euler = (Vector((0.0, 0.0, 0.05)) - camera.location).to_track_quat("-Z", "Y").to_euler()
    sun = bpy.data.objects.new("Sun B", bpy.data.lights.new("Sun B", "SUN"))
    b.collection.objects.link(sun)
    sun.data.energy = 3.0
    sun.rotation_euler = (0.3, 0.2, 0.0)
    bpy.ops.mesh.primitive_plane_add(size=0.2, location=(0.08, 0.0, 1.0))  # over part of the hair
    obj = object_from_groom(bpy.context, synthetic.scalp_groom(150, 10, seed=4))
    bpy.context.view_layer.update()
    bpy.context.view_layer.objects.active = obj
    obj.select_set(True)
    assert bpy.ops.satf.build_clusters() == {"FINISHED"}
    window.scene = a
    yield obj
    window.scene = a


def _render(addon, source, context_scene, fresh: bool = True) -> tuple:
    """Render B with `context_scene` as the context's: B's maps and light slot 0's flags.
    `fresh`: the groom's last key is dropped first, so that the render makes its own maps."""
    session = addon.operators.live.session
    bpy.context.window.scene = context_scene
    state = session.state_of(source)
    updates = state.updates
    if fresh:
        state.last = None
    bpy.ops.render.render(scene="B")
    assert not session.rendering() and session.state_of(source).updates > updates  # this render made maps
    key = source.satf.groom_key
    images = [bpy.data.images[name] for name in session.image_names(key)]
    pixels = []
    for img in images:
        px = np.empty(len(img.pixels), np.float32)
        img.pixels.foreach_get(px)
        pixels.append(px)
    return np.concatenate(pixels), tuple(bpy.data.scenes["B"][f"satf_{key}_l0_flags"])


def test_a_scene_rendered_from_another_scenes_context_gets_its_own_maps(addon, scene_b):
    a, b = bpy.data.scenes["Scene"], bpy.data.scenes["B"]
    assert bpy.context.scene == a
    own, own_flags = _render(addon, scene_b, b)
    other, other_flags = _render(addon, scene_b, a)
    assert own_flags == other_flags == (1.0, 1.0, 1.0)  # B's sun, lighting from slot 0
    assert 0 in addon.operators.live.session.state_of(scene_b).plan.occluded  # and B's plate shading it
    assert np.isfinite(other).all() and other.max() > 0
    np.testing.assert_allclose(other, own, rtol=0, atol=1e-6)

    b.camera.location.x += 0.15  # moved by a script, from A's context: B is not evaluated
    moved, _ = _render(addon, scene_b, a, fresh=False)  # the view changed: new maps unasked
    own_moved, _ = _render(addon, scene_b, b)
    assert np.abs(own_moved - own).max() > 1e-3  # the view changed the maps
    np.testing.assert_allclose(moved, own_moved, rtol=0, atol=1e-6)

    for turned in (b.objects["Sun B"], scene_b):  # its sun, then its groom, turned by a script from A's context
        turned.rotation_euler.z += 0.6
        moved, _ = _render(addon, scene_b, a, fresh=False)
        before, own_moved = own_moved, _render(addon, scene_b, b)[0]
        assert np.abs(own_moved - before).max() > 1e-3  # followed in either render
        np.testing.assert_allclose(moved, own_moved, rtol=0, atol=1e-6)

    bpy.context.window.scene = a
    updates = addon.operators.live.session.state_of(scene_b).updates
    scene_b.satf.k_shadow *= 0.5  # a map setting set by a script from A's context: refreshed in B
    assert addon.operators.live.session.state_of(scene_b).updates == updates + 1
    assert f"satf_{scene_b.satf.groom_key}_l0_flags" not in a


def test_another_scenes_animated_world_is_read_at_the_frame_it_renders(addon, scene_b):
    """B's world strength, keyed 1 at frame 1 and 4 at frame 10, rendered from A's
    context at frame 10 (render(scene=...) renders the context scene's frame): the
    render's depsgraph evaluates 4, while B's original world, which only an
    evaluation of B as the active depsgraph writes back to, still holds 1."""
    import math

    a, b = bpy.data.scenes["Scene"], bpy.data.scenes["B"]
    sky = bpy.data.worlds.new("Sky B")
    b.world = sky
    tree = sky.node_tree if bpy.app.version >= (5, 0, 0) else (setattr(sky, "use_nodes", True) or sky.node_tree)
    background = tree.nodes.get("Background") or tree.nodes.new("ShaderNodeBackground")
    background.inputs["Color"].default_value = (0.2, 0.3, 0.4, 1.0)
    strength = background.inputs["Strength"]
    for frame, value in ((1, 1.0), (10, 4.0)):
        strength.default_value = value
        strength.keyframe_insert("default_value", frame=frame)
    strength.default_value = 1.0  # the original as frame 1 left it
    a.frame_set(10)  # A's frame, which B's render takes; B itself is not evaluated
    try:
        _render(addon, scene_b, a)
    finally:
        a.frame_set(1)
    world = addon.operators.live.session.state_of(scene_b).plan.world
    assert world is not None and strength.default_value == 1.0
    np.testing.assert_allclose(world.sh[0], np.array([0.2, 0.3, 0.4]) * 4.0 * 2.0 * math.sqrt(math.pi), rtol=1e-5)
