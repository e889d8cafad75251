"""The scene in: Blender's camera and lights as hrir.scene objects, and a key
of everything the maps depend on, so maps are refreshed only when it changes."""

import hashlib
import math

import bpy
import numpy as np

from ...hrir.lights import area_of
from ...hrir.occluders import Occluders
from ...hrir.scene import LIGHT_KINDS, Camera, Light
from . import scene_walk


def render_size(scene) -> tuple[int, int]:
    r = scene.render
    scale = r.resolution_percentage / 100.0
    return max(1, round(r.resolution_x * scale)), max(1, round(r.resolution_y * scale))


def depsgraph_of(scene):
    """The scene's own evaluated depsgraph: the context's where it is the
    context's scene, else one of its own view layers' (a window's, or the first
    one rendered), evaluated here. The context's view layer is another scene's
    when a script or a compositor renders several (issue 31 §9)."""
    context = bpy.context
    if context.scene == scene:
        return context.evaluated_depsgraph_get()
    windows = context.window_manager.windows if context.window_manager is not None else ()
    layer = next((w.view_layer for w in windows if w.scene == scene), None)
    if layer is None:
        layer = next((v for v in scene.view_layers if v.use), scene.view_layers[0])
    with context.temp_override(scene=scene, view_layer=layer):
        return context.evaluated_depsgraph_get()


def holding(obj, scene, depsgraph=None):
    """`depsgraph` where it evaluated `obj`, else the scene's own: a render's holds
    nothing hidden in renders (the curves, with Hair Casts Shadows off), and the
    original curves would read without their modifiers."""
    if depsgraph is not None and obj.evaluated_get(depsgraph).is_evaluated:
        return depsgraph
    return depsgraph_of(scene)


def evaluated(obj, depsgraph):
    """`obj` as `depsgraph` evaluated it: only the context's depsgraph writes its
    matrices back to the originals, so another scene's would be read stale."""
    return obj.evaluated_get(depsgraph) if depsgraph is not None else obj


def camera_of(scene, size: tuple[int, int] | None = None, depsgraph=None) -> Camera:
    """The scene camera (world space), its vertical field of view from the sensor
    fit; as `depsgraph` evaluated it, where one is given."""
    obj = scene.camera
    if obj is None:
        raise ValueError("the scene has no camera: add one, or set Scene > Camera")
    obj = evaluated(obj, depsgraph)
    width, height = size or render_size(scene)
    m = np.array(obj.matrix_world, np.float64)
    forward, up = -m[:3, 2], m[:3, 1]
    data = obj.data
    aspect = width / height
    if data.type == "ORTHO":
        extent = (
            data.ortho_scale
            if (data.sensor_fit == "VERTICAL" or (data.sensor_fit == "AUTO" and aspect < 1))
            else data.ortho_scale / aspect
        )
        return Camera(m[:3, 3], forward, up, width=width, height=height, ortho_scale=extent)
    half = math.atan(0.5 * (data.sensor_height if data.sensor_fit == "VERTICAL" else data.sensor_width) / data.lens)
    fits_width = data.sensor_fit == "HORIZONTAL" or (data.sensor_fit == "AUTO" and aspect >= 1)
    fov = 2 * half if data.sensor_fit == "VERTICAL" or not fits_width else 2 * math.atan(math.tan(half) / aspect)
    return Camera(m[:3, 3], forward, up, fov=fov, width=width, height=height)


def camera_of_view(view_matrix, window_matrix, width: int, height: int) -> Camera:
    """A viewport's view as a Camera: its pose from the view matrix (world to
    view), its field of view or orthographic extent from the projection (window)
    matrix, its size the region's (at least a pixel)."""
    try:
        inverse = np.linalg.inv(np.asarray(view_matrix, np.float64))
    except np.linalg.LinAlgError:
        inverse = np.full((4, 4), np.nan)
    proj = np.asarray(window_matrix, np.float64)
    if not (np.isfinite(inverse).all() and np.isfinite(proj).all() and proj[1, 1] > 0):
        raise ValueError("the viewport's view or projection matrix is not usable")
    size = {"width": max(1, int(width)), "height": max(1, int(height))}
    pose = (inverse[:3, 3], -inverse[:3, 2], inverse[:3, 1])
    if abs(proj[3, 3] - 1.0) < 1e-9:  # orthographic: y_ndc = 2 y / extent
        return Camera(*pose, ortho_scale=2.0 / proj[1, 1], **size)
    return Camera(*pose, fov=2.0 * math.atan(1.0 / proj[1, 1]), **size)


