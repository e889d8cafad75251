"""The artist's Principled Hair BSDF in: the node Cycles shades a hair Curves object
with, read into plain values (HAIR_SHADING §4.5) for the fibre model.

Which material: the one Cycles renders, the object's first material slot (its
`link` honoured through `MaterialSlot.material`); Cycles' `export_hair_curves`
(blender/blender `intern/cycles/blender/curves.cpp`) gives every curve shader 0, and
`find_used_shaders` (`geometry.cpp`) builds the shaders from `Object.material_slots`,
or from the view layer's material override when there is one (pass `view_layer`).

Which node: the material's active output for Cycles (`get_output_node('CYCLES')`, then
'ALL'), its Surface followed upstream through reroutes, muted nodes (their internal
links, as Blender's sync does), node groups (their active Group Output, and Group Input
back out to the group node), Mix Shader and Add Shader. A Mix Shader whose factor is
unlinked and ≤ 0 or ≥ 1 keeps one input only, as Cycles' constant folding does
(`MixClosureNode::constant_fold`). When the hair node is mixed with anything else, the
hair node is taken at full weight and a note says what was left out.

Which values: every input by name (`KEYS`, the names of Blender 5.0.1's node; the lobe
weights' identifiers are "R lobe", "TT lobe", "TRT lobe", their names "Reflection",
"Transmission", "Secondary Reflection"). Sockets are found by iterating `node.inputs`,
not by `inputs[name]`, which in Blender 5.0 misses sockets the current model or
parametrization hides. An unlinked input gives its `default_value`; one fed by a Value
or an RGB node gives that node's value (converted as Cycles' `ConvertNode` does: colour
to float by Rec. 709 luminance, vector to float by the mean, float to (v, v, v)); any
other source gives the socket's own default_value and a note. Colours and vectors come
back as 3-tuples (scene-linear RGB, alpha dropped), angles in radians as RNA holds them.

"Random": when the socket reaches no node (unlinked, or only through groups and
reroutes to an unlinked socket) Cycles reads the per-curve attribute instead
(`PrincipledHairBsdfNode::attributes`, blender/cycles `src/scene/shader_nodes.cpp`,
which looks before constant folding, after proxy removal): then `values["Random"]` is
None and the caller uses `hrir.curve_hash.curve_random`. Hair Info's Random output is
that same attribute, so Random fed by it reads as unlinked (with a note).
When it is linked, `random_linked` is True and `values["Random"]` is what was taken.

Nothing here raises on user data or writes to the material. The only data-block ever
created is a temporary node group, once a session, to read a fresh node's defaults.
"""

from __future__ import annotations

import dataclasses
import math

import bpy

HAIR = "ShaderNodeBsdfHairPrincipled"
KEYS = (
    "Color",
    "Melanin",
    "Melanin Redness",
    "Tint",
    "Absorption Coefficient",
    "Roughness",
    "Radial Roughness",
    "Coat",
    "IOR",
    "Offset",
    "Random Color",
    "Random Roughness",
    "Random",
    "Aspect Ratio",
    "Reflection",
    "Transmission",
    "Secondary Reflection",
)
# other spellings of an input, tried after the key itself (identifiers first, then names)
ALIASES = {"Reflection": ("R lobe",), "Transmission": ("TT lobe",), "Secondary Reflection": ("TRT lobe",)}

# The inputs each model and each parametrization uses: the sockets Blender 5.0.1's node
# shows for them (tests/test_hair_material.py checks this against `socket.enabled`).
USED_BY_MODEL = {
    "CHIANG": ("Roughness", "Radial Roughness", "Coat", "IOR", "Offset", "Random Roughness", "Random"),
    "HUANG": (
        "Aspect Ratio",
        "Roughness",
        "IOR",
        "Offset",
        "Random Roughness",
        "Random",
        "Reflection",
        "Transmission",
        "Secondary Reflection",
    ),
}
USED_BY_PARAMETRIZATION = {
    "COLOR": ("Color",),
    "MELANIN": ("Melanin", "Melanin Redness", "Tint", "Random Color"),
    "ABSORPTION": ("Absorption Coefficient",),
}

