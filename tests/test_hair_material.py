"""bpy tier: the curves' Principled Hair BSDF read into values (operators/adapters/hair_material.py):
no material, a plain hair node (model, parametrization and inputs changed), one behind
a Mix / Add Shader, inside a node group, a material that is no hair material, inputs
fed by a Color Ramp, a Value or an RGB node, Random linked, values that are not numbers
or out of range; reading changes nothing. And Cycles itself, rendering each curve's
Hair Info Random, agrees bit for bit with hrir.curve_hash."""

import math

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

from hrir import curve_hash  # noqa: E402

pytestmark = [pytest.mark.bpy, pytest.mark.usefixtures("fresh_file")]


def hm():
    from satf_hair.operators.adapters import hair_material

    return hair_material


def f32(x):
    return float(np.float32(x))


def rgb32(*c):
    return tuple(f32(v) for v in c)


# A fresh node's values (Blender 5.0.1, HAIR_SHADING §1.8), as RNA's float32 gives them.
DEFAULTS = {
    "Color": rgb32(0.017513, 0.005763, 0.002059),
    "Melanin": f32(0.8),
    "Melanin Redness": 1.0,
    "Tint": (1.0, 1.0, 1.0),
    "Absorption Coefficient": rgb32(0.245531, 0.52, 1.365),
    "Roughness": f32(0.3),
    "Radial Roughness": f32(0.3),
    "Coat": 0.0,
    "IOR": f32(1.55),
    "Offset": f32(math.radians(2.0)),
    "Random Color": 0.0,
    "Random Roughness": 0.0,
    "Random": None,
    "Aspect Ratio": f32(0.85),
    "Reflection": 1.0,
    "Transmission": 1.0,
    "Secondary Reflection": 1.0,
}
FALLBACK_NOTE = (
    'material "Hair": its surface is {}, not a Principled Hair BSDF; the default Principled Hair is used instead'
)


def curves_object(name="Curves"):
    obj = bpy.data.objects.new(name, bpy.data.hair_curves.new(name))
    bpy.context.scene.collection.objects.link(obj)
    return obj


def material(obj, name="Hair"):
    """A material on `obj` with only its Material Output: (material, tree, output)."""
    mat = bpy.data.materials.new(name)
    if bpy.app.version < (5, 0, 0):
        mat.use_nodes = True
    obj.data.materials.append(mat)
    tree = mat.node_tree
    for n in list(tree.nodes):
        if n.bl_idname != "ShaderNodeOutputMaterial":
            tree.nodes.remove(n)
    return mat, tree, tree.get_output_node("CYCLES")


def hair_material(obj, name="Hair"):
    mat, tree, out = material(obj, name)
    hair = tree.nodes.new("ShaderNodeBsdfHairPrincipled")
    tree.links.new(hair.outputs["BSDF"], out.inputs["Surface"])
    return mat, tree, out, hair


def inp(node, key):
    """A node's input by identifier or name (inputs[name] misses hidden sockets in 5.0)."""
    return next(s for s in node.inputs if key in (s.identifier, s.name))


def test_no_material_gives_blenders_own_defaults():
    obj = curves_object()
    hm()._DEFAULTS.clear()  # read a fresh node again
    groups = len(bpy.data.node_groups)
    r = hm().read(obj)
    assert r.values == DEFAULTS
    assert (r.model, r.parametrization) == ("CHIANG", "COLOR")
    assert r.source == "no material: Cycles' default Principled Hair"
    assert r.notes == [
        "no material: the default Principled Hair BSDF is used "
        "(Cycles itself renders curves without a material with its default surface)"
    ]
    assert not r.fallback and not r.random_linked
    assert len(bpy.data.node_groups) == groups  # the temporary group is gone
    assert hm().BLENDER_DEFAULTS == DEFAULTS  # the table for contexts that cannot create a node
    assert list(r.values) == list(hm().KEYS)


