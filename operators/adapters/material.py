"""The node material of a groom's shells: per pixel, eq. 8 and 13 with the
fibre model of the curves' own Principled Hair (hrir/fibre.py: Cycles' M_p
analytic in nodes, the far-field azimuthal terms sampled from the groom's
slice image, `fibre_image`) for up to four lights and the world, times the
reflectance and self-shadow maps; α from the α map (eq. 14 by EEVEE's
blended transparency, faces in index order with back faces culled: each
cluster's far-side copies outer layer first, then its near side inner layer
first, operators/adapters/shell_mesh.py). `see_through` 0 makes the far-side copies
clear; `satf_spread` widens the lobes as the cluster's strands turn (v + 4σ²,
hrir.lighting).

Built the glTF-Blender-IO way: one small function per sub-graph, each headed
by its diagram, nodes placed on a grid. Lights come in as view-layer
attributes (scene custom properties `satf_<groom>_l<N>_*`, see `light_props`),
which EEVEE re-reads between frames without recompiling the shader; the
fibre's variances, offset and the reflectance scale as Value nodes that
`set_appearance` writes, and its slice as an image it fills.
"""

import math

import bpy
import numpy as np

from ...hrir import fibre as hrir_fibre
from ...hrir import lighting as hrir_lighting
from ...hrir import shading_settings
from ...hrir import world as hrir_world
from ...hrir.effects import MAX_LIGHTS
from ...hrir.lighting import Appearance
from ...hrir.satf import IMAGE_LAYOUT

GROUP = "SATF Fibre Lamp"  # renamed with its inputs: groups of older files keep their name
ANGLES_GROUP = "SATF Fibre Angles"
LOBES_GROUP = "SATF Fibre Lobes"
M_GROUP = "SATF Fibre M"
# the Value nodes set_appearance writes: the fibre's lobe variances and offset, the shares' powers
# (declared in hrir/shading_settings.py, in the native frame's order)
APPEARANCE = shading_settings.NODES
_FIBRE = tuple(p.name for p in shading_settings.PACKED if p.field in ("lobe_v", "offset"))  # the lobes group's
_TINT = tuple(p.name for p in shading_settings.PACKED if p.field == "tint")  # combined into one vector
# the shading model's version in the material (1: the paper's Kajiya-Kay; 2: re scaled by
# the records' mean; 3: re the share lit; 4: the share per channel): a material of another
# version is remade; 5: the maps sampled bilinearly by hand, without mipmaps
FIBRE_MODEL = 5
# the Value nodes holding the maps' atlas size in texels (set_map_size), for the hand-made bilinear look-up
MAP_SIZE = ("map_width", "map_height")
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

    def madd(self, a, b, c):
        """a × b + c (Math Multiply Add)."""
        n = self.node("ShaderNodeMath", operation="MULTIPLY_ADD")
        for socket, value in zip(n.inputs, (a, b, c), strict=True):
            self._feed(socket, value)
        return n.outputs[0]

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


def _new_group(name: str, inputs: list, outputs: list):
    """A new shader node group with these (name, socket type) inputs and outputs:
    (tree, graph, group input sockets)."""
    tree = bpy.data.node_groups.new(name, "ShaderNodeTree")
    for socket, kind in inputs:
        tree.interface.new_socket(socket, in_out="INPUT", socket_type=kind)
    for socket, kind in outputs:
        tree.interface.new_socket(socket, in_out="OUTPUT", socket_type=kind)
    g = Graph(tree)
    return tree, g, g.node("NodeGroupInput").outputs


def _outputs(g, **sockets):
    g.next_column()
    out = g.node("NodeGroupOutput")
    for name, socket in sockets.items():
        g.tree.links.new(socket, out.inputs[name])


_F, _V = "NodeSocketFloat", "NodeSocketVector"


def lamp_group():
    """(unit vector to the light, its falloff) of one light slot (`_light_vector`)."""
    tree = bpy.data.node_groups.get(GROUP)
    if tree is not None:
        return tree
    ins = [("Position", _V), ("Light Direction", _V), ("Light Position", _V), ("Flags", _V)]
    ins += [("Light Cone", _V), ("Light Area", _V)]
    tree, g, inp = _new_group(GROUP, ins, [("To Light", _V), ("Falloff", _F)])
    g.next_column()
    flags, cone, area = (g.node("ShaderNodeSeparateXYZ") for _ in range(3))
    for node, name in ((flags, "Flags"), (cone, "Light Cone"), (area, "Light Area")):
        tree.links.new(inp[name], node.inputs[0])
    l, falloff = _light_vector(
        g, inp["Position"], inp["Light Position"], inp["Light Direction"], flags.outputs[0], cone.outputs, area.outputs
    )
    _outputs(g, **{"To Light": l, "Falloff": falloff})
    return tree


def _clamp1(g, x):
    return g.math("MINIMUM", g.math("MAXIMUM", x, -1.0), 1.0)


