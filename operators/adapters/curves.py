"""Blender hair Curves in and out: the bpy side of `hrir.groom.from_curves`,
and a Curves object made from a Groom."""

import bpy
import numpy as np

from ...hrir import groom as hrir_groom

# The radius Cycles and EEVEE draw a curve at where the Curves have no `radius` attribute (object
# units; measured on bpy 5.0.1: five curves in an orthographic view covered 2 x 0.00500 each in both)
DEFAULT_RADIUS = 0.005


class NotHairCurves(ValueError):
    """The object is not something the pipeline can read; the message says what to do."""


def check_source(obj) -> None:
    """Raise NotHairCurves with a useful message unless `obj` is a hair Curves object."""
    if obj is None:
        raise NotHairCurves("no active object: select a hair Curves object")
    if obj.type == "CURVES":
        return
    if obj.type == "MESH" and any(m.type == "PARTICLE_SYSTEM" for m in obj.modifiers):
        raise NotHairCurves(
            f"'{obj.name}' has legacy particle hair: convert it to a Curves object first "
            "(Object > Convert > Curves), then build shells from that"
        )
    raise NotHairCurves(f"'{obj.name}' is a {obj.type.lower()} object, not a hair Curves object")


def active_groom(operator, context):
    """The active object if it is hair Curves, else None after reporting why to `operator`."""
    obj = context.active_object
    try:
        check_source(obj)
    except NotHairCurves as exc:
        operator.report({"ERROR"}, str(exc))
        return None
    return obj


def groom_from_object(obj, depsgraph, *, skip_bad: bool = False) -> hrir_groom.Groom:
    """The evaluated curves of `obj` (modifiers applied) as a world-space Groom.

    Reads positions, curve offsets and the `radius` point attribute, or where
    there is none the DEFAULT_RADIUS the render engines draw the curves at
    (the shells are as opaque as the curves, hrir.coverage); never writes to
    the object."""
    check_source(obj)
    evaluated = obj.evaluated_get(depsgraph) if depsgraph is not None else obj  # matrix too: renders write none back
    data = evaluated.data
    if len(data.curves) == 0:
        raise hrir_groom.GroomError(f"Curves '{obj.name}': the groom has no strands")
    points = np.empty(len(data.points) * 3, np.float32)
    data.position_data.foreach_get("vector", points)
    offsets = np.empty(len(data.curves) + 1, np.int32)
    data.curve_offset_data.foreach_get("value", offsets)
    radii = np.full(len(data.points), DEFAULT_RADIUS, np.float32)
    attr = data.attributes.get("radius")
    if attr is not None and attr.domain == "POINT" and attr.data_type == "FLOAT":
        attr.data.foreach_get("value", radii)
    matrix = np.array(evaluated.matrix_world, np.float64)
    return hrir_groom.from_curves(
        points.reshape(-1, 3), offsets, radii, matrix, skip_bad=skip_bad, source=f"Curves '{obj.name}'"
    )


def object_from_groom(context, groom: hrir_groom.Groom, name: str = "Hair"):
    """A new hair Curves object holding `groom`'s strands (world = object space),
    linked to the scene and made active: the way back from files and arrays."""

    data = bpy.data.hair_curves.new(name)
    data.add_curves(np.diff(groom.offsets).tolist())
    data.position_data.foreach_set("vector", groom.points.astype(np.float32).ravel())
    obj = bpy.data.objects.new(name, data)
    context.scene.collection.objects.link(obj)
    context.view_layer.objects.active = obj
    return obj
