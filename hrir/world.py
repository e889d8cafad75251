"""The world's light on the hair (issue 12 §1) [choice: NOTES has lamps only].

The world's radiance L(ω) (a colour, or an equirectangular environment
texture) is projected once per world change onto real spherical harmonics of
degree ≤ 2: nine RGB coefficients. Every lobe of eq. 9–11 depends on a light
direction ω only through its angle to one axis (the tangent for the diffuse
term, the shifted tangent for a highlight), so by the Funk–Hecke theorem its
integral against L is a weighted sum of the coefficients' bands evaluated at
that axis:

    ∫ L(ω) f(a·ω) dω = Σ_l λ_l Σ_m L_lm Y_lm(a),   λ_l = 2π ∫ f(x) P_l(x) dx.

Diffuse (f = sin(t, ω) = √(1 − x²)): λ_0 = π², λ_1 = 0, λ_2 = −π²/8, exactly.
A highlight (f = max(0, sin(t', ω) sin(t', v) − (t'·ω)(t'·v))^k, c = t'·v)
peaks at x = −c with width ~1/√k, so λ_l ≈ 2π √(1 − c²) I(k) P_l(−c), with
I(k) = ∫ cos^k u du ≈ √(2π / (k + ½ + 1/(8k + 4))) (within 0.5 % for k ≥ 1; the whole lobe
within 3 % of brute-force integration for k ≥ 80, 10 % at k = 20; tested).

Why spherical harmonics and not a few extracted lights: nine coefficients are
nine view-layer attributes the material reads without a recompile and no map
slot (the four reflectance channels stay the lamps'); what degree 2 cannot
hold is a sharp sun in the HDRI, whose highlight it spreads (the README says
so). The self-shadow map (eq. 12) attenuates the world light as it attenuates
lamps, and the maps' world atlas carries the rest (hrir.satf: the hair's global
and other objects' shadows over a few world-weighted directions, times the DB
records' mean reflectance, `record_mean`).
Units are Blender's: a world colour C at strength S is radiance C·S in every
direction, so a sun of irradiance E and a world of radiance E/π light a
diffuse surface alike.
"""

from __future__ import annotations

import dataclasses
import hashlib
import math

import numpy as np

from . import lighting

SH_COUNT = 9
DIFFUSE_BANDS = (math.pi**2, 0.0, -(math.pi**2) / 8.0)  # λ_l of sin(t, ω), eq. 9
SH_DEGREE = (0, 1, 1, 1, 2, 2, 2, 2, 2)  # the degree l of each coefficient
_BAND = np.array(SH_DEGREE)


class WorldError(ValueError):
    """A world that cannot be read as light; the message names what and why."""


@dataclasses.dataclass(frozen=True, eq=False)
class World:
    """Radiance as SH coefficients (9 x 3, W m⁻² sr⁻¹ per unit of Blender's strength),
    what it was made from, and why it fell back when it did."""

    sh: np.ndarray
    source: str = "colour"
    note: str = ""

    def __post_init__(self):
        sh = np.asarray(self.sh, np.float64).reshape(SH_COUNT, 3)
        if not np.isfinite(sh).all():
            raise WorldError(f"world {self.source}: its light holds NaN or Inf")
        object.__setattr__(self, "sh", sh)

    @property
    def dark(self) -> bool:
        """No light at all: the planner skips the world term."""
        return not np.any(self.sh)

    def radiance(self, directions) -> np.ndarray:
        """L(ω) as the coefficients give it (..., 3): for tests and the reference."""
        return basis(directions) @ self.sh

    def key(self) -> bytes:
        return hashlib.blake2b(self.sh.tobytes(), digest_size=16).digest()


BLACK = World(np.zeros((SH_COUNT, 3)), "none")


