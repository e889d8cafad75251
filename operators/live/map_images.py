"""The groom's two float images in Blender: made at the atlas size (the
reflectance image only once two lights need it), pointed at by its material,
set from the maps (hrir.satf.Images' layout, one copy an image), removed with
the groom."""

import bpy

from ...hrir import satf
from ..adapters import material
from .session import fibre_image_name, image_names, material_name


def holds_pixels(img, width: int, height: int) -> bool:
    """Whether the image is this size and its pixels can be written (reading
    them loads a packed one; an unpacked one whose file is gone has none)."""
    if tuple(img.size) != (width, height) or img.library is not None:
        return False
    return len(img.pixels) == width * height * 4 and img.has_data


def ensure(name: str, width: int, height: int):
    """The groom's float image `name` at this size, made anew when missing, of
    another size or without pixels (an appended or pasted copy whose maps were
    never packed: writing into it failed)."""
    img = bpy.data.images.get(name)
    if img is not None and not holds_pixels(img, width, height):
        bpy.data.images.remove(img)
        img = None
    if img is None:
        img = bpy.data.images.new(name, width, height, alpha=True, float_buffer=True)
    img.colorspace_settings.name = "Non-Color"
    img.alpha_mode = "CHANNEL_PACKED"  # four data channels, not colour and opacity
    return img


def relink(key: str) -> None:
    """Point the groom's material at its current images (after they were remade)."""
    mat = bpy.data.materials.get(material_name(key))
    if mat is None:
        return
    for node, name in material.image_nodes(mat, image_names(key)):
        node.image = bpy.data.images[name]
    opacity = bpy.data.images.get(image_names(key)[1])
    if opacity is not None:
        material.set_map_size(mat, *opacity.size)


def write(key: str, maps: satf.Maps) -> None:
    """The maps into the groom's images (made again when missing or of another
    size): the opacity image always, the reflectance image only with two lights
    or more (slot 0 is in the opacity image; hrir.satf.Images)."""
    re_name, op_name = image_names(key)
    h, w = maps.alpha.shape
    names = (op_name, re_name) if len(maps.reflectance) > 1 else (op_name,)
    if not all(n in bpy.data.images and holds_pixels(bpy.data.images[n], w, h) for n in names):
        for name in names:  # deleted, or lost their pixels since (a Save Copy unpacks them)
            ensure(name, w, h)
        relink(key)
    images = maps.images
    if images is None:  # maps of their own, not made into images: into the images' layout
        images = satf.Images.new(h, w)
        images.hold(maps)
    if len(names) > 1:
        images.channel(1)  # the reflectance buffer, made if the maps had none
    for name, rgba in zip(names, (images.opacity, images.reflectance), strict=False):
        bpy.data.images[name].pixels.foreach_set(rgba.ravel())
        bpy.data.images[name].update()


def remove(key: str) -> None:
    """The groom's images (its maps and its fibre slice), if there are any."""
    for name in (*image_names(key), fibre_image_name(key)):
        if name in bpy.data.images:
            bpy.data.images.remove(bpy.data.images[name])