def angles_group():
    """(sinθ_i, sinθ_o) about the tangent (hrir.fibre.angles) and where the slice
    image holds the lobes' terms at (|sinθ_o|, φ = acos cos φ) (hrir.fibre.Slice.packed:
    columns φ on its nodes, rows |sinθ_o| on its nodes): the lower texel's
    column and row and the fractions toward the next, for a bilinear look-up
    done by hand (`_bilinear`: EEVEE's own filtering mipmaps, which blends the
    tiles where the angles' screen derivatives are large)."""
    tree = bpy.data.node_groups.get(ANGLES_GROUP)
    if tree is not None:
        return tree
    outs = [("Sin I", _F), ("Sin O", _F), ("Column", _F), ("Column Fraction", _F), ("Row", _F), ("Row Fraction", _F)]
    tree, g, inp = _new_group(ANGLES_GROUP, [("Tangent", _V), ("View", _V), ("To Light", _V)], outs)
    g.next_column()
    t, v, l = (g.vmath("NORMALIZE", inp[s]) for s in ("Tangent", "View", "To Light"))
    g.next_column()
    # [l·t], [v·t] => [clamp ±1]; [l − (l·t) t], [v − (v·t) t] => [normalize] => [dot] = cos φ
    si, so = _clamp1(g, g.vmath("DOT_PRODUCT", l, t)), _clamp1(g, g.vmath("DOT_PRODUCT", v, t))
    lp = g.vmath("NORMALIZE", g.vmath("SUBTRACT", l, g.vmath("SCALE", t, si)))
    vp = g.vmath("NORMALIZE", g.vmath("SUBTRACT", v, g.vmath("SCALE", t, so)))
    g.next_column()
    phi = g.math("ARCCOSINE", _clamp1(g, g.vmath("DOT_PRODUCT", lp, vp)))
    n_t, n_f = hrir_fibre.TABLE_THETA, hrir_fibre.TABLE_PHI
    # [φ (F − 1)/π] => [floor, at most F − 2] and the rest; [|sinθ_o| (T − 1)] likewise
    x = g.math("MULTIPLY", phi, (n_f - 1) / math.pi)
    y = g.math("MULTIPLY", g.math("MINIMUM", g.math("ABSOLUTE", so), 1.0), n_t - 1.0)
    g.next_column()
    i = g.math("MINIMUM", g.math("FLOOR", x), n_f - 2.0)
    j = g.math("MINIMUM", g.math("FLOOR", y), n_t - 2.0)
    outs = {"Sin I": si, "Sin O": so, "Column": i, "Column Fraction": g.math("SUBTRACT", x, i)}
    _outputs(g, **outs, Row=j, **{"Row Fraction": g.math("SUBTRACT", y, j)})
    return tree


def _texel_uv(g, column, row):
    """The UV of a texel's centre in the slice image: ((c + ½)/F, (r + ½)/H)."""
    n_f, height = hrir_fibre.TABLE_PHI, 3 * hrir_fibre.TABLE_THETA + 1
    return _combine(
        g, g.math("DIVIDE", g.math("ADD", column, 0.5), n_f), g.math("DIVIDE", g.math("ADD", row, 0.5), height)
    )


def _bilinear(g, image, column, row, fx, fy, name, rows=True, texel_uv=_texel_uv):
    """(RGB, alpha) of an image between texels (column, row) and the next ones,
    by hand from Closest look-ups at their centres (`texel_uv`: a texel's UV;
    the slice image's by default; `rows` False: along the columns only). Not
    the Image node's Linear: EEVEE mipmaps it."""
    corners = [(0, 0), (1, 0), (0, 1), (1, 1)] if rows else [(0, 0), (1, 0)]
    got = []
    for dx, dy in corners:
        c = g.math("ADD", column, float(dx)) if dx else column
        r = g.math("ADD", row, float(dy)) if dy else row
        tex = g.node("ShaderNodeTexImage", image=image, interpolation="Closest", extension="EXTEND")
        tex.name = tex.label = f"{name} {dx}{dy}"
        g.tree.links.new(texel_uv(g, c, r), tex.inputs["Vector"])
        got.append((tex.outputs["Color"], tex.outputs["Alpha"]))
    colour = g.mix_vector(fx, got[0][0], got[1][0])
    alpha = g.mix_float(fx, got[0][1], got[1][1])
    if rows:
        colour = g.mix_vector(fy, colour, g.mix_vector(fx, got[2][0], got[3][0]))
        alpha = g.mix_float(fy, alpha, g.mix_float(fx, got[2][1], got[3][1]))
    return colour, alpha


def _combine(g, x, y):
    node = g.node("ShaderNodeCombineXYZ")
    g._feed(node.inputs[0], x)
    g._feed(node.inputs[1], y)
    return node.outputs[0]