# A fresh node's values in Blender 5.0.1 (float32, as RNA returns them). Used only where
# Blender's own cannot be read (a context that forbids creating data, or an input this
# Blender's node lacks); tests check it against a fresh node.
BLENDER_DEFAULTS = {
    "Color": (0.01751299947500229, 0.005762999877333641, 0.002059000078588724),
    "Melanin": 0.800000011920929,
    "Melanin Redness": 1.0,
    "Tint": (1.0, 1.0, 1.0),
    "Absorption Coefficient": (0.24553099274635315, 0.5199999809265137, 1.3650000095367432),
    "Roughness": 0.30000001192092896,
    "Radial Roughness": 0.30000001192092896,
    "Coat": 0.0,
    "IOR": 1.5499999523162842,
    "Offset": 0.03490658476948738,
    "Random Color": 0.0,
    "Random Roughness": 0.0,
    "Random": None,
    "Aspect Ratio": 0.8500000238418579,
    "Reflection": 1.0,
    "Transmission": 1.0,
    "Secondary Reflection": 1.0,
}
BLENDER_MODEL = "CHIANG"
BLENDER_PARAMETRIZATION = "COLOR"

NO_MATERIAL = "no material: Cycles' default Principled Hair"
DEFAULT_USED = "the default Principled Hair is used instead"

# The range each input is meaningful in (Blender's socket range; IOR ≥ 1, |Offset| ≤ 90°,
# absorption and lobe weights ≥ 0). A value outside is kept as read and noted.
_RANGES = {
    "Color": (0.0, 1.0),
    "Melanin": (0.0, 1.0),
    "Melanin Redness": (0.0, 1.0),
    "Tint": (0.0, 1.0),
    "Absorption Coefficient": (0.0, math.inf),
    "Roughness": (0.0, 1.0),
    "Radial Roughness": (0.0, 1.0),
    "Coat": (0.0, 1.0),
    "IOR": (1.0, math.inf),
    "Offset": (-math.pi / 2, math.pi / 2),
    "Random Color": (0.0, 1.0),
    "Random Roughness": (0.0, 1.0),
    "Random": (0.0, 1.0),
    "Aspect Ratio": (0.0, 1.0),
    "Reflection": (0.0, math.inf),
    "Transmission": (0.0, math.inf),
    "Secondary Reflection": (0.0, math.inf),
}
_FLT_MAX = 3.4028234663852886e38  # RNA stores an infinity typed in as this
_LUMINANCE = (0.2126729, 0.7151522, 0.0721750)  # Rec. 709 Y: Cycles' colour → float in the default config
_DEPTH = 64  # links followed at most from one socket: a guard, node trees have no cycles


@dataclasses.dataclass
class Reading:
    """What `read` found. `values` has every key of `KEYS`: floats, 3-tuples for
    Color, Tint and Absorption Coefficient, and None for an unlinked Random."""

    values: dict
    model: str  # 'CHIANG' or 'HUANG'
    parametrization: str  # 'COLOR', 'MELANIN' or 'ABSORPTION'
    source: str  # where the values come from, for the panel
    notes: list  # plain sentences: what was taken instead of what
    fallback: bool  # no Principled Hair could be read: the defaults are used
    random_linked: bool  # Random is linked: values["Random"] is what was taken instead of the attribute


def used_inputs(model: str, parametrization: str) -> set:
    """The inputs a node of this model and parametrization shades with."""
    return set(USED_BY_MODEL.get(model, ())) | set(USED_BY_PARAMETRIZATION.get(parametrization, ()))


# --- small helpers ----------------------------------------------------------------------


def _plain(value):
    """A socket value as a float or a tuple of floats (alpha dropped)."""
    if isinstance(value, bool | int | float):
        return float(value)
    try:
        seq = tuple(float(v) for v in value)
    except (TypeError, ValueError):  # a string or shader socket: no number
        return None
    return seq[:3] if len(seq) >= 3 else (seq[0] if seq else None)


def _convert(value, to_type: str, from_kind: str = ""):
    """`value` (float or 3-tuple) in the shape a socket of type `to_type` holds,
    converted as Cycles' ConvertNode does."""
    if value is None:
        return None
    if to_type in ("RGBA", "VECTOR"):
        return (value, value, value) if isinstance(value, float) else tuple(value[:3])
    if isinstance(value, tuple):
        if from_kind == "RGBA":
            return sum(w * c for w, c in zip(_LUMINANCE, value, strict=True))
        return sum(value) / 3.0
    return value


def _fmt(value) -> str:
    if isinstance(value, tuple):
        return "(" + ", ".join(f"{v:.4g}" for v in value) + ")"
    return f"{value:.4g}"


