"""The on-line phase in Blender: per groom, the hrir MapBuilder kept for the
session, the maps written into two float images, the lights into the scene
properties the material reads, and handlers that refresh all of it when the
camera, a light or the hair changed (viewport) and before every frame of a
render, and only then.
"""

import contextlib
import dataclasses
import hashlib
import time
import uuid

import bpy
import numpy as np
from bpy.app.handlers import persistent

from ..hrir import db as hrir_db
from ..hrir import effects, satf
from ..hrir import shells as hrir_shells
from ..hrir.effects import MAX_LIGHTS
from ..hrir.shells import Shells
from . import cache, material, pipeline, scene_read, shell_mesh, world_read


@dataclasses.dataclass
class GroomState:
    shells: Shells
    clusters: object  # hrir.cluster.Clusters, kept so that moved hair refits cheaply
    builder: satf.MapBuilder
    centre: np.ndarray
    radius: float
    hair: bytes = b""  # digest of the curves (object space) the shells were fitted to
    matrix: np.ndarray | None = None  # the object's world matrix then
    last: tuple | None = None  # the key the maps were last made for
    plan: effects.Plan | None = None
    seconds: float = 0.0
    updates: int = 0  # how many times the maps were made
    warnings: list = dataclasses.field(default_factory=list)  # lamps left out, said in the log and the panel
    images: satf.Images | None = None  # the RGBA buffers the update writes and the images are set from


_STATE: dict[str, GroomState] = {}
_VIEW = [None]  # the viewport's view the maps follow (operators/viewport.py), or None: the scene camera
_RENDERING = [False]  # between render_pre and render_post / render_cancel: the render camera wins
_PROBLEMS: dict[str, str] = {}  # source name -> why its last refresh failed (panel, batch)
REFRESH_FAILURES = (ValueError, FloatingPointError, hrir_db.DBError, OSError)
_BUSY = False  # a refresh writes to the scene, which must not trigger another


def new_key() -> str:
    return uuid.uuid4().hex[:8]


def image_names(key: str) -> tuple[str, str]:
    return f"SATF reflectance {key}", f"SATF opacity {key}"


def material_name(key: str) -> str:
    return f"SATF Hair {key}"


def _state(key, clusters, shells, builder, hair, matrix) -> GroomState:
    """A groom's session state; its centre and radius are its shells' bounds."""
    pts = shells.positions.reshape(-1, 3)
    lo, hi = pts.min(0), pts.max(0)
    state = GroomState(shells, clusters, builder, (lo + hi) / 2.0, float(np.linalg.norm(hi - lo)) / 2.0, hair, matrix)
    _STATE[key] = state
    return state


def _holds_pixels(img, width: int, height: int) -> bool:
    """Whether the image is this size and its pixels can be written (reading
    them loads a packed one; an unpacked one whose file is gone has none)."""
    if tuple(img.size) != (width, height) or img.library is not None:
        return False
    return len(img.pixels) == width * height * 4 and img.has_data


def _image(name: str, width: int, height: int):
    """The groom's float image `name` at this size, made anew when missing, of
    another size or without pixels (an appended or pasted copy whose maps were
    never packed: writing into it failed)."""
    img = bpy.data.images.get(name)
    if img is not None and not _holds_pixels(img, width, height):
        bpy.data.images.remove(img)
        img = None
    if img is None:
        img = bpy.data.images.new(name, width, height, alpha=True, float_buffer=True)
    img.colorspace_settings.name = "Non-Color"
    img.alpha_mode = "CHANNEL_PACKED"  # four data channels, not colour and opacity
    return img


def hair_digest(source, depsgraph=None) -> bytes:
    """A digest of the evaluated curves in object space: what the fit saw."""
    data = source.evaluated_get(depsgraph).data if depsgraph is not None else source.data
    points = np.empty(len(data.points) * 3, np.float32)
    data.position_data.foreach_get("vector", points)
    h = hashlib.blake2b(points.tobytes(), digest_size=16)
    h.update(len(data.curves).to_bytes(8, "little"))
    return h.digest()