def m_group():
    """One lobe's M (hrir.fibre.longitudinal): exp(ln I0(a) − b + c(v)), a =
    cos_i cos_o / v, b = sin_i sin_o / v, Cycles' ln I0 (its ten-term series to
    12, by Horner, the asymptote above), c(v) = −1/v − ln v − ln(1 − e^{−2/v})."""
    tree = bpy.data.node_groups.get(M_GROUP)
    if tree is not None:
        return tree
    ins = [("Sin I", _F), ("Cos I", _F), ("Sin O", _F), ("Cos O", _F), ("V", _F)]
    tree, g, inp = _new_group(M_GROUP, ins, [("M", _F)])
    g.next_column()
    v = g.math("MAXIMUM", inp["V"], 1e-7)
    a = g.math("DIVIDE", g.math("MULTIPLY", inp["Cos I"], inp["Cos O"]), v)
    b = g.math("DIVIDE", g.math("MULTIPLY", inp["Sin I"], inp["Sin O"]), v)
    g.next_column()
    # series: y = min(a, 12)²/4, acc = 1 + (y / k²) acc for k = 9 … 1 => ln
    small = g.math("MINIMUM", a, 12.0)
    y = g.math("MULTIPLY", g.math("MULTIPLY", small, small), 0.25)
    acc = 1.0
    for k in range(9, 0, -1):
        acc = g.madd(acc, g.math("MULTIPLY", y, 1.0 / (k * k)), 1.0)
    series = g.math("LOGARITHM", acc, math.e)
    g.next_column()
    # asymptote: a + ½ (1/(8a) − ln 2π − ln a), a floored where the series is taken anyway
    big = g.math("MAXIMUM", a, 12.0)
    asym = g.math(
        "ADD",
        big,
        g.math(
            "MULTIPLY",
            g.math(
                "SUBTRACT",
                g.math("SUBTRACT", g.math("DIVIDE", 1.0, g.math("MULTIPLY", big, 8.0)), math.log(2 * math.pi)),
                g.math("LOGARITHM", big, math.e),
            ),
            0.5,
        ),
    )
    log_i0 = g.mix_float(g.math("GREATER_THAN", a, 12.0), series, asym)
    g.next_column()
    inv = g.math("DIVIDE", 1.0, v)
    tail = g.math("LOGARITHM", g.math("SUBTRACT", 1.0, g.math("EXPONENT", g.math("MULTIPLY", inv, -2.0))), math.e)
    c = g.math("SUBTRACT", g.math("SUBTRACT", g.math("MULTIPLY", inv, -1.0), g.math("LOGARITHM", v, math.e)), tail)
    g.next_column()
    m = g.math("EXPONENT", g.math("ADD", g.math("SUBTRACT", log_i0, b), c))
    _outputs(g, M=m)
    return tree


def _m(g, sin_i, cos_i, sin_o, cos_o, v):
    node = g.node("ShaderNodeGroup", node_tree=m_group())
    for socket, source in zip(node.inputs, (sin_i, cos_i, sin_o, cos_o, v), strict=False):
        g._feed(socket, source)
    return node.outputs[0]


def shade_group():
    """S̄ (hrir.fibre.bcsdf) from the angles, the slice image's three tiles at
    them and the fibre's values: Σ M_p N̄_p + M_res Ā_res / 2π, each lobe's
    variance widened by the tangent spread (v + 4σ²), its view angle tilted by
    the cuticle (hrir.fibre.tilted)."""
    tree = bpy.data.node_groups.get(LOBES_GROUP)
    if tree is not None:
        return tree
    ins = [("Sin I", _F), ("Sin O", _F), ("Spread", _F), *((f, _F) for f in _FIBRE)]
    ins += [("R", "NodeSocketColor"), ("R Alpha", _F), ("TT", "NodeSocketColor"), ("TRT", "NodeSocketColor")]
    tree, g, inp = _new_group(LOBES_GROUP, ins, [("Colour", "NodeSocketColor")])
    g.next_column()
    si, so = inp["Sin I"], inp["Sin O"]
    ci = g.math("SQRT", g.math("MAXIMUM", g.math("SUBTRACT", 1.0, g.math("MULTIPLY", si, si)), 0.0))
    co = g.math("SQRT", g.math("MAXIMUM", g.math("SUBTRACT", 1.0, g.math("MULTIPLY", so, so)), 0.0))
    a = g.math("MULTIPLY", inp["offset"], -1.0)
    widen = g.math("MULTIPLY", g.math("MULTIPLY", inp["Spread"], inp["Spread"]), 4.0)
    g.next_column()
    lobes = []
    for factor, sign, name in ((2.0, -1.0, "v_R"), (1.0, 1.0, "v_TT"), (4.0, 1.0, "v_TRT")):
        # sin(θ_o + k a) and |cos(θ_o + k a)| with k a the lobe's tilt (R: −2a written as so c − co s)
        angle = g.math("MULTIPLY", a, factor)
        s, c = g.math("SINE", angle), g.math("COSINE", angle)
        sin_t = g.math("ADD", g.math("MULTIPLY", so, c), g.math("MULTIPLY", g.math("MULTIPLY", co, s), sign))
        cos_t = g.math(
            "ABSOLUTE",
            g.math("SUBTRACT", g.math("MULTIPLY", co, c), g.math("MULTIPLY", g.math("MULTIPLY", so, s), sign)),
        )
        lobes.append(_m(g, si, ci, sin_t, cos_t, g.math("ADD", inp[name], widen)))
    lobes.append(_m(g, si, ci, so, co, g.math("ADD", inp["v_res"], widen)))
    g.next_column()
    # [M_R N̄_R] + [M_TT N̄_TT] + [M_TRT N̄_TRT] + [M_res Ā_res / 2π]
    total = g.vmath("SCALE", (1.0, 1.0, 1.0), g.math("MULTIPLY", lobes[0], inp["R Alpha"]))
    total = g.vmath("ADD", total, g.vmath("SCALE", inp["TT"], lobes[1]))
    total = g.vmath("ADD", total, g.vmath("SCALE", inp["TRT"], lobes[2]))
    total = g.vmath("ADD", total, g.vmath("SCALE", inp["R"], g.math("DIVIDE", lobes[3], 2.0 * math.pi)))
    _outputs(g, Colour=total)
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