def _quoted(node) -> str:
    """A node as the panel names it: its label, and its name where that differs."""
    label = node.bl_label
    return label if node.name == label else f'{label} "{node.name}"'


def _group_name(node) -> str:
    """A group node as its header shows it: the name of its node tree."""
    tree = getattr(node, "node_tree", None)
    return tree.name if tree is not None else node.name


def _a(node) -> str:
    text = _quoted(node)
    return ("an " if text[:1].upper() in "AEIOU" else "a ") + text


def _socket(sockets, key: str, names=()):
    """The socket of `sockets` whose identifier, then name, is `key` or one of `names`."""
    wanted = (key, *names)
    for attr in ("identifier", "name"):
        for want in wanted:
            for s in sockets:
                if getattr(s, attr, None) == want:
                    return s
    return None


def _live_link(socket):
    """The link into an input socket that Blender evaluates, or None."""
    if socket is None or not socket.is_linked:
        return None
    for link in socket.links:
        if getattr(link, "is_muted", False) or not getattr(link, "is_valid", True):
            continue
        if not getattr(link.from_socket, "enabled", True):
            continue
        return link
    return None


@dataclasses.dataclass
class _Source:
    """Where an input's value comes from: `node`'s `output`, or, when `node` is None,
    `socket`'s own default_value (the last socket reached, e.g. a group node's input)."""

    socket: object
    node: object = None
    output: object = None
    stack: tuple = ()


def _upstream(socket, stack: tuple) -> _Source:
    """Follow `socket` upstream through reroutes, muted nodes and group inputs; `stack`
    holds the group nodes we are inside, innermost last."""
    for _ in range(_DEPTH):
        link = _live_link(socket)
        if link is None:
            return _Source(socket, stack=stack)
        node, out = link.from_node, link.from_socket
        if node.bl_idname == "NodeReroute":
            socket = node.inputs[0] if len(node.inputs) else None
            continue
        if getattr(node, "mute", False):  # Blender's sync keeps only the internal links
            through = next(
                (il.from_socket for il in node.internal_links if il.to_socket.identifier == out.identifier), None
            )
            if through is None:
                return _Source(socket, stack=stack)
            socket = through
            continue
        if node.bl_idname == "NodeGroupInput":
            if not stack:
                return _Source(socket, stack=stack)
            outer = _socket(stack[-1].inputs, out.identifier)
            if outer is None:
                return _Source(socket, stack=stack)
            socket, stack = outer, stack[:-1]
            continue
        return _Source(socket, node, out, stack)
    return _Source(socket, stack=stack)


def _evaluate(socket, stack: tuple):
    """(value, None) when `socket`'s value is known without evaluating the graph;
    else (socket's own default_value, the node that feeds it)."""
    own = _convert(_plain(getattr(socket, "default_value", None)), socket.type)
    src = _upstream(socket, stack)
    if src.node is None:
        value = _plain(getattr(src.socket, "default_value", None))
        if value is None:
            return own, None
        return _convert(value, socket.type, src.socket.type), None
    if src.node.bl_idname in ("ShaderNodeValue", "ShaderNodeRGB"):
        value = _plain(getattr(src.output, "default_value", None))
        if value is not None:
            return _convert(value, socket.type, src.output.type), None
    return own, src.node


# --- the node's defaults ----------------------------------------------------------------

_DEFAULTS: dict = {}  # once a session: values, model, parametrization


def _fresh_defaults():
    """(values, model, parametrization, notes) of a freshly created Principled Hair
    BSDF: Blender's own, read from a node in a temporary node group."""
    if _DEFAULTS:
        return dict(_DEFAULTS["values"]), _DEFAULTS["model"], _DEFAULTS["parametrization"], []
    try:
        group = bpy.data.node_groups.new(".satf_hair_defaults", "ShaderNodeTree")
    except (AttributeError, RuntimeError, TypeError):  # e.g. drawing: no new data-blocks here
        note = "Blender's own Principled Hair defaults cannot be read here; those of Blender 5.0.1 are used"
        return dict(BLENDER_DEFAULTS), BLENDER_MODEL, BLENDER_PARAMETRIZATION, [note]
    try:
        node = group.nodes.new(HAIR)
        values = {}
        for key in KEYS:
            s = _socket(node.inputs, key, ALIASES.get(key, ()))
            values[key] = None if key == "Random" else _plain(s.default_value) if s is not None else None
        model, parametrization = str(node.model), str(node.parametrization)
    finally:
        bpy.data.node_groups.remove(group)
    for key in KEYS:  # an input this Blender's node lacks: 5.0.1's value
        if values[key] is None and key != "Random":
            values[key] = BLENDER_DEFAULTS[key]
    _DEFAULTS.update(values=dict(values), model=model, parametrization=parametrization)
    return values, model, parametrization, []


