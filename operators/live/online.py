"""The on-line phase in Blender, one groom at a time: fit or restore its shells
into the session (operators/live/session.py), plan the effects, shape the material,
write the lights' and the world's properties it reads, and remake the maps
into the groom's images (operators/live/map_images.py) when the view, the lights or
the map settings changed, and only then. operators/live/handlers.py calls it.
"""

import contextlib
import dataclasses
import time

import bpy
import numpy as np

from ...hrir import db as hrir_db
from ...hrir import effects, satf, shading_settings
from ...hrir import shells as hrir_shells
from ...hrir.effects import MAX_LIGHTS
from ...hrir.shells import Shells
from ..adapters import cache, curves, material, pipeline, scene_read, scene_walk, shell_mesh, world_read
from . import background_update, map_images, session
from .session import GroomState, fibre_image_name, hair_digest, image_names, material_name, state_of

REFRESH_FAILURES = (ValueError, FloatingPointError, hrir_db.DBError, OSError)


def _track(key: str, clusters, shells: Shells, db, hair: bytes = b"", matrix=None, builder=None) -> GroomState:
    """The session state of a groom's shells, and its two images at the atlas size;
    `builder` (the shells' satf.MapBuilder), when the caller made it already."""
    builder = builder if builder is not None else satf.MapBuilder(shells, db)
    re_name, op_name = image_names(key)
    map_images.ensure(re_name, 1, 1)  # at the atlas size once two lights need it
    map_images.ensure(op_name, builder.width, builder.height)
    map_images.relink(key)
    return session.keep(key, clusters, shells, builder, hair, matrix)


def attach(context, source, clusters, shells: Shells, db, builder=None, images=None):
    """Material, images and session state for a groom's new shells; returns the
    material. `builder`: their satf.MapBuilder, and `images` its satf.Images,
    if made already (off the main thread: at 100 K strands the builder's DB
    neighbours and axes take ~4 s, the images' 756 MB buffer ~1–2.5 s)."""
    s = source.satf
    if not s.groom_key:
        s.groom_key = session.new_key()
    key = s.groom_key
    depsgraph = context.evaluated_depsgraph_get()
    matrix = np.array(source.evaluated_get(depsgraph).matrix_world)
    _track(key, clusters, shells, db, hair_digest(source, depsgraph), matrix, builder).images = images
    old = bpy.data.materials.get(material_name(key))
    if old is not None:
        bpy.data.materials.remove(old)
    return _new_material(source)


def _new_material(source, slots: int = 1, world: bool = False):
    """The groom's material (named for its key) on its images; refresh() gives it
    the shape the plan asks for."""
    s = source.satf
    re_name, op_name = image_names(s.groom_key)
    images = bpy.data.images[re_name], bpy.data.images[op_name]
    key, look = s.groom_key, s.appearance()
    fibre = material.fibre_image(fibre_image_name(key), look)
    return material.groom_material(material_name(key), key, *images, look, slots, world, fibre)


def _reshape(source, mat, plan):
    """A material with as many light terms as the plan simulates and the world's
    term only while the world lights the hair, rebuilt (a shader compile) only
    when that shape changes (or it was made for another shading model); the
    shells' meshes are pointed at it."""
    wanted = (len(plan.lights), material.FIBRE_MODEL, plan.world is not None)
    if material.shape_of(mat) == (*wanted, satf.IMAGE_LAYOUT):
        return mat
    name = mat.name
    mat.name = f"{name} (old)"
    new = _new_material(source, wanted[0], wanted[2])
    mat.user_remap(new)
    bpy.data.materials.remove(mat)
    new.name = name
    return new


def _fit(scene, source, previous: GroomState | None = None, depsgraph=None) -> GroomState:
    """The shells' arrays of `source` as its settings and curves give them, and
    its session state (with `previous`, only the cylinders are fitted again);
    the curves as the scene's own depsgraph (or `depsgraph`) evaluated them."""
    depsgraph = scene_read.holding(source, scene, depsgraph)
    curves.check_source(source)
    groom = curves.groom_from_object(source, depsgraph, skip_bad=source.satf.skip_bad)
    clusters, shells = pipeline.fit(groom, pipeline.settings_of(source), previous=previous and previous.clusters)
    digest = hair_digest(source, depsgraph)
    db = previous.builder.db if previous else db_for(scene)
    matrix = np.array(source.evaluated_get(depsgraph).matrix_world)
    return _track(source.satf.groom_key, clusters, shells, db, digest, matrix)


