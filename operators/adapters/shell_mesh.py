"""Shell arrays out: one mesh object per cluster, in a collection of its own,
parented to the source Curves object and replaced as a whole on rebuild.

EEVEE's blended transparency composites a mesh's faces in index order, and
its material culls back faces. A cluster's mesh holds each face twice: first
a reversed copy of every face, outer layer first (those face the camera only
on the cluster's far side, which they draw back to front), then hrir's faces,
inner layer first (the near side, back to front); so every ray is composited
far to near, as hrir.composite does with both sides. Separate objects, each
with its origin at its cluster's centre, are sorted back to front by EEVEE,
which orders the clusters (DESIGN.md, facts checked). Per point:
`satf_tangent` (hair direction), `satf_normal` (outward cluster surface, also
the custom normals), `satf_spread` (the strands' tangent spread); per face: `satf_layer`, `satf_far` (1 on the copies);
per corner: the `UVMap` atlas coordinates the maps are drawn in.

Levels of detail: each object keeps a mesh per level (`satf_level_0` the fine
one, then every 2nd and 4th section's rings, hrir.shells.level_mesh) in its
custom properties; show_levels points it at the level the last update made
its maps at, so the triangle count follows the screen as the maps' work does.
"""

import bpy
import numpy as np

from ...hrir import satf
from ...hrir import shells as hrir_shells
from ...hrir.shells import Shells
from . import scene_walk, visibility

COLLECTION_PREFIX = "SATF Shells"
LEVEL_KEYS = tuple(f"satf_level_{n}" for n in range(satf.LEVELS))  # each level's mesh, on its object


def is_generated(obj) -> bool:
    """An object this module made (one cluster's shells)."""
    return obj.type == "MESH" and "satf_cluster" in obj


def remove_objects(objects) -> None:
    """Delete generated objects and their now unused meshes (every level's), in
    one batch each: Blender's removal of one ID looks through every other ID
    for its users, so one at a time was quadratic (measured: 10 of an 18 s
    rebuild at 802 clusters; a whole rebuild at 3 998 clusters took 378 s)."""
    objects = list(objects)
    meshes = [m for obj in objects for m in _meshes_of(obj)]
    bpy.data.batch_remove(objects)
    _remove_unused(meshes)
    scene_walk.objects_changed()


def _remove_unused(meshes) -> None:
    """Those of `meshes` nothing uses any more, in one batch (one the artist uses elsewhere stays)."""
    bpy.data.batch_remove(list({m.as_pointer(): m for m in meshes if m.users == 0}.values()))


def _move_out(collection, scene) -> None:
    """Whatever the artist put into a generated collection moves to the scene's
    own collection before ours is deleted: never deleted with it."""
    for obj in list(collection.objects):
        if obj.name not in scene.collection.objects:
            scene.collection.objects.link(obj)
        collection.objects.unlink(obj)
    for child in list(collection.children):
        if child.name not in scene.collection.children:
            scene.collection.children.link(child)
        collection.children.unlink(child)


def remove_shells(source, scene=None) -> bool:
    """Delete the source's generated collection and the shells in it; False if none."""
    collection = source.satf.shells_collection
    if collection is None:
        return False
    remove_objects([o for o in collection.objects if is_generated(o)])
    _move_out(collection, scene or bpy.context.scene)
    bpy.data.collections.remove(collection)
    source.satf.shells_collection = None
    return True


def in_scene(collection, scene) -> bool:
    """Whether a collection is linked anywhere under the scene's own collection."""
    return any(c == collection for c in scene.collection.children_recursive)


def shell_collection(context, source):
    """The collection generated for `source`, linked into the scene (again, if
    it was unlinked by hand); created on first use. Its generated objects stay:
    replace_shells fills them again."""
    collection = source.satf.shells_collection
    if collection is not None and collection.name in bpy.data.collections:
        if not in_scene(collection, context.scene):
            context.scene.collection.children.link(collection)
        collection.satf_owner = source
        return collection
    collection = bpy.data.collections.new(f"{COLLECTION_PREFIX}: {source.name}")
    context.scene.collection.children.link(collection)
    collection.satf_owner = source
    source.satf.shells_collection = collection
    return collection


