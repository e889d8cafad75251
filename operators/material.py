"""The node material of a groom's shells: per pixel, eq. 8–13 from the shell's
tangent attribute, its normal, the view vector and up to four lights, times
the reflectance and self-shadow maps; α from the α map (eq. 14 by EEVEE's
blended transparency, faces in index order with back faces culled: each
cluster's far-side copies outer layer first, then its near side inner layer
first, operators/shell_mesh.py). The normal is the `satf_normal` attribute
(outward on both copies); `see_through` 0 makes the far-side copies clear;
`satf_spread` widens the highlights as the cluster's strands turn.

Built the glTF-Blender-IO way: one small function per sub-graph, each headed
by its diagram, nodes placed on a grid. Lights come in as view-layer
attributes (scene custom properties `satf_<groom>_l<N>_*`, see `light_props`),
which EEVEE re-reads between frames without recompiling the shader; the
appearance as Value nodes the panel's sliders write to.
"""

import bpy
import numpy as np

from ..hrir import world as hrir_world
from ..hrir.effects import MAX_LIGHTS
from ..hrir.lighting import Appearance
from ..hrir.satf import IMAGE_LAYOUT

GROUP = "SATF Hair Lamp"  # renamed with its inputs: groups of older files keep their name
APPEARANCE = ("k_dif", "k_spe1", "k_spe2", "xi1", "xi2", "k_h")
GRID = 180


def eevee_engine() -> str:
    """EEVEE's engine id: EEVEE Next in 4.2–4.5, BLENDER_EEVEE again from 5.0."""
    return "BLENDER_EEVEE_NEXT" if bpy.app.version < (5, 0, 0) else "BLENDER_EEVEE"


class Graph:
    """Adds math nodes to a node tree left to right; inputs are sockets or constants."""

    def __init__(self, tree):
        self.tree = tree
        self.column = 0
        self.row = 0

    def node(self, kind, **props):
        n = self.tree.nodes.new(kind)
        for k, v in props.items():
            setattr(n, k, v)
        n.location = (self.column * GRID, -self.row * 120)
        self.row += 1
        return n

    def next_column(self):
        self.column += 1
        self.row = 0

    def _feed(self, socket, value):
        if isinstance(value, bpy.types.NodeSocket):
            self.tree.links.new(value, socket)
        else:
            socket.default_value = value

    def math(self, op, a, b=0.0):
        n = self.node("ShaderNodeMath", operation=op)
        self._feed(n.inputs[0], a)
        self._feed(n.inputs[1], b)
        return n.outputs[0]

    def vmath(self, op, a, b=None):
        n = self.node("ShaderNodeVectorMath", operation=op)
        self._feed(n.inputs[0], a)
        if b is not None:
            self._feed(n.inputs[3] if op == "SCALE" else n.inputs[1], b)
        return n.outputs["Value"] if op in ("DOT_PRODUCT", "LENGTH") else n.outputs["Vector"]

    def mix_vector(self, fac, a, b):
        n = self.node("ShaderNodeMix", data_type="VECTOR")
        self._feed(n.inputs["Factor"], fac)
        self._feed(n.inputs[4], a)
        self._feed(n.inputs[5], b)
        return n.outputs[1]

    def mix_float(self, fac, a, b):
        n = self.node("ShaderNodeMix", data_type="FLOAT")
        self._feed(n.inputs["Factor"], fac)
        self._feed(n.inputs[2], a)
        self._feed(n.inputs[3], b)
        return n.outputs[0]


def _sin(g, c):
    # [cos] => [1 − cos²] => [max 0] => [sqrt]
    return g.math("SQRT", g.math("MAXIMUM", g.math("SUBTRACT", 1.0, g.math("MULTIPLY", c, c)), 0.0))


def _kk(g, t, l, v):
    """max(0, sin(t,l) sin(t,v) − (t·l)(t·v)) (hrir.lighting.kk, the cone sign)."""
    # [t·l], [t·v] => [sin sin − cos cos] => [max 0]
    tl, tv = g.vmath("DOT_PRODUCT", t, l), g.vmath("DOT_PRODUCT", t, v)
    both = g.math("SUBTRACT", g.math("MULTIPLY", _sin(g, tl), _sin(g, tv)), g.math("MULTIPLY", tl, tv))
    return g.math("MAXIMUM", both, 0.0)