# Y_lm = SH_NORMS[k] × SH_FACTORS[k](x, y, z), in the order (0,0), (1,−1), (1,0), (1,1),
# (2,−2), (2,−1), (2,0), (2,1), (2,2); the material (operators/material.py) reads both,
# native/src/frame.c repeats them (held together by the render and frame tests).
SH_NORMS = (
    0.28209479177387814,
    0.4886025119029199,
    0.4886025119029199,
    0.4886025119029199,
    1.0925484305920792,
    1.0925484305920792,
    0.31539156525252005,
    1.0925484305920792,
    0.5462742152960396,
)
SH_FACTORS = ("1", "y", "z", "x", "xy", "yz", "3zz-1", "xz", "xx-yy")


def basis(directions) -> np.ndarray:
    """The nine real SH functions Y_lm of unit directions (..., 3) -> (..., 9)."""
    d = np.asarray(directions, np.float64)
    x, y, z = d[..., 0], d[..., 1], d[..., 2]
    factors = [np.ones_like(x), y, z, x, x * y, y * z, 3.0 * z * z - 1.0, x * z, x * x - y * y]
    return np.stack([norm * f for norm, f in zip(SH_NORMS, factors, strict=True)], axis=-1)


def bands(world: World, axis) -> np.ndarray:
    """S_l(a) = Σ_m L_lm Y_lm(a) for l = 0, 1, 2 at unit axes (..., 3) -> (3, ..., 3)."""
    y = basis(axis)[..., :, None] * world.sh  # (..., 9, 3)
    return np.stack([y[..., band == _BAND, :].sum(-2) for band in range(3)])


def from_colour(colour, strength: float = 1.0, source: str = "colour", note: str = "") -> World:
    """A uniform world: radiance colour × strength everywhere (L_00 = L · 2√π)."""
    c = np.asarray(colour, np.float64).reshape(3) * float(strength)
    if not (np.isfinite(c).all() and (c >= 0).all()):
        raise WorldError(f"world {source}: colour × strength {tuple(c)} must be finite and not negative")
    sh = np.zeros((SH_COUNT, 3))
    sh[0] = c * 2.0 * math.sqrt(math.pi)
    return World(sh, source, note)


def equirect_directions(height: int, width: int) -> tuple[np.ndarray, np.ndarray]:
    """Unit directions of an equirectangular image's pixel centres (row 0 at the
    top, as images are read) and each pixel's solid angle. Blender's (and
    Cycles') mapping: u = ½ − atan2(y, x) / 2π, v = ½ + asin(z) / π, v up."""
    v = 1.0 - (np.arange(height) + 0.5) / height
    u = (np.arange(width) + 0.5) / width
    elevation = (v - 0.5) * math.pi
    azimuth = (0.5 - u) * 2.0 * math.pi
    ce = np.cos(elevation)[:, None]
    d = np.stack(
        [
            ce * np.cos(azimuth)[None, :],
            ce * np.sin(azimuth)[None, :],
            np.broadcast_to(np.sin(elevation)[:, None], (height, width)),
        ],
        axis=-1,
    )
    solid = (2.0 * math.pi / width) * (math.pi / height) * np.broadcast_to(ce, (height, width))
    return d, solid


def euler_matrix(rotation) -> np.ndarray:
    """Blender's XYZ Euler rotation as a matrix (R = Rz Ry Rx)."""
    ax, ay, az = (float(a) for a in rotation)
    cx, sx, cy, sy, cz, sz = math.cos(ax), math.sin(ax), math.cos(ay), math.sin(ay), math.cos(az), math.sin(az)
    rx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    return rz @ ry @ rx


def from_equirect(pixels, strength: float = 1.0, rotation=None, source: str = "texture") -> World:
    """Project an equirectangular radiance image (H x W x ≥3, linear, row 0 at the
    top) onto the SH basis. `rotation` is the matrix a Mapping node of type
    POINT applies to the lookup vector (the texture at R·ω lights direction ω)."""
    img = np.asarray(pixels, np.float64)
    if img.ndim != 3 or img.shape[2] < 3 or img.shape[0] < 1 or img.shape[1] < 1:
        raise WorldError(f"world {source}: an environment image must be H x W x 3 or more, not {img.shape}")
    img = img[..., :3]
    if not np.isfinite(img).all():
        raise WorldError(f"world {source}: the image holds NaN or Inf pixels")
    img = np.maximum(img, 0.0)  # real HDRIs carry small negative values from their processing: no light
    d, solid = equirect_directions(*img.shape[:2])
    if rotation is not None:  # ω = Rᵀ d: the direction whose lookup vector is d
        d = d @ np.asarray(rotation, np.float64)
    y = basis(d) * solid[..., None]  # H x W x 9
    sh = np.einsum("hwk,hwc->kc", y, img) * float(strength)
    return World(sh, source)