def _bands(g, axis, coefficients):
    node = g.node("ShaderNodeGroup", node_tree=sh_bands_group())
    g.tree.links.new(axis, node.inputs["Axis"])
    for k, socket in enumerate(coefficients):
        g.tree.links.new(socket, node.inputs[f"L{k}"])
    return [node.outputs[f"S{band}"] for band in range(3)]


def term_group():
    """One light's term of eq. 13: S̄ × its colour × falloff × re (the share
    that reaches the strands, per channel: `tinted_group`) × the self-shadow
    (where it casts) × enabled. (Named apart from the earlier versions', whose
    re had a scale input or one channel.)"""
    name = f"{GROUP} Tinted Term"
    tree = bpy.data.node_groups.get(name)
    if tree is not None:
        return tree
    ins = [("Fibre", "NodeSocketColor"), ("Light Colour", "NodeSocketColor"), ("Falloff", _F), ("Flags", _V)]
    ins += [("Reflectance", _V), ("Shadow", _F)]
    tree, g, inp = _new_group(name, ins, [("Colour", "NodeSocketColor")])
    g.next_column()
    flags = g.node("ShaderNodeSeparateXYZ")
    tree.links.new(inp["Flags"], flags.inputs[0])
    shadow = g.mix_float(flags.outputs[1], 1.0, inp["Shadow"])
    scale = g.math("MULTIPLY", inp["Falloff"], g.math("MULTIPLY", shadow, flags.outputs[2]))
    g.next_column()
    lit = g.vmath("MULTIPLY", g.vmath("MULTIPLY", inp["Fibre"], inp["Light Colour"]), inp["Reflectance"])
    _outputs(g, Colour=g.vmath("SCALE", lit, scale))
    return tree


def tinted_group():
    """A map's share in each channel, clamp(share)^p_c (hrir.lighting.tinted;
    the powers from the Value nodes tint_r, tint_g, tint_b)."""
    name = f"{GROUP} Tinted Share"
    tree = bpy.data.node_groups.get(name)
    if tree is not None:
        return tree
    tree, g, inp = _new_group(name, [("Share", _F), ("Tint", _V)], [("Share", _V)])
    g.next_column()
    share = g.math("MINIMUM", g.math("MAXIMUM", inp["Share"], 0.0), 1.0)
    powers = g.node("ShaderNodeSeparateXYZ")
    tree.links.new(inp["Tint"], powers.inputs[0])
    g.next_column()
    out = g.node("ShaderNodeCombineXYZ")
    for k in range(3):
        tree.links.new(g.math("POWER", share, powers.outputs[k]), out.inputs[k])
    _outputs(g, Share=out.outputs[0])
    return tree


def _tinted(g, share, tint):
    node = g.node("ShaderNodeGroup", node_tree=tinted_group())
    g.tree.links.new(share, node.inputs["Share"])
    g.tree.links.new(tint, node.inputs["Tint"])
    return node.outputs[0]


def _gathered(g, axis, coefficients):
    """The world's cosine-weighted mean radiance about a unit axis (hrir.world.gathered)."""
    bands = _bands(g, axis, coefficients)
    lam = hrir_world.GATHER_BANDS
    out = g.vmath("SCALE", bands[0], lam[0] / math.pi)
    out = g.vmath("ADD", out, g.vmath("SCALE", bands[1], lam[1] / math.pi))
    return g.vmath("ADD", out, g.vmath("SCALE", bands[2], lam[2] / math.pi))