def _spread_lobe(g, k_h, spread):
    """(exponent, weight) of a spread highlight: k/q and 1/√q, q = 1 + 4kσ² (hrir.lighting.spread_lobe)."""
    # [σ²] => [1 + 4 k σ²] => [k / q], [1 / √q]
    q = g.math("ADD", 1.0, g.math("MULTIPLY", g.math("MULTIPLY", k_h, 4.0), g.math("MULTIPLY", spread, spread)))
    return g.math("DIVIDE", k_h, q), g.math("DIVIDE", 1.0, g.math("SQRT", q))


def _highlight(g, t, n, l, v, xi, sign, k_spe, k_h):
    # [t ± ξ n] => [normalize] => [KK] => [^ k_h] => [× k_spe]
    shifted = g.vmath("NORMALIZE", g.vmath("ADD", t, g.vmath("SCALE", n, g.math("MULTIPLY", xi, sign))))
    return g.math("MULTIPLY", g.math("POWER", _kk(g, shifted, l, v), k_h), k_spe)


def _light_vector(g, position, light_pos, light_dir, is_sun, cone, area):
    """(unit vector to the light, falloff) in Blender's units (hrir/lights.py): a
    sun's direction and 1; else toward the lamp, 1 / (4π d²) (a point or spot,
    the spot × Cycles' smoothstep over its blend) or cos_e / (π d² + A) (an area
    lamp's facing side), zero past a custom distance."""
    # [lamp − P] => [normalize] ⟶ [mix by is_sun with the sun's direction]
    d = g.vmath("SUBTRACT", light_pos, position)
    d2 = g.vmath("DOT_PRODUCT", d, d)
    toward = g.vmath("NORMALIZE", d)
    l = g.mix_vector(is_sun, toward, light_dir)
    cos_e = g.vmath("DOT_PRODUCT", toward, light_dir)  # light_dir is −(where it points)
    # [1 / (4π d²)] or [max(cos_e, 0) / (π d² + A)] by is_area
    point = g.math("DIVIDE", 1.0, g.math("MAXIMUM", g.math("MULTIPLY", d2, 12.566370614359172), 1e-12))
    facing = g.math("MAXIMUM", cos_e, 0.0)
    lambert = g.math(
        "DIVIDE", facing, g.math("MAXIMUM", g.math("ADD", g.math("MULTIPLY", d2, 3.141592653589793), area[1]), 1e-12)
    )
    base = g.mix_float(area[0], point, lambert)
    # [(cos_e − cos ½α) / smooth] => [clamp] => [t² (3 − 2t)] ⟶ [mix by is_spot with 1]
    t = g.math("DIVIDE", g.math("SUBTRACT", cos_e, cone[1]), g.math("MAXIMUM", cone[2], 1e-9))
    t = g.math("MINIMUM", g.math("MAXIMUM", t, 0.0), 1.0)
    smooth = g.math("MULTIPLY", g.math("MULTIPLY", t, t), g.math("SUBTRACT", 3.0, g.math("MULTIPLY", t, 2.0)))
    spot = g.mix_float(cone[0], 1.0, smooth)
    # [d² > cutoff², cutoff ≥ 0] => [1 − both]
    past = g.math("GREATER_THAN", d2, g.math("MULTIPLY", area[2], area[2]))
    cut = g.math("SUBTRACT", 1.0, g.math("MULTIPLY", past, g.math("GREATER_THAN", area[2], -0.5)))
    lamp = g.math("MULTIPLY", g.math("MULTIPLY", base, spot), cut)
    return l, g.mix_float(is_sun, lamp, 1.0)