def test_defaults_where_no_data_block_can_be_made(monkeypatch):
    """In a panel's draw Blender refuses new data-blocks: 5.0.1's table, said so."""

    class Refusing:
        def new(self, *args):
            raise AttributeError("Writing to ID classes in this context is not allowed")

    class FakeBpy:
        app = bpy.app
        data = type("Data", (), {"node_groups": Refusing()})()

    hm()._DEFAULTS.clear()
    monkeypatch.setattr(hm(), "bpy", FakeBpy)
    r = hm().read(curves_object())
    assert r.values == DEFAULTS and (r.model, r.parametrization) == ("CHIANG", "COLOR") and not r.fallback
    assert r.notes[-1] == "Blender's own Principled Hair defaults cannot be read here; those of Blender 5.0.1 are used"
    assert not hm()._DEFAULTS  # not cached: Blender's own are read once it can


def test_used_inputs_are_the_sockets_blender_shows():
    tree = bpy.data.node_groups.new("probe", "ShaderNodeTree")
    node = tree.nodes.new("ShaderNodeBsdfHairPrincipled")
    for model in ("CHIANG", "HUANG"):
        for parametrization in ("COLOR", "MELANIN", "ABSORPTION"):
            node.model, node.parametrization = model, parametrization
            shown = {k for k in hm().KEYS if inp(node, hm().ALIASES.get(k, (k,))[0]).enabled}
            assert shown == hm().used_inputs(model, parametrization), (model, parametrization)
    # the lobe weights: identifiers "R lobe", "TT lobe", "TRT lobe", names Reflection, ...
    assert [(s.identifier, s.name) for s in node.inputs if s.identifier.endswith("lobe")] == [
        ("R lobe", "Reflection"),
        ("TT lobe", "Transmission"),
        ("TRT lobe", "Secondary Reflection"),
    ]


def test_a_principled_hair_node_read_as_set():
    obj = curves_object()
    _, _, _, hair = hair_material(obj)
    hair.name = "Strands"
    hair.model, hair.parametrization = "HUANG", "MELANIN"
    inp(hair, "Melanin").default_value = 0.42
    inp(hair, "Melanin Redness").default_value = 0.25
    inp(hair, "Tint").default_value = (0.5, 0.6, 0.7, 1.0)
    inp(hair, "Roughness").default_value = 0.123
    inp(hair, "IOR").default_value = 1.7
    inp(hair, "Offset").default_value = math.radians(5.0)
    inp(hair, "Random Color").default_value = 0.1
    inp(hair, "Aspect Ratio").default_value = 0.6
    inp(hair, "R lobe").default_value = 0.25
    inp(hair, "TRT lobe").default_value = 0.5
    inp(hair, "Color").default_value = (0.9, 0.1, 0.1, 1.0)  # unused in Melanin mode, still read
    r = hm().read(obj)
    want = dict(
        DEFAULTS,
        **{
            "Melanin": f32(0.42),
            "Melanin Redness": 0.25,
            "Tint": rgb32(0.5, 0.6, 0.7),
            "Roughness": f32(0.123),
            "IOR": f32(1.7),
            "Offset": f32(math.radians(5.0)),
            "Random Color": f32(0.1),
            "Aspect Ratio": f32(0.6),
            "Reflection": 0.25,
            "Secondary Reflection": 0.5,
            "Color": rgb32(0.9, 0.1, 0.1),
        },
    )
    assert r.values == want
    assert (r.model, r.parametrization) == ("HUANG", "MELANIN")
    assert r.source == 'material "Hair" › node "Strands"'
    assert r.notes == [] and not r.fallback and not r.random_linked