def lights_of(scene, problems: list | None = None, depsgraph=None) -> list[Light]:
    """Every visible light of the scene, strength = Blender's energy (W/m² for a
    sun, W for the others), colour linear. A lamp that cannot be simulated (a
    negative strength) is left out and said in `problems`; the rest still light.
    With `depsgraph`: visible in its view layer and placed as it evaluated them
    (without, the context's view layer, which may be another scene's), and the
    lamps it holds only as instances too (`_instanced_lamps`)."""
    out = []
    layer = depsgraph.view_layer if depsgraph is not None else None
    for obj in scene_walk.objects(scene, "LIGHT"):
        if obj.hide_render or not obj.visible_get(view_layer=layer):
            continue
        lamp = evaluated(obj, depsgraph)
        _add_light(out, lamp.data, np.array(lamp.matrix_world, np.float64), obj.name, problems)
    if depsgraph is not None:
        _instanced_lamps(depsgraph, out, problems)
    return out


def _instanced_lamps(depsgraph, out: list, problems) -> None:
    """The lamps that reach the render only as instances (in a collection an
    Empty instances, or geometry nodes' instances), which EEVEE and Cycles light
    with as they light with any lamp: each placed by its instance's matrix and
    named by its instancer and itself ("Empty ▸ Lamp", numbered where one
    instancer places it more than once)."""
    count: dict[str, int] = {}
    for inst in depsgraph.object_instances:
        if not inst.is_instance or inst.object.type != "LIGHT" or inst.object.original.hide_render:
            continue
        parent = inst.parent.original.name if inst.parent is not None else "instance"
        base = f"{parent} ▸ {inst.object.original.name}"
        count[base] = count.get(base, 0) + 1
        name = base if count[base] == 1 else f"{base} {count[base]}"
        _add_light(out, inst.object.data, np.array(inst.matrix_world, np.float64), name, problems)


def _add_light(out: list, data, m: np.ndarray, name: str, problems) -> None:
    """One lamp (its light data, world matrix and name) as an hrir.scene.Light in `out`."""
    kwargs = {
        "position": m[:3, 3],
        "direction": -m[:3, 2],
        "colour": np.array(data.color, np.float64),
        "strength": float(data.energy),
        "shadow": bool(data.use_shadow),
        "name": name,
    }
    if data.type == "SPOT":
        kwargs["spot_angle"] = float(data.spot_size)
        kwargs["spot_blend"] = float(data.spot_blend)
    if data.type == "AREA":
        kwargs["area"] = area_of(data.shape, float(data.size), float(data.size_y))
    if data.type in ("POINT", "SPOT"):
        kwargs["radius"] = float(getattr(data, "shadow_soft_size", 0.0))
    if data.type == "SUN":
        kwargs["radius"] = float(getattr(data, "angle", 0.0))
    if data.type != "SUN" and getattr(data, "use_custom_distance", False):
        kwargs["cutoff"] = float(data.cutoff_distance)
    try:
        out.append(Light(data.type, **kwargs))
    except ValueError as exc:
        if problems is None:
            raise
        problems.append(f"{exc}; left out")
        return
    if problems is not None:
        problems.extend(_odd_lamp(name, data, kwargs))