def lobe_integral(k) -> np.ndarray:
    """I(k) = ∫ cos^k u du over (−π/2, π/2), as √(2π / (k + ½ + 1/(8k + 4))) (a
    Stirling series of √π Γ((k+1)/2) / Γ(k/2+1)): the material evaluates the same
    formula (operators/material.py)."""
    k = np.asarray(k, np.float64)
    return np.sqrt(2.0 * math.pi / (k + 0.5 + 1.0 / (8.0 * k + 4.0)))


def diffuse(world: World, tangent) -> np.ndarray:
    """∫ L(ω) sin(t, ω) dω at unit tangents (..., 3) -> (..., 3): eq. 9 under the world."""
    s = bands(world, tangent)
    return DIFFUSE_BANDS[0] * s[0] + DIFFUSE_BANDS[2] * s[2]


def highlight(world: World, shifted, view, k_h) -> np.ndarray:
    """∫ L(ω) KK(t', ω, v)^k dω (eq. 10–11's lobe, without its weight) at unit
    shifted tangents and views (..., 3) -> (..., 3)."""
    c = np.clip(np.einsum("...i,...i->...", shifted, view), -1.0, 1.0)
    s = bands(world, shifted)
    p2 = 0.5 * (3.0 * c * c - 1.0)
    scale = 2.0 * math.pi * np.sqrt(1.0 - c * c) * lobe_integral(k_h)
    return (s[0] - c[..., None] * s[1] + p2[..., None] * s[2]) * scale[..., None]


def colour(world: World, t, n, v, look, spread=0.0) -> np.ndarray:
    """Y of eq. 8 under the world (... x 3): the diffuse term (eq. 9) and both
    highlights (eq. 10–11, their tangents shifted and spread as a lamp's are)
    integrated over every direction of the world's light."""
    t, n, v = (lighting._normalize(np.asarray(a, np.float64)) for a in (t, n, v))
    k, weight = lighting.spread_lobe(look.k_h, np.asarray(spread, np.float64))
    hair = np.asarray(look.hair_colour, np.float64)
    out = look.k_dif * diffuse(world, t) * hair
    for k_spe, xi, tinted in ((look.k_spe1, look.xi1, False), (look.k_spe2, -look.xi2, True)):
        if k_spe <= 0:
            continue
        s = lighting.shifted(t, n, xi)
        r2 = np.einsum("...i,...i->...", s, s)  # KK of a shortened tangent shrinks with |t'|², as lighting.kk
        lobe = highlight(world, lighting._normalize(s), v, k) * (np.power(r2, k) * k_spe * weight)[..., None]
        out = out + (lobe * hair if tinted else lobe)
    return out


def directions(world: World, count: int = 16) -> tuple[np.ndarray, np.ndarray]:
    """`count` directions spread evenly over the sphere (a Fibonacci lattice) and
    weights summing to 1 by the world's luminance there: where the world's light
    comes from, for its shadows (MapBuilder.world_visibility)."""
    k = np.arange(count) + 0.5
    z = 1.0 - 2.0 * k / count
    phi = k * math.pi * (3.0 - math.sqrt(5.0))
    r = np.sqrt(np.maximum(0.0, 1.0 - z * z))
    dirs = np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=1)
    lum = np.maximum(world.radiance(dirs) @ np.array([0.2126, 0.7152, 0.0722]), 0.0)
    weights = lum / lum.sum() if lum.sum() > 0 else np.full(count, 1.0 / count)
    return dirs, weights
