"""bpy tier: the meshes that shadow the hair are read as the render draws them, from
the evaluated depsgraph's instances (issue 31 §7): collection, geometry-nodes and
particle instances, and curves, text and metaballs by their meshes; and so are the
lamps that light it (a lamp in an instanced collection, once per instancer)."""

import math

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

from hrir import synthetic  # noqa: E402

pytestmark = [pytest.mark.bpy, pytest.mark.usefixtures("fresh_file")]


def _clear(scene):
    for o in [o for o in scene.objects if o.type in ("LIGHT", "MESH")]:
        bpy.data.objects.remove(o)


def _instancer(scene, collection, name, location):
    empty = bpy.data.objects.new(name, None)
    empty.instance_type = "COLLECTION"
    empty.instance_collection = collection
    empty.location = location
    scene.collection.objects.link(empty)
    return empty


def _quad_collection(name="Props", size=1.0, location=(0.0, 0.0, 0.0)):
    """A collection holding one quad, linked to no scene: seen only through its instancers."""
    bpy.ops.mesh.primitive_plane_add(size=size, location=location)
    quad = bpy.context.active_object
    for c in list(quad.users_collection):
        c.objects.unlink(quad)
    collection = bpy.data.collections.new(name)
    collection.objects.link(quad)
    return collection, quad


def _points_instancer(location):
    """A plane whose geometry nodes put a cone on each of its four corners (and drop the plane)."""
    bpy.ops.mesh.primitive_plane_add(size=2.0, location=location)
    obj = bpy.context.active_object
    tree = bpy.data.node_groups.new("Cones", "GeometryNodeTree")
    tree.interface.new_socket("Geometry", in_out="INPUT", socket_type="NodeSocketGeometry")
    tree.interface.new_socket("Geometry", in_out="OUTPUT", socket_type="NodeSocketGeometry")
    into, out = tree.nodes.new("NodeGroupInput"), tree.nodes.new("NodeGroupOutput")
    on_points, cone = tree.nodes.new("GeometryNodeInstanceOnPoints"), tree.nodes.new("GeometryNodeMeshCone")
    tree.links.new(into.outputs[0], on_points.inputs["Points"])
    tree.links.new(cone.outputs["Mesh"], on_points.inputs["Instance"])
    tree.links.new(on_points.outputs[0], out.inputs[0])
    obj.modifiers.new("Cones", "NODES").node_group = tree
    return obj


def _read(addon, changed=None):
    ops = addon.operators
    scene = bpy.context.scene
    return ops.adapters.scene_read.occluders_of(
        scene, bpy.context.evaluated_depsgraph_get(), ops.adapters.shell_mesh.is_generated, changed
    )


def _near(occ, x: float) -> int:
    """How many of the occluders' triangles lie within 3 of x along X."""
    return int(np.sum(np.abs(occ.triangles.mean(axis=1)[:, 0] - x) < 3.0)) if len(occ) else 0


def test_every_kind_of_instance_and_evaluated_mesh_casts_and_the_exclusions_hold(addon):
    scene = bpy.context.scene
    _clear(scene)
    collection, _ = _quad_collection()
    first = _instancer(scene, collection, "First", (0.0, 0.0, 0.0))
    second = _instancer(scene, collection, "Second", (10.0, 0.0, 0.0))
    _points_instancer((20.0, 0.0, 0.0))
    bpy.ops.object.text_add(location=(30.0, 0.0, 0.0))
    text = bpy.context.active_object
    bpy.ops.object.metaball_add(location=(40.0, 0.0, 0.0))
    bpy.ops.curve.primitive_bezier_circle_add(location=(50.0, 0.0, 0.0))
    bpy.context.active_object.data.bevel_depth = 0.1
    bpy.ops.mesh.primitive_ico_sphere_add(location=(60.0, 0.0, 5.0), radius=0.2)
    ball = bpy.context.active_object
    bpy.ops.mesh.primitive_cube_add(location=(60.0, 0.0, 0.0))
    emitter = bpy.context.active_object
    emitter.show_instancer_for_render = emitter.show_instancer_for_viewport = False
    particles = emitter.modifiers.new("P", "PARTICLE_SYSTEM").particle_system.settings
    particles.count, particles.frame_end, particles.render_type = 4, 1, "OBJECT"
    particles.instance_object = ball
    ball.location.x = 100.0  # the particles' object itself stands away from its instances
    bpy.ops.mesh.primitive_plane_add(location=(70.0, 0.0, 0.0))
    bpy.context.active_object["satf_cluster"] = 0  # a shell: never its own hair's occluder
    bpy.context.view_layer.update()

    occ = _read(addon)
    assert _near(occ, 0.0) == _near(occ, 10.0) == 2  # one quad an instancer, placed by its matrix
    assert _near(occ, 20.0) > 0 and _near(occ, 30.0) > 0 and _near(occ, 40.0) > 0 and _near(occ, 50.0) > 0
    assert _near(occ, 60.0) == 4 * _near(occ, 100.0)  # four particles of the ball, the emitter not drawn
    assert _near(occ, 70.0) == 0
    assert np.isfinite(occ.triangles).all()
    assert _read(addon, changed=set()).key() == occ.key()  # nothing updated: the same occluders

    second.location.x = 12.0  # an instancer moved: its instances follow
    bpy.context.view_layer.update()
    moved = _read(addon, changed={"Second"})
    assert moved.key() != occ.key() and _near(moved, 12.0) == 2 and _near(moved, 0.0) == 2

    second.visible_shadow = False  # the instancer's flag, as Cycles reads it
    first.hide_render = True
    text.hide_set(True)  # not visible in the view layer
    bpy.context.view_layer.update()
    left = _read(addon)
    assert _near(left, 0.0) == _near(left, 12.0) == _near(left, 30.0) == 0
    assert _near(left, 20.0) == _near(occ, 20.0) and _near(left, 40.0) == _near(occ, 40.0)
    collection.objects[0].visible_shadow = False  # the instanced object's own flag
    second.visible_shadow = True
    bpy.context.view_layer.update()
    assert _near(_read(addon), 12.0) == 0