def _odd_lamp(name: str, data, kwargs: dict) -> list[str]:
    """What a lamp's settings make of it when they sit at an edge (it is still simulated)."""
    said = []
    if data.type == "SPOT" and kwargs["spot_angle"] < math.radians(0.5):
        said.append(f"light '{name}': a spot of size {math.degrees(kwargs['spot_angle']):.2g}° lights almost nothing")
    if data.type == "SPOT" and kwargs["spot_angle"] > math.pi - 1e-6:
        said.append(f"light '{name}': a spot of size 180° lights a half space, as a point lamp would")
    if data.type == "AREA" and kwargs["area"] <= 0:
        said.append(f"light '{name}': an area lamp of size 0 is simulated as a point-like emitter")
    if kwargs["strength"] == 0 or not any(kwargs["colour"]):
        said.append(f"light '{name}': its strength or colour is zero: it lights nothing")
    return said


def view_key(camera: Camera, lights: list[Light]) -> tuple:
    """What the maps depend on besides the hair, rounded so that float noise is no
    change: the camera, and each light's kind, name, place, aim, cone, reach and
    shadow flag. Not colour or strength: the material reads those (light
    properties), and a colour change must not remake every map."""
    parts = [camera.position, camera.forward, camera.up, [camera.fov, camera.width, camera.height]]
    parts.append([camera.ortho_scale if camera.ortho_scale is not None else -1.0])
    names = []
    for light in lights:
        cutoff = light.cutoff if light.cutoff is not None else -1.0
        shape = [LIGHT_KINDS.index(light.kind), light.shadow, light.spot_angle, cutoff]
        parts += [light.position, light.direction, shape]
        names.append(light.name)
    numbers = np.round(np.concatenate([np.ravel(np.asarray(p, np.float64)) for p in parts]), 7).tolist()
    return (*names, *numbers)


# per plain mesh object, by (depsgraph mode, name): (digest, world-space triangles) as last read
_OCCLUDERS: dict[tuple, tuple] = {}
_LOCAL: dict[bytes, np.ndarray] = {}  # an instanced mesh's object-space triangles, by its digest
LOCAL_KEPT = 256  # instanced meshes kept beyond the last read's
_LAST_READ: dict[str, Occluders] = {}  # per scene: occluders_of's last result, which a view change keeps


def _vertices(mesh):
    """A mesh's vertices (V x 3) and a digest of them and its face count, still open."""
    co = np.empty(len(mesh.vertices) * 3, np.float32)
    mesh.vertices.foreach_get("co", co)
    digest = hashlib.blake2b(co.tobytes(), digest_size=16)
    digest.update(len(mesh.polygons).to_bytes(8, "little"))
    return co.reshape(-1, 3).astype(np.float64), digest


def _triangles(mesh, co: np.ndarray) -> np.ndarray:
    mesh.calc_loop_triangles()
    tri = np.empty(len(mesh.loop_triangles) * 3, np.int32)
    mesh.loop_triangles.foreach_get("vertices", tri)
    return co[tri].reshape(-1, 3, 3)


def _mesh_triangles(obj, key: tuple) -> tuple[bytes, np.ndarray]:
    """An evaluated mesh object as world-space triangles (T x 3 x 3) and a digest
    of its vertices and matrix; triangulated again only when that digest changed."""
    co, digest = _vertices(obj.data)
    matrix = np.array(obj.matrix_world, np.float64)
    digest.update(matrix.tobytes())
    digest = digest.digest()
    last = _OCCLUDERS.get(key)
    if last is None or last[0] != digest:
        last = _OCCLUDERS[key] = (digest, _triangles(obj.data, co @ matrix[:3, :3].T + matrix[:3, 3]))
    return last


def _local_triangles(mesh, used: set) -> tuple[bytes, np.ndarray]:
    """An instanced mesh in its own space (T x 3 x 3) and its digest: triangulated once
    however many instances draw it."""
    co, digest = _vertices(mesh)
    digest = digest.digest()
    tri = _LOCAL.get(digest)
    if tri is None:
        tri = _LOCAL[digest] = _triangles(mesh, co)
    used.add(digest)
    return digest, tri


def _casts(obj, view_layer, generated) -> bool:
    """Whether the object heading an entry (the instancer of an instance) shadows the
    hair in renders: not the hair's own (its shells, hair curves: the maps hold their
    shadow), not hidden in renders nor in the depsgraph's view layer, casting shadows."""
    return not (
        generated(obj)
        or obj.type == "CURVES"
        or obj.hide_render
        or not obj.visible_get(view_layer=view_layer)
        or not getattr(obj, "visible_shadow", True)
    )


