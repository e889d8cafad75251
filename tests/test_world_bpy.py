"""bpy tier: the scene's world read as light (operators/adapters/world_read.py): a colour, an
environment texture from a file or packed, a Mapping node's rotation, and worlds
that cannot be evaluated or read, which fall back to the viewport colour with a
message, never to black."""

import math

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")
oiio = pytest.importorskip("OpenImageIO")

from hrir import world as hrir_world  # noqa: E402

pytestmark = [pytest.mark.bpy, pytest.mark.usefixtures("fresh_file")]


def read(scene=None):
    from satf_hair.operators.adapters import world_read

    return world_read.world_of(scene or bpy.context.scene)


def nodes(world):
    if bpy.app.version < (5, 0, 0):
        world.use_nodes = True
    return world.node_tree


def write_exr(path, pixels):
    buf = oiio.ImageBuf(oiio.ImageSpec(pixels.shape[1], pixels.shape[0], 3, oiio.FLOAT))
    buf.set_pixels(
        oiio.ROI(0, pixels.shape[1], 0, pixels.shape[0], 0, 1, 0, 3), np.ascontiguousarray(pixels, np.float32)
    )
    assert buf.write(str(path))
    return path


def environment(world, image, rotation=None, strength=1.0):
    tree = nodes(world)
    background = next(n for n in tree.nodes if n.bl_idname == "ShaderNodeBackground")
    env = tree.nodes.new("ShaderNodeTexEnvironment")
    env.image = image
    tree.links.new(env.outputs["Color"], background.inputs["Color"])
    background.inputs["Strength"].default_value = strength
    if rotation is not None:
        mapping = tree.nodes.new("ShaderNodeMapping")
        mapping.inputs["Rotation"].default_value = rotation
        tree.links.new(mapping.outputs["Vector"], env.inputs["Vector"])
    return env


def band_sky(height=32, width=64):
    d, _ = hrir_world.equirect_directions(height, width)
    return np.where(d[..., :1] > 0.6, 4.0, 0.2) * np.ones(3)


def test_a_colour_world_and_no_world():
    scene = bpy.context.scene
    background = next(n for n in nodes(scene.world).nodes if n.bl_idname == "ShaderNodeBackground")
    background.inputs["Color"].default_value = (0.2, 0.4, 0.6, 1.0)
    background.inputs["Strength"].default_value = 2.0
    w = read()
    np.testing.assert_allclose(w.radiance(np.array([0.0, 0.0, 1.0])), [0.4, 0.8, 1.2], atol=1e-6)
    assert w.source == "colour" and not w.note
    scene.world = None
    assert read().dark


def test_an_environment_file_through_a_mapping_node(tmp_path):
    sky = band_sky()
    path = write_exr(tmp_path / "band.exr", sky)
    env = environment(bpy.context.scene.world, bpy.data.images.load(str(path)), (0.0, 0.0, math.radians(90)), 2.0)
    w = read()
    assert "environment texture 'band.exr'" in w.source and not w.note
    direct = hrir_world.from_equirect(sky, 2.0, hrir_world.euler_matrix((0.0, 0.0, math.radians(90))))
    np.testing.assert_allclose(w.sh, direct.sh, rtol=0.05, atol=0.05 * np.abs(direct.sh).max())
    assert read() is w  # cached: the same file, strength and rotation
    env.image.pack()  # packed: Blender's own pixels
    packed = read()
    np.testing.assert_allclose(packed.sh, w.sh, atol=0.05 * np.abs(w.sh).max())


@pytest.mark.parametrize(
    "case",
    ["missing file", "nan pixels", "sky texture", "linked strength", "mirror ball", "negative hdri", "negative colour"],
)
def test_worlds_that_cannot_be_read_fall_back_to_the_colour_with_a_reason(tmp_path, case):
    world = bpy.context.scene.world
    world.color = (0.3, 0.2, 0.1)
    tree = nodes(world)
    background = next(n for n in tree.nodes if n.bl_idname == "ShaderNodeBackground")
    if case == "missing file":
        image = bpy.data.images.load(str(write_exr(tmp_path / "gone.exr", band_sky())))
        environment(world, image)
        (tmp_path / "gone.exr").unlink()
        reason = "gone.exr cannot be read"
    elif case == "nan pixels":
        sky = band_sky()
        sky[3, 5] = np.nan
        environment(world, bpy.data.images.load(str(write_exr(tmp_path / "nan.exr", sky))))
        reason = "NaN or Inf"
    elif case == "sky texture":
        tree.links.new(tree.nodes.new("ShaderNodeTexSky").outputs["Color"], background.inputs["Color"])
        reason = "Sky Texture node"
    elif case == "linked strength":
        tree.links.new(tree.nodes.new("ShaderNodeValue").outputs[0], background.inputs["Strength"])
        reason = "strength is linked"
    elif case == "negative hdri":  # its SH reached −21 and the hair rendered black, with no word
        environment(world, bpy.data.images.load(str(write_exr(tmp_path / "sky.exr", band_sky()))), strength=-3.0)
        reason = "Background strength -3 must be finite and not negative"
    elif case == "negative colour":  # a black colour gave 0 × −3 = 0 and passed
        background.inputs["Color"].default_value = (0.0, 0.0, 0.0, 1.0)
        background.inputs["Strength"].default_value = -3.0
        reason = "Background strength -3 must be finite and not negative"
    else:
        env = environment(world, bpy.data.images.load(str(write_exr(tmp_path / "ball.exr", band_sky()))))
        env.projection = "MIRROR_BALL"
        reason = "mirror_ball"
    w = read()
    assert w.source == "viewport colour" and reason in w.note and "lit by the world's viewport colour" in w.note
    np.testing.assert_allclose(w.radiance(np.array([0.0, 0.0, 1.0])), [0.3, 0.2, 0.1], atol=1e-6)
