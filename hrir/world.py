"""The world's light on the hair (issue 12 §1) [choice: NOTES has lamps only].

The world's radiance L(ω) (a colour, or an equirectangular environment
texture) is projected once per world change onto real spherical harmonics of
degree ≤ 2: nine RGB coefficients. What reaches the fibre is gathered as a
cylinder along the tangent gathers it: ∫ L(ω) sin(t, ω) dω, by the
Funk–Hecke theorem a weighted sum of the coefficients' bands at t,

    ∫ L(ω) f(t·ω) dω = Σ_l λ_l Σ_m L_lm Y_lm(t),   λ_l = 2π ∫ f(x) P_l(x) dx,

with f = sin(t, ω) = √(1 − x²): λ_0 = π², λ_1 = 0, λ_2 = −π²/8, exactly, and
a cosine lobe about an axis, max(0, a·ω): π, 2π/3, π/4. The fibre turns them
into light toward the eye lobe by lobe (`colour`).

Why spherical harmonics and not a few extracted lights: nine coefficients are
nine view-layer attributes the material reads without a recompile and no map
slot (the four reflectance channels stay the lamps'); what degree 2 cannot
hold is a sharp sun in the HDRI (the README says so). The self-shadow map
(eq. 12) attenuates the world light as it attenuates lamps, and the maps'
world atlas carries the rest (hrir.satf: the hair's global and other objects'
shadows over a few world-weighted directions, the share of its light that
reaches each texel, as the lamps' reflectance maps hold theirs).
Units are Blender's: a world colour C at strength S is radiance C·S in every
direction, so a sun of irradiance E and a world of radiance E/π light a
diffuse surface alike.
"""

from __future__ import annotations

import dataclasses
import hashlib
import math

import numpy as np

from . import fibre, lighting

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
# (2,−2), (2,−1), (2,0), (2,1), (2,2); the material (operators/adapters/material.py) reads both,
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


def checked_strength(strength, source: str) -> float:
    """A Background's strength, finite and not negative, or a WorldError naming
    it: the one check of every world source (a negative strength on an
    environment texture made negative light and black hair, with no word)."""
    s = float(strength)
    if not (math.isfinite(s) and s >= 0.0):
        raise WorldError(f"world {source}: the Background strength {s:g} must be finite and not negative")
    return s


def from_colour(colour, strength: float = 1.0, source: str = "colour", note: str = "") -> World:
    """A uniform world: radiance colour × strength everywhere (L_00 = L · 2√π)."""
    c = np.asarray(colour, np.float64).reshape(3) * checked_strength(strength, source)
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
    strength = checked_strength(strength, source)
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
    sh = np.einsum("hwk,hwc->kc", y, img) * strength
    return World(sh, source)


def diffuse(world: World, tangent) -> np.ndarray:
    """∫ L(ω) sin(t, ω) dω at unit tangents (..., 3) -> (..., 3): the world's light
    as a cylinder along t gathers it (Funk–Hecke with DIFFUSE_BANDS)."""
    s = bands(world, tangent)
    return DIFFUSE_BANDS[0] * s[0] + DIFFUSE_BANDS[2] * s[2]


GATHER_BANDS = (math.pi, 2.0 * math.pi / 3.0, math.pi / 4.0)  # λ_l of max(0, a·ω): a cosine lobe about a
DIRECTIONAL_ERROR = 0.22  # what `colour` is measured within on a smooth HDRI (tests/test_world.py): ±22 %


def gathered(world: World, axis) -> np.ndarray:
    """The world's radiance averaged over the hemisphere about unit axes with a
    cosine weight, (Σ_l λ_l S_l(a)) / π (..., 3): L itself for a uniform world."""
    s = bands(world, axis)
    return (GATHER_BANDS[0] * s[0] + GATHER_BANDS[1] * s[1] + GATHER_BANDS[2] * s[2]) / math.pi


def colour(world: World, t, v, piece) -> np.ndarray:
    """The world's light leaving the fibre toward v (... x 3): each lobe's
    directional albedo at θ_o (hrir.fibre.Slice.lobes, ∫ N̄_p dφ) times the
    world's light where the lobe gathers it: R and TRT about the mirror
    direction v − 2(v·t)t (their lobes' centres, φ ≈ 0), TT about −v (φ ≈ π),
    each as a cosine-weighted mean (`gathered`), the residual (N = 1/2π) as a
    cylinder along t gathers it, diffuse(world, t) / π².

    Exact for a uniform world (the white furnace: a white fibre in a world of
    radiance 1 gives 1). For a directional world it keeps where each lobe's
    light comes from and drops its exact shape (measured within ±22 % on a
    degree-2 field against brute force, tests/test_world.py; gathering every
    lobe's light about the tangent alone was ±45 %); a sharp sun in the HDRI is spread
    as degree 2 spreads it (the README says so)."""
    t, v = (lighting._normalize(np.asarray(a, np.float64)) for a in (t, v))
    sin_o = np.einsum("...i,...i->...", v, t)
    lb = fibre.sample_albedo(piece.lobes, sin_o)
    mirror = v - 2.0 * sin_o[..., None] * t
    front, back = gathered(world, mirror), gathered(world, -v)
    residual = diffuse(world, t) / (math.pi**2)
    return (lb[..., 0:1] + lb[..., 4:7]) * front + lb[..., 1:4] * back + lb[..., 7:10] * residual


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
