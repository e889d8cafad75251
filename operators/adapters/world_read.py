"""The scene's world in: Blender's world as an hrir.world.World (SH radiance),
read once per world change and cached by what it was made from.

Understood: a world colour; a Background node whose Color is unlinked or comes
from an Environment Texture (equirectangular, read through OpenImageIO, or
Blender's own pixels when packed or generated), optionally through a Mapping
node (its rotation honoured) from Texture Coordinate. Anything else (another
node feeding the Background, a linked Strength, a mirror-ball projection) is
not evaluated: the world's viewport colour lights the hair instead and the
World says why (the panel and the log show it). Never black without a message.
"""

from __future__ import annotations

import contextlib
import os

import bpy
import numpy as np

from ...hrir import world as hrir_world

PROJECTED = (256, 128)  # the environment is resized to this before projecting: degree 2 needs no more
_PIXELS: dict[tuple, np.ndarray] = {}  # resized environment images by their file's path, size and time
_CACHE: dict[tuple, hrir_world.World] = {}  # worlds by image key, strength and rotation


def _fallback(world, why: str) -> hrir_world.World:
    colour = tuple(world.color)
    return hrir_world.from_colour(colour, 1.0, "viewport colour", f"{why}; lit by the world's viewport colour")


def _linked_node(socket):
    return socket.links[0].from_node if socket.is_linked else None


def _rotation(texture) -> np.ndarray | None:
    """The rotation a Mapping node before the texture applies to its lookup vector."""
    mapping = _linked_node(texture.inputs["Vector"])
    if mapping is None or mapping.bl_idname == "ShaderNodeTexCoord":
        return None
    if mapping.bl_idname != "ShaderNodeMapping":
        raise ValueError(f"its texture's vector comes from a {mapping.bl_label} node")
    if mapping.inputs["Rotation"].is_linked:
        raise ValueError("its Mapping node's rotation is linked")
    r = hrir_world.euler_matrix(mapping.inputs["Rotation"].default_value)
    kind = mapping.vector_type
    if kind in ("POINT", "VECTOR"):
        return r
    if kind == "TEXTURE":  # the inverse transform
        return r.T
    raise ValueError(f"its Mapping node is of type {kind}")


def _pixels(image) -> tuple[np.ndarray, tuple]:
    """The image's linear RGB (row 0 at the top), resized for projection, and a
    key of its content's source."""
    path = bpy.path.abspath(image.filepath_from_user()) if image.filepath else ""
    if image.packed_file is None and image.source == "FILE" and path:
        try:
            stat = os.stat(path)
        except OSError as exc:
            raise ValueError(f"its image {path} cannot be read ({exc.strerror})") from None
        key = ("file", path, stat.st_size, stat.st_mtime_ns)
        if key in _PIXELS:
            return _PIXELS[key], key
        import OpenImageIO as oiio

        buf = oiio.ImageBuf(path)
        if buf.has_error or buf.spec().width < 1 or buf.spec().height < 1:
            raise ValueError(f"its image {path} cannot be read ({buf.geterror() or 'empty'})")
        small = oiio.ImageBufAlgo.resize(buf, roi=oiio.ROI(0, PROJECTED[0], 0, PROJECTED[1], 0, 1, 0, 3))
        pixels = small.get_pixels(oiio.FLOAT)
        if pixels is None or small.has_error:
            raise ValueError(f"its image {path} cannot be read ({small.geterror()})")
        if len(_PIXELS) > 8:
            _PIXELS.clear()
        _PIXELS[key] = np.asarray(pixels, np.float64)[..., :3]
        return _PIXELS[key], key
    width, height = image.size
    if width < 1 or height < 1:
        raise ValueError(f"its image '{image.name}' is empty")
    packed = image.packed_file.size if image.packed_file is not None else 0
    key = ("pixels", image.name, width, height, packed, image.is_dirty)
    if key not in _PIXELS:
        px = np.empty(width * height * 4, np.float32)
        image.pixels.foreach_get(px)
        rgb = px.reshape(height, width, 4)[::-1, :, :3]  # Blender's rows run bottom up
        step_y, step_x = max(1, height // PROJECTED[1]), max(1, width // PROJECTED[0])
        if len(_PIXELS) > 8:
            _PIXELS.clear()
        _PIXELS[key] = rgb[::step_y, ::step_x].astype(np.float64)
    return _PIXELS[key], key


def _background(world):
    out = next(
        (n for n in world.node_tree.nodes if n.bl_idname == "ShaderNodeOutputWorld" and n.is_active_output), None
    )
    out = out or next((n for n in world.node_tree.nodes if n.bl_idname == "ShaderNodeOutputWorld"), None)
    node = _linked_node(out.inputs["Surface"]) if out is not None else None
    if node is None:
        raise ValueError("its output has no surface")
    if node.bl_idname != "ShaderNodeBackground":
        raise ValueError(f"its surface is a {node.bl_label} node, not a Background")
    if node.inputs["Strength"].is_linked:
        raise ValueError("its Background strength is linked")
    return node


def world_of(scene, depsgraph=None) -> hrir_world.World:
    """The scene's world light (BLACK when there is no world). With `depsgraph`
    (a render's or a frame's), the world as it evaluated it: an animated
    strength or colour at that depsgraph's frame, which the original holds only
    for the context's own scene (a script rendering another scene read its
    world as some earlier frame left it)."""
    world = scene.world
    if world is None:
        return hrir_world.BLACK
    if depsgraph is not None:
        with contextlib.suppress(RuntimeError):  # not in that depsgraph: its original is all there is
            world = world.evaluated_get(depsgraph)
    tree = world.node_tree
    if bpy.app.version < (5, 0, 0) and not world.use_nodes:  # node trees are always on from 5.0
        tree = None
    if tree is None:
        return hrir_world.from_colour(tuple(world.color), 1.0, "colour")
    try:
        background = _background(world)
        strength = float(background.inputs["Strength"].default_value)
        colour = background.inputs["Color"]
        source = _linked_node(colour)
        if source is None:
            return hrir_world.from_colour(tuple(colour.default_value)[:3], strength, "colour")
        if source.bl_idname != "ShaderNodeTexEnvironment":
            raise ValueError(f"its Background colour comes from a {source.bl_label} node")
        if source.projection != "EQUIRECTANGULAR":
            raise ValueError(f"its environment texture's projection is {source.projection.lower()}")
        if source.image is None:
            raise ValueError("its environment texture has no image")
        rotation = _rotation(source)
        pixels, key = _pixels(source.image)
        key = (*key, strength, None if rotation is None else tuple(np.round(rotation, 9).ravel()))
        if key not in _CACHE:
            if len(_CACHE) > 32:
                _CACHE.clear()
            name = f"environment texture '{source.image.name}'"
            _CACHE[key] = hrir_world.from_equirect(pixels, strength, rotation, name)
        return _CACHE[key]
    except (ValueError, hrir_world.WorldError) as exc:
        return _fallback(world, f"the world cannot be evaluated: {exc}")
