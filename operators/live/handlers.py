"""The handlers that keep every groom's maps in step: after a depsgraph update
(the camera, a light or the hair changed), before each frame and render, on
load and save; and the repair of copies and hand deletions they run first.

In Blender's UI a depsgraph update's maps (a lamp dragged, a slider, the
camera moved, a new frame in playback) are made off the UI thread
(operators/live/maps_job.py), as the viewport's are: the UI waits only for their
upload. Updates that come while maps are in flight are merged into one
refresh, made once those are written (refresh_wanted, a timer), so a drag
never queues a refresh a step. Renders and batch runs make theirs in step."""

import bpy
import numpy as np
from bpy.app.handlers import persistent

from ..adapters import scene_read, scene_walk
from . import background_update, maps_job, online, session


def _refresh_all(scene, touched: set, changed=None, background: bool = False, depsgraph=None) -> None:
    """Refresh every groom of the scene; `touched` names the objects whose hair may
    have changed (then the digest decides whether to fit again); `changed` the
    objects the depsgraph updated (None: not known), so that other objects' meshes
    are not read again. The occluders are read once for all grooms.
    `background`: the maps are made on the worker thread (operators/live/maps_job.py)
    and written at the next settle; a fit again stays here. Everything is read
    from `depsgraph` (a render's, a frame's), else the scene's own, evaluated
    again after a fit: never the context's, which may be another scene's (issue
    31 §9)."""
    if session.busy():
        return
    with session.handlers_held(), scene_walk.one_walk():  # the grooms, lamps and meshes read in one walk
        occluders, pending, given = None, [], depsgraph
        for source in session.grooms(scene):
            try:
                depsgraph = given if given is not None else scene_read.depsgraph_of(scene)
                if occluders is None:  # before a fit: the objects it makes are not in a given depsgraph yet
                    occluders = online.scene_occluders(scene, changed, depsgraph)
                state = session.state_of(source)
                if state is not None and source.name in touched:
                    hair = scene_read.holding(source, scene, depsgraph)
                    matrix = np.array(source.evaluated_get(hair).matrix_world)
                    if session.hair_digest(source, hair) != state.hair:
                        online.refit(scene, source, hair)
                    elif not np.allclose(matrix, state.matrix, rtol=0, atol=1e-9):
                        online.follow(scene, source, state, hair)
                if (p := online.prepare(scene, source, occluders=occluders, depsgraph=given)) is not None:
                    pending.append((source.name, p))
                    continue  # its problem is said once its maps are made
            except online.REFRESH_FAILURES as exc:  # no camera, hair that cannot be fitted, a cache it cannot write
                said(source.name, exc)
            else:
                said(source.name, None)
        maps_job.make(pending, said, background)


def said(name: str, refusal) -> None:
    """How a groom's refresh fared, on its panel (and the console): a refusal, or None."""
    source = bpy.data.objects.get(name)
    if source is not None:
        session.set_problem(source, None if refusal is None else str(refusal))
    if refusal is not None:
        print(f"SATF Hair: '{name}' not refreshed: {refusal}")


POLL = 0.02  # seconds between two asks whether the update in flight is done (viewport.POLL's)
# scene name -> [objects whose hair may have moved, objects updated (None: not known)] since the
# maps in flight started: one refresh for all of them once they are written (a drag is many updates)
_WANTED: dict[str, list] = {}


def in_ui() -> bool:
    """Whether the handlers' maps are made off the UI thread: in Blender's UI
    (a timer runs), outside renders (whose frames wait for their maps)."""
    return not bpy.app.background and not session.rendering()


def _refresh_soon(scene, touched: set, updated: set | None, depsgraph=None) -> None:
    """Refresh the scene's grooms for an update or a frame: `touched` names the
    objects whose hair may have moved, `updated` those the depsgraph updated
    (None: not known); `depsgraph` the frame's (evaluated). In the UI their
    maps are made off the UI thread, and while maps are in flight the refresh
    is kept, merged with any kept before it, and made by refresh_wanted once
    those are written (from the scene's own depsgraph then)."""
    if not (in_ui() and (background_update.busy() or scene.name in _WANTED)):
        _refresh_all(scene, touched, updated, background=in_ui(), depsgraph=depsgraph)
        return
    wanted = _WANTED.setdefault(scene.name, [set(), set()])
    wanted[0] |= touched
    wanted[1] = None if updated is None or wanted[1] is None else wanted[1] | updated
    if not bpy.app.background and not bpy.app.timers.is_registered(refresh_wanted):
        bpy.app.timers.register(refresh_wanted, first_interval=POLL)