# --- finding the node -------------------------------------------------------------------


@dataclasses.dataclass
class _Leaf:
    """One closure the surface sums: a node (None: nothing linked) at a weight (None:
    unknown, a factor is linked), reached through `branch`: (Mix/Add node text, input
    index, this input's weight or None, the text of what feeds a linked factor or None)."""

    node: object
    text: str
    stack: tuple
    weight: float | None
    branch: tuple


def _is_hair(node) -> bool:
    return node is not None and node.bl_idname == HAIR


def _collect(socket, stack: tuple, weight, branch: tuple, depth: int = 0) -> list:
    """The closures feeding the shader input `socket`."""
    src = _upstream(socket, stack)
    node = src.node
    if node is None:
        return [_Leaf(None, "nothing linked", src.stack, weight, branch)]
    if depth > _DEPTH:
        return [_Leaf(None, _a(node), src.stack, weight, branch)]
    stack = src.stack
    where = " in " + " in ".join(f'node group "{_group_name(g)}"' for g in reversed(stack)) if stack else ""
    if node.bl_idname == HAIR:
        return [_Leaf(node, f'a Principled Hair BSDF "{node.name}"{where}', stack, weight, branch)]
    if node.bl_idname in ("ShaderNodeMixShader", "ShaderNodeAddShader"):
        mix = node.bl_idname == "ShaderNodeMixShader"
        shaders = [s for s in node.inputs if s.type == "SHADER"][:2]
        if len(shaders) < 2:
            return [_Leaf(None, _a(node) + where, stack, weight, branch)]
        local, factor = [1.0, 1.0], None
        if mix:
            fac_socket = _socket(node.inputs, "Fac", ("Factor",))
            fac, fed = _evaluate(fac_socket, stack) if fac_socket is not None else (0.5, None)
            if fed is not None:
                local, factor = [None, None], _quoted(fed)
            else:
                f = min(max(float(fac), 0.0), 1.0) if fac == fac else 0.5
                local = [1.0 - f, f]
        first, second = (_upstream(s, stack) for s in shaders)
        same = first.node is not None and first.node == second.node and first.output == second.output
        if same:  # Cycles drops such a mix (the same closure twice)
            return _collect(shaders[0], stack, weight, branch, depth + 1)
        leaves = []
        for i, s in enumerate(shaders):
            w = None if weight is None or local[i] is None else weight * local[i]
            step = (_quoted(node) + where, i, local[i] if mix else None, factor)
            leaves += _collect(s, stack, w, (*branch, step), depth + 1)
        return leaves
    if node.bl_idname == "ShaderNodeGroup":
        tree = node.node_tree
        out = None
        if tree is not None:
            outs = [n for n in tree.nodes if n.bl_idname == "NodeGroupOutput"]
            out = next((n for n in outs if n.is_active_output), outs[0] if outs else None)
        inner = _socket(out.inputs, src.output.identifier) if out is not None else None
        if inner is None:
            return [_Leaf(None, f'node group "{_group_name(node)}" with no output{where}', stack, weight, branch)]
        return _collect(inner, (*stack, node), weight, branch, depth + 1)
    return [_Leaf(None, _a(node) + where, stack, weight, branch)]


def _leaf_notes(chosen: _Leaf, leaves: list) -> list:
    """One note for each Mix / Add node where something else joins the chosen hair node."""
    ignored: dict[int, list] = {}
    for leaf in leaves:
        if leaf is chosen or leaf.weight == 0.0:
            continue  # a zero-weight branch: Cycles folds it away too
        split = next((i for i, (a, b) in enumerate(zip(leaf.branch, chosen.branch, strict=False)) if a != b), None)
        if split is None:
            continue
        ignored.setdefault(split, []).append(leaf.text)
    notes = []
    for split, texts in sorted(ignored.items()):
        text, _, local, factor = chosen.branch[split]
        why = ""
        if factor is not None:
            why = f" (its factor, linked to {factor}, is not evaluated)"
        elif local is not None and local != 1.0:
            why = f" (Cycles weighs it by {local:.3g})"
        others = " and ".join(dict.fromkeys(texts))
        notes.append(f"{text}: the other input ({others}) is ignored; the Principled Hair is taken at full weight{why}")
    return notes