def world_group():
    """The world's term (hrir.world.colour): R's and TRT's albedo times the world
    gathered about the mirror direction, TT's about −v, the residual's as the
    fibre's cylinder gathers it ((λ0 S0(t) + λ2 S2(t)) / π²), times the shadow."""
    tree = bpy.data.node_groups.get(WORLD_GROUP)
    if tree is not None:
        return tree
    ins = [("Tangent", _V), ("View", _V), ("Residual", "NodeSocketColor"), ("R", _F)]
    ins += [("TT", "NodeSocketColor"), ("TRT", "NodeSocketColor"), ("Shadow", _F)]
    ins += [(f"L{k}", _V) for k in range(9)]
    tree, g, inp = _new_group(WORLD_GROUP, ins, [("Colour", "NodeSocketColor")])
    g.next_column()
    t, v = g.vmath("NORMALIZE", inp["Tangent"]), g.vmath("NORMALIZE", inp["View"])
    coefficients = [inp[f"L{k}"] for k in range(9)]
    # [v − 2 (v·t) t], [−v]
    mirror = g.vmath("SUBTRACT", v, g.vmath("SCALE", t, g.math("MULTIPLY", g.vmath("DOT_PRODUCT", v, t), 2.0)))
    back = g.vmath("SCALE", v, -1.0)
    g.next_column()
    front_l, back_l = _gathered(g, mirror, coefficients), _gathered(g, back, coefficients)
    bands = _bands(g, t, coefficients)
    lam0, _, lam2 = hrir_world.DIFFUSE_BANDS
    cylinder = g.vmath(
        "ADD", g.vmath("SCALE", bands[0], lam0 / math.pi**2), g.vmath("SCALE", bands[2], lam2 / math.pi**2)
    )
    g.next_column()
    # [(ρ_R + ρ_TRT) front] + [ρ_TT back] + [ρ_res cylinder]
    r = g.vmath("ADD", g.vmath("SCALE", (1.0, 1.0, 1.0), inp["R"]), inp["TRT"])
    out = g.vmath("MULTIPLY", r, front_l)
    out = g.vmath("ADD", out, g.vmath("MULTIPLY", inp["TT"], back_l))
    out = g.vmath("ADD", out, g.vmath("MULTIPLY", inp["Residual"], cylinder))
    g.next_column()
    _outputs(g, Colour=g.vmath("SCALE", out, inp["Shadow"]))
    return tree


IMAGE_ROLES = ("reflectance", "opacity")  # the texture nodes' names, in the order of session.image_names


def image_nodes(mat, names) -> list:
    """(texture node, image name) of a groom material for its images `names`
    (reflectance, opacity): every look-up of each (`_image_node`'s four, named
    the role and a corner), or in node order for older
    materials; a material with one light has no reflectance node."""
    textures = [n for n in mat.node_tree.nodes if n.bl_idname == "ShaderNodeTexImage"]
    found = [
        (n, name)
        for role, name in zip(IMAGE_ROLES, names, strict=True)
        for n in textures
        if n.name == role or n.name.startswith(role + " ")
    ]
    return found or list(zip(textures, names, strict=False))


def set_map_size(mat, width: int, height: int) -> None:
    """The maps' atlas size the material's bilinear look-ups divide by (MAP_SIZE's
    Value nodes), where it changed."""
    for name, texels in zip(MAP_SIZE, (width, height), strict=True):
        node = mat.node_tree.nodes.get(name)
        if node is not None and node.outputs[0].default_value != float(texels):
            node.outputs[0].default_value = float(texels)


def _map_texels(g, uv, image):
    """The fragment's place among the maps' texels: (x₀, y₀, fx, fy) with
    x = u·W − ½ and x₀ = ⌊x⌋, as hrir.composite.sample has it (W, H the atlas
    size, MAP_SIZE's Value nodes)."""
    size = []
    for name, texels in zip(MAP_SIZE, image.size, strict=True):
        node = g.node("ShaderNodeValue", label=name, name=name)
        node.outputs[0].default_value = float(max(texels, 1))
        size.append(node.outputs[0])
    split = g.node("ShaderNodeSeparateXYZ")
    g.tree.links.new(uv, split.inputs[0])
    g.next_column()
    x, y = (g.math("SUBTRACT", g.math("MULTIPLY", split.outputs[k], size[k]), 0.5) for k in (0, 1))
    x0, y0 = g.math("FLOOR", x), g.math("FLOOR", y)
    return x0, y0, g.math("SUBTRACT", x, x0), g.math("SUBTRACT", y, y0), size