def refresh_wanted():
    """The timer (and the tests): once no update is in flight, the refreshes kept
    meanwhile are made, one for all of each scene's; polls while one is, and
    while a render runs (its render_pre made the render's maps)."""
    if background_update.busy() or session.rendering():
        return POLL
    wanted = dict(_WANTED)
    _WANTED.clear()
    for name, (touched, updated) in wanted.items():
        scene = bpy.data.scenes.get(name)
        if scene is not None:
            _refresh_all(scene, touched, updated, background=in_ui())
    return None


_CENSUS = [None]  # objects and collections at the last reconcile


def _reconcile(force: bool = False) -> None:
    """Repair copies, pastes and hand deletions when objects or collections came
    or went (ownership.reconcile), and say what was done."""
    from . import ownership  # it builds on the online module

    now = ownership.census()
    if now == _CENSUS[0] and not force:
        return
    for line in ownership.reconcile():
        print(f"SATF Hair: {line}")
    _CENSUS[0] = ownership.census()
    session.meshes_changed()  # objects came or went: the next refresh points every one at its level's mesh


@persistent
def on_depsgraph_update(scene, depsgraph):
    # read the update list first: a repair below may delete objects it names
    objects = [u for u in depsgraph.updates if isinstance(u.id, bpy.types.Object)]
    touched = {u.id.original.name for u in objects if u.is_updated_geometry or u.is_updated_transform}
    updated = {u.id.original.name for u in objects}
    collections = depsgraph.id_type_updated("COLLECTION")
    session.note_change()
    if not session.busy():
        with session.handlers_held():
            _reconcile(force=collections)
    # not this update's depsgraph: a repair may have deleted objects it holds; the scene's own, evaluated again
    _refresh_soon(scene, touched, updated)


@persistent
def on_frame_change(scene, depsgraph=None):
    """A new frame (playback, a scrub, a render's), once evaluated (frame_change_post: the camera,
    lamps and hair where the frame puts them, in `depsgraph`: a render's own, which writes nothing
    back to the originals): the grooms whose hair is animated may fit again, and in a render every
    groom (another scene's, moved by a script, had no depsgraph update to say so)."""
    rendering = session.rendering()
    with scene_walk.one_walk():
        touched = {s.name for s in session.grooms(scene) if rendering or online.hair_moves(s)}
        _refresh_soon(scene, touched, None, depsgraph)


@persistent
def on_render_pre(scene, depsgraph=None):
    """A render starts: its camera, not a viewport's view, makes the maps. Another scene's
    render (render(scene=...), a compositor's or sequencer's) waits for the frame_change_post
    of its own render depsgraph, which comes before the engine draws (bpy 5.0.1): the maps are
    made once, without evaluating that scene's viewport depsgraph for nothing."""
    session.set_rendering(True)
    if scene == bpy.context.scene:
        on_frame_change(scene, depsgraph)


@persistent
def on_render_done(*_):
    """The render ended or was cancelled: the viewport's view is followed again."""
    session.set_rendering(False)


@persistent
def on_undo(*_):
    """An undo or redo restored the objects as they were: their meshes are set again at the next
    refresh, and the scene's occluders read again."""
    session.meshes_changed()
    session.note_change()
    scene_read.forget_occluders()


@persistent
def on_load(*_):
    _WANTED.clear()  # the scenes they named are gone
    session.clear()
    scene_read.forget_occluders()
    _reconcile(force=True)


@persistent
def on_save(*_):
    """Pack every groom's maps into the .blend as float EXR, so the file shows the
    last maps even where the extension is not installed (it remakes them anyway)."""
    for scene in bpy.data.scenes:
        for source in session.grooms(scene):
            for name in session.image_names(source.satf.groom_key):
                img = bpy.data.images.get(name)
                if img is not None and img.has_data:
                    img.file_format = "OPEN_EXR"
                    img.pack()


HANDLERS = (
    (bpy.app.handlers.depsgraph_update_post, on_depsgraph_update),
    (bpy.app.handlers.frame_change_post, on_frame_change),
    (bpy.app.handlers.render_pre, on_render_pre),
    (bpy.app.handlers.render_post, on_render_done),
    (bpy.app.handlers.render_cancel, on_render_done),
    (bpy.app.handlers.load_post, on_load),
    (bpy.app.handlers.undo_post, on_undo),
    (bpy.app.handlers.redo_post, on_undo),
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
    if bpy.app.timers.is_registered(refresh_wanted):
        bpy.app.timers.unregister(refresh_wanted)
    _WANTED.clear()
    session.drop_all()