def two_sided(faces: np.ndarray, uv: np.ndarray, layer: np.ndarray, layers: int):
    """One cluster's faces (F x 4), corner UVs (F x 4 x 2) and layers (F), innermost
    layer first, with reversed copies in front, outermost first: (faces, uv,
    layer, far) for the mesh."""

    def outer_first(a):
        return a.reshape(layers, -1, *a.shape[1:])[::-1].reshape(a.shape)

    faces_far = outer_first(faces)[:, ::-1]
    uv_far = outer_first(uv)[:, ::-1]
    far = np.concatenate([np.ones(len(faces), np.int32), np.zeros(len(faces), np.int32)])
    return (
        np.concatenate([faces_far, faces]),
        np.concatenate([uv_far, uv]),
        np.concatenate([outer_first(layer), layer]),
        far,
    )


_FREE_NORMALS = [None]  # whether this Blender takes custom normals as a `custom_normal` attribute (None: not asked)


def _new_mesh(name, pos, faces, uv, layer, layers: int, tangents, normals, spread, into=None):
    """A mesh of one cluster's shells at one level: its vertices (relative to its
    object's origin) and point attributes, and its faces two-sided; `into`: an
    old mesh of ours to fill again instead (its geometry and materials cleared).

    Written through attributes where this Blender has them (the corners'
    vertices, the UV map, the custom normals): at 100 K strands a build makes
    ~12 000 of these meshes, and the RNA paths (loops, uv_layers, split
    normals) were ~2.5 of a mesh's ~4.5 ms (measured, bpy 5.0)."""
    mesh = into if into is not None else bpy.data.meshes.new(name)
    if into is not None:
        mesh.clear_geometry()  # every attribute of ours goes with it
        mesh.materials.clear()
        if mesh.name != name:
            mesh.name = name
    faces, uv, layer, far = two_sided(faces, uv, layer, layers)
    faces = np.ascontiguousarray(faces, np.int32)
    mesh.vertices.add(len(pos))
    mesh.vertices.foreach_set("co", np.ascontiguousarray(pos, np.float32).ravel())
    mesh.loops.add(faces.size)
    corners = mesh.attributes.get(".corner_vert")
    if corners is not None:
        corners.data.foreach_set("value", faces.ravel())
    else:
        mesh.loops.foreach_set("vertex_index", faces.ravel())
    mesh.polygons.add(len(faces))
    mesh.polygons.foreach_set("loop_start", np.arange(len(faces), dtype=np.int32) * 4)
    if len(faces) and ("sharp_face" in mesh.attributes or not mesh.polygons[0].use_smooth):  # smooth since 4.1
        mesh.polygons.foreach_set("use_smooth", np.ones(len(faces), bool))
    mesh.update(calc_edges=True)
    mesh.attributes.new("UVMap", "FLOAT2", "CORNER").data.foreach_set("vector", np.ascontiguousarray(uv).ravel())
    for attr, values in (("satf_tangent", tangents), ("satf_normal", normals)):
        mesh.attributes.new(attr, "FLOAT_VECTOR", "POINT").data.foreach_set("vector", values.ravel())
    mesh.attributes.new("satf_layer", "INT", "FACE").data.foreach_set("value", layer)
    mesh.attributes.new("satf_far", "INT", "FACE").data.foreach_set("value", far)
    mesh.attributes.new("satf_spread", "FLOAT", "POINT").data.foreach_set("value", spread)
    _set_normals(mesh, normals)
    return mesh


def _set_normals(mesh, normals) -> None:
    """The custom normals: per point as they are (`custom_normal`, Blender's free
    normals, where it has them), else through the split normals, which encode
    them in each corner's fan and bend some corners of the two-sided faces."""
    if _FREE_NORMALS[0] is not False:
        try:
            free = mesh.attributes.new("custom_normal", "FLOAT_VECTOR", "POINT")
        except RuntimeError:  # a name this Blender keeps for itself
            free = None
        if free is not None:
            free.data.foreach_set("vector", np.ascontiguousarray(normals, np.float32).ravel())
            if _FREE_NORMALS[0] or mesh.has_custom_normals:
                _FREE_NORMALS[0] = True
                return
            mesh.attributes.remove(free)  # an attribute of that name alone: not normals in this Blender
        _FREE_NORMALS[0] = False
    mesh.normals_split_custom_set_from_vertices(normals)