def _relink(key: str) -> None:
    """Point the groom's material at its current images (after they were remade)."""
    mat = bpy.data.materials.get(material_name(key))
    if mat is None:
        return
    textures = [n for n in mat.node_tree.nodes if n.bl_idname == "ShaderNodeTexImage"]
    for node, name in zip(textures, image_names(key), strict=False):
        node.image = bpy.data.images[name]


def _track(key: str, clusters, shells: Shells, db, hair: bytes = b"", matrix=None) -> GroomState:
    """The session state of a groom's shells, and its two images at the atlas size."""
    builder = satf.MapBuilder(shells, db)
    re_name, op_name = image_names(key)
    _image(re_name, builder.width, builder.height)
    _image(op_name, builder.width, builder.height)
    _relink(key)
    return _state(key, clusters, shells, builder, hair, matrix)


def attach(context, source, clusters, shells: Shells, db):
    """Material, images and session state for a groom's new shells; returns the material."""
    s = source.satf
    if not s.groom_key:
        s.groom_key = new_key()
    key = s.groom_key
    _track(
        key, clusters, shells, db, hair_digest(source, context.evaluated_depsgraph_get()), np.array(source.matrix_world)
    )
    old = bpy.data.materials.get(material_name(key))
    if old is not None:
        bpy.data.materials.remove(old)
    return _new_material(source)


def _new_material(source, slots: int = 1, secondary: bool = True, world: bool = False):
    """The groom's material (named for its key) on its images; refresh() gives it
    the shape the plan asks for."""
    s = source.satf
    re_name, op_name = image_names(s.groom_key)
    images = bpy.data.images[re_name], bpy.data.images[op_name]
    key, look = s.groom_key, s.appearance()
    return material.groom_material(material_name(key), key, *images, look, slots, secondary, world)


def _reshape(source, mat, plan):
    """A material with as many light groups as the plan simulates, the secondary
    highlight only while its toggle is on and the world's term only while the
    world lights the hair, rebuilt (a shader compile) only when that shape
    changes; the shells' meshes are pointed at it."""
    wanted = (len(plan.lights), bool(source.satf.use_secondary), plan.world is not None)
    if material.shape_of(mat) == wanted:
        return mat
    name = mat.name
    mat.name = f"{name} (old)"
    new = _new_material(source, *wanted)
    mat.user_remap(new)
    bpy.data.materials.remove(mat)
    new.name = name
    return new


def _fit(scene, source, previous: GroomState | None = None) -> GroomState:
    """The shells' arrays of `source` as its settings and curves give them, and
    its session state (with `previous`, only the cylinders are fitted again)."""
    _, clusters, shells = pipeline.build_for_object(
        bpy.context, source, previous=previous.clusters if previous else None
    )
    digest = hair_digest(source, bpy.context.evaluated_depsgraph_get())
    db = previous.builder.db if previous else db_for(scene)
    return _track(source.satf.groom_key, clusters, shells, db, digest, np.array(source.matrix_world))


def restore(scene, source) -> GroomState:
    """After a file is opened: the shells' arrays again (the fit is deterministic
    for the saved settings and curves), the images, the session state; the
    meshes and the material in the file are kept as they are."""
    return _fit(scene, source)


def refit(scene, source) -> GroomState:
    """The curves changed: fit again (only the cylinders, when the strands are the
    same ones) and replace the shell meshes (the material and images stay,
    resized if the atlas changed)."""
    state = _fit(scene, source, state_of(source))
    shell_mesh.replace_shells(
        bpy.context, source, state.shells, bpy.data.materials.get(material_name(source.satf.groom_key))
    )
    return state


def follow(scene, source, state: GroomState) -> GroomState:
    """The object moved, its curves did not: move the arrays, keep the meshes."""
    now = np.array(source.matrix_world)
    shells = hrir_shells.transformed(state.shells, now @ np.linalg.inv(state.matrix))
    moved = _state(source.satf.groom_key, state.clusters, shells, state.builder.moved(shells), state.hair, now)
    moved.plan, moved.updates = state.plan, state.updates
    return moved