def restore(scene, source, depsgraph=None) -> GroomState:
    """After a file is opened: the shells' arrays again (the fit is deterministic
    for the saved settings and curves), the images, the session state; the
    meshes and the material in the file are kept as they are."""
    return _fit(scene, source, depsgraph=depsgraph)


def refit(scene, source, depsgraph=None) -> GroomState:
    """The curves changed: fit again (only the cylinders, when the strands are the
    same ones) and replace the shell meshes (the material and images stay,
    resized if the atlas changed)."""
    background_update.settle()  # the viewport's update in flight uses the state replaced here
    state = _fit(scene, source, state_of(source), depsgraph)
    mat = bpy.data.materials.get(material_name(source.satf.groom_key))
    shell_mesh.replace_shells(bpy.context, source, state.shells, mat, levels=source.satf.level_of_detail)
    return state


def follow(scene, source, state: GroomState, depsgraph=None) -> GroomState:
    """The object moved, its curves did not: move the arrays, keep the meshes
    (its matrix as `depsgraph` evaluated it, where given)."""
    background_update.settle()  # the viewport's update in flight uses the builder moved here
    now = np.array(scene_read.evaluated(source, depsgraph).matrix_world)
    shells = hrir_shells.transformed(state.shells, now @ np.linalg.inv(state.matrix))
    moved = session.keep(source.satf.groom_key, state.clusters, shells, state.builder.moved(shells), state.hair, now)
    moved.plan, moved.updates = state.plan, state.updates
    return moved


def forget(source) -> None:
    """Drop a groom's session state, material, images and light properties."""
    key = source.satf.groom_key
    if not key:
        return
    background_update.discard()
    session.drop(key)
    mat = bpy.data.materials.get(material_name(key))
    if mat is not None:
        bpy.data.materials.remove(mat)
    map_images.remove(key)
    props = [p for slot in range(MAX_LIGHTS) for p in material.light_props(key, slot).values()]
    for scene in bpy.data.scenes:  # written on the groom's scenes, not only the context's
        for prop in [*props, *material.world_props(key)]:
            if prop in scene:
                del scene[prop]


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


def animated(scene, source) -> dict:
    """Which of camera, lights and hair have animation (the planner's 'moves')."""
    lights = scene_walk.objects(scene, "LIGHT")
    return {
        "camera": _has_action(scene.camera),
        "lights": any(_has_action(o) or _has_action(o.data) for o in lights),
        "hair": hair_moves(source),
    }


def hair_moves(source) -> bool:
    """Whether the groom's curves may change from frame to frame (animated, or
    modifiers): the frame handler's question, without animated()'s walk of the lights."""
    return _has_action(source) or bool(source.modifiers)


def _has_action(obj) -> bool:
    return obj is not None and obj.animation_data is not None and obj.animation_data.action is not None


def refresh(scene, source, force: bool = False, occluders=None, coarse: bool = False, depsgraph=None) -> bool:
    """Plan the effects, set the material's shading from the plan, and remake the
    groom's maps if the camera, its lights or the map settings changed (or
    `force`); returns whether the maps were remade. Needs this session's shells.
    `occluders` (the scene's, read once for every groom) are read here if not given.
    `coarse` (the viewport while its view moves): with level of detail and
    *Coarse While the View Moves* on, every cluster's records satf.MOVING_COARSER
    levels down, filling the rows of the mesh it shows (no mesh changes), remade
    at its own levels once the view rests. The viewport's update in flight
    (operators/live/background_update.py) is settled first.
    `depsgraph`: the scene's own evaluated one (a render's); by default the
    scene's (scene_read.depsgraph_of). The handlers wait meanwhile (evaluating
    the depsgraph here calls them)."""
    pending = prepare(scene, source, force, occluders, coarse, depsgraph)
    if pending is None:
        return False
    finish(source, pending, make(pending))
    return True