def test_behind_a_mix_shader_with_a_principled_bsdf():
    obj = curves_object()
    _, tree, out, hair = hair_material(obj)
    inp(hair, "Roughness").default_value = 0.6
    mix = tree.nodes.new("ShaderNodeMixShader")
    bsdf = tree.nodes.new("ShaderNodeBsdfPrincipled")
    tree.links.new(bsdf.outputs[0], mix.inputs[1])
    tree.links.new(hair.outputs[0], mix.inputs[2])
    tree.links.new(mix.outputs[0], out.inputs["Surface"])
    inp(mix, "Fac").default_value = 0.25
    r = hm().read(obj)
    assert r.values["Roughness"] == f32(0.6) and not r.fallback
    assert r.notes == [
        "Mix Shader: the other input (a Principled BSDF) is ignored; "
        "the Principled Hair is taken at full weight (Cycles weighs it by 0.25)"
    ]
    # a factor of 0 keeps only the first input, as Cycles folds it: no hair is rendered
    inp(mix, "Fac").default_value = 0.0
    r = hm().read(obj)
    assert r.fallback and r.values == DEFAULTS
    assert r.notes == [
        FALLBACK_NOTE.format("a Principled BSDF"),
        'the Principled Hair BSDF "Principled Hair BSDF" has no weight: Mix Shader\'s factor excludes it',
    ]
    # a linked factor is not evaluated; an Add Shader with an Emission, through a reroute
    inp(mix, "Fac").default_value = 0.5
    ramp = tree.nodes.new("ShaderNodeValToRGB")
    tree.links.new(ramp.outputs["Alpha"], inp(mix, "Fac"))
    add = tree.nodes.new("ShaderNodeAddShader")
    emission = tree.nodes.new("ShaderNodeEmission")
    reroute = tree.nodes.new("NodeReroute")
    tree.links.new(hair.outputs[0], reroute.inputs[0])
    tree.links.new(emission.outputs[0], add.inputs[0])
    tree.links.new(reroute.outputs[0], add.inputs[1])
    tree.links.new(add.outputs[0], mix.inputs[2])
    r = hm().read(obj)
    assert not r.fallback and r.values["Roughness"] == f32(0.6)
    assert r.notes == [
        "Mix Shader: the other input (a Principled BSDF) is ignored; the Principled Hair is taken at full "
        "weight (its factor, linked to Color Ramp, is not evaluated)",
        "Add Shader: the other input (an Emission) is ignored; the Principled Hair is taken at full weight",
    ]


def test_two_hair_nodes_and_a_muted_mix():
    obj = curves_object()
    _, tree, out, hair = hair_material(obj)
    other = tree.nodes.new("ShaderNodeBsdfHairPrincipled")
    inp(other, "Coat").default_value = 0.7
    mix = tree.nodes.new("ShaderNodeMixShader")
    tree.links.new(hair.outputs[0], mix.inputs[1])
    tree.links.new(other.outputs[0], mix.inputs[2])
    tree.links.new(mix.outputs[0], out.inputs["Surface"])
    inp(mix, "Fac").default_value = 0.8  # the second has the larger weight
    r = hm().read(obj)
    assert r.values["Coat"] == f32(0.7) and r.source == 'material "Hair" › node "Principled Hair BSDF.001"'
    assert r.notes == [
        'Mix Shader: the other input (a Principled Hair BSDF "Principled Hair BSDF") is ignored; '
        "the Principled Hair is taken at full weight (Cycles weighs it by 0.8)"
    ]
    mix.mute = True  # a muted Mix Shader passes its first shader through
    r = hm().read(obj)
    assert r.values["Coat"] == 0.0 and r.notes == [] and r.source == 'material "Hair" › node "Principled Hair BSDF"'


def test_a_plain_principled_bsdf_falls_back():
    obj = curves_object()
    _, tree, out = material(obj)
    bsdf = tree.nodes.new("ShaderNodeBsdfPrincipled")
    tree.links.new(bsdf.outputs[0], out.inputs["Surface"])
    r = hm().read(obj)
    assert r.fallback and r.values == DEFAULTS and (r.model, r.parametrization) == ("CHIANG", "COLOR")
    assert r.source == 'material "Hair"'
    assert r.notes == [FALLBACK_NOTE.format("a Principled BSDF")]
    tree.links.remove(out.inputs["Surface"].links[0])
    r = hm().read(obj)
    assert r.fallback and r.notes == [FALLBACK_NOTE.format("empty (nothing linked)")]