def forget(source) -> None:
    """Drop a groom's session state, material, images and light properties."""
    key = source.satf.groom_key
    if not key:
        return
    _STATE.pop(key, None)
    mat = bpy.data.materials.get(material_name(key))
    if mat is not None:
        bpy.data.materials.remove(mat)
    for name in image_names(key):
        if name in bpy.data.images:
            bpy.data.images.remove(bpy.data.images[name])
    scene = bpy.context.scene
    props = [p for slot in range(MAX_LIGHTS) for p in material.light_props(key, slot).values()]
    for prop in [*props, *material.world_props(key)]:
        if prop in scene:
            del scene[prop]


def set_view(camera) -> None:
    """The view the maps follow outside renders (an hrir Camera), or None."""
    _VIEW[0] = camera


def rendering() -> bool:
    return _RENDERING[0]


def problem_of(source) -> str | None:
    """Why the groom's last refresh failed, or None."""
    return _PROBLEMS.get(source.name)


def state_of(source) -> GroomState | None:
    return _STATE.get(source.satf.groom_key) if source.satf.groom_key else None


def grooms(scene):
    """The scene's hair Curves objects that have shells."""
    return [o for o in scene.objects if o.type == "CURVES" and o.satf.shells_collection is not None]


def _write_lights(scene, key: str, lights) -> bool:
    """The material's light properties (only those that changed are written)."""
    values = {}
    for slot in range(MAX_LIGHTS):
        props = material.light_props(key, slot)
        parts = dict.fromkeys(props, (0.0, 0.0, 0.0))
        if slot < len(lights):
            li = lights[slot]
            parts = {
                "dir": tuple(-li.direction),  # toward a sun
                "pos": tuple(li.position),
                "col": tuple(li.colour * li.strength),
                "flags": (float(li.kind == "SUN"), float(li.shadow), 1.0),
                "cone": (float(li.kind == "SPOT"), li.cone_cos, (1.0 - li.cone_cos) * li.spot_blend),
                "area": (float(li.kind == "AREA"), li.area, -1.0 if li.cutoff is None else li.cutoff),
            }
        values.update({props[part]: value for part, value in parts.items()})
    return _write_props(scene, values)


def _write_props(scene, values: dict) -> bool:
    """Scene custom properties, each written only if it changed (a write is a scene
    update, which would call the handlers again); returns whether any was."""
    changed = False
    for name, value in values.items():
        value = tuple(float(v) for v in value)
        if name not in scene or tuple(scene[name]) != value:
            scene[name] = value
            changed = True
    return changed


def _write_world(scene, key: str, world) -> bool:
    """The world's SH light into the properties the material reads (zeros: none)."""
    sh = world.sh if world is not None else np.zeros((9, 3))
    return _write_props(scene, dict(zip(material.world_props(key), sh, strict=True)))


def _write_images(key: str, maps: satf.Maps) -> None:
    re_name, op_name = image_names(key)
    h, w = maps.alpha.shape
    if not all(n in bpy.data.images and _holds_pixels(bpy.data.images[n], w, h) for n in (re_name, op_name)):
        for name in (re_name, op_name):  # deleted, or lost their pixels since (a Save Copy unpacks them)
            _image(name, w, h)
        _relink(key)
    images = maps.images
    if images is None:  # maps of their own (the numpy oracle): into the images' layout (hrir.satf.Images)
        images = satf.Images.new(h, w)
        for slot, re in enumerate(maps.reflectance[: satf.IMAGE_LIGHTS]):
            images.reflectance[..., slot] = re
        images.opacity[..., 0] = maps.alpha
        if maps.shadow is not None:
            images.opacity[..., 1] = maps.shadow
        if maps.world is not None:
            images.opacity[..., 2] = maps.world  # the world's light reaching the texel
    bpy.data.images[re_name].pixels.foreach_set(images.reflectance.ravel())
    bpy.data.images[op_name].pixels.foreach_set(images.opacity.ravel())
    for name in (re_name, op_name):
        bpy.data.images[name].update()


def animated(scene, source) -> dict:
    """Which of camera, lights and hair have animation (the planner's 'moves')."""

    def moves(obj):
        return obj is not None and (obj.animation_data is not None and obj.animation_data.action is not None)

    lights = [o for o in scene.objects if o.type == "LIGHT"]
    return {
        "camera": moves(scene.camera),
        "lights": any(moves(o) or moves(o.data) for o in lights),
        "hair": moves(source) or bool(source.modifiers),
    }