def _cluster_points(shells: Shells, cluster: int, origin):
    """One cluster's point arrays for its meshes: positions relative to `origin`,
    tangents, normals and the strands' spread (each a row per vertex)."""
    pos = shells.positions[cluster].reshape(-1, 3) - np.asarray(origin, np.float32)
    spread = np.zeros(len(pos), np.float32)
    if shells.tangent_spread is not None:
        spread[:] = shells.tangent_spread[cluster]
    return pos, shells.tangents[cluster].reshape(-1, 3), shells.normals[cluster].reshape(-1, 3), spread


def _level_mesh(name: str, shells: Shells, cluster: int, level: int, points, into=None):
    """A new mesh (or `into` filled again) of one cluster at `level`
    (hrir.shells.level_mesh) from its point arrays at level 0
    (_cluster_points' order: pos, tangents, normals, spread)."""
    vertices, faces, uv, layer = hrir_shells.level_mesh(shells, cluster, level)
    pos, tangents, normals, spread = (a[vertices] for a in points) if level else points
    return _new_mesh(name, pos, faces, uv, layer, shells.layers, tangents, normals, spread, into)


def _point_values(mesh, attr: str, width: int) -> np.ndarray:
    values = np.empty(len(mesh.vertices) * width, np.float32)
    mesh.attributes[attr].data.foreach_get("vector" if width == 3 else "value", values)
    return values.reshape(-1, width) if width > 1 else values


def level_from_mesh(fine, shells: Shells, cluster: int, level: int):
    """Cluster `cluster`'s mesh at a coarser level (hrir.shells.level_mesh), its
    vertices and point attributes read from its fine mesh, so that it lies where
    that one does whatever moved since (the shells give faces and UVs only)."""
    if len(fine.vertices) != shells.layers * shells.sections * (shells.sectors + 1):
        raise ValueError(f"mesh '{fine.name}' has {len(fine.vertices)} vertices, not these shells' cluster's")
    pos = np.empty(len(fine.vertices) * 3, np.float32)
    fine.vertices.foreach_get("co", pos)
    points = (pos.reshape(-1, 3), *(_point_values(fine, a, 3) for a in ("satf_tangent", "satf_normal")))
    return _with_materials(
        _level_mesh(f"{fine.name} L{level}", shells, cluster, level, (*points, _point_values(fine, "satf_spread", 1))),
        fine,
    )


def _with_materials(mesh, fine):
    """`mesh` given the fine mesh's materials."""
    for material in fine.materials:
        mesh.materials.append(material)
    return mesh


def level_of(obj, shells: Shells, level: int):
    """The object's mesh at `level`, made from its fine mesh the first time it is
    asked for (and again if it was deleted); kept in the object's custom
    properties, which make it a user of each, so a saved file keeps them."""
    fine = obj.get(LEVEL_KEYS[0])
    if not isinstance(fine, bpy.types.Mesh):  # shells built before levels existed: the data is the fine mesh
        fine = obj.data
        obj[LEVEL_KEYS[0]] = fine
    level = min(max(int(level), 0), len(LEVEL_KEYS) - 1)
    if level == 0:
        return fine
    mesh = obj.get(LEVEL_KEYS[level])
    if not isinstance(mesh, bpy.types.Mesh):
        mesh = level_from_mesh(fine, shells, int(obj["satf_cluster"]), level)
        obj[LEVEL_KEYS[level]] = mesh
    return mesh


def show_levels(objects, shells: Shells, levels) -> int:
    """Point every cluster's object at its mesh for `levels` (per cluster; None:
    every one at level 0), so the triangles drawn follow the screen as the
    maps' work does; returns the faces shown."""
    shown = 0
    for obj in objects:
        if not is_generated(obj):
            continue
        c = int(obj["satf_cluster"])
        mesh = level_of(obj, shells, int(levels[c]) if levels is not None and c < len(levels) else 0)
        if obj.data != mesh:
            obj.data = mesh
        shown += len(mesh.polygons)
    return shown


