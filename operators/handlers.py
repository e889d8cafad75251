"""The handlers that keep every groom's maps in step: after a depsgraph update
(the camera, a light or the hair changed), before each frame and render, on
load and save; and the repair of copies and hand deletions they run first."""

import bpy
import numpy as np
from bpy.app.handlers import persistent

from . import online, scene_read, session


def _refresh_all(scene, moved=None, changed=None) -> None:
    """Refresh every groom of the scene; `moved(source)` says whether its hair may
    have changed (then the digest decides whether to fit again); `changed` the
    objects the depsgraph updated (None: not known), so that other objects' meshes
    are not read again. The occluders are read once for all grooms."""
    if session.busy():
        return
    with session.handlers_held():
        occluders = None
        for source in session.grooms(scene):
            try:
                state = session.state_of(source)
                if state is not None and moved is not None and moved(source):
                    if session.hair_digest(source, bpy.context.evaluated_depsgraph_get()) != state.hair:
                        online.refit(scene, source)
                    elif not np.allclose(np.array(source.matrix_world), state.matrix, rtol=0, atol=1e-9):
                        online.follow(scene, source, state)
                if occluders is None:
                    occluders = online.scene_occluders(scene, changed)
                online.refresh(scene, source, occluders=occluders)
            except online.REFRESH_FAILURES as exc:  # no camera, hair that cannot be fitted, a cache it cannot write
                session.set_problem(source, str(exc))
                print(f"SATF Hair: '{source.name}' not refreshed: {exc}")
            else:
                session.set_problem(source, None)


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
    if not session.busy():
        with session.handlers_held():
            _reconcile(force=collections)
    _refresh_all(scene, lambda source: source.name in touched, updated)


@persistent
def on_frame_change(scene, depsgraph=None):
    _refresh_all(scene, lambda source: online.animated(scene, source)["hair"])


@persistent
def on_render_pre(scene, depsgraph=None):
    """A render starts: its camera, not a viewport's view, makes the maps."""
    session.set_rendering(True)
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
    scene_read.forget_occluders()


@persistent
def on_load(*_):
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
    (bpy.app.handlers.frame_change_pre, on_frame_change),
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
    session.drop_all()