def occluders_of(scene, depsgraph, generated, changed=None) -> Occluders:
    """Every mesh that casts shadows in renders, as world-space triangles, read as
    EEVEE and Cycles read them: from the depsgraph's instances, so collection,
    geometry-nodes and particle instances count, and curves, text and metaballs by
    the meshes they evaluate to (they come as their own entries). Left out: the
    hair's own shells (`generated(obj)`) and hair curves, what `_casts` refuses (for
    an instance: its instancer's flags and its own, as Cycles takes both). With
    `changed` (the object names the depsgraph updated) a plain mesh outside it keeps
    what was read last; instances are read every time, each mesh once, placed by
    every instance's matrix. Measured (bpy 5.0.1, 2 busy cores): 1 000 Empties
    instancing a quad ~8-13 ms a read, 1 000 geometry-nodes instances ~4-10 ms;
    the walk costs ~1.4 ms more than scene.objects' at 4 000 shell objects."""
    parts, names, digest = [], [], hashlib.blake2b(digest_size=16)
    layer, mode = depsgraph.view_layer, depsgraph.mode
    heads: dict[str, bool] = {}  # whether each entry's head casts, asked once a read
    meshes: dict[int, tuple] = {}  # the instanced meshes read this time, by address: (digest, triangles)
    placed: dict[bytes, tuple] = {}  # per instanced mesh: (its triangles, [instance matrices])
    used, seen = set(), set()
    for inst in depsgraph.object_instances:
        obj = inst.object
        if obj.type != "MESH" or obj.hide_render or not getattr(obj, "visible_shadow", True):
            continue
        instance = inst.is_instance
        if not (instance or inst.show_self):  # an instancer that does not show itself
            continue
        head = (inst.parent if instance else obj).original
        casts = heads.get(head.name)
        if casts is None:
            casts = heads[head.name] = _casts(head, layer, generated)
            if casts:
                names.append(head.name)
        if not casts or generated(obj):
            continue
        if not instance:
            key = (mode, head.name)
            seen.add(key)
            last = _OCCLUDERS.get(key)
            if changed is None or head.name in changed or last is None:
                last = _mesh_triangles(obj, key)
            parts.append(last[1])
            digest.update(last[0])
            continue
        mesh = obj.data
        read = meshes.get(mesh.as_pointer())
        if read is None:
            read = meshes[mesh.as_pointer()] = _local_triangles(mesh, used)
        placed.setdefault(read[0], (read[1], []))[1].append(np.array(inst.matrix_world, np.float64))
    for key, (local, matrices) in placed.items():
        m = np.array(matrices)
        world = np.einsum("nij,tkj->ntki", m[:, :3, :3], local) + m[:, None, None, :3, 3]
        parts.append(world.reshape(-1, 3, 3))
        digest.update(key)
        digest.update(m.tobytes())
    # what this depsgraph no longer draws (deleted, hidden): no name looked up (~0.1 ms each at 4 000 objects)
    for gone in [key for key in _OCCLUDERS if key[0] == mode and key not in seen]:
        del _OCCLUDERS[gone]
    if len(_LOCAL) > LOCAL_KEPT + len(used):
        for stale in [key for key in _LOCAL if key not in used]:
            del _LOCAL[stale]
    parts = [p for p in parts if len(p)]
    read = Occluders(np.concatenate(parts), tuple(names), digest.digest()) if parts else Occluders(np.zeros((0, 3, 3)))
    _LAST_READ[scene.name] = read
    return read


def last_occluders(scene) -> Occluders | None:
    """The scene's occluders as occluders_of last read them (the handlers read
    them again after every depsgraph update), or None since forget_occluders:
    a viewport's view change moves no mesh, and walking thousands of cluster
    objects again cost ~85 ms a look at 3 998 (measured)."""
    return _LAST_READ.get(scene.name)


def forget_occluders() -> None:
    """A new file, an undo: the next read walks the scene again."""
    _LAST_READ.clear()