def _image_node(g, image, texels, role: str):
    """A map image's four channels at the fragment, bilinear by hand (`_bilinear`,
    EXTEND clamping the edges as hrir.composite.sample does). Not the Image
    node's Linear: EEVEE mipmaps it, and a minified cluster's look-up then
    averaged its texels with the dead texels and padding around them, whose
    reflectance is 0 (0.7 of the CPU compositor's brightness on the TressFX
    ponytail at 128²; issue 29)."""
    x0, y0, fx, fy, size = texels

    def centre(g, column, row):  # a map texel's centre: ((x + ½) / W, (y + ½) / H)
        return _combine(
            g, g.math("DIVIDE", g.math("ADD", column, 0.5), size[0]), g.math("DIVIDE", g.math("ADD", row, 0.5), size[1])
        )

    colour, alpha = _bilinear(g, image, x0, y0, fx, fy, role, texel_uv=centre)
    split = g.node("ShaderNodeSeparateColor")
    g.tree.links.new(colour, split.inputs[0])
    return [split.outputs[i] for i in range(3)] + [alpha]


def shape_of(mat) -> tuple[int, int, bool, int]:
    """(light slots, shading model, world light, image layout) a groom material
    was built with (older materials: every slot, the paper's model 1, no world,
    layout 1)."""
    return (
        int(mat.get("satf_slots", MAX_LIGHTS)),
        int(mat.get("satf_model", 1)),
        bool(mat.get("satf_world", False)),
        int(mat.get("satf_layout", 1)),
    )


def fibre_values(look: Appearance) -> dict:
    """The Value nodes' values: the fibre's lobe variances, its cuticle offset
    and the shares' per-channel powers (hrir.lighting.shading_values, by the
    nodes' declared names). The powers are hrir.lighting.share_tint's for
    shells with radii, which a Blender groom's always have
    (operators/adapters/curves.py gives curves without a radius attribute
    Cycles' default)."""
    values = hrir_lighting.shading_values(look, tint=look.depth_tint())
    return {name: values[name] for name in APPEARANCE}


def fill_fibre_image(image, look: Appearance) -> bool:
    """Write the fibre's slice (hrir.fibre.Slice.packed) into `image`, sized to
    it, where it differs. True when written."""
    packed = look.slice().packed()
    h, w = packed.shape[:2]
    if tuple(image.size) != (w, h):
        image.scale(w, h)
    flat = packed.ravel()
    held = np.empty(w * h * 4, np.float32)
    image.pixels.foreach_get(held)
    if np.array_equal(held, flat) and image.get("satf_fibre") == repr(look.fibre):
        return False
    image.pixels.foreach_set(flat)
    image["satf_fibre"] = repr(look.fibre)
    image.update()
    return True


def fibre_image(name: str, look: Appearance):
    """The groom's slice image (float, Non-Color, alpha channel-packed: the R
    tile's alpha holds N̄_R), made when missing, filled with look's fibre."""
    image = bpy.data.images.get(name)
    packed_shape = (3 * _T() + 1, _PHI())
    if image is None:
        image = bpy.data.images.new(name, packed_shape[1], packed_shape[0], alpha=True, float_buffer=True)
    image.colorspace_settings.name = "Non-Color"
    image.alpha_mode = "CHANNEL_PACKED"
    fill_fibre_image(image, look)
    return image


def _T() -> int:
    return hrir_fibre.TABLE_THETA


def _PHI() -> int:
    return hrir_fibre.TABLE_PHI


def _light_term(g, key, slot, image, inputs, settings, reflectance, shadow):
    """One light slot: [lamp] => [angles] => [slice R, TT, TRT] => [lobes] => [term]."""
    attrs = {
        part: g.node("ShaderNodeAttribute", attribute_type="VIEW_LAYER", attribute_name=prop).outputs["Vector"]
        for part, prop in light_props(key, slot).items()
    }
    lamp = g.node("ShaderNodeGroup", node_tree=lamp_group(), label=f"light {slot}")
    for socket, source in (("Position", inputs["Position"]), ("Light Direction", attrs["dir"])):
        g.tree.links.new(source, lamp.inputs[socket])
    for socket, part in (("Light Position", "pos"), ("Flags", "flags"), ("Light Cone", "cone"), ("Light Area", "area")):
        g.tree.links.new(attrs[part], lamp.inputs[socket])
    angles = g.node("ShaderNodeGroup", node_tree=angles_group(), label=f"angles {slot}")
    g.tree.links.new(inputs["Tangent"], angles.inputs["Tangent"])
    g.tree.links.new(inputs["View"], angles.inputs["View"])
    g.tree.links.new(lamp.outputs["To Light"], angles.inputs["To Light"])
    a = angles.outputs
    n_t = hrir_fibre.TABLE_THETA
    tiles = {}
    for k, lobe in enumerate(("R", "TT", "TRT")):
        row = g.math("ADD", a["Row"], float(k * n_t)) if k else a["Row"]
        tiles[lobe] = _bilinear(
            g, image, a["Column"], row, a["Column Fraction"], a["Row Fraction"], f"fibre {lobe} {slot}"
        )
    lobes = g.node("ShaderNodeGroup", node_tree=shade_group(), label=f"fibre {slot}")
    links = {"Sin I": angles.outputs["Sin I"], "Sin O": angles.outputs["Sin O"], "Spread": inputs["Spread"]}
    links.update({f: settings[f] for f in _FIBRE})
    links.update({"R": tiles["R"][0], "R Alpha": tiles["R"][1], "TT": tiles["TT"][0], "TRT": tiles["TRT"][0]})
    for socket, source in links.items():
        g.tree.links.new(source, lobes.inputs[socket])
    term = g.node("ShaderNodeGroup", node_tree=term_group(), label=f"term {slot}")
    links = {"Fibre": lobes.outputs[0], "Light Colour": attrs["col"], "Falloff": lamp.outputs["Falloff"]}
    links.update({"Flags": attrs["flags"], "Reflectance": _tinted(g, reflectance, settings["tint"]), "Shadow": shadow})
    for socket, source in links.items():
        g.tree.links.new(source, term.inputs[socket])
    return term.outputs[0]


