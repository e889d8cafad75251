"""The shading settings, declared once (issue 32): every other place reads them
from here instead of listing them again.

Three kinds:
- TOGGLES, the effects the artist switches on or off (hrir.effects.Toggles'
  fields and defaults, panels/properties.py's checkboxes and menu), Settings
  too.
- SETTINGS, the artist's own (hrir.lighting.Appearance's besides the fibre):
  name, label, default, range, unit, description and, for a menu, its choices.
  Appearance takes its defaults and checks from them, panels/properties.py its
  sliders and menus, the maps' key (operators/live/online.py) and
  hrir.satf.MapBuilder.update's defaults their names; each marked `maps`
  remakes the maps, the others the material's fibre image alone.
- PACKED, the floats of the native frame's shading settings (native/src/frame.h,
  `satf_frame` from `lobe_v` on), in that struct's order: hrir.lighting.packed
  fills them in this order, the groom material's Value nodes are the ones
  marked `node` (operators/adapters/material.py), and tests/test_platform.py
  holds the order to the library's struct.

No bpy and no other hrir module here: the lowest rung of hrir/'s order.
"""

from __future__ import annotations

import dataclasses
import itertools
import math

import numpy as np


@dataclasses.dataclass(frozen=True)
class Setting:
    """One of the artist's settings: a slider (a float from `minimum` up), a
    checkbox (a bool default) or, with `choices`, a menu of (value, label,
    description). `prop`: the object's property that holds it, where it is
    not named `name` (panels/properties.py)."""

    name: str
    label: str
    description: str
    default: float | str | bool
    minimum: float | None = None  # inclusive
    soft_max: float | None = None  # where the slider stops; typed values may pass it
    unit: str = ""  # "" for a plain number
    choices: tuple[tuple[str, str, str], ...] = ()
    maps: bool = True  # whether the maps depend on it (MapBuilder.update takes it); else the material alone
    prop: str = ""

    @property
    def prop_name(self) -> str:
        """The object's property that holds the setting."""
        return self.prop or self.name

    def problem(self, value) -> str | None:
        """Why `value` is refused (the message names the setting), or None."""
        if isinstance(self.default, bool):
            return None if isinstance(value, bool) else f"{self.name} = {value!r} must be True or False"
        if self.choices:
            values = [c[0] for c in self.choices]
            if value not in values:
                return f"{self.name} = {value!r} must be " + " or ".join(repr(v) for v in values)
            return None
        if not (np.isfinite(value) and value >= self.minimum):
            return f"{self.name} = {value} must be a finite value >= {self.minimum:g}"
        return None


SETTINGS = (
    Setting(
        "k_shadow",
        "Self-Shadow",
        "k_shadow: strength of the layers' self-shadowing (eq. 12)",
        0.6,
        minimum=0.0,
        soft_max=2.0,
    ),
    Setting(
        "shadow_form",
        "Shadow Form",
        "How eq. 12 combines the layers outside",
        "sum",
        choices=(
            ("sum", "Clamped Sum", "The paper's form: clamp(1 − k Σ α, 0, 1)"),
            ("product", "Product", "Π (1 − k α): never leaves [0, 1], softer where many layers overlap"),
        ),
    ),
    Setting(
        "kappa",
        "Uniformity κ",
        "κ of eq. 6: below it an HSV sweeps one record, above it blends two",
        0.05,
        minimum=0.0,
        soft_max=1.0,
    ),
    Setting(
        "scattering",
        "Scattering",
        "Which light between the strands the shells shade with (hrir.dual_scattering)",
        "dual",
        choices=(
            (
                "dual",
                "Dual Scattering",
                "Each strand's own scattering and the light its neighbours scatter back (Zinke et al. 2008's "
                "local term), where it changes the hair's light by 1 % or more",
            ),
            ("single", "Single Scattering", "Each strand's own scattering only (what Cycles gives with no bounces)"),
        ),
        maps=False,
    ),
)
BY_NAME = {s.name: s for s in SETTINGS}


# the effects the artist switches (hrir.effects.Toggles' fields, by `name`): each remakes the maps
TOGGLES = (
    Setting("lighting", "Lighting", "Simulate the scene's lights", True, prop="use_lighting"),
    Setting("shadows", "Self-Shadows", "Make the self-shadow map", True, prop="use_shadows"),
    Setting(
        "global_shadows",
        "Global Shadows",
        "Shadows cast through the hair toward each light (beyond eq. 12's layers)",
        "auto",
        choices=(
            (
                "auto",
                "Auto",
                "Where eq. 12 cannot darken the hair: every shadow-casting light while the clusters' far sides "
                "show (See Through), else lights behind the hair",
            ),
            ("on", "On", "For every shadow-casting light"),
            ("off", "Off", "Eq. 12's layer shadows only, as the paper"),
        ),
    ),
    Setting(
        "see_through",
        "See Through",
        "Draw each cluster's far side through its near side (off: the near side only, as the paper's "
        "eq. 14, with about a quarter less coverage than the strands have)",
        True,
    ),
)


@dataclasses.dataclass(frozen=True)
class Packed:
    """One float of the native frame's shading settings: `field` is its
    satf_frame member (an array's elements follow each other), [low, high]
    what frame.c accepts (`low_open`: low itself refused)."""

    name: str
    field: str
    unit: str
    description: str
    low: float = -math.inf
    high: float = math.inf
    low_open: bool = False
    node: bool = True  # a Value node of the groom material

    def accepts(self, value: float) -> bool:
        """Whether frame.c takes `value` for this float."""
        above = value > self.low if self.low_open else value >= self.low
        return math.isfinite(value) and above and value <= self.high


_LOBE = "the fibre's longitudinal variance of lobe {} (hrir.fibre.Fibre.lobe_variances)"
_TINT = "the power > 0 the maps' shares are raised to in {} (hrir.lighting.share_tint)"
PACKED = (
    *(Packed(f"v_{p}", "lobe_v", "rad²", _LOBE.format(p), low=0.0, low_open=True) for p in ("R", "TT", "TRT", "res")),
    Packed("offset", "offset", "rad", "the cuticle tilt (the node's Offset)", -math.pi / 2, math.pi / 2),
    *(Packed(f"tint_{c}", "tint", "", _TINT.format(c), low=0.0, high=1e6, low_open=True) for c in "rgb"),
    *(Packed(f"background_{c}", "background", "", f"the frame's background, {c}", node=False) for c in "rgb"),
)
# the material's Value nodes, in PACKED's order
NODES = tuple(p.name for p in PACKED if p.node)
# satf_frame's shading members in order, each (name, floats)
FRAME_FIELDS = tuple((field, len(list(run))) for field, run in itertools.groupby(PACKED, lambda p: p.field))
