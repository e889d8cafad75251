"""bpy tier: lamps are read as the render lights with them (issue 31): a lamp in a
collection that an Empty instances lights the hair as the same lamp in the scene
does, once per instancer, named by both; a hidden instanced lamp does not."""

import math

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

pytestmark = [pytest.mark.bpy, pytest.mark.usefixtures("fresh_file")]


def _lamp_collection():
    """A collection holding one spot lamp, linked to no scene: seen only through its instancers."""
    spot = bpy.data.objects.new("Spot", bpy.data.lights.new("Spot", "SPOT"))
    spot.location = (0.0, 0.0, 2.0)
    spot.rotation_euler = (math.radians(30), 0.0, 0.0)
    spot.data.energy = 50.0
    collection = bpy.data.collections.new("Rig")
    collection.objects.link(spot)
    return collection, spot


def _instancer(scene, collection, name, location):
    empty = bpy.data.objects.new(name, None)
    empty.instance_type = "COLLECTION"
    empty.instance_collection = collection
    empty.location = location
    scene.collection.objects.link(empty)
    return empty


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
