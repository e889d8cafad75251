"""The scene in: Blender's camera and lights as hrir.scene objects, and a key
of everything the maps depend on, so maps are refreshed only when it changes."""

import hashlib
import math

import numpy as np

from ..hrir.lights import area_of
from ..hrir.occluders import Occluders
from ..hrir.scene import LIGHT_KINDS, Camera, Light
from . import scene_walk


def render_size(scene) -> tuple[int, int]:
    r = scene.render
    scale = r.resolution_percentage / 100.0
    return max(1, round(r.resolution_x * scale)), max(1, round(r.resolution_y * scale))


def camera_of(scene, size: tuple[int, int] | None = None) -> Camera:
    """The scene camera (world space), its vertical field of view from the sensor fit."""
    obj = scene.camera
    if obj is None:
        raise ValueError("the scene has no camera: add one, or set Scene > Camera")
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


def lights_of(scene, problems: list | None = None) -> list[Light]:
    """Every visible light of the scene, strength = Blender's energy (W/m² for a
    sun, W for the others), colour linear. A lamp that cannot be simulated (a
    negative strength) is left out and said in `problems`; the rest still light."""
    out = []
    for obj in scene_walk.objects(scene, "LIGHT"):
        if obj.hide_render or not obj.visible_get():
            continue
        data = obj.data
        m = np.array(obj.matrix_world, np.float64)
        kwargs = {
            "position": m[:3, 3],
            "direction": -m[:3, 2],
            "colour": np.array(data.color, np.float64),
            "strength": float(data.energy),
            "shadow": bool(data.use_shadow),
            "name": obj.name,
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
            continue
        if problems is not None:
            problems.extend(_odd_lamp(obj.name, data, kwargs))
    return out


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


_OCCLUDERS: dict[str, tuple] = {}  # per object: (polygon count, digest, world-space triangles) as last read
_LAST_READ: dict[str, Occluders] = {}  # per scene: occluders_of's last result, which a view change keeps


def _mesh_triangles(obj, depsgraph) -> tuple[np.ndarray, bytes]:
    """The evaluated mesh of `obj` as world-space triangles (T x 3 x 3) and a digest
    of its vertices and matrix; triangulated again only when that digest changed."""
    evaluated = obj.evaluated_get(depsgraph)
    mesh = evaluated.data
    co = np.empty(len(mesh.vertices) * 3, np.float32)
    mesh.vertices.foreach_get("co", co)
    matrix = np.array(evaluated.matrix_world, np.float64)
    digest = hashlib.blake2b(co.tobytes(), digest_size=16)
    digest.update(matrix.tobytes())
    digest = digest.digest()
    last = _OCCLUDERS.get(obj.name)
    if last is None or last[:2] != (len(mesh.polygons), digest):
        mesh.calc_loop_triangles()
        tri = np.empty(len(mesh.loop_triangles) * 3, np.int32)
        mesh.loop_triangles.foreach_get("vertices", tri)
        world = co.reshape(-1, 3).astype(np.float64) @ matrix[:3, :3].T + matrix[:3, 3]
        last = _OCCLUDERS[obj.name] = (len(mesh.polygons), digest, world[tri].reshape(-1, 3, 3))
    return last[2], digest


def occluders_of(scene, depsgraph, generated, changed=None) -> Occluders:
    """Every mesh of the scene that casts shadows in renders (not the hair's own
    shells, named by `generated(obj)`), as world-space triangles. With `changed`
    (the object names the depsgraph updated) an object outside it keeps what was
    read last, without reading its vertices again."""
    parts, names, digest = [], [], hashlib.blake2b(digest_size=16)
    for obj in scene_walk.objects(scene, "MESH"):
        if generated(obj) or obj.hide_render or not obj.visible_get():
            continue
        if not getattr(obj, "visible_shadow", True):
            continue
        last = _OCCLUDERS.get(obj.name)
        if changed is not None and obj.name not in changed and last is not None:
            tri, key = last[2], last[1]
        else:
            tri, key = _mesh_triangles(obj, depsgraph)
        if len(tri):
            parts.append(tri)
            names.append(obj.name)
            digest.update(key)
    for gone in [name for name in _OCCLUDERS if name not in scene.objects]:  # the few read, not every object
        del _OCCLUDERS[gone]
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
