"""The scene's objects by type (lamps, hair curves, meshes), found in one walk
of scene.objects and shared by everything one refresh or one viewport look
reads inside `one_walk()`. At 100 K strands a scene holds ~4 000 cluster
objects, and the grooms, the lamps, their animation and the occluders each
walking them again cost ~7 ms a walk (measured). Outside a block every ask
walks the scene as before; objects made or deleted inside one (the shells
replaced by a refit) end what the block holds (`objects_changed`)."""

import contextlib

_HELD: list = [None]  # inside one_walk: {scene name: {type: [objects]}}; None outside


@contextlib.contextmanager
def one_walk():
    """Within the block each scene's objects are walked at most once (a block
    inside another shares the outer one's walk)."""
    outer = _HELD[0] is not None
    if not outer:
        _HELD[0] = {}
    try:
        yield
    finally:
        if not outer:
            _HELD[0] = None


def objects(scene, kind: str) -> list:
    """The scene's objects of this type ('LIGHT', 'CURVES', 'MESH', ...), in scene.objects' order."""
    held = _HELD[0]
    if held is None:
        return [o for o in scene.objects if o.type == kind]
    by_type = held.get(scene.name)
    if by_type is None:
        by_type = held[scene.name] = {}
        for o in scene.objects:
            by_type.setdefault(o.type, []).append(o)
    return list(by_type.get(kind, ()))


def objects_changed() -> None:
    """Objects were made or deleted: the next ask inside a block walks again."""
    if _HELD[0] is not None:
        _HELD[0].clear()