def _world_term(g, key, image, inputs, shadow):
    """The world: [angles' albedo UVs] => [slice albedos R, TT, TRT] => [world group]."""
    angles = g.node("ShaderNodeGroup", node_tree=angles_group(), label="angles world")
    g.tree.links.new(inputs["Tangent"], angles.inputs["Tangent"])
    g.tree.links.new(inputs["View"], angles.inputs["View"])
    g.tree.links.new(inputs["View"], angles.inputs["To Light"])  # unused by the albedos' UVs
    a, n_t = angles.outputs, hrir_fibre.TABLE_THETA
    runs = {}
    for k, lobe in enumerate(("R", "TT", "TRT")):  # the last row: runs of T texels at |sinθ_o|
        column = g.math("ADD", a["Row"], float(k * n_t)) if k else a["Row"]
        runs[lobe] = _bilinear(g, image, column, 3.0 * n_t, a["Row Fraction"], 0.0, f"albedo {lobe}", rows=False)
    node = g.node("ShaderNodeGroup", node_tree=world_group(), label="world")
    links = {"Tangent": inputs["Tangent"], "View": inputs["View"], "Residual": runs["R"][0]}
    links.update({"R": runs["R"][1], "TT": runs["TT"][0], "TRT": runs["TRT"][0], "Shadow": shadow})
    for socket, source in links.items():
        g.tree.links.new(source, node.inputs[socket])
    for k, prop in enumerate(world_props(key)):
        attr = g.node("ShaderNodeAttribute", attribute_type="VIEW_LAYER", attribute_name=prop)
        g.tree.links.new(attr.outputs["Vector"], node.inputs[f"L{k}"])
    return node.outputs[0]


def groom_material(
    name: str,
    key: str,
    reflectance,
    opacity,
    look: Appearance,
    slots: int = MAX_LIGHTS,
    world: bool = False,
    fibre=None,
):
    """A new material for one groom on the images of hrir.satf.Images' layout:
    `opacity` (R: α, G: self-shadow, B: the world's light reaching the texel,
    A: light slot 0) and `reflectance` (slots 1..3, sampled only with two slots
    or more), and `fibre`, the groom's slice image (`fibre_image`); `slots`
    light terms (the lights the plan simulates: each is evaluated per fragment)
    and the world's light (`world`) from the properties of `world_props`."""
    if not 0 <= slots <= MAX_LIGHTS:
        raise ValueError(f"slots = {slots} must be in [0, {MAX_LIGHTS}]")
    if fibre is None:
        fibre = fibre_image(f"SATF fibre {key}", look)
    mat = _new_material(name, slots, world)
    g = Graph(mat.node_tree)
    uv, inputs, far, settings, see = _shading_inputs(g, look)
    g.next_column()
    texels = _map_texels(g, uv, opacity)
    alpha, shadow, world_lit, slot0 = _image_node(g, opacity, texels, "opacity")
    re = [slot0, *_image_node(g, reflectance, texels, "reflectance")[:3]] if slots > 1 else [slot0]
    g.next_column()
    total = None
    for slot in range(slots):
        term = _light_term(g, key, slot, fibre, inputs, settings, re[slot], shadow)
        total = term if total is None else g.vmath("ADD", total, term)
    if world:
        # eq. 12, then × its global and occluders' shadows (the world map: the share of its light that
        # reaches, per channel)
        term = g.vmath("MULTIPLY", _world_term(g, key, fibre, inputs, shadow), _tinted(g, world_lit, settings["tint"]))
        total = term if total is None else g.vmath("ADD", total, term)
    if total is None:  # no light and no world: the hair shows its opacity, unlit
        total = g.node("ShaderNodeRGB").outputs[0]
        total.default_value = (0.0, 0.0, 0.0, 1.0)
    # [far] => [1 − far (1 − see_through)] => [× α]: the far-side copies clear when not seen through
    hidden = g.math("MULTIPLY", far, g.math("SUBTRACT", 1.0, see))
    _emit(g, total, g.math("MULTIPLY", alpha, g.math("SUBTRACT", 1.0, hidden)))
    return mat