def scene_occluders(scene, changed=None, depsgraph=None):
    """The scene's shadow-casting meshes other than any groom's shells, as
    `depsgraph` (by default the scene's own) evaluated them; `changed` (object
    names the depsgraph updated) lets the others keep what was read.
    The handlers wait meanwhile (evaluating the depsgraph calls them)."""
    with session.handlers_held():
        if depsgraph is None:
            depsgraph = scene_read.depsgraph_of(scene)
        return scene_read.occluders_of(scene, depsgraph, shell_mesh.is_generated, changed)


@dataclasses.dataclass
class Pending:
    """A refresh decided on the main thread whose maps are still to be made:
    what make() needs (no bpy), and what finish() records."""

    state: GroomState
    key: tuple
    camera: object  # hrir.scene.Camera
    plan: effects.Plan
    occluders: object
    views: dict  # update's into, cull, lod, coarser and shown
    seconds: float = 0.0  # spent making the maps (make) and writing them (finish)


def prepare(scene, source, force: bool = False, occluders=None, coarse: bool = False, depsgraph=None) -> Pending | None:
    """refresh()'s first part, on the main thread: the plan and the material set,
    the lights' and the world's properties written; the maps to make (a
    Pending), or None where they stand. The camera, lights and occluders are read
    from `depsgraph`, by default the scene's own (not the context's: another
    scene's view layer and stale matrices, issue 31 §9). The update in flight is
    settled first."""
    background_update.settle()
    with session.handlers_held():
        if depsgraph is None:
            depsgraph = scene_read.depsgraph_of(scene)
        return _pending(scene, source, force, occluders, coarse, depsgraph)


def _pending(scene, source, force: bool, occluders, coarse: bool, depsgraph) -> Pending | None:
    """prepare()'s work, with the handlers held."""
    state = state_of(source)
    if state is None:
        if source.satf.shells_collection is None or not source.satf.groom_key:
            return None
        state = restore(scene, source, depsgraph)
    s = source.satf
    camera, lights, world = _seen(scene, source, state, depsgraph)
    look = s.appearance()
    toggles = effects.Toggles.of(s)
    lod = bool(s.level_of_detail)
    coarse = coarse and lod and bool(s.coarse_while_moving)  # the view moving: finer once it rests
    moving = animated(scene, source)
    if occluders is None:
        occluders = scene_occluders(scene, depsgraph=depsgraph)
    own = state.shells.optical_depth is not None  # the strands' radii: clusters shade themselves (effects.plan)
    plan = effects.plan(
        lights, state.centre, state.radius, look, toggles, moving, camera.position, world, len(occluders), own
    )
    state.plan = plan
    mat = bpy.data.materials.get(material_name(s.groom_key))
    if mat is not None:
        mat = _reshape(source, mat, plan)
        material.set_appearance(mat, plan.appearance, s.see_through)
    key = _maps_key(camera, plan, look, occluders, lod, coarse)
    _write_lights(scene, s.groom_key, plan.lights)  # colour and strength change no map
    _write_world(scene, s.groom_key, plan.world)
    if key == state.last and not force:
        _show_levels(source, state)  # after an undo: set again
        return None
    return Pending(state, key, camera, plan, occluders, _views(state, lod, coarse))


def _seen(scene, source, state: GroomState, depsgraph) -> tuple:
    """The camera (the viewport's view where it is not the camera's), the lights
    and the world; what could not be read is said once, not every refresh."""
    view = session.view()
    camera = view if view is not None else scene_read.camera_of(scene, depsgraph=depsgraph)
    problems = []
    lights = scene_read.lights_of(scene, problems, depsgraph)
    world = world_read.world_of(scene, depsgraph)
    if world.note:
        problems.append(world.note)
    if problems != state.warnings:
        for line in problems:
            print(f"SATF Hair: '{source.name}': {line}")
        state.warnings = problems
    return camera, lights, world


