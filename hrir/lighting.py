"""Per-texel lighting (NOTES §7.3, eq. 8–11): Kajiya-Kay diffuse and two
highlights from tangents shifted along the cluster-surface normal.

KK as printed, (t·l)(t·v) + sin(t,l)·sin(t,v) = cos(θ_l − θ_v), peaks where v
and l make the same angle with t, which is not where a cylinder reflects. With
l and v pointing away from the surface the specular cone is t·v = −t·l, so the
sign of the product term is flipped [choice, NOTES §7.3: "check the sign
convention"]: KK = sin(t,l)·sin(t,v) − (t·l)(t·v) = −cos(θ_l + θ_v), whose peak
lies on the cone (tests/test_lighting.py). With n the outward normal, t + ξ n
moves the primary highlight toward the tip and t − ξ n the secondary toward
the root, as eq. 10–11 say.

Tangent spread [choice]: a shell gives all the strands of a cluster its
surface's tangent, but the strands turn around it (hrir.shells.tangent_spread:
σ, the RMS angle per axis). Near its peak KK^k ≈ exp(−2k δ²) in the tangent's
tilt δ (on the cone both angles move by δ); averaged over tilts of spread σ
that is a lobe √q times wider and lower, q = 1 + 4kσ²: exponent k/q, weight
1/√q, which keeps the highlight's energy and spreads it as the strands do
(tests/test_lighting.py checks it against jittered tangents). Measured against
the exact reference, whose strands keep their own tangents (bench_study).
"""

from __future__ import annotations

import dataclasses

import numpy as np


@dataclasses.dataclass(frozen=True)
class Appearance:
    """The shading settings of eq. 8–14 (colours linear RGB)."""

    hair_colour: tuple = (0.35, 0.22, 0.12)  # f_dif and f_spe2
    # [choice] the three weights keep their ratios (0.6 : 0.35 : 0.25) at 1.5 x the scale they had:
    # against Cycles' Principled Hair on the same curves (bench_scene: a head under an HDRI, with a
    # spot, an area lamp alone; test_render: a sun) the shells read 0.51-0.85 of its mean hair
    # luminance, 0.65 on (geometric) mean; KK has no transmission or multiple scattering. The
    # study against the exact reference does not move: both share these weights and its errors
    # are scaled by the reference's peak.
    k_dif: float = 0.9
    k_spe1: float = 0.525
    k_spe2: float = 0.375
    xi1: float = 0.15  # primary shift toward the tip
    xi2: float = 0.15  # secondary shift toward the root
    k_h: float = 40.0  # Phong exponent of both highlights
    k_shadow: float = 0.6
    shadow_form: str = "sum"  # "sum": eq. 12 clamped; "product": Π(1 − k α)
    kappa: float = 0.05  # uniformity threshold of eq. 6

    def __post_init__(self):
        problems = [
            f"{name} = {getattr(self, name)} must be a finite value >= 0"
            for name in ("k_dif", "k_spe1", "k_spe2", "xi1", "xi2", "k_h", "k_shadow", "kappa")
            if not (np.isfinite(getattr(self, name)) and getattr(self, name) >= 0)
        ]
        if self.shadow_form not in ("sum", "product"):
            problems.append(f"shadow_form = {self.shadow_form!r} must be 'sum' or 'product'")
        if self.k_h > 1e4:
            problems.append(f"k_h = {self.k_h} is above 10000")
        if problems:
            raise ValueError("; ".join(problems))


DEFAULT = Appearance()


def _dot(a, b):
    return np.einsum("...i,...i->...", a, b)


def _normalize(v):
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return v / np.maximum(n, 1e-30)


def sin_between(a, b):
    """sin of the angle between unit vectors, ‖a × b‖ (eq. 9), from the cosine so
    that it is exact near parallel and never above 1."""
    c = np.clip(_dot(a, b), -1.0, 1.0)
    return np.sqrt(np.maximum(0.0, 1.0 - c * c))


def kk(t, l, v):
    """The highlight term, max(0, ‖t×l‖‖t×v‖ − (t·l)(t·v)) [choice, see module].

    For a unit t that is sin(t,l) sin(t,v) − cos cos; for a shorter t (a shift
    that nearly cancels it) it shrinks with |t|², so it stays continuous."""
    cross = np.linalg.norm(np.cross(t, l), axis=-1) * np.linalg.norm(np.cross(t, v), axis=-1)
    return np.maximum(0.0, cross - _dot(t, l) * _dot(t, v))


def shifted(t, n, xi, floor: float = 1e-3):
    """(t + ξ n) / max(‖t + ξ n‖, floor): unit except where the shift nearly
    cancels the tangent (t ≈ −ξ n), where it fades to zero continuously."""
    s = t + xi * n
    return s / np.maximum(np.linalg.norm(s, axis=-1, keepdims=True), floor)


def spread_lobe(k_h, spread):
    """(exponent, weight) of a highlight whose strands' tangents spread by σ
    radians per axis: (k/q, 1/√q), q = 1 + 4kσ² (see the module)."""
    q = 1.0 + 4.0 * k_h * np.square(spread)
    return k_h / q, 1.0 / np.sqrt(q)


def terms(t, n, l, v, look: Appearance | None = None, spread=0.0):
    """(Y_dif, Y_spe1, Y_spe2) without their colours (eq. 9–11), per point.

    t, n, l, v: ... x 3 unit vectors (tangent, outward normal, to light, to eye);
    `spread`: the strands' tangent spread σ there (radians, scalar or per point)."""
    look = look or DEFAULT
    t, n, l, v = (_normalize(np.asarray(a, np.float64)) for a in (t, n, l, v))
    dif = look.k_dif * sin_between(t, l)
    k, weight = spread_lobe(look.k_h, np.asarray(spread, np.float64))
    zero = np.zeros_like(dif)
    spe1 = look.k_spe1 * weight * kk(shifted(t, n, look.xi1), l, v) ** k if look.k_spe1 > 0 else zero
    spe2 = look.k_spe2 * weight * kk(shifted(t, n, -look.xi2), l, v) ** k if look.k_spe2 > 0 else zero
    return dif, spe1, spe2


def colour(t, n, l, v, light_colour, look: Appearance | None = None, spread=0.0):
    """Y of eq. 8, RGB (... x 3): diffuse and secondary in the hair colour, the
    primary in the light's colour, all times the light's colour."""
    look = look or DEFAULT
    dif, spe1, spe2 = terms(t, n, l, v, look, spread)
    hair = np.asarray(look.hair_colour, np.float64)
    light = np.asarray(light_colour, np.float64)
    return ((dif + spe2)[..., None] * hair + spe1[..., None]) * light