def _shading_group(name: str, own: list):
    """A new node group with the inputs every shading term reads (tangent, normal,
    view, shadow, spread, hair colour, the appearance) and `own` ones, one
    Colour output: (tree, graph, group input sockets)."""
    tree = bpy.data.node_groups.new(name, "ShaderNodeTree")
    common = [("Tangent", "NodeSocketVector"), ("Normal", "NodeSocketVector"), ("View", "NodeSocketVector")]
    shared = [("Shadow", "NodeSocketFloat"), ("Spread", "NodeSocketFloat"), ("Hair Colour", "NodeSocketColor")]
    for socket, kind in [*common, *own, *shared, *((f, "NodeSocketFloat") for f in APPEARANCE)]:
        tree.interface.new_socket(socket, in_out="INPUT", socket_type=kind)
    tree.interface.new_socket("Colour", in_out="OUTPUT", socket_type="NodeSocketColor")
    g = Graph(tree)
    return tree, g, g.node("NodeGroupInput").outputs


def light_group(secondary: bool = True):
    """The node group of one light's term, eq. 8–13 (without α); without the
    secondary highlight (eq. 11) when the plan leaves it out."""
    name = GROUP if secondary else f"{GROUP} (no secondary)"
    tree = bpy.data.node_groups.get(name)
    if tree is not None:
        return tree
    tree, g, inp = _shading_group(
        name,
        [
            ("Position", "NodeSocketVector"),
            ("Light Direction", "NodeSocketVector"),
            ("Light Position", "NodeSocketVector"),
            ("Light Colour", "NodeSocketColor"),
            ("Flags", "NodeSocketVector"),  # x: is sun, y: casts shadows, z: enabled
            ("Light Cone", "NodeSocketVector"),  # x: is spot, y: cos of half its angle, z: its smooth edge
            ("Light Area", "NodeSocketVector"),  # x: is area, y: its area, z: custom distance (< 0: none)
            ("Reflectance", "NodeSocketFloat"),
        ],
    )
    g.next_column()
    flags = g.node("ShaderNodeSeparateXYZ")
    tree.links.new(inp["Flags"], flags.inputs[0])
    t = g.vmath("NORMALIZE", inp["Tangent"])
    n = g.vmath("NORMALIZE", inp["Normal"])
    v = g.vmath("NORMALIZE", inp["View"])
    g.next_column()
    cone, area = g.node("ShaderNodeSeparateXYZ"), g.node("ShaderNodeSeparateXYZ")
    tree.links.new(inp["Light Cone"], cone.inputs[0])
    tree.links.new(inp["Light Area"], area.inputs[0])
    l, falloff = _light_vector(
        g, inp["Position"], inp["Light Position"], inp["Light Direction"], flags.outputs[0], cone.outputs, area.outputs
    )
    g.next_column()
    # Y = ((k_dif sin(t,l) + Y_spe2) hair + Y_spe1) × light × falloff × re × shadow (eq. 8–13)
    dif = g.math("MULTIPLY", _sin(g, g.vmath("DOT_PRODUCT", t, l)), inp["k_dif"])
    k_h, weight = _spread_lobe(g, inp["k_h"], inp["Spread"])
    spe1 = _highlight(g, t, n, l, v, inp["xi1"], 1.0, g.math("MULTIPLY", inp["k_spe1"], weight), k_h)
    if secondary:
        spe2 = _highlight(g, t, n, l, v, inp["xi2"], -1.0, g.math("MULTIPLY", inp["k_spe2"], weight), k_h)
        dif = g.math("ADD", dif, spe2)
    g.next_column()
    hair = g.vmath("SCALE", inp["Hair Colour"], dif)
    lit = g.vmath("ADD", hair, g.vmath("SCALE", (1.0, 1.0, 1.0), spe1))
    shadow = g.mix_float(flags.outputs[1], 1.0, inp["Shadow"])
    scale = g.math(
        "MULTIPLY", g.math("MULTIPLY", falloff, inp["Reflectance"]), g.math("MULTIPLY", shadow, flags.outputs[2])
    )
    g.next_column()
    out = g.vmath("SCALE", g.vmath("MULTIPLY", lit, inp["Light Colour"]), scale)
    g.next_column()
    tree.links.new(out, g.node("NodeGroupOutput").inputs["Colour"])
    return tree


def light_props(key: str, slot: int) -> dict[str, str]:
    """The scene custom properties that feed light slot `slot` of groom `key`."""
    return {part: f"satf_{key}_l{slot}_{part}" for part in ("dir", "pos", "col", "flags", "cone", "area")}