def groom_object(strands=150, points=10):
    from satf_hair.operators.adapters.curves import object_from_groom

    obj = object_from_groom(bpy.context, synthetic.scalp_groom(strands, points, seed=4))
    scene = bpy.context.scene
    scene.camera.location = (0.0, -1.2, 0.1)
    scene.camera.rotation_euler = (1.5, 0.0, 0.0)
    bpy.context.view_layer.update()
    return obj


def test_a_quad_in_an_instanced_collection_shadows_the_hair_as_the_plain_quad_does(addon):
    """A plate over the hair toward the sun darkens that light's map the same as a plain
    mesh and inside a collection an Empty instances; it follows the Empty and its flag."""
    obj = groom_object()
    scene, online = bpy.context.scene, addon.operators.live.online
    _clear(scene)
    bpy.ops.object.light_add(type="SUN", location=(0, 0, 3))
    bpy.context.active_object.data.energy = 3.0
    bpy.ops.mesh.primitive_plane_add(size=4.0, location=(0.0, 0.0, 1.5))
    plate = bpy.context.active_object
    bpy.context.view_layer.objects.active = obj
    obj.select_set(True)
    assert bpy.ops.satf.build_clusters() == {"FINISHED"}
    st = addon.operators.live.session.state_of(obj)

    def reflectance():  # light slot 0: the opacity image's A (hrir.satf.Images)
        img = bpy.data.images[addon.operators.live.session.image_names(obj.satf.groom_key)[1]]
        px = np.empty(len(img.pixels), np.float32)
        img.pixels.foreach_get(px)
        return float(px[3::4].sum())

    plain = reflectance()
    for c in list(plate.users_collection):
        c.objects.unlink(plate)
    props = bpy.data.collections.new("Props")
    props.objects.link(plate)
    empty = _instancer(scene, props, "Props", (0.0, 0.0, 0.0))
    bpy.context.view_layer.update()  # the handlers read the scene again
    assert 0 in st.plan.occluded
    assert reflectance() == pytest.approx(plain, rel=1e-5)
    empty.visible_shadow = False
    online.refresh(scene, obj, force=True)
    free = reflectance()
    assert free > 0 and plain < 0.05 * free  # the plate covers the whole groom
    empty.visible_shadow = True
    online.refresh(scene, obj, force=True)
    assert reflectance() == pytest.approx(plain, rel=1e-5)
    empty.location.x += 10.0  # the instancer moved away: the light back
    bpy.context.view_layer.update()
    assert reflectance() == pytest.approx(free, rel=1e-5)


def _lamp_collection():
    """A collection holding one spot lamp, linked to no scene: seen only through its instancers."""
    spot = bpy.data.objects.new("Spot", bpy.data.lights.new("Spot", "SPOT"))
    spot.location = (0.0, 0.0, 2.0)
    spot.rotation_euler = (math.radians(30), 0.0, 0.0)
    spot.data.energy = 50.0
    collection = bpy.data.collections.new("Rig")
    collection.objects.link(spot)
    return collection, spot


def _lights(addon, scene):
    return addon.operators.adapters.scene_read.lights_of(scene, [], bpy.context.evaluated_depsgraph_get())


def test_a_lamp_in_an_instanced_collection_lights_as_the_plain_lamp_does(addon):
    scene = bpy.context.scene
    for o in [o for o in scene.objects if o.type == "LIGHT"]:
        bpy.data.objects.remove(o)
    collection, spot = _lamp_collection()
    _instancer(scene, collection, "Left", (-3.0, 0.0, 0.0))
    _instancer(scene, collection, "Right", (3.0, 0.0, 0.0))
    bpy.context.view_layer.update()
    lights = _lights(addon, scene)
    assert sorted(li.name for li in lights) == ["Left ▸ Spot", "Right ▸ Spot"]
    plain = bpy.data.objects.new("Plain", spot.data)
    plain.location = (-3.0, 0.0, 2.0)
    plain.rotation_euler = spot.rotation_euler
    scene.collection.objects.link(plain)
    bpy.context.view_layer.update()
    by_name = {li.name: li for li in _lights(addon, scene)}
    left, same = by_name["Left ▸ Spot"], by_name["Plain"]
    np.testing.assert_allclose(left.position, same.position, atol=1e-6)
    np.testing.assert_allclose(left.direction, same.direction, atol=1e-6)
    assert left.kind == same.kind == "SPOT" and left.strength == same.strength == 50.0
    np.testing.assert_allclose(by_name["Right ▸ Spot"].position, [3.0, 0.0, 2.0], atol=1e-6)
    spot.hide_render = True
    bpy.context.view_layer.update()
    assert [li.name for li in _lights(addon, scene)] == ["Plain"]