def _own_meshes(obj) -> list:
    """The object's level meshes (LEVEL_KEYS' order) that nothing but it uses,
    so a rebuild may fill them again; None for any other (the artist's too)."""
    own = []
    for key in LEVEL_KEYS:
        mesh = obj.get(key)
        if not isinstance(mesh, bpy.types.Mesh) or mesh.library is not None or mesh in own:
            own.append(None)  # not a mesh, linked from a library, or one level's already
            continue
        ours = (obj.data == mesh) + sum(obj.get(k) == mesh for k in LEVEL_KEYS)
        own.append(mesh if mesh.users == ours else None)
    return own


def _meshes_of(obj) -> list:
    """The meshes an object of ours shows or keeps (its data and its levels')."""
    return [m for m in (obj.data, *(obj.get(k) for k in LEVEL_KEYS)) if isinstance(m, bpy.types.Mesh)]


def _cluster_order(obj):
    """Old shells in their clusters' order (any value an artist typed in last), so a
    rebuild gives each cluster the object that had its number."""
    c = obj.get("satf_cluster")
    return (0, c, obj.name) if isinstance(c, int) else (1, 0, obj.name)


def replace_shells(context, source, shells: Shells, material=None, levels: bool = True):
    """Put `shells` into the source's generated collection, one object per
    cluster (its fine mesh and, with `levels`, its coarser levels' meshes),
    replacing what was there. The objects and meshes there are filled again
    where they can be (IDs removed and made anew cost Blender far more: at
    100 K strands a rebuild spent ~18 of its ~42 s removing them, measured);
    the rest are removed or made. Returns the collection and the objects."""
    collection = shell_collection(context, source)
    old = sorted((o for o in collection.objects if is_generated(o)), key=_cluster_order)
    remove_objects(old[shells.clusters :])
    old = old[: shells.clusters]
    inverse = source.matrix_world.inverted()  # vertices are in world space
    count = len(LEVEL_KEYS) if levels else 1
    meshes = []  # every mesh before any new object: a material given to a mesh is looked for on each
    for c in range(shells.clusters):
        origin = shells.section_points[c].mean(axis=0)
        name = f"{COLLECTION_PREFIX}: {source.name} {c:03d}"
        points = _cluster_points(shells, c, origin)
        into = _own_meshes(old[c]) if c < len(old) else [None] * len(LEVEL_KEYS)
        mesh = _level_mesh(name, shells, c, 0, points, into[0])
        if material is not None:
            mesh.materials.append(material)
        # the coarser levels from the arrays in hand, as level_of would make them from the fine mesh
        coarse = [
            _with_materials(_level_mesh(f"{mesh.name} L{n}", shells, c, n, points, into[n]), mesh)
            for n in range(1, count)
        ]
        meshes.append((origin, name, [mesh, *coarse]))
    made, replaced = [], []  # replaced: the old objects' meshes, those not filled again removed below
    for c, (origin, name, level_meshes) in enumerate(meshes):
        if c < len(old):
            obj = old[c]
            replaced += _meshes_of(obj)
            obj.data = level_meshes[0]
            if obj.name != name:
                obj.name = name
        else:
            obj = bpy.data.objects.new(name, level_meshes[0])
            collection.objects.link(obj)
        visibility.shells_cast_nothing(obj)
        obj.location = origin
        obj.parent = source
        obj.matrix_parent_inverse = inverse
        obj["satf_source"] = source.name
        obj["satf_cluster"] = c
        obj["satf_layers"] = shells.layers
        for n, key in enumerate(LEVEL_KEYS):
            if n < len(level_meshes):
                obj[key] = level_meshes[n]
            elif key in obj:
                del obj[key]
        made.append(obj)
    _remove_unused(replaced)  # levels no longer made, and meshes made before the levels were kept
    scene_walk.objects_changed()
    return collection, made