def world_props(key: str) -> list[str]:
    """The scene custom properties holding groom `key`'s world light: nine SH
    coefficients (RGB), hrir.world."""
    return [f"satf_{key}_world_{k}" for k in range(9)]


SH_GROUP = "SATF SH Bands"
WORLD_GROUP = "SATF Hair World"


def _sh_factor(g, axis, factor: str):
    """One of hrir.world.SH_FACTORS as nodes (None for the constant 1)."""
    if factor == "1":
        return None
    if factor == "3zz-1":
        return g.math("SUBTRACT", g.math("MULTIPLY", g.math("MULTIPLY", axis["z"], axis["z"]), 3.0), 1.0)
    if factor == "xx-yy":
        return g.math("SUBTRACT", g.math("MULTIPLY", axis["x"], axis["x"]), g.math("MULTIPLY", axis["y"], axis["y"]))
    return axis[factor] if len(factor) == 1 else g.math("MULTIPLY", axis[factor[0]], axis[factor[1]])


def sh_bands_group():
    """S_l(a) = Σ_m L_lm Y_lm(a), l = 0, 1, 2 (hrir.world.bands), as a node group."""
    tree = bpy.data.node_groups.get(SH_GROUP)
    if tree is not None:
        return tree
    tree = bpy.data.node_groups.new(SH_GROUP, "ShaderNodeTree")
    tree.interface.new_socket("Axis", in_out="INPUT", socket_type="NodeSocketVector")
    for k in range(9):
        tree.interface.new_socket(f"L{k}", in_out="INPUT", socket_type="NodeSocketVector")
    for band in range(3):
        tree.interface.new_socket(f"S{band}", in_out="OUTPUT", socket_type="NodeSocketVector")
    g = Graph(tree)
    inp = g.node("NodeGroupInput").outputs
    g.next_column()
    xyz = g.node("ShaderNodeSeparateXYZ")
    tree.links.new(inp["Axis"], xyz.inputs[0])
    axis = {c: xyz.outputs[i] for i, c in enumerate("xyz")}
    g.next_column()
    # [Y_lm(axis)] => [× L_lm] => [Σ per band] (hrir.world.SH_NORMS, SH_FACTORS)
    bands = [None, None, None]
    for k, (norm, factor) in enumerate(zip(hrir_world.SH_NORMS, hrir_world.SH_FACTORS, strict=True)):
        y = _sh_factor(g, axis, factor)
        term = g.vmath("SCALE", inp[f"L{k}"], norm if y is None else g.math("MULTIPLY", y, norm))
        band = hrir_world.SH_DEGREE[k]
        bands[band] = term if bands[band] is None else g.vmath("ADD", bands[band], term)
    g.next_column()
    out = g.node("NodeGroupOutput")
    for band in range(3):
        tree.links.new(bands[band], out.inputs[f"S{band}"])
    return tree


def _world_highlight(g, t, n, v, coefficients, xi, sign, k_spe, k, lobe):
    """One highlight lobe under the world (hrir.world.highlight, eq. 10–11)."""
    # [t ± ξ n] => [unit, and |t'|² floored as lighting.shifted] => [c = t'·v]
    s = g.vmath("ADD", t, g.vmath("SCALE", n, g.math("MULTIPLY", xi, sign)))
    length = g.vmath("LENGTH", s)
    r = g.math("DIVIDE", length, g.math("MAXIMUM", length, 1e-3))
    unit = g.vmath("NORMALIZE", s)
    c = g.math("MINIMUM", g.math("MAXIMUM", g.vmath("DOT_PRODUCT", unit, v), -1.0), 1.0)
    # [S0 − c S1 + P2(c) S2] × 2π √(1 − c²) I(k) r^(2k) k_spe
    bands = _bands(g, unit, coefficients)
    p2 = g.math("MULTIPLY", g.math("SUBTRACT", g.math("MULTIPLY", g.math("MULTIPLY", c, c), 3.0), 1.0), 0.5)
    mixed = g.vmath("ADD", g.vmath("SUBTRACT", bands[0], g.vmath("SCALE", bands[1], c)), g.vmath("SCALE", bands[2], p2))
    scale = g.math("MULTIPLY", g.math("MULTIPLY", _sin(g, c), 6.283185307179586), lobe)
    scale = g.math("MULTIPLY", g.math("MULTIPLY", scale, g.math("POWER", r, g.math("MULTIPLY", k, 2.0))), k_spe)
    return g.vmath("SCALE", mixed, scale)


