"""This session's grooms: per groom the hrir MapBuilder, its shells and the
last plan (GroomState, by the groom's key), the view the maps follow, why a
refresh failed, and whether the handlers wait (a refresh writes to the scene
and evaluates the depsgraph, which calls them)."""

import contextlib
import dataclasses
import hashlib
import uuid

import numpy as np

from ...hrir import effects, satf
from ...hrir.shells import Shells
from ..adapters import scene_walk
from . import background_update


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
    skipped: int = 0  # clusters out of view the last update kept as they were
    hidden: int = 0  # sections it could not see (behind the hair in front, out of frame) whose rows it kept
    levels: np.ndarray | None = None  # each cluster's level of detail its maps were last made at (None: all 0)
    shown: int = 0  # the faces its meshes draw at those levels
    coarse: bool = False  # whether they were made coarser while the view moved (satf.MOVING_COARSER)
    # the levels the objects were last pointed at (levels' bytes), None: not known (new state, an undo)
    shown_levels: bytes | None = None


_STATE: dict[str, GroomState] = {}
_VIEW = [None]  # the viewport's view the maps follow (operators/live/viewport.py), or None: the scene camera
_RENDERING = [False]  # between render_pre and render_post / render_cancel: the render camera wins
_PROBLEMS: dict[str, str] = {}  # source name -> why its last refresh failed (panel, batch)
_BUSY = [False]  # a refresh writes to the scene, which must not trigger another
_CHANGES = [0]  # how many times anything the maps may follow changed (a depsgraph update, a render, a file)


def new_key() -> str:
    return uuid.uuid4().hex[:8]


def image_names(key: str) -> tuple[str, str]:
    return f"SATF reflectance {key}", f"SATF opacity {key}"


def fibre_image_name(key: str) -> str:
    """The groom's fibre slice image (operators/adapters/material.py, fibre_image)."""
    return f"SATF fibre {key}"


def material_name(key: str) -> str:
    return f"SATF Hair {key}"


def keep(key, clusters, shells, builder, hair, matrix) -> GroomState:
    """A groom's session state; its centre and radius are its shells' bounds."""
    pts = shells.positions.reshape(-1, 3)
    lo, hi = pts.min(0), pts.max(0)
    state = GroomState(shells, clusters, builder, (lo + hi) / 2.0, float(np.linalg.norm(hi - lo)) / 2.0, hair, matrix)
    _STATE[key] = state
    return state


def drop(key: str) -> None:
    _STATE.pop(key, None)


def state_of(source) -> GroomState | None:
    return _STATE.get(source.satf.groom_key) if source.satf.groom_key else None


def hair_digest(source, depsgraph=None) -> bytes:
    """A digest of the evaluated curves in object space: what the fit saw."""
    data = source.evaluated_get(depsgraph).data if depsgraph is not None else source.data
    points = np.empty(len(data.points) * 3, np.float32)
    data.position_data.foreach_get("vector", points)
    h = hashlib.blake2b(points.tobytes(), digest_size=16)
    h.update(len(data.curves).to_bytes(8, "little"))
    return h.digest()


def grooms(scene):
    """The scene's hair Curves objects that have shells."""
    return [o for o in scene_walk.objects(scene, "CURVES") if o.satf.shells_collection is not None]


def set_view(camera) -> None:
    """The view the maps follow outside renders (an hrir Camera), or None."""
    _VIEW[0] = camera


def view():
    """The view the maps follow now: the viewport's, or None (the scene camera; always while rendering)."""
    return _VIEW[0] if not _RENDERING[0] else None


def set_rendering(on: bool) -> None:
    _RENDERING[0] = on
    note_change()


def note_change() -> None:
    """Something the maps may follow changed: the viewport's next look is a full one."""
    _CHANGES[0] += 1


def changes() -> int:
    """A count that grows with every note_change (the viewport compares two looks' counts)."""
    return _CHANGES[0]


def rendering() -> bool:
    return _RENDERING[0]


def problem_of(source) -> str | None:
    """Why the groom's last refresh failed, or None."""
    return _PROBLEMS.get(source.name)


def set_problem(source, problem: str | None) -> None:
    if problem is None:
        _PROBLEMS.pop(source.name, None)
    else:
        _PROBLEMS[source.name] = problem


def busy() -> bool:
    return _BUSY[0]


@contextlib.contextmanager
def handlers_held():
    """The handlers wait while the body writes to the scene or evaluates the depsgraph."""
    was, _BUSY[0] = _BUSY[0], True
    try:
        yield was
    finally:
        _BUSY[0] = was


def meshes_changed() -> None:
    """An undo or redo may have put other levels' meshes on the shells' objects."""
    for state in _STATE.values():
        state.shown_levels = None


def drop_all() -> None:
    """The extension unregistered: no groom is kept (nor the viewport's update in flight)."""
    background_update.discard()
    _STATE.clear()


def clear() -> None:
    """A new file, or the extension unregistered: no groom, problem, view or
    update in flight (its maps are the last file's) is kept."""
    background_update.discard()
    _STATE.clear()
    _PROBLEMS.clear()
    _VIEW[0] = None
    note_change()