def test_a_node_group_around_the_hair_node():
    obj = curves_object()
    _, tree, out = material(obj)
    group = bpy.data.node_groups.new("Hair Look", "ShaderNodeTree")
    group.interface.new_socket("Shader", in_out="OUTPUT", socket_type="NodeSocketShader")
    group.interface.new_socket("Rough", in_out="INPUT", socket_type="NodeSocketFloat")
    g_in, g_out = group.nodes.new("NodeGroupInput"), group.nodes.new("NodeGroupOutput")
    inner = group.nodes.new("ShaderNodeBsdfHairPrincipled")
    group.links.new(g_in.outputs[0], inp(inner, "Roughness"))
    group.links.new(inner.outputs[0], g_out.inputs[0])
    node = tree.nodes.new("ShaderNodeGroup")
    node.node_tree = group
    node.inputs[0].default_value = 0.55
    tree.links.new(node.outputs[0], out.inputs["Surface"])
    r = hm().read(obj)
    assert r.values["Roughness"] == f32(0.55) and not r.fallback
    assert r.source == 'material "Hair" › group "Hair Look" › node "Principled Hair BSDF"'
    assert r.notes == ['the Principled Hair BSDF "Principled Hair BSDF" is read inside node group "Hair Look"']
    # a group with no hair node inside
    group.links.remove(g_out.inputs[0].links[0])
    emission = group.nodes.new("ShaderNodeEmission")
    group.links.new(emission.outputs[0], g_out.inputs[0])
    r = hm().read(obj)
    assert r.fallback and r.notes == [FALLBACK_NOTE.format('an Emission in node group "Hair Look"')]


def test_melanin_linked_from_a_color_ramp_takes_its_default():
    obj = curves_object()
    _, tree, _, hair = hair_material(obj)
    hair.parametrization = "MELANIN"
    inp(hair, "Melanin").default_value = 0.6
    ramp = tree.nodes.new("ShaderNodeValToRGB")
    tree.links.new(ramp.outputs["Color"], inp(hair, "Melanin"))
    r = hm().read(obj)
    assert r.values["Melanin"] == f32(0.6)
    assert r.notes == ["Melanin is linked to Color Ramp: its default 0.6 is taken instead"]
    ramp.name = "Greying"
    info = tree.nodes.new("ShaderNodeHairInfo")
    tree.links.new(info.outputs["Intercept"], inp(hair, "Color"))  # Color is unused in Melanin mode: no note
    assert hm().read(obj).notes == ['Melanin is linked to Color Ramp "Greying": its default 0.6 is taken instead']


def test_inputs_fed_by_value_and_rgb_nodes_take_their_values():
    obj = curves_object()
    _, tree, _, hair = hair_material(obj)
    value = tree.nodes.new("ShaderNodeValue")
    value.outputs[0].default_value = 0.33
    rgb = tree.nodes.new("ShaderNodeRGB")
    rgb.outputs[0].default_value = (0.2, 0.3, 0.4, 1.0)
    reroute = tree.nodes.new("NodeReroute")
    tree.links.new(value.outputs[0], reroute.inputs[0])
    tree.links.new(reroute.outputs[0], inp(hair, "Roughness"))
    tree.links.new(rgb.outputs[0], inp(hair, "Color"))
    tree.links.new(rgb.outputs[0], inp(hair, "Coat"))  # colour to float: Rec. 709 luminance, as Cycles
    tree.links.new(value.outputs[0], inp(hair, "Absorption Coefficient"))  # hidden with Direct coloring
    r = hm().read(obj)
    assert r.values["Roughness"] == f32(0.33)
    assert r.values["Color"] == rgb32(0.2, 0.3, 0.4)
    assert r.values["Coat"] == pytest.approx(0.2126729 * f32(0.2) + 0.7151522 * f32(0.3) + 0.072175 * f32(0.4))
    assert r.values["Absorption Coefficient"] == DEFAULTS["Absorption Coefficient"]  # a link Blender ignores
    assert r.notes == [] and not r.random_linked
    hair.parametrization = "ABSORPTION"  # now the link counts: float to vector is (v, v, v)
    r = hm().read(obj)
    assert r.values["Absorption Coefficient"] == (f32(0.33),) * 3
    assert r.values["Color"] == DEFAULTS["Color"] and r.notes == []