def _bands(g, axis, coefficients):
    node = g.node("ShaderNodeGroup", node_tree=sh_bands_group())
    g.tree.links.new(axis, node.inputs["Axis"])
    for k, socket in enumerate(coefficients):
        g.tree.links.new(socket, node.inputs[f"L{k}"])
    return [node.outputs[f"S{band}"] for band in range(3)]


def world_group(secondary: bool = True):
    """The world's term, eq. 8–11 integrated over its SH light (hrir.world.colour),
    times the self-shadow map."""
    name = WORLD_GROUP if secondary else f"{WORLD_GROUP} (no secondary)"
    tree = bpy.data.node_groups.get(name)
    if tree is not None:
        return tree
    tree, g, inp = _shading_group(name, [(f"L{k}", "NodeSocketVector") for k in range(9)])
    g.next_column()
    t, n, v = (g.vmath("NORMALIZE", inp[s]) for s in ("Tangent", "Normal", "View"))
    coefficients = [inp[f"L{k}"] for k in range(9)]
    g.next_column()
    # diffuse: (λ0 S0(t) + λ2 S2(t)) k_dif hair (hrir.world.DIFFUSE_BANDS: π², −π²/8)
    bands = _bands(g, t, coefficients)
    lam0, _, lam2 = hrir_world.DIFFUSE_BANDS
    dif = g.vmath("ADD", g.vmath("SCALE", bands[0], lam0), g.vmath("SCALE", bands[2], lam2))
    k, weight = _spread_lobe(g, inp["k_h"], inp["Spread"])
    # I(k) = √(2π / (k + ½ + 1/(8k + 4))) (hrir.world.lobe_integral)
    lobe = g.math(
        "SQRT",
        g.math(
            "DIVIDE",
            6.283185307179586,
            g.math("ADD", g.math("ADD", k, 0.5), g.math("DIVIDE", 1.0, g.math("ADD", g.math("MULTIPLY", k, 8.0), 4.0))),
        ),
    )
    g.next_column()
    tinted = g.vmath("SCALE", dif, inp["k_dif"])
    spe1 = _world_highlight(
        g, t, n, v, coefficients, inp["xi1"], 1.0, g.math("MULTIPLY", inp["k_spe1"], weight), k, lobe
    )
    if secondary:
        spe2 = _world_highlight(
            g, t, n, v, coefficients, inp["xi2"], -1.0, g.math("MULTIPLY", inp["k_spe2"], weight), k, lobe
        )
        tinted = g.vmath("ADD", tinted, spe2)
    g.next_column()
    lit = g.vmath("ADD", g.vmath("MULTIPLY", tinted, inp["Hair Colour"]), spe1)
    out = g.vmath("SCALE", lit, inp["Shadow"])
    g.next_column()
    tree.links.new(out, g.node("NodeGroupOutput").inputs["Colour"])
    return tree


IMAGE_ROLES = ("reflectance", "opacity")  # the texture nodes' names, in the order of session.image_names


def image_nodes(mat, names) -> list:
    """(texture node, image name) of a groom material for its images `names`
    (reflectance, opacity): by the nodes' names, or in node order for older
    materials; a material with one light has no reflectance node."""
    textures = [n for n in mat.node_tree.nodes if n.bl_idname == "ShaderNodeTexImage"]
    by_role = {n.name: n for n in textures if n.name in IMAGE_ROLES}
    if by_role:
        return [(by_role[role], name) for role, name in zip(IMAGE_ROLES, names, strict=True) if role in by_role]
    return list(zip(textures, names, strict=False))


