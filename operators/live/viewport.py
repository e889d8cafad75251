"""The maps follow the artist's view (issue 13, in part): in Material Preview or
Rendered shading, when a 3D viewport does not look through the scene camera,
the maps are made for that viewport's view; renders use the render camera.

A timer (the UI only; batch renders have no viewport) reads each 3D viewport's
view and projection matrices at most every THROTTLE seconds. Bursts of view
changes coalesce: only the latest view is kept, and one update is in flight
at a time, never more. While the view moves the maps are coarser (every cluster's
records at the coarsest level of detail, filling the rows of the mesh it
shows: no mesh changes; 0.64 of the update's time at 100 K strands, 1080p,
measured), and made at their own levels on the first look that finds it at
rest. The timer's maps are made off the UI thread
(operators/live/background_update.py): the UI waits only for their upload, and the
next look is taken once they are written (POLL). A look that finds the view
at rest, as the last one did, with nothing changed since the last full look
(`idle`: a depsgraph update, a render, an undo or a new file count as
changes) skips the scene's walk, for at most FULL_LOOK seconds. While a render runs
(render_pre to render_post or cancel) the render camera wins; after it the
view's maps are made again. `follow` is the entry point, also driven
headless by the tests with a view matrix.
"""

import atexit
import math
import time
import traceback

import bpy
import numpy as np

from ..adapters import scene_read, scene_walk
from . import background_update, maps_job, online, session

THROTTLE = 0.1  # seconds between two looks at the viewports
POLL = 0.02  # seconds between two asks whether the update in flight is done
# [choice] seconds between two full looks while nothing changed: a full look walks the scene's objects
# for the lamps and grooms (~2.5 ms at 100 K strands' 3 998 cluster objects, ~23 before scene_walk's
# one walk, measured), which an idle viewport repeated ten times a second
FULL_LOOK = 1.0
_LAST_LOOK = [None]  # the view the last look saw (view_of's), to tell a moving view from one at rest
_LOOKED = {"changed": False, "changes": None, "at": -math.inf}  # the last look's view changed; the last full look
SHADED = ("MATERIAL", "RENDERED")  # the shadings that show the shells' material


def view_of(area):
    """(view matrix, window matrix, width, height) of a 3D viewport showing the
    shells' material and not looking through the camera, else None."""
    space = area.spaces.active
    if space.shading.type not in SHADED:
        return None
    region = next((r for r in area.regions if r.type == "WINDOW"), None)
    r3d = space.region_3d
    if region is None or r3d is None or r3d.view_perspective == "CAMERA":
        return None
    return np.array(r3d.view_matrix), np.array(r3d.window_matrix), region.width, region.height


def follow(
    scene, view_matrix, window_matrix, width: int, height: int, moving: bool = False, background: bool = False
) -> int:
    """Make every groom's maps for this view (None: the scene camera again);
    `moving` (the view changed since the last look): coarser maps
    (hrir.satf.MOVING_COARSER), made at their own levels on the first look at rest.
    `background`: the maps are made on a worker thread and written by
    background_update.settle() (the timer's next look, or anything that needs
    the state first). Returns how many are remade."""
    session.set_view(
        None if view_matrix is None else scene_read.camera_of_view(view_matrix, window_matrix, width, height)
    )
    with scene_walk.one_walk():  # the grooms, every groom's lamps and the occluders: one walk of the objects
        occluders = None
        pending = []
        for source in session.grooms(scene):
            try:
                if occluders is None:  # a view change moves no mesh: what the handlers read last stands
                    occluders = scene_read.last_occluders(scene)
                if occluders is None:
                    occluders = online.scene_occluders(scene, changed=set())
                if (p := online.prepare(scene, source, occluders=occluders, coarse=moving)) is not None:
                    pending.append((source.name, p))
            except online.REFRESH_FAILURES as exc:
                _said(source.name, exc)
    maps_job.make(pending, _said, background)
    return len(pending)


def _said(name: str, refusal) -> None:
    """How a groom's maps for the view fared: a refusal is said (in step or off the UI thread alike)."""
    if refusal is not None:
        print(f"SATF Hair: '{name}' not refreshed for the view: {refusal}")


def _tick():
    """The timer: the first viewport that shows the material decides the view.
    While an update is being made the UI goes on; once it is, its maps are
    written and the view looked at again."""
    context = bpy.context
    scene = context.scene
    if scene is None or session.rendering():
        return THROTTLE
    if background_update.busy():
        return POLL
    try:
        background_update.settle()
    except Exception:  # a fault in the update: said, and the timer keeps running
        traceback.print_exc()
    view = first_view(context)
    changed = not same_view(view, _LAST_LOOK[0])  # moving, or a viewport that came or went
    moving = moved(view)
    if not idle(changed):
        follow(scene, *(view or (None, None, 0, 0)), moving=moving, background=True)
    return THROTTLE


def first_view(context):
    """view_of the first 3D viewport that shows the material, or None (the camera's maps)."""
    views = (view_of(a) for w in context.window_manager.windows for a in w.screen.areas if a.type == "VIEW_3D")
    return next((v for v in views if v is not None), None)


def idle(changed: bool) -> bool:
    """Whether this look may skip follow: the view the same now as at the last
    look (`changed` false) and at the one before, nothing changed since the
    last full look (session.changes: every depsgraph update, render, undo or
    new file counts) and that look less than FULL_LOOK ago. Otherwise this
    look is a full one."""
    now, changes = time.monotonic(), session.changes()
    rest = not changed and not _LOOKED["changed"] and changes == _LOOKED["changes"]
    _LOOKED["changed"] = changed
    if rest and now - _LOOKED["at"] < FULL_LOOK:
        return True
    _LOOKED.update(changes=changes, at=now)
    return False


def moved(view) -> bool:
    """Whether a viewport's view (view_of's, or None) differs from the one
    the last look saw (the first look, and the camera, count as resting)."""
    last, _LAST_LOOK[0] = _LAST_LOOK[0], view
    return view is not None and last is not None and not same_view(view, last)


def same_view(a, b) -> bool:
    """Whether two looks (view_of's, or None: the camera) saw the same view."""
    if a is None or b is None:
        return a is b
    return all(np.array_equal(x, y) if isinstance(x, np.ndarray) else x == y for x, y in zip(a, b, strict=True))


def register():
    if not bpy.app.background and not bpy.app.timers.is_registered(_tick):
        bpy.app.timers.register(_tick, first_interval=THROTTLE, persistent=True)
    atexit.register(background_update.discard)  # Blender quitting waits for the update in flight


def unregister():
    if bpy.app.timers.is_registered(_tick):
        bpy.app.timers.unregister(_tick)
    background_update.discard()
    atexit.unregister(background_update.discard)
    session.set_view(None)
    _LAST_LOOK[0] = None
    _LOOKED.update(changed=False, changes=None, at=-math.inf)