def _new_material(name: str, slots: int, world: bool):
    """An empty blended material marked with what it was made for (its shape, `shape_of`)."""
    mat = bpy.data.materials.new(name)
    mat["satf_slots"], mat["satf_model"], mat["satf_world"] = slots, FIBRE_MODEL, int(world)
    mat["satf_layout"] = IMAGE_LAYOUT
    if bpy.app.version < (5, 0, 0):  # node trees are always on from 5.0 (use_nodes deprecated)
        mat.use_nodes = True
    mat.surface_render_method = "BLENDED"
    mat.use_backface_culling = True
    mat.node_tree.nodes.clear()
    return mat


def _shading_inputs(g, look: Appearance):
    """The first column: the UV map, the shells' attributes and the geometry
    the terms read, and the Value nodes set_appearance writes. Returns (uv,
    inputs, far, settings, see_through), each an output socket or a dict of them."""
    uv = g.node("ShaderNodeUVMap", uv_map="UVMap").outputs["UV"]
    attr = lambda name, out: g.node("ShaderNodeAttribute", attribute_type="GEOMETRY", attribute_name=name).outputs[out]  # noqa: E731
    geometry = g.node("ShaderNodeNewGeometry").outputs
    inputs = {"Tangent": attr("satf_tangent", "Vector"), "Spread": attr("satf_spread", "Fac")}
    inputs.update({"View": geometry["Incoming"], "Position": geometry["Position"]})
    far = attr("satf_far", "Fac")
    settings = {}
    for field, value in fibre_values(look).items():
        node = g.node("ShaderNodeValue", label=field, name=field)
        node.outputs[0].default_value = value
        settings[field] = node.outputs[0]
    tint = g.node("ShaderNodeCombineXYZ")
    for k, channel in enumerate(_TINT):
        g.tree.links.new(settings[channel], tint.inputs[k])
    settings["tint"] = tint.outputs[0]
    see = g.node("ShaderNodeValue", label="see_through", name="see_through")
    see.outputs[0].default_value = 1.0
    return uv, inputs, far, settings, see.outputs[0]


def _emit(g, colour, alpha) -> None:
    """[colour] => [Emission] ⟶ [Mix Shader by α with Transparent] => [Output]."""
    tree = g.tree
    g.next_column()
    emit = g.node("ShaderNodeEmission")
    tree.links.new(colour, emit.inputs["Color"])
    clear = g.node("ShaderNodeBsdfTransparent")
    mix = g.node("ShaderNodeMixShader")
    tree.links.new(alpha, mix.inputs["Fac"])
    tree.links.new(clear.outputs[0], mix.inputs[1])
    tree.links.new(emit.outputs[0], mix.inputs[2])
    g.next_column()
    tree.links.new(mix.outputs[0], g.node("ShaderNodeOutputMaterial").inputs["Surface"])


def fibre_image_of(mat):
    """The slice image a groom material samples, or None (a material of the paper's model)."""
    node = mat.node_tree.nodes.get("fibre R 0 00") or mat.node_tree.nodes.get("albedo R 00")
    return node.image if node is not None else None


def set_appearance(mat, look: Appearance, see_through: bool = True) -> None:
    """Write the shading settings into the material's Value nodes and its slice
    image (no recompile, no refit), each only where it changed: every refresh
    sets them, and a write is a material update, which re-evaluates every shell
    object (a lamp moved at 100 K strands, 4 000 objects: ~150 ms a depsgraph
    update with the writes, ~60 without; Blender's own ~45, measured)."""
    nodes = mat.node_tree.nodes
    values = fibre_values(look)
    if "see_through" in nodes:  # absent from materials made before it existed: Build Hair Shells remakes them
        values["see_through"] = float(see_through)
    for name, value in values.items():
        if name not in nodes:
            continue
        socket = nodes[name].outputs[0]
        if np.any(np.float32(socket.default_value) != np.float32(value)):  # as the socket holds it
            socket.default_value = value
    image = fibre_image_of(mat)
    if image is not None:
        fill_fibre_image(image, look)


def rekey(mat, old: str, new: str) -> None:
    """Point a groom material's light attributes at the properties of key `new`
    (a pasted or appended copy given a key of its own)."""
    names = dict(zip(world_props(old), world_props(new), strict=True))
    for slot in range(MAX_LIGHTS):
        names.update(zip(light_props(old, slot).values(), light_props(new, slot).values(), strict=True))
    for node in mat.node_tree.nodes:
        if node.bl_idname == "ShaderNodeAttribute" and node.attribute_name in names:
            node.attribute_name = names[node.attribute_name]