# --- the material -----------------------------------------------------------------------


def _render_material(obj, view_layer):
    """(material or None, notes): the material Cycles renders `obj` with."""
    notes = []
    override = getattr(view_layer, "material_override", None) if view_layer is not None else None
    if override is not None:
        return override, [f'the view layer\'s material override "{override.name}" is read, as Cycles renders it']
    if obj is None:
        return None, ["no object"]
    if obj.type != "CURVES":
        notes.append(f'"{obj.name}" is a {obj.type.lower()} object, not hair Curves: its first material is read')
    slots = list(obj.material_slots)
    if not slots:
        return None, notes
    material = slots[0].material
    others = [s.material.name for s in slots[1:] if s.material is not None and s.material != material]
    if material is not None and others:
        names = ", ".join(f'"{n}"' for n in dict.fromkeys(others))
        notes.append(f'Cycles renders every curve with the first material slot ("{material.name}"); {names} unused')
    return material, notes


def _defaults_reading(source: str, notes: list, fallback: bool) -> Reading:
    values, model, parametrization, more = _fresh_defaults()
    return Reading(values, model, parametrization, source, notes + more, fallback, False)


def _check(values: dict, used: set) -> list:
    """Notes for the values of used inputs that are not numbers or outside their range."""
    notes = []
    for key in KEYS:
        value = values[key]
        if key not in used or value is None:
            continue
        parts = value if isinstance(value, tuple) else (value,)
        lo, hi = _RANGES[key]
        if any(math.isnan(v) for v in parts):
            notes.append(f"{key} is {_fmt(value)}: not a number")
        elif any(abs(v) >= _FLT_MAX for v in parts):
            notes.append(f"{key} is {_fmt(value)}: an infinity typed in (RNA keeps the largest float)")
        elif any(v < lo or v > hi for v in parts):
            top = "∞" if hi == math.inf else f"{hi:.4g}"
            notes.append(f"{key} is {_fmt(value)}, outside [{lo:.4g}, {top}]")
    return notes


def _read_node(node, stack: tuple, defaults: dict) -> tuple[dict, bool, list]:
    """(values, random_linked, notes) of a Principled Hair node inside groups `stack`."""
    used = used_inputs(str(node.model), str(node.parametrization))
    values, notes, random_linked = {}, [], False
    for key in KEYS:
        s = _socket(node.inputs, key, ALIASES.get(key, ()))
        if s is None:
            values[key] = defaults[key]
            if key in used:
                taken = "the attribute" if defaults[key] is None else _fmt(defaults[key])
                notes.append(f"{key} is not an input of this Blender's Principled Hair BSDF: {taken} is taken")
            continue
        if key == "Random":
            src = _upstream(s, stack)
            if src.node is None:
                values[key] = None  # Cycles reads the curves' "Random" attribute
                continue
            if src.node.bl_idname == "ShaderNodeHairInfo" and src.output.identifier == "Random":
                values[key] = None  # the same attribute, ATTR_STD_CURVE_RANDOM
                notes.append(f"Random is linked to {_quoted(src.node)}'s Random: the per-curve random, as unlinked")
                continue
            random_linked = True
        value, fed = _evaluate(s, stack)
        values[key] = value
        if key == "Random":
            if fed is not None:
                notes.append(
                    f"Random is linked to {_quoted(fed)}: its value {_fmt(value)} is taken for every strand "
                    "instead of the per-curve random"
                )
            else:
                notes.append(f"Random is linked to a constant: {_fmt(value)} is taken for every strand")
        elif fed is not None and key in used:
            notes.append(f"{key} is linked to {_quoted(fed)}: its default {_fmt(value)} is taken instead")
    return values, random_linked, notes + _check(values, used)


