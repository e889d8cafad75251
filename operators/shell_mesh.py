"""Shell arrays out: one mesh object per groom in a collection of its own,
parented to the source Curves object and replaced as a whole on rebuild.

Faces keep hrir's order (cluster, then layer innermost first), which EEVEE's
blended transparency composites in index order (DESIGN.md, facts checked).
Per point: `satf_tangent` (hair direction) and custom normals (the cluster
surface); per face: `satf_layer`, `satf_cluster`; per corner: the `UVMap`
atlas coordinates the maps are drawn in.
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


def mesh_from_shells(name: str, shells: Shells):
    """A new mesh holding every shell of `shells` (world-space coordinates)."""
    mesh = bpy.data.meshes.new(name)
    pos = shells.positions.reshape(-1, 3)
    faces = shells.faces
    mesh.vertices.add(len(pos))
    mesh.vertices.foreach_set("co", pos.ravel())
    mesh.loops.add(faces.size)
    mesh.loops.foreach_set("vertex_index", faces.ravel())
    mesh.polygons.add(len(faces))
    mesh.polygons.foreach_set("loop_start", np.arange(len(faces), dtype=np.int32) * 4)
    mesh.polygons.foreach_set("use_smooth", np.ones(len(faces), bool))
    mesh.update(calc_edges=True)
    mesh.uv_layers.new(name="UVMap").data.foreach_set("uv", shells.uv.ravel())
    tangent = mesh.attributes.new("satf_tangent", "FLOAT_VECTOR", "POINT")
    tangent.data.foreach_set("vector", shells.tangents.reshape(-1))
    for attr, values in (("satf_layer", shells.face_layer()), ("satf_cluster", shells.face_cluster())):
        mesh.attributes.new(attr, "INT", "FACE").data.foreach_set("value", values)
    mesh.normals_split_custom_set_from_vertices(shells.normals.reshape(-1, 3))
    return mesh


def replace_shells(context, source, shells: Shells):
    """Put `shells` into the source's generated collection, replacing what was there."""
    collection = shell_collection(context, source)
    mesh = mesh_from_shells(f"{COLLECTION_PREFIX}: {source.name}", shells)
    obj = bpy.data.objects.new(mesh.name, mesh)
    collection.objects.link(obj)
    obj.parent = source
    obj.matrix_parent_inverse = source.matrix_world.inverted()  # vertices are already in world space
    obj["satf_source"] = source.name
    obj["satf_layers"] = shells.layers
    obj["satf_clusters"] = shells.clusters
    return collection, obj