def refresh(scene, source, force: bool = False, occluders=None) -> bool:
    """Plan the effects, set the material's shading from the plan, and remake the
    groom's maps if the camera, its lights or the map settings changed (or
    `force`); returns whether the maps were remade. Needs this session's shells.
    `occluders` (the scene's, read once for every groom) are read here if not given.
    The handlers wait meanwhile (evaluating the depsgraph here calls them)."""
    global _BUSY
    was, _BUSY = _BUSY, True
    try:
        return _refresh(scene, source, force, occluders)
    finally:
        _BUSY = was


def scene_occluders(scene, changed=None):
    """The scene's shadow-casting meshes other than any groom's shells; `changed`
    (object names the depsgraph updated) lets the others keep what was read.
    The handlers wait meanwhile (evaluating the depsgraph calls them)."""
    global _BUSY
    was, _BUSY = _BUSY, True
    try:
        depsgraph = bpy.context.evaluated_depsgraph_get()
        return scene_read.occluders_of(scene, depsgraph, shell_mesh.is_generated, changed)
    finally:
        _BUSY = was


def _refresh(scene, source, force: bool, occluders) -> bool:
    state = state_of(source)
    if state is None:
        if source.satf.shells_collection is None or not source.satf.groom_key:
            return False
        state = restore(scene, source)
    s = source.satf
    view = _VIEW[0] if not _RENDERING[0] else None
    camera = view if view is not None else scene_read.camera_of(scene)
    problems = []
    lights = scene_read.lights_of(scene, problems)
    world = world_read.world_of(scene)
    if world.note:
        problems.append(world.note)
    if problems != state.warnings:  # said once, not every refresh
        for line in problems:
            print(f"SATF Hair: '{source.name}': {line}")
        state.warnings = problems
    look = s.appearance()
    toggles = effects.Toggles(s.use_lighting, s.use_shadows, s.use_secondary, s.global_shadows, s.see_through)
    moving = animated(scene, source)
    if occluders is None:
        occluders = scene_occluders(scene)
    plan = effects.plan(
        lights, state.centre, state.radius, look, toggles, moving, camera.position, world, len(occluders)
    )
    state.plan = plan
    mat = bpy.data.materials.get(material_name(s.groom_key))
    if mat is not None:
        mat = _reshape(source, mat, plan)
        material.set_appearance(mat, plan.appearance, s.see_through)
    key = (
        scene_read.view_key(camera, plan.lights),
        plan.shadow,
        plan.through,
        look.kappa,
        look.k_shadow,
        look.shadow_form,
        plan.occluded,
        occluders.key() if plan.occluded or plan.world is not None else b"",
        plan.world.key() if plan.world is not None else b"",  # its shadows are in the maps
        plan.world_through,
    )
    _write_lights(scene, s.groom_key, plan.lights)  # colour and strength change no map
    _write_world(scene, s.groom_key, plan.world)
    if key == state.last and not force:
        return False
    started = time.perf_counter()
    builder = state.builder
    if state.images is None or state.images.opacity.shape[:2] != (builder.height, builder.width):
        state.images = satf.Images.new(builder.height, builder.width)
    maps = builder.update_planned(camera, plan, occluders=occluders, into=state.images)  # it owns its global shadow
    _write_images(s.groom_key, maps)
    state.last, state.seconds = key, time.perf_counter() - started
    state.updates += 1
    return True


def appearance_changed(source, maps: bool = False) -> None:
    """Property callbacks: a shading slider only re-plans and writes the material;
    κ, k_shadow, the shadow form and the toggles remake the maps too."""
    scene = bpy.context.scene
    if scene is None or state_of(source) is None:
        return
    with contextlib.suppress(ValueError):  # no camera yet: the next refresh reports it
        refresh(scene, source, force=maps)


def db_for(scene):
    return hrir_db.cached(cache.cache_folder(), cache.scene_params(scene))


