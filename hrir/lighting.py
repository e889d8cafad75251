"""Per-texel lighting (NOTES §7.3, eq. 8 and 13): the paper's Kajiya-Kay terms
(eq. 9–11) replaced by the far-field Principled Hair fibre of hrir/fibre.py,
so that the shells show the curves' own material in Cycles' units.

Eq. 13 keeps its form, Y_k = Y_lighting · re_k · s_k: Y_lighting is the fibre's
S̄ times the light's irradiance; re_k is the share of the light that reaches
layer k's strands past the hair and the other objects (hrir.satf.lit_texels:
the global shadows' Beer–Lambert through the strands' own optical depth, the
occluders'), while the fibre model gives the colour and the lobes, and the
records give α, what each layer shows; s_k is eq. 12's self-shadow.

Tangent spread: a shell gives all the strands of a cluster its surface's
tangent, but the strands turn around it (hrir.shells.tangent_spread: σ, the
RMS angle per axis). Near its peak M_p is a Gaussian in θ_i + θ_o of variance
v (d'Eon's lobe: exp(cos(θ_i + θ_o)/v)); a strand tilted by δ moves both angles
by δ, their sum by 2δ, so over tilts of spread σ the lobe's variance is
v + 4σ², its integral unchanged (`spread_variance`; tests/test_lighting.py
checks it against jittered tangents).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from . import dual_scattering, fibre_cache
from . import fibre as hrir_fibre
from .shading_settings import BY_NAME, FRAME_FIELDS, PACKED, SETTINGS


@dataclasses.dataclass(frozen=True)
class Appearance:
    """The shading settings of eq. 8–14: the fibre (the curves' material, read
    by operators/adapters/hair_material.py) and the paper's own shadow and uniformity
    settings."""

    fibre: hrir_fibre.Fibre = hrir_fibre.DEFAULT
    k_shadow: float = BY_NAME["k_shadow"].default
    shadow_form: str = BY_NAME["shadow_form"].default  # "sum": eq. 12 clamped; "product": Π(1 − k α)
    kappa: float = BY_NAME["kappa"].default  # uniformity threshold of eq. 6
    scattering: str = BY_NAME["scattering"].default  # "dual": hrir.dual_scattering's local term; "single"

    def __post_init__(self):
        """The declared settings' checks (hrir.shading_settings), then the fibre's."""
        problems = [p for s in SETTINGS if (p := s.problem(getattr(self, s.name))) is not None]
        if not isinstance(self.fibre, hrir_fibre.Fibre):
            problems.append(f"fibre = {self.fibre!r} must be an hrir.fibre.Fibre")
        if problems:
            raise ValueError("; ".join(problems))

    def fibre_slice(self) -> hrir_fibre.Slice:
        """The fibre's own slice of its table, single scattering (baked once per
        (IOR, radial roughness), hrir.fibre_cache)."""
        return fibre_cache.slice_of(self.fibre)

    def slice(self) -> hrir_fibre.Slice:
        """The slice every shading path samples: the fibre's own, with
        hrir.dual_scattering's local term where `scattering` is "dual" and the
        term matters (hrir.dual_scattering.matters)."""
        piece = self.fibre_slice()
        return dual_scattering.shading_slice(piece) if self.scattering == "dual" else piece

    def forward_k(self) -> float:
        """k = 1 − ā_f (luminance): the share of the light that a strand it
        crosses does not pass on forward (hrir.fibre.Slice.forward_albedo, the
        fibre's own)."""
        return float(1.0 - np.clip(self.fibre_slice().forward_albedo, 0.0, 1.0) @ LUMINANCE)

    def depth_tint(self) -> np.ndarray:
        """(p_R, p_G, p_B): the powers each channel raises a map's share of the
        light to (hrir.satf.MapBuilder.through_k).

        The hair's share of a light is T = exp(−k τ), k = 1 − ā_f's luminance,
        the light that a Poisson count of strands with mean τ passes on; a
        channel's own is exp(−k_c τ), k_c = 1 − ā_f in that channel, which is
        T^(k_c / k): the light deep in brown or blonde hair takes the colour of
        what the strands pass on, from the one share the maps hold. An
        object's shadow, 0 or 1, stays itself under any power > 0 (k_c is kept
        above 1e-6 for that). Ones where the strands pass on nothing of the
        light or nearly all of it (k below 1e-6)."""
        k = np.maximum(1.0 - np.clip(self.fibre_slice().forward_albedo, 0.0, 1.0), 1e-6)
        k_lum = self.forward_k()
        return k / k_lum if k_lum > 1e-6 else np.ones(3)


DEFAULT = Appearance()


def share_tint(look: Appearance, shells) -> np.ndarray:
    """The per-channel powers of the maps' shares (Appearance.depth_tint) where
    the global shadows go through the strands' own optical depth (the shells
    know their radii, MapBuilder.through_k), ones where they take k_shadow on
    the DB's density (a single k, no colour of its own)."""
    return look.depth_tint() if getattr(shells, "optical_depth", None) is not None else np.ones(3)


def tinted(share, tint) -> np.ndarray:
    """A map's share (...) in each channel (... x 3): share^p_c (Appearance.depth_tint)."""
    return np.power(np.clip(np.asarray(share, np.float64), 0.0, 1.0)[..., None], np.asarray(tint, np.float64))


LUMINANCE = np.array([0.2126, 0.7152, 0.0722])  # Rec. 709: a share's one channel


def _normalize(v):
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return v / np.maximum(n, 1e-30)


def spread_variance(v, spread) -> np.ndarray:
    """A lobe's variance v widened by the strands' tangent spread σ: v + 4σ² (see the module)."""
    return np.asarray(v, np.float64) + 4.0 * np.square(np.asarray(spread, np.float64))


def colour(t, l, v, light_colour, look: Appearance | None = None, spread=0.0, piece=None) -> np.ndarray:
    """Y_lighting of eq. 8, RGB (... x 3): the fibre's S̄ at unit tangents, light
    and view directions (... x 3) times the light's colour and irradiance
    (`light_colour`, ... x 3 or 3). `piece`: the fibre's Slice when the caller holds it."""
    look = look or DEFAULT
    piece = piece or look.slice()
    t, l, v = (_normalize(np.asarray(a, np.float64)) for a in (t, l, v))
    return hrir_fibre.bcsdf(piece, t, l, v, spread) * np.asarray(light_colour, np.float64)


def shading_values(look: Appearance, background=(0.0, 0.0, 0.0), tint=(1.0, 1.0, 1.0)) -> dict:
    """The native frame's shading settings by their declared names, in its
    order (hrir.shading_settings.PACKED): the lobes' variances, the cuticle
    offset, the shares' per-channel powers (share_tint) and the background."""
    members = {
        "lobe_v": look.fibre.lobe_variances,
        "offset": (look.fibre.offset,),
        "tint": tint,
        "background": background,
    }
    values = [float(x) for field, _ in FRAME_FIELDS for x in members[field]]
    return dict(zip((p.name for p in PACKED), values, strict=True))


def packed(look: Appearance, background, tint=(1.0, 1.0, 1.0)) -> np.ndarray:
    """shading_values as the array the native frame reads (native/src/frame.h)."""
    values = list(shading_values(look, background, tint).values())
    if not all(math.isfinite(x) for x in values):
        raise ValueError(f"the frame's shading settings hold NaN or Inf: {values}")
    return np.array(values, np.float64)
