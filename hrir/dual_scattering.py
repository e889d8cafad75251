"""Multiple scattering between strands, after Zinke et al. 2008's dual
scattering (HAIR_SHADING §3.3 and §4.4): what of it the shells carry, in one
home that the numpy path, the native compositor and the node material all read
through the fibre's slice (hrir.fibre.Slice).

Dual scattering splits the light that has crossed other strands into a global
part, what reaches a strand along the light's path through n fibres, and a
local part, what the strands around it scatter back toward the eye.

- **Global**: the light a Poisson count of strands of mean τ passes on forward,
  E[ā_f^n] = exp(−τ (1 − ā_f)), is what the global shadows already give
  (hrir.satf.MapBuilder.through_k; the maps' shares with their per-channel
  powers, hrir.lighting.Appearance.depth_tint). Taken with Zinke's d_f = 1
  there and the forward-scattered light shaded by the strand's own S̄ (not
  N_G's azimuthal average) [choice: back-lit hair measured at 0.87–1.13 of
  Cycles' luminance, bench colour at 1 024 samples].
- **Local**: light that reaches a strand's neighbourhood goes back and forth
  between the strands there before it leaves toward the eye. Over a
  semi-infinite layer of locally parallel strands its albedo is (Zinke eq. 14)

      Ā_b = ā_b ā_f² / (1 − ā_f²) + ā_b³ ā_f² / (1 − ā_f²)³,

  per channel and θ, from the fibre's own forward and backward hemisphere
  albedos (hrir.fibre.Slice.hemisphere_albedos), ā_f clamped to A_MAX as UE5
  and Unity clamp it. It is added to each strand's BCSDF, scaled by Zinke's
  d_b = D_B, as a lobe of its own:

      f_back = d_b Ā_b(θ_o) M_res(θ_i, θ_o) (1 + cos φ) / 2π.

  Its azimuth: the back-scattered light leaves on the light's side, a
  cardioid about φ = 0 that integrates to 1 over φ (Zinke's 1/π over the
  backward half, made smooth so that a moving light draws no terminator);
  its longitudinal lobe the residual's M (variance 4v, untilted) [choice:
  Zinke's σ̄_b² (eq. 17) is ≈ 2–3 v at the node's defaults, its shift Δ̄_b
  (eq. 16) a few degrees: both within the residual's]. So the lobe is the
  residual's term gaining d_b Ā_b (1 + cos φ) per φ node (`with_local`), and
  every path that samples the slice shades it with no code of its own; the
  world's light takes it through the residual's albedo, which gains d_b Ā_b
  (the cardioid's mean over φ is 1).

The effects planner runs it where it changes the hair's light by at least
NEGLIGIBLE (hrir.effects; `change`, against what front-lit hair shows): black
hair passes almost nothing forward, so its Ā_b is ~0 and it is left out, and
says so.
"""

from __future__ import annotations

import collections
import math

import numpy as np

from . import fibre as hrir_fibre

D_B = 0.7  # Zinke's back-scattering density factor d_b, "the constant used in the original paper" (UE5, Unity)
A_MAX = 0.99  # ā_f and ā_b clamped as UE5 and Unity clamp them: Ā_b's series diverges as ā_f → 1
NEGLIGIBLE = 0.01  # the share of the hair's light below which the local term is left out (the 1 %)
KEEP = 16  # slices kept per fibre, as hrir.fibre_cache keeps the single-scattering ones

_SLICES: collections.OrderedDict = collections.OrderedDict()


def back_albedo(forward, backward) -> np.ndarray:
    """Ā_b (Zinke eq. 14) from the hemisphere albedos ā_f, ā_b (any shape,
    element-wise), each clamped to [0, A_MAX] first: finite for any input,
    0 where the strands pass nothing on forward."""
    a_f = np.clip(np.nan_to_num(np.asarray(forward, np.float64)), 0.0, A_MAX)
    a_b = np.clip(np.nan_to_num(np.asarray(backward, np.float64)), 0.0, A_MAX)
    f2 = a_f * a_f
    rest = 1.0 - f2
    return a_b * f2 / rest + a_b**3 * f2 / rest**3


def local_albedo(piece: hrir_fibre.Slice) -> np.ndarray:
    """d_b Ā_b, TABLE_THETA x 3 (RGB) at the slice's θ rows: the local term's albedo."""
    forward, backward = piece.hemisphere_albedos()
    return D_B * back_albedo(forward, backward)


def change(piece: hrir_fibre.Slice) -> float:
    """The most the local term changes the hair's light: its albedo's luminance
    over the fibre's own backward albedo's (light across the strand, θ = 0),
    which is what hair lit from the eye's side shows (the forward half goes
    into the hair). Measured on bench colour's blonde lit from the front, this
    estimate 0.50 against the render's 0.37; it only decides where the term
    is left out."""
    _, backward = piece.hemisphere_albedos()
    own = float(backward[0] @ hrir_fibre.LUMINANCE)
    added = float(local_albedo(piece)[0] @ hrir_fibre.LUMINANCE)
    return added / own if own > 1e-12 else 0.0


def matters(piece: hrir_fibre.Slice) -> bool:
    """Whether the local term changes the hair's light by NEGLIGIBLE or more."""
    return change(piece) >= NEGLIGIBLE


def with_local(piece: hrir_fibre.Slice) -> hrir_fibre.Slice:
    """The slice with the local term in its residual (the module's f_back):
    terms[..., 7:10] gain d_b Ā_b(θ_o) (1 + cos φ) at each φ node, lobes' residual
    albedos d_b Ā_b. The slice itself where the term does not matter."""
    if not matters(piece):
        return piece
    added = local_albedo(piece)  # θ x 3
    phi = np.linspace(0.0, math.pi, hrir_fibre.TABLE_PHI)
    terms = piece.terms.copy()
    terms[..., 7:10] += added[:, None, :] * (1.0 + np.cos(phi))[None, :, None]
    lobes = piece.lobes.copy()
    lobes[:, 7:10] += added
    return hrir_fibre.Slice(piece.fibre, terms, lobes)


def shading_slice(piece: hrir_fibre.Slice) -> hrir_fibre.Slice:
    """with_local(piece), kept per fibre (the shells ask for it on every frame)."""
    key = piece.fibre
    hit = _SLICES.get(key)
    if hit is not None and hit[0] is piece:
        _SLICES.move_to_end(key)
        return hit[1]
    out = with_local(piece)
    _SLICES[key] = (piece, out)
    while len(_SLICES) > KEEP:
        _SLICES.popitem(last=False)
    return out