def _refresh_all(scene, moved=None, changed=None) -> None:
    """Refresh every groom of the scene; `moved(source)` says whether its hair may
    have changed (then the digest decides whether to fit again); `changed` the
    objects the depsgraph updated (None: not known), so that other objects' meshes
    are not read again. The occluders are read once for all grooms."""
    global _BUSY
    if _BUSY:
        return
    _BUSY = True
    try:
        occluders = None
        for source in grooms(scene):
            try:
                state = state_of(source)
                if state is not None and moved is not None and moved(source):
                    if hair_digest(source, bpy.context.evaluated_depsgraph_get()) != state.hair:
                        refit(scene, source)
                    elif not np.allclose(np.array(source.matrix_world), state.matrix, rtol=0, atol=1e-9):
                        follow(scene, source, state)
                if occluders is None:
                    occluders = scene_occluders(scene, changed)
                refresh(scene, source, occluders=occluders)
            except REFRESH_FAILURES as exc:  # no camera, hair that cannot be fitted, a cache it cannot write
                _PROBLEMS[source.name] = str(exc)
                print(f"SATF Hair: '{source.name}' not refreshed: {exc}")
            else:
                _PROBLEMS.pop(source.name, None)
    finally:
        _BUSY = False


_CENSUS = [None]  # objects and collections at the last reconcile


def _reconcile(force: bool = False) -> None:
    """Repair copies, pastes and hand deletions when objects or collections came
    or went (ownership.reconcile), and say what was done."""
    from . import ownership  # it builds on this module

    now = ownership.census()
    if now == _CENSUS[0] and not force:
        return
    for line in ownership.reconcile():
        print(f"SATF Hair: {line}")
    _CENSUS[0] = ownership.census()


@persistent
def on_depsgraph_update(scene, depsgraph):
    # read the update list first: a repair below may delete objects it names
    objects = [u for u in depsgraph.updates if isinstance(u.id, bpy.types.Object)]
    touched = {u.id.original.name for u in objects if u.is_updated_geometry or u.is_updated_transform}
    updated = {u.id.original.name for u in objects}
    collections = depsgraph.id_type_updated("COLLECTION")
    global _BUSY
    if not _BUSY:
        _BUSY = True
        try:
            _reconcile(force=collections)
        finally:
            _BUSY = False
    _refresh_all(scene, lambda source: source.name in touched, updated)


@persistent
def on_frame_change(scene, depsgraph=None):
    _refresh_all(scene, lambda source: animated(scene, source)["hair"])


@persistent
def on_render_pre(scene, depsgraph=None):
    """A render starts: its camera, not a viewport's view, makes the maps."""
    _RENDERING[0] = True
    on_frame_change(scene, depsgraph)


@persistent
def on_render_done(*_):
    """The render ended or was cancelled: the viewport's view is followed again."""
    _RENDERING[0] = False


@persistent
def on_load(*_):
    _STATE.clear()
    _PROBLEMS.clear()
    _VIEW[0] = None
    _reconcile(force=True)


@persistent
def on_save(*_):
    """Pack every groom's maps into the .blend as float EXR, so the file shows the
    last maps even where the extension is not installed (it remakes them anyway)."""
    for scene in bpy.data.scenes:
        for source in grooms(scene):
            for name in image_names(source.satf.groom_key):
                img = bpy.data.images.get(name)
                if img is not None and img.has_data:
                    img.file_format = "OPEN_EXR"
                    img.pack()


HANDLERS = (
    (bpy.app.handlers.depsgraph_update_post, on_depsgraph_update),
    (bpy.app.handlers.frame_change_pre, on_frame_change),
    (bpy.app.handlers.render_pre, on_render_pre),
    (bpy.app.handlers.render_post, on_render_done),
    (bpy.app.handlers.render_cancel, on_render_done),
    (bpy.app.handlers.load_post, on_load),
    (bpy.app.handlers.save_pre, on_save),
)


def register_handlers():
    for handlers, fn in HANDLERS:
        if fn not in handlers:
            handlers.append(fn)


def unregister_handlers():
    for handlers, fn in HANDLERS:
        while fn in handlers:
            handlers.remove(fn)
    _STATE.clear()