def test_random_linked():
    obj = curves_object()
    _, tree, _, hair = hair_material(obj)
    value = tree.nodes.new("ShaderNodeValue")
    value.outputs[0].default_value = 0.77
    tree.links.new(value.outputs[0], inp(hair, "Random"))
    r = hm().read(obj)
    assert r.random_linked and r.values["Random"] == f32(0.77)
    assert r.notes == ["Random is linked to a constant: 0.77 is taken for every strand"]
    noise = tree.nodes.new("ShaderNodeTexNoise")
    tree.links.new(noise.outputs["Fac"], inp(hair, "Random"))
    r = hm().read(obj)
    assert r.random_linked and r.values["Random"] == 0.0  # the socket's own (hidden) value
    assert r.notes == [
        "Random is linked to Noise Texture: its value 0 is taken for every strand instead of the per-curve random"
    ]
    info = tree.nodes.new("ShaderNodeHairInfo")
    tree.links.new(info.outputs["Random"], inp(hair, "Random"))  # the very attribute Cycles reads unlinked
    r = hm().read(obj)
    assert not r.random_linked and r.values["Random"] is None
    label = info.bl_label  # "Curves Info" in 5.0, "Hair Info" before
    assert r.notes == [f"Random is linked to {label}'s Random: the per-curve random, as unlinked"]


def test_bad_values_are_kept_and_named():
    obj = curves_object()
    _, _, _, hair = hair_material(obj)
    inp(hair, "Roughness").default_value = float("nan")
    inp(hair, "IOR").default_value = 0.5
    inp(hair, "Radial Roughness").default_value = -0.25
    inp(hair, "Offset").default_value = float("inf")
    inp(hair, "Absorption Coefficient").default_value = (-1.0, 0.0, 0.0)  # unused with Direct coloring
    r = hm().read(obj)
    assert math.isnan(r.values["Roughness"]) and r.values["IOR"] == 0.5 and r.values["Radial Roughness"] == -0.25
    assert r.values["Absorption Coefficient"] == (-1.0, 0.0, 0.0) and not r.fallback
    assert r.notes == [
        "Roughness is nan: not a number",
        "Radial Roughness is -0.25, outside [0, 1]",
        "IOR is 0.5, outside [1, ∞]",
        "Offset is 3.403e+38: an infinity typed in (RNA keeps the largest float)",
    ]


def test_material_slots_and_override():
    obj = curves_object()
    hair_material(obj, "Hair")
    second = bpy.data.materials.new("Other")
    obj.data.materials.append(second)
    obj.active_material_index = 1  # the active slot is not what Cycles renders curves with
    r = hm().read(obj)
    assert r.source == 'material "Hair" › node "Principled Hair BSDF"'
    assert r.notes == ['Cycles renders every curve with the first material slot ("Hair"); "Other" unused']
    view_layer = bpy.context.view_layer
    view_layer.material_override = second  # its surface: the default Principled BSDF
    r = hm().read(obj, view_layer)
    assert r.fallback and r.notes[0] == 'the view layer\'s material override "Other" is read, as Cycles renders it'


def _snapshot():
    def value(s):
        v = getattr(s, "default_value", None)
        return repr(tuple(v) if hasattr(v, "__len__") else v)

    trees = [(m.name, m.node_tree) for m in bpy.data.materials if m.node_tree is not None]
    trees += [(g.name, g) for g in bpy.data.node_groups]
    snap = {"materials": sorted(m.name for m in bpy.data.materials), "groups": sorted(bpy.data.node_groups.keys())}
    for name, tree in trees:
        nodes = []
        for n in tree.nodes:
            props = tuple(repr(getattr(n, p, None)) for p in ("model", "parametrization", "mute", "name", "label"))
            # not `enabled`: Blender's derived socket availability, which any node tree update
            # (as making the temporary group is) refreshes in every tree, e.g. the startup
            # file's stale "Subsurface IOR"; it is recomputed from the node's own properties
            ins = tuple((s.identifier, value(s), s.hide, s.is_linked) for s in n.inputs)
            outs = tuple((s.identifier, value(s)) for s in n.outputs)
            ramp = tuple((e.position, tuple(e.color)) for e in n.color_ramp.elements) if n.type == "VALTORGB" else ()
            nodes.append((n.bl_idname, props, ins, outs, ramp, tuple(n.location)))
        links = sorted(
            (lk.from_node.name, lk.from_socket.identifier, lk.to_node.name, lk.to_socket.identifier, lk.is_muted)
            for lk in tree.links
        )
        snap[name] = (nodes, links)
    return snap