def _image_node(g, image, uv, role: str):
    # [UV Map] => [Image (linear, extend, non-colour)] => [Separate Color]
    tex = g.node("ShaderNodeTexImage", image=image, interpolation="Linear", extension="EXTEND", name=role)
    g.tree.links.new(uv, tex.inputs["Vector"])
    split = g.node("ShaderNodeSeparateColor")
    g.tree.links.new(tex.outputs["Color"], split.inputs[0])
    return [split.outputs[i] for i in range(3)] + [tex.outputs["Alpha"]]


def shape_of(mat) -> tuple[int, bool, bool, int]:
    """(light slots, secondary highlight, world light, image layout) a groom
    material was built with (older materials: every slot, the secondary, no
    world, layout 1)."""
    return (
        int(mat.get("satf_slots", MAX_LIGHTS)),
        bool(mat.get("satf_secondary", True)),
        bool(mat.get("satf_world", False)),
        int(mat.get("satf_layout", 1)),
    )


def groom_material(
    name: str,
    key: str,
    reflectance,
    opacity,
    look: Appearance,
    slots: int = MAX_LIGHTS,
    secondary: bool = True,
    world: bool = False,
):
    """A new material for one groom on the images of hrir.satf.Images' layout:
    `opacity` (R: α, G: self-shadow, B: the world's light reaching the texel,
    A: light slot 0) and `reflectance` (slots 1..3, sampled only with two slots
    or more); `slots` light groups (the lights
    the plan simulates: each is evaluated per fragment) and the secondary
    highlight only where the plan keeps it; the world's light (`world`) from the
    properties of `world_props`."""
    if not 0 <= slots <= MAX_LIGHTS:
        raise ValueError(f"slots = {slots} must be in [0, {MAX_LIGHTS}]")
    mat = bpy.data.materials.new(name)
    mat["satf_slots"], mat["satf_secondary"], mat["satf_world"] = slots, int(secondary), int(world)
    mat["satf_layout"] = IMAGE_LAYOUT
    if bpy.app.version < (5, 0, 0):  # node trees are always on from 5.0 (use_nodes deprecated)
        mat.use_nodes = True
    mat.surface_render_method = "BLENDED"
    mat.use_backface_culling = True
    tree = mat.node_tree
    tree.nodes.clear()
    g = Graph(tree)
    uv = g.node("ShaderNodeUVMap", uv_map="UVMap").outputs["UV"]
    tangent = g.node("ShaderNodeAttribute", attribute_type="GEOMETRY", attribute_name="satf_tangent").outputs["Vector"]
    normal = g.node("ShaderNodeAttribute", attribute_type="GEOMETRY", attribute_name="satf_normal").outputs["Vector"]
    far = g.node("ShaderNodeAttribute", attribute_type="GEOMETRY", attribute_name="satf_far").outputs["Fac"]
    spread = g.node("ShaderNodeAttribute", attribute_type="GEOMETRY", attribute_name="satf_spread").outputs["Fac"]
    geometry = g.node("ShaderNodeNewGeometry").outputs
    settings = {}
    colour = g.node("ShaderNodeRGB", label="hair_colour", name="hair_colour")
    colour.outputs[0].default_value = (*look.hair_colour, 1.0)
    for field in APPEARANCE:
        node = g.node("ShaderNodeValue", label=field, name=field)
        node.outputs[0].default_value = float(getattr(look, field))
        settings[field] = node.outputs[0]
    see = g.node("ShaderNodeValue", label="see_through", name="see_through")
    see.outputs[0].default_value = 1.0
    g.next_column()
    alpha, shadow, world_lit, slot0 = _image_node(g, opacity, uv, "opacity")
    re = [slot0, *_image_node(g, reflectance, uv, "reflectance")[:3]] if slots > 1 else [slot0]
    g.next_column()
    group = light_group(secondary)
    total = None
    for slot in range(slots):
        attrs = {
            part: g.node("ShaderNodeAttribute", attribute_type="VIEW_LAYER", attribute_name=prop).outputs["Vector"]
            for part, prop in light_props(key, slot).items()
        }
        node = g.node("ShaderNodeGroup", node_tree=group, label=f"light {slot}")
        links = {
            "Tangent": tangent,
            "Normal": normal,
            "View": geometry["Incoming"],
            "Position": geometry["Position"],
            "Light Direction": attrs["dir"],
            "Light Position": attrs["pos"],
            "Light Colour": attrs["col"],
            "Flags": attrs["flags"],
            "Light Cone": attrs["cone"],
            "Light Area": attrs["area"],
            "Reflectance": re[slot],
            "Shadow": shadow,
            "Spread": spread,
            "Hair Colour": colour.outputs[0],
            **settings,
        }
        for socket, source in links.items():
            tree.links.new(source, node.inputs[socket])
        total = node.outputs[0] if total is None else g.vmath("ADD", total, node.outputs[0])
    if world:
        node = g.node("ShaderNodeGroup", node_tree=world_group(secondary), label="world")
        links = {
            "Tangent": tangent,
            "Normal": normal,
            "View": geometry["Incoming"],
            "Shadow": g.math("MULTIPLY", shadow, world_lit),  # eq. 12 × its global and occluders' shadows
            "Spread": spread,
            "Hair Colour": colour.outputs[0],
            **settings,
        }
        for k, prop in enumerate(world_props(key)):
            links[f"L{k}"] = g.node("ShaderNodeAttribute", attribute_type="VIEW_LAYER", attribute_name=prop).outputs[
                "Vector"
            ]
        for socket, source in links.items():
            tree.links.new(source, node.inputs[socket])
        total = node.outputs[0] if total is None else g.vmath("ADD", total, node.outputs[0])
    if total is None:  # no light and no world: the hair shows its opacity, unlit
        total = g.node("ShaderNodeRGB").outputs[0]
        total.default_value = (0.0, 0.0, 0.0, 1.0)
    # [far] => [1 − far (1 − see_through)] => [× α]: the far-side copies clear when not seen through
    hidden = g.math("MULTIPLY", far, g.math("SUBTRACT", 1.0, see.outputs[0]))
    alpha = g.math("MULTIPLY", alpha, g.math("SUBTRACT", 1.0, hidden))
    g.next_column()
    # [Σ lights] => [Emission] ⟶ [Mix Shader by α with Transparent] => [Output]
    emit = g.node("ShaderNodeEmission")
    tree.links.new(total, emit.inputs["Color"])
    clear = g.node("ShaderNodeBsdfTransparent")
    mix = g.node("ShaderNodeMixShader")
    tree.links.new(alpha, mix.inputs["Fac"])
    tree.links.new(clear.outputs[0], mix.inputs[1])
    tree.links.new(emit.outputs[0], mix.inputs[2])
    g.next_column()
    tree.links.new(mix.outputs[0], g.node("ShaderNodeOutputMaterial").inputs["Surface"])
    return mat