def _maps_key(camera, plan: effects.Plan, look, occluders, lod: bool, coarse: bool) -> tuple:
    """What the maps are made from: a refresh with the last one's key keeps them."""
    return (
        scene_read.view_key(camera, plan.lights),
        plan.shadow,
        plan.through,
        *(getattr(look, s.name) for s in shading_settings.SETTINGS if s.maps),  # κ, k_shadow, the shadow form
        plan.occluded,
        occluders.key() if plan.occluded or plan.world is not None else b"",
        plan.world.key() if plan.world is not None else b"",  # its shadows are in the maps
        plan.world_through,
        lod,
        coarse,
    )


def _views(state: GroomState, lod: bool, coarse: bool) -> dict:
    """The update's images (made again at the atlas's size when it changed) and
    its culling and levels of detail."""
    builder = state.builder
    if state.images is None or state.images.opacity.shape[:2] != (builder.height, builder.width):
        state.images = satf.Images.new(builder.height, builder.width)
    # clusters out of view, and sections hidden behind the hair in front, keep their texels: the
    # view is in the key, so they are made when seen
    coarser = satf.MOVING_COARSER if coarse else 0
    # while the view moves the records are coarser but fill the rows of the meshes shown: no mesh
    # changes (a change of every cluster's costs Blender's depsgraph ~0.15-0.2 ms an object, measured)
    shown = None
    if coarse:
        shown = state.levels if state.levels is not None else np.zeros(builder.shells.clusters, np.uint8)
    return {"into": state.images, "cull": True, "lod": lod, "coarser": coarser, "shown": shown}


def make(pending: Pending) -> satf.Maps:
    """The maps of a Pending (no bpy: the viewport runs it on a worker thread)."""
    started = time.perf_counter()
    builder = pending.state.builder
    maps = builder.update_planned(pending.camera, pending.plan, occluders=pending.occluders, **pending.views)
    pending.seconds += time.perf_counter() - started
    return maps


def finish(source, pending: Pending, maps: satf.Maps) -> None:
    """refresh()'s last part, on the main thread: the maps into the groom's images,
    each cluster's object at its maps' level, the state's record of them."""
    started = time.perf_counter()
    state = pending.state
    with session.handlers_held():
        map_images.write(source.satf.groom_key, maps)
        state.levels = _levels_now(state.levels, maps, state.builder.shells.clusters)
        _show_levels(source, state)
    state.last, state.skipped = pending.key, maps.skipped
    state.seconds = pending.seconds + time.perf_counter() - started
    state.hidden, state.coarse = maps.hidden, bool(pending.views["coarser"])
    state.updates += 1


def _levels_now(before, maps, clusters: int):
    """Each cluster's level after this update: the one its maps were made at;
    a cluster out of view keeps its maps, and so the level they have."""
    now = np.zeros(clusters, np.uint8) if maps.cluster_levels is None else maps.cluster_levels.copy()
    if maps.culled is not None and before is not None and len(before) == clusters:
        now[maps.culled] = before[maps.culled]
    return now


def _show_levels(source, state) -> None:
    """Each cluster's object shows the mesh of its maps' level (operators/adapters/shell_mesh.py);
    nothing to do where they are the levels shown last and no undo came between
    (walking 3 998 cluster objects cost ~25 ms an update, measured)."""
    levels = b"" if state.levels is None else state.levels.tobytes()
    if state.shown_levels == levels:
        return
    collection = source.satf.shells_collection
    if collection is not None:
        state.shown = shell_mesh.show_levels(collection.objects, state.shells, state.levels)
    state.shown_levels = levels


def appearance_changed(source, maps: bool = False) -> None:
    """Property callbacks: a shading slider only re-plans and writes the material;
    κ, k_shadow, the shadow form and the toggles remake the maps too. In the
    groom's own scene: a script may set them from another scene's context."""
    scene, scenes = bpy.context.scene, source.users_scene
    if scene is None or scene not in scenes:
        scene = scenes[0] if scenes else None
    if scene is None or state_of(source) is None:
        return
    with contextlib.suppress(ValueError):  # no camera yet: the next refresh reports it
        refresh(scene, source, force=maps)


def db_for(scene):
    return cache.scene_db(scene)
