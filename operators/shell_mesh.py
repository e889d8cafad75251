"""Shell arrays out: one mesh object per cluster, in a collection of its own,
parented to the source Curves object and replaced as a whole on rebuild.

A cluster's faces keep hrir's order (layer innermost first), which EEVEE's
blended transparency composites in index order; separate objects, each with
its origin at its cluster's centre, are sorted back to front by EEVEE, which
orders the clusters (DESIGN.md, facts checked). Per point: `satf_tangent`
(hair direction) and custom normals (the cluster surface); per face:
`satf_layer`; per corner: the `UVMap` atlas coordinates the maps are drawn in.
"""

import bpy
import numpy as np

from ..hrir.shells import Shells

COLLECTION_PREFIX = "SATF Shells"


def _remove_generated(collection) -> None:
    """Delete the objects (and their now unused meshes) of a generated collection."""
    for obj in list(collection.objects):
        mesh = obj.data if obj.type == "MESH" else None
        bpy.data.objects.remove(obj, do_unlink=True)
        if mesh is not None and mesh.users == 0:
            bpy.data.meshes.remove(mesh)


def remove_shells(source) -> bool:
    """Delete the source's generated collection and everything in it; False if none."""
    collection = source.satf.shells_collection
    if collection is None:
        return False
    _remove_generated(collection)
    bpy.data.collections.remove(collection)
    source.satf.shells_collection = None
    return True


def shell_collection(context, source):
    """The collection generated for `source`, emptied; created and linked on first use."""
    collection = source.satf.shells_collection
    if collection is not None and collection.name in bpy.data.collections:
        _remove_generated(collection)
        return collection
    collection = bpy.data.collections.new(f"{COLLECTION_PREFIX}: {source.name}")
    context.scene.collection.children.link(collection)
    source.satf.shells_collection = collection
    return collection


def mesh_from_shells(name: str, shells: Shells, cluster: int, origin):
    """A new mesh of one cluster's shells, its coordinates relative to `origin`."""
    mesh = bpy.data.meshes.new(name)
    pos = shells.positions[cluster].reshape(-1, 3) - np.asarray(origin, np.float32)
    per = shells.layers * (shells.sections - 1) * shells.sectors
    faces = shells.faces[cluster * per : (cluster + 1) * per] - cluster * len(pos)
    mesh.vertices.add(len(pos))
    mesh.vertices.foreach_set("co", pos.ravel())
    mesh.loops.add(faces.size)
    mesh.loops.foreach_set("vertex_index", faces.ravel())
    mesh.polygons.add(len(faces))
    mesh.polygons.foreach_set("loop_start", np.arange(len(faces), dtype=np.int32) * 4)
    mesh.polygons.foreach_set("use_smooth", np.ones(len(faces), bool))
    mesh.update(calc_edges=True)
    uv = shells.uv[cluster * per : (cluster + 1) * per]
    mesh.uv_layers.new(name="UVMap").data.foreach_set("uv", uv.ravel())
    tangent = mesh.attributes.new("satf_tangent", "FLOAT_VECTOR", "POINT")
    tangent.data.foreach_set("vector", shells.tangents[cluster].reshape(-1))
    layer = shells.face_layer()[cluster * per : (cluster + 1) * per]
    mesh.attributes.new("satf_layer", "INT", "FACE").data.foreach_set("value", layer)
    mesh.normals_split_custom_set_from_vertices(shells.normals[cluster].reshape(-1, 3))
    return mesh


def replace_shells(context, source, shells: Shells, material=None):
    """Put `shells` into the source's generated collection, one object per
    cluster, replacing what was there. Returns the collection and the objects."""
    collection = shell_collection(context, source)
    inverse = source.matrix_world.inverted()  # vertices are in world space
    made = []
    for c in range(shells.clusters):
        origin = shells.section_points[c].mean(axis=0)
        name = f"{COLLECTION_PREFIX}: {source.name} {c:03d}"
        mesh = mesh_from_shells(name, shells, c, origin)
        if material is not None:
            mesh.materials.append(material)
        obj = bpy.data.objects.new(name, mesh)
        obj.location = origin
        collection.objects.link(obj)
        obj.parent = source
        obj.matrix_parent_inverse = inverse
        obj["satf_source"] = source.name
        obj["satf_cluster"] = c
        obj["satf_layers"] = shells.layers
        made.append(obj)
    return collection, made