def test_reading_never_changes_the_material():
    obj = curves_object()
    _, tree, out, hair = hair_material(obj)
    hair.parametrization = "MELANIN"
    inp(hair, "Roughness").default_value = float("nan")
    mix = tree.nodes.new("ShaderNodeMixShader")
    bsdf = tree.nodes.new("ShaderNodeBsdfPrincipled")
    ramp = tree.nodes.new("ShaderNodeValToRGB")
    value = tree.nodes.new("ShaderNodeValue")
    value.outputs[0].default_value = 0.4
    tree.links.new(bsdf.outputs[0], mix.inputs[1])
    tree.links.new(hair.outputs[0], mix.inputs[2])
    tree.links.new(mix.outputs[0], out.inputs["Surface"])
    tree.links.new(ramp.outputs[0], inp(hair, "Melanin"))
    tree.links.new(value.outputs[0], inp(hair, "Random"))
    hm()._DEFAULTS.clear()  # the temporary node group is made again
    before = _snapshot()
    r = hm().read(obj)
    assert not r.fallback and r.random_linked and len(r.notes) == 4
    assert _snapshot() == before
    assert ".satf_hair_defaults" not in bpy.data.node_groups


@pytest.mark.slow
def test_cycles_gives_each_curve_the_hash_of_its_index(tmp_path):
    """Cycles renders Hair Info > Random as emission: each strand's pixels are exactly
    hrir.curve_hash.curve_random of its index (float32 EXR)."""
    oiio = pytest.importorskip("OpenImageIO")
    scene = bpy.context.scene
    for o in list(scene.objects):
        bpy.data.objects.remove(o)
    n, px = 12, 8
    data = bpy.data.hair_curves.new("Strands")
    data.add_curves([2] * n)
    x = np.repeat(np.arange(n) - (n - 1) / 2, 2)
    pos = np.stack([x, np.tile([-2.0, 2.0], n), np.zeros(2 * n)], axis=1).astype(np.float32)
    data.position_data.foreach_set("vector", pos.ravel())
    radius = data.attributes.get("radius") or data.attributes.new("radius", "FLOAT", "POINT")
    radius.data.foreach_set("value", np.full(2 * n, 0.3, np.float32))
    obj = bpy.data.objects.new("Strands", data)
    scene.collection.objects.link(obj)
    _, tree, out = material(obj, "Random")
    emission, info = tree.nodes.new("ShaderNodeEmission"), tree.nodes.new("ShaderNodeHairInfo")
    tree.links.new(info.outputs["Random"], emission.inputs["Color"])
    tree.links.new(emission.outputs[0], out.inputs["Surface"])
    camera = bpy.data.objects.new("Camera", bpy.data.cameras.new("Camera"))
    camera.data.type, camera.data.ortho_scale = "ORTHO", float(n)
    camera.location = (0.0, 0.0, 10.0)
    scene.collection.objects.link(camera)
    scene.camera, scene.world = camera, None
    scene.render.engine = "CYCLES"
    scene.cycles.device, scene.cycles.samples, scene.cycles.use_denoising = "CPU", 4, False
    scene.cycles.filter_width = 0.01
    scene.render.resolution_x, scene.render.resolution_y, scene.render.resolution_percentage = n * px, px, 100
    scene.render.image_settings.file_format = "OPEN_EXR"
    scene.render.image_settings.color_depth = "32"
    scene.render.filepath = str(tmp_path / "random.exr")
    bpy.ops.render.render(write_still=True)
    pixels = oiio.ImageBuf(str(tmp_path / "random.exr")).get_pixels(oiio.FLOAT)
    centres = pixels[px // 2, px // 2 :: px, :3]  # the middle pixel of each strand, left to right
    want = curve_hash.curve_random(np.arange(n))
    np.testing.assert_array_equal(centres, np.repeat(want[:, None], 3, axis=1))