def read(obj, view_layer=None) -> Reading:
    """The Principled Hair BSDF Cycles would shade `obj` (a hair Curves object) with.
    Never raises on user data and never writes to it. `view_layer`: where a material
    override applies (Cycles renders with it instead of the object's material)."""
    material, notes = _render_material(obj, view_layer)
    if material is None:
        note = (
            "no material: the default Principled Hair BSDF is used "
            "(Cycles itself renders curves without a material with its default surface)"
        )
        return _defaults_reading(NO_MATERIAL, [*notes, note], fallback=False)
    name = f'material "{material.name}"'
    tree = material.node_tree
    if bpy.app.version < (5, 0, 0) and not material.use_nodes:  # node trees are always on from 5.0
        tree = None
    if tree is None:
        return _defaults_reading(
            f"{name}: no node tree; Cycles' default Principled Hair",
            [*notes, f"{name} has no node tree: the default Principled Hair BSDF is used"],
            fallback=False,
        )
    out = tree.get_output_node("CYCLES") or tree.get_output_node("ALL")
    if out is None:
        return _defaults_reading(name, [*notes, f"{name} has no Material Output; {DEFAULT_USED}"], fallback=True)
    surface = _socket(out.inputs, "Surface")
    leaves = _collect(surface, (), 1.0, ()) if surface is not None else []
    hairs = [leaf for leaf in leaves if _is_hair(leaf.node) and leaf.weight != 0.0]
    if not hairs:
        shown = [
            leaf.text
            for leaf in leaves
            if leaf.weight != 0.0 and not _is_hair(leaf.node) and leaf.text != "nothing linked"
        ]
        what = " and ".join(dict.fromkeys(shown)) if shown else "empty (nothing linked)"
        more = [
            f'the Principled Hair BSDF "{leaf.node.name}" has no weight: {leaf.branch[-1][0]}\'s factor excludes it'
            for leaf in leaves
            if _is_hair(leaf.node) and leaf.weight == 0.0 and leaf.branch
        ]
        note = f"{name}: its surface is {what}, not a Principled Hair BSDF; {DEFAULT_USED}"
        return _defaults_reading(name, [*notes, note, *more], fallback=True)
    chosen = max(hairs, key=lambda leaf: -1.0 if leaf.weight is None else leaf.weight)
    notes += _leaf_notes(chosen, leaves)
    path = [name, *(f'group "{_group_name(g)}"' for g in chosen.stack), f'node "{chosen.node.name}"']
    if chosen.stack:
        groups = " in ".join(f'node group "{_group_name(g)}"' for g in reversed(chosen.stack))
        notes.append(f'the Principled Hair BSDF "{chosen.node.name}" is read inside {groups}')
    defaults = _fresh_defaults()[0]
    values, random_linked, more = _read_node(chosen.node, chosen.stack, defaults)
    return Reading(
        values=values,
        model=str(chosen.node.model),
        parametrization=str(chosen.node.parametrization),
        source=" › ".join(path),
        notes=notes + more,
        fallback=False,
        random_linked=random_linked,
    )


def _fibre_reading(reading: Reading):
    """(hrir.fibre.Fibre, notes) of a reading: Cycles' svm mapping (hrir.fibre.from_node)
    and what the shells take instead of what Cycles does."""
    from ...hrir import fibre as hrir_fibre

    values = dict(reading.values)
    notes = []
    if reading.model == "HUANG":
        # Cycles' Huang takes Roughness for the colour inversion and has no radial roughness
        values["Radial Roughness"] = values.get("Roughness", hrir_fibre.NODE_DEFAULTS["Roughness"])
        notes.append(
            "Model Huang: shaded with Chiang's far-field lobes at its Roughness (both radial and longitudinal); "
            "its elliptical cross-section and lobe weights are not simulated"
        )
    xi = 0.5
    if reading.random_linked and values.get("Random") is not None:
        xi = float(values["Random"])
    else:
        varies = [k for k in ("Random Color", "Random Roughness") if float(values.get(k) or 0.0) != 0.0]
        if varies:
            notes.append(
                f"{' and '.join(varies)} vary per strand in Cycles: the shells take the centre of their range "
                "(ξ = ½) for the whole groom"
            )
    fibre, mapped = hrir_fibre.from_node(values, reading.parametrization, xi)
    return fibre, notes + mapped


def fibre_of(obj):
    """The fibre the shells shade `obj` with: its Principled Hair as Cycles maps it
    (a material that cannot be read: the defaults, said by notes_of)."""
    return _fibre_reading(read(obj))[0]


def notes_of(obj, reading: Reading | None = None) -> list:
    """Every sentence the panel shows about the shading: what was read instead of
    what, and what the fibre model takes instead of what Cycles does."""
    reading = reading or read(obj)
    return [*reading.notes, *_fibre_reading(reading)[1]]