def set_appearance(mat, look: Appearance, see_through: bool = True) -> None:
    """Write the shading settings into the material's Value nodes (no recompile,
    no refit), each only where it changed: every refresh sets them, and a write
    is a material update, which re-evaluates every shell object (a lamp moved at
    100 K strands, 4 000 objects: ~150 ms a depsgraph update with the writes,
    ~60 without; Blender's own ~45, measured)."""
    nodes = mat.node_tree.nodes
    values = {"hair_colour": (*look.hair_colour, 1.0), **{f: float(getattr(look, f)) for f in APPEARANCE}}
    if "see_through" in nodes:  # absent from materials made before it existed: Build Hair Shells remakes them
        values["see_through"] = float(see_through)
    for name, value in values.items():
        socket = nodes[name].outputs[0]
        if np.any(np.float32(socket.default_value) != np.float32(value)):  # as the socket holds it
            socket.default_value = value


def rekey(mat, old: str, new: str) -> None:
    """Point a groom material's light attributes at the properties of key `new`
    (a pasted or appended copy given a key of its own)."""
    names = dict(zip(world_props(old), world_props(new), strict=True))
    for slot in range(MAX_LIGHTS):
        names.update(zip(light_props(old, slot).values(), light_props(new, slot).values(), strict=True))
    for node in mat.node_tree.nodes:
        if node.bl_idname == "ShaderNodeAttribute" and node.attribute_name in names:
            node.attribute_name = names[node.attribute_name]
