"""The hair fibre model, in one home: Cycles' Principled Hair BSDF (Chiang et al.
2016, `bsdf_principled_hair_chiang.h`) in the far field, as the shells need it
(`../shared/paper/HAIR_SHADING.md` §1, cited there by its sources).

What a shell texel sees is many strands, each crossed at every offset h in
[−1, 1], so the BCSDF it shades with is Cycles' S averaged over h (§1.5):

    S̄_c = Σ_{p=R,TT,TRT} M_p(θ_i, θ_o) N̄_p,c(φ, θ_o) + M_res(θ_i, θ_o) Ā_res,c(θ_o) / 2π,
    N̄_p,c = ½ ∫ A_p,c(h, θ_o) N_p(φ; h, θ_o) dh,       Ā_res,c = ½ ∫ A_res,c(h, θ_o) dh,

with Cycles' parametrization exactly: roughness → variance v (§1.3; R from
(1 − Coat)·β, TT v/4, TRT 4v, residual 4v), radial roughness → logistic scale
s (§1.4), the cuticle tilt on θ_o per lobe (R +2α, TT −α, TRT −4α, Offset α as
the node has it), the exact dielectric Fresnel of cos θ_o cos γ_o and the
absorption along the refracted path, T = exp(−σ_a 2 cos γ_t / cos θ_t) (§1.2).
Units are Cycles': a sun of irradiance E gives L = S̄·E (no cos θ_i, no 1/π),
and a white fibre (σ_a = 0) under a uniform world of radiance 1 gives 1
(tests/test_fibre.py: the white furnace).

The h-integrals are the only costly part, and they depend on (φ, |sin θ_o|,
e^{−σ_a}) for a given (η, β_N): they are baked into one small table
(`azimuthal_table`: the layout below, natively by native/src/fibre.c, here in
numpy as the oracle the native bake is held to), from which a material's own
2-D slice (its three channels' absorption, `Slice`) is taken on the CPU; the
node material, the native compositor and the numpy compositor sample that
same slice bilinearly. M_p is analytic everywhere (Cycles' own formula, its
truncated I0 series included), so no lobe's sharpness is limited by a table.

Table values are the far field averaged over each φ bin, computed from the
logistic's CDF (exact for any s): at a radial roughness of 0.001 the logistic
is far narrower than a bin, and a point sample would miss it; the bin average
keeps every lobe's energy (Σ bins = ∫ N̄ dφ), which is what the furnace tests.
"""

from __future__ import annotations

import dataclasses
import hashlib
import math

import numpy as np

TABLE_THETA = 32  # |sin θ_o| nodes on [0, 1]
TABLE_U = 32  # u = e^{−σ_a} nodes on [0, 1]
TABLE_PHI = 128  # φ nodes on [0, π] (N̄ is even in φ, §1.5)
H_NODES = 512  # midpoints in γ_o = asin h over (−π/2, π/2): dh = cos γ dγ, no end singularity
TABLE_CHANNELS = ("R", "TT", "TRT", "residual")  # N̄_R, N̄_TT, N̄_TRT, Ā_res
TABLE_VERSION = 1  # bumped when the definition changes (the cache key holds it)

MIN_ROUGHNESS = 0.001  # Cycles clamps roughness and radial roughness to [0.001, 1]
LUMINANCE = np.array([0.2126, 0.7152, 0.0722])  # Rec. 709, Cycles' default scene-linear space


def _clip01(x):
    return np.minimum(np.maximum(x, MIN_ROUGHNESS), 1.0)


def variance(beta) -> np.ndarray:
    """Cycles' roughness → longitudinal variance v = (0.726β + 0.812β² + 3.7β²⁰)²
    (HAIR_SHADING §1.3), β clamped to [0.001, 1] first."""
    b = _clip01(np.asarray(beta, np.float64))
    return np.square(0.726 * b + 0.812 * b * b + 3.7 * b**20)


def logistic_scale(beta_n) -> np.ndarray:
    """Cycles' radial roughness → logistic scale s = √(π/8)(0.265β + 1.194β² + 5.372β²²)
    (HAIR_SHADING §1.4), β clamped to [0.001, 1] first."""
    b = _clip01(np.asarray(beta_n, np.float64))
    return math.sqrt(math.pi / 8.0) * (0.265 * b + 1.194 * b * b + 5.372 * b**22)


def _albedo_scale(beta_n):
    """P(β_N) of the direct colouring's inversion (HAIR_SHADING §1.7, Cycles' Horner form)."""
    x = np.asarray(beta_n, np.float64)
    return ((((0.245 * x + 5.574) * x - 10.73) * x + 2.532) * x - 0.215) * x + 5.969


def absorption_from_colour(colour, beta_n) -> np.ndarray:
    """Direct colouring: σ_a = (ln C / P(β_N))² per channel (Cycles'
    `sigma_from_reflectance`, the code form: the whole ratio squared). A channel
    of 0 (ln 0 = −∞ in Cycles, σ_a = ∞) is taken at 1e-20 (σ_a ≈ 60 /
    P², T ≈ 0 as in Cycles, but finite)."""
    c = np.maximum(np.asarray(colour, np.float64), 1e-20)
    return np.square(np.log(c) / _albedo_scale(beta_n))


EUMELANIN = (0.506, 0.841, 1.653)
PHEOMELANIN = (0.343, 0.733, 1.924)


def absorption_from_melanin(melanin, redness, tint, beta_n, random_factor=1.0) -> np.ndarray:
    """Melanin concentration (Cycles' svm closure): m' = Melanin × the random
    colour factor, m = −ln(max(1 − m', 10⁻⁴)), eumelanin m(1 − Redness),
    pheomelanin m·Redness, plus the Tint's direct colouring (white adds 0)."""
    m = np.asarray(melanin, np.float64) * random_factor
    m = -np.log(np.maximum(1.0 - m, 1e-4))
    r = np.asarray(redness, np.float64)
    sigma = (m * (1.0 - r))[..., None] * EUMELANIN + (m * r)[..., None] * PHEOMELANIN
    return sigma + absorption_from_colour(tint, beta_n)


DEFAULT_COLOUR = (0.017513, 0.005763, 0.002059)  # a new Principled Hair node's Color (HAIR_SHADING §1.8)


@dataclasses.dataclass(frozen=True)
class Fibre:
    """One fibre's optical parameters as Cycles' Chiang closure holds them
    (after its svm node: the parametrization already mapped to σ_a, the random
    factors applied). Angles in radians."""

    sigma_a: tuple = tuple(float(x) for x in absorption_from_colour(DEFAULT_COLOUR, 0.3))  # a new node's
    roughness: float = 0.3
    radial_roughness: float = 0.3
    coat: float = 0.0
    ior: float = 1.55
    offset: float = math.radians(2.0)

    def __post_init__(self):
        sigma = np.asarray(self.sigma_a, np.float64)
        if sigma.shape != (3,) or not np.all(np.isfinite(sigma)) or np.any(sigma < 0):
            raise ValueError(f"sigma_a = {self.sigma_a} must be three finite values >= 0")
        object.__setattr__(self, "sigma_a", tuple(float(x) for x in sigma))  # hashable, whatever was given
        for name in ("roughness", "radial_roughness", "coat", "ior", "offset"):
            if not math.isfinite(getattr(self, name)):
                raise ValueError(f"{name} = {getattr(self, name)} must be finite")
        if self.ior < 1.0:
            raise ValueError(f"ior = {self.ior} must be >= 1 (Cycles' hair has no IOR below 1)")
        if abs(self.offset) > math.pi / 2 + 1e-9:
            raise ValueError(f"offset = {self.offset} rad must be within ±90°")

    @property
    def lobe_variances(self) -> tuple[float, float, float, float]:
        """(v_R, v_TT, v_TRT, v_res): R from the coat-scaled roughness (Cycles'
        m0_roughness = clamp((1 − Coat)·β)), the others v/4, 4v, 4v (§1.3)."""
        beta = min(max(self.roughness, MIN_ROUGHNESS), 1.0)
        v = float(variance(beta))
        coat = min(max(self.coat, 0.0), 1.0)
        return float(variance((1.0 - coat) * beta)), 0.25 * v, 4.0 * v, 4.0 * v

    @property
    def scale(self) -> float:
        return float(logistic_scale(self.radial_roughness))

    def table_key(self) -> bytes:
        """What the azimuthal table depends on: (η, β_N) and the layout."""
        beta_n = min(max(self.radial_roughness, MIN_ROUGHNESS), 1.0)
        layout = (TABLE_VERSION, TABLE_THETA, TABLE_U, TABLE_PHI, H_NODES)
        return hashlib.sha256(np.array([float(self.ior), beta_n, *layout], np.float64).tobytes()).digest()


DEFAULT = Fibre()


# --- longitudinal M_p: Cycles' formula, analytic ---------------------------------------------


def bessel_i0(x) -> np.ndarray:
    """Cycles' I0: the power series Σ (x²/4)^k / (k!)² to k = 9 (its loop's
    length, and its truncation: 2 % low at x = 12, where the log form takes over)."""
    y = np.square(np.asarray(x, np.float64)) * 0.25
    total = np.ones_like(y)
    term = np.ones_like(y)
    for k in range(1, 10):
        term = term * y / (k * k)
        total = total + term
    return total


def log_bessel_i0(x) -> np.ndarray:
    """Cycles' ln I0: x + ½(1/(8x) − ln 2π − ln x) above 12, else ln of the series."""
    x = np.asarray(x, np.float64)
    big = x > 12.0
    safe = np.where(big, x, 1.0)
    asymptotic = safe + 0.5 * (1.0 / (8.0 * safe) - math.log(2.0 * math.pi) - np.log(safe))
    return np.where(big, asymptotic, np.log(bessel_i0(np.where(big, 0.0, x))))


def normalizer(v) -> np.ndarray:
    """c(v) = −ln(2v sinh(1/v)) without overflow at small v: −1/v − ln v − ln(1 − e^{−2/v})."""
    v = np.asarray(v, np.float64)
    return -1.0 / v - np.log(v) - np.log1p(-np.exp(-2.0 / v))


def longitudinal(sin_i, cos_i, sin_o, cos_o, v) -> np.ndarray:
    """d'Eon's M(θ_i, θ_o; v) = exp(ln I0(cosθ_i cosθ_o / v) − sinθ_i sinθ_o / v + c(v)),
    cosθ_o the tilted one's absolute value, ln I0 Cycles' (`log_bessel_i0`).
    Cycles takes the same form for v ≤ 0.1 with ln 2 written 0.6931 and the
    e^{−2/v} < 2·10⁻⁹ dropped, and I0/(2v sinh(1/v)) directly above (the same
    value): so this is Cycles' M within 5·10⁻⁵ relative. native/src/fibre.c
    (`satf_fibre_longitudinal`) and the node material repeat it."""
    return np.exp(log_bessel_i0(cos_i * cos_o / v) - sin_i * sin_o / v + normalizer(v))


def tilted(sin_o, cos_o, offset: float):
    """((sinθ', |cosθ'|) for R, TT, TRT): Cycles' `hair_alpha_angles` with its
    closure's α = −Offset: R at θ_o + 2·Offset, TT θ_o − Offset, TRT θ_o − 4·Offset."""
    a = -float(offset)
    s1, c1 = math.sin(a), math.cos(a)
    s2, c2 = 2.0 * s1 * c1, c1 * c1 - s1 * s1
    s4, c4 = 2.0 * s2 * c2, c2 * c2 - s2 * s2
    return (
        (sin_o * c2 - cos_o * s2, np.abs(cos_o * c2 + sin_o * s2)),
        (sin_o * c1 + cos_o * s1, np.abs(cos_o * c1 - sin_o * s1)),
        (sin_o * c4 + cos_o * s4, np.abs(cos_o * c4 - sin_o * s4)),
    )


def lobes_m(fibre: Fibre, sin_i, sin_o, spread=0.0) -> np.ndarray:
    """(M_R, M_TT, M_TRT, M_res) at sinθ_i, sinθ_o (... -> ... x 4); each lobe's
    variance widened by the strands' tangent spread σ to v + 4σ² (hrir.lighting)."""
    sin_i = np.clip(np.asarray(sin_i, np.float64), -1.0, 1.0)
    sin_o = np.clip(np.asarray(sin_o, np.float64), -1.0, 1.0)
    cos_i, cos_o = np.sqrt(1.0 - sin_i * sin_i), np.sqrt(1.0 - sin_o * sin_o)
    widen = 4.0 * np.square(np.asarray(spread, np.float64))
    variances = [v + widen for v in fibre.lobe_variances]
    lobes = zip(tilted(sin_o, cos_o, fibre.offset), variances[:3], strict=True)
    out = [longitudinal(sin_i, cos_i, s, c, v) for (s, c), v in lobes]
    out.append(longitudinal(sin_i, cos_i, sin_o, cos_o, variances[3]))
    return np.stack(out, axis=-1)


# --- azimuthal: the h-averaged table --------------------------------------------------------


def fresnel(cos_i, eta: float) -> np.ndarray:
    """The unpolarised dielectric Fresnel reflectance (Cycles' fresnel_dielectric_cos)."""
    c = np.abs(np.asarray(cos_i, np.float64))
    g2 = eta * eta - 1.0 + c * c
    g = np.sqrt(np.maximum(g2, 0.0))
    a = (g - c) / np.maximum(g + c, 1e-300)
    b = (c * (g + c) - 1.0) / np.maximum(c * (g - c) + 1.0, 1e-300)
    return np.where(g2 > 0.0, 0.5 * a * a * (1.0 + b * b), 1.0)


def _geometry(sin_o, eta: float, n_h: int):
    """Per (θ_o, h node): γ_o, γ_t, the Fresnel f, the path exponent 2cosγ_t/cosθ_t and the h weight."""
    gamma_o = (np.arange(n_h) + 0.5) * (math.pi / n_h) - 0.5 * math.pi
    h = np.sin(gamma_o)
    weight = 0.5 * np.cos(gamma_o) * (math.pi / n_h)  # ½ dh = ½ cos γ dγ
    sin_o = np.asarray(sin_o, np.float64)[:, None]
    cos_o = np.sqrt(np.maximum(1.0 - sin_o * sin_o, 0.0))
    sin_t = sin_o / eta
    cos_t = np.sqrt(np.maximum(1.0 - sin_t * sin_t, 0.0))
    sin_gt = np.clip(h * cos_o / np.sqrt(np.maximum(eta * eta - sin_o * sin_o, 1e-300)), -1.0, 1.0)
    gamma_t = np.arcsin(sin_gt)
    f = fresnel(cos_o * np.cos(gamma_o), eta)
    path = 2.0 * np.sqrt(1.0 - sin_gt * sin_gt) / np.maximum(cos_t, 1e-300)
    return np.broadcast_to(gamma_o, gamma_t.shape), gamma_t, f, path, weight


def attenuations(f, transmittance) -> np.ndarray:
    """(A_R, A_TT, A_TRT, A_res) from the Fresnel f and transmittance T (§1.2):
    f, (1−f)²T, (1−f)²T²f and A_TRT·Tf/(1 − Tf), the TRRT+ series."""
    tt = np.square(1.0 - f) * transmittance
    trt = tt * transmittance * f
    tf = transmittance * f
    res = trt * tf / np.maximum(1.0 - tf, 1e-300)
    return np.stack(np.broadcast_arrays(f, tt, trt, res), axis=-1)


def _wrapped_cdf(x, s: float) -> np.ndarray:
    """The cumulative of Cycles' trimmed logistic repeated every 2π (rises by 1 a period)."""
    k = np.floor((x + math.pi) / (2.0 * math.pi))
    y = x - 2.0 * math.pi * k
    lo = 1.0 / (1.0 + math.exp(math.pi / s)) if math.pi / s < 700 else 0.0
    cdf = 1.0 / (1.0 + np.exp(np.minimum(-y / s, 700.0)))
    return k + (cdf - lo) / (1.0 - 2.0 * lo)


TABLE_SIZES = (TABLE_THETA, TABLE_U, TABLE_PHI, H_NODES)


def table_axes(sizes=TABLE_SIZES):
    """(|sinθ_o| nodes, u nodes, φ nodes) of the azimuthal table."""
    return (
        np.linspace(0.0, 1.0, sizes[0]),
        np.linspace(0.0, 1.0, sizes[1]),
        np.linspace(0.0, math.pi, sizes[2]),
    )


def azimuthal_table(ior: float, radial_roughness: float, sizes=TABLE_SIZES) -> np.ndarray:
    """The table of (η, β_N): TABLE_THETA x TABLE_U x TABLE_PHI x 4, float64:
    N̄_R, N̄_TT, N̄_TRT (each averaged over its φ bin, width π/(TABLE_PHI − 1),
    centred on the node) and Ā_res, at |sinθ_o|, u = e^{−σ_a} and φ, over
    H_NODES midpoints in γ_o (`sizes` gives other counts, in that order).
    The numpy oracle of native/src/fibre.c (`satf_fibre_bake`)."""
    if not (math.isfinite(ior) and ior >= 1.0):
        raise ValueError(f"the IOR {ior} must be finite and >= 1")
    if not math.isfinite(radial_roughness):
        raise ValueError(f"the radial roughness {radial_roughness} must be finite")
    n_theta, n_u, n_phi, n_h = (int(x) for x in sizes)
    s = float(logistic_scale(radial_roughness))
    sin_o, u, phi = table_axes(sizes)
    gamma_o, gamma_t, f, path, weight = _geometry(sin_o, float(ior), n_h)
    half = 0.5 * math.pi / (n_phi - 1)
    out = np.zeros((n_theta, n_u, n_phi, 4))
    # T = u^path per (θ, h, u): 0^0 is 1 (no path, no absorption)
    with np.errstate(divide="ignore"):
        log_u = np.log(u)
    transmittance = np.exp(np.where(u > 0, path[..., None] * log_u, -np.inf))
    a = attenuations(f[..., None], transmittance)  # θ x h x u x 4
    for p in range(3):
        centre = 2.0 * p * gamma_t - 2.0 * gamma_o + p * math.pi  # θ x h
        x = phi[None, None, :] - centre[..., None]
        n = (_wrapped_cdf(x + half, s) - _wrapped_cdf(x - half, s)) / (2.0 * half)  # θ x h x φ
        out[..., p] = np.einsum("th,thu,thf->tuf", np.broadcast_to(weight, centre.shape), a[..., p], n)
    out[..., 3] = np.einsum("h,thu->tu", weight, a[..., 3])[..., None]
    return out


# --- a material's slice ------------------------------------------------------------------------

SLICE_CHANNELS = 10  # N̄_R, N̄_TT (RGB), N̄_TRT (RGB), Ā_res (RGB)


def _lerp_u(table, u):
    """The table at u (per channel c: θ x φ x 4) by linear interpolation in u."""
    x = np.clip(u, 0.0, 1.0) * (TABLE_U - 1)
    i = min(int(x), TABLE_U - 2)
    w = x - i
    return table[:, i] * (1.0 - w) + table[:, i + 1] * w


@dataclasses.dataclass(frozen=True, eq=False)
class Slice:
    """A material's azimuthal terms and albedos, what every shading path samples.

    `terms`: TABLE_THETA x TABLE_PHI x 10 (N̄_R, N̄_TT RGB, N̄_TRT RGB, Ā_res RGB)
    over (|sinθ_o|, φ); `lobes`: TABLE_THETA x 10, each lobe's directional
    albedo in the same order (∫ N̄_p dφ over (−π, π], and Ā_res: each M_p
    integrates to 1 against cosθ_i, d'Eon's normalization), which the world's
    light uses (hrir.world.colour); `albedo` their sum per channel (∫ S̄ dω_i)."""

    fibre: Fibre
    terms: np.ndarray
    lobes: np.ndarray

    @property
    def albedo(self) -> np.ndarray:
        lb = self.lobes
        return lb[:, 0:1] + lb[:, 1:4] + lb[:, 4:7] + lb[:, 7:10]

    def hemisphere_albedos(self) -> tuple[np.ndarray, np.ndarray]:
        """(ā_f, ā_b), each TABLE_THETA x 3 (RGB) at the θ rows: the share of
        light crossing a strand that it scatters into the forward half of the
        azimuths, |φ| > π/2, and into the backward half (Zinke et al. 2008's
        forward and backward scattering attenuations; HAIR_SHADING §3.3): the
        R, TT and TRT terms integrated over each half (trapezoids on the φ
        nodes, the node at π/2 split between them), the residual's isotropic
        half to each. ā_f + ā_b is the directional albedo."""
        t = self.terms
        w = np.full(TABLE_PHI, math.pi / (TABLE_PHI - 1))
        w[[0, -1]] *= 0.5
        nodes = np.arange(TABLE_PHI) - (TABLE_PHI - 1) / 2
        forward = np.where(nodes > 0, w, np.where(nodes == 0, 0.5 * w, 0.0))
        halves = []
        for half in (forward, w - forward):
            lobe = 2.0 * np.einsum("tfk,f->tk", t[..., :7], half)  # ∫ over both sides of φ = 0
            halves.append(lobe[:, 0:1] + lobe[:, 1:4] + lobe[:, 4:7] + 0.5 * self.lobes[:, 7:10])
        return halves[0], halves[1]

    @property
    def forward_albedo(self) -> np.ndarray:
        """ā_f (RGB) of light across the strand (θ = 0, hemisphere_albedos' first
        row), what the global shadows pass on (hrir.satf.MapBuilder.through_k)."""
        return self.hemisphere_albedos()[0][0]

    def packed(self) -> np.ndarray:
        """One float32 RGBA image, height 3·TABLE_THETA + 1, width TABLE_PHI,
        rows bottom to top as Blender's images: tile R (RGB Ā_res, A N̄_R),
        tile TT (RGB N̄_TT, A 1), tile TRT (RGB N̄_TRT, A 1), rows |sinθ_o| on
        its nodes, columns φ on its nodes; and a last row holding the lobes'
        albedos at x = |sinθ_o| in three runs of TABLE_THETA texels (R's in A
        and the residual's in RGB, TT's RGB, TRT's RGB). The node material
        samples it (operators/adapters/material.py) at the texel centres."""
        t, lb, n = self.terms, self.lobes, TABLE_THETA
        img = np.zeros((3 * n + 1, TABLE_PHI, 4), np.float32)
        img[:n, :, 0:3] = t[..., 7:10]
        img[:n, :, 3] = t[..., 0]
        img[n : 2 * n, :, 0:3] = t[..., 1:4]
        img[2 * n : 3 * n, :, 0:3] = t[..., 4:7]
        img[n : 3 * n, :, 3] = 1.0
        last = img[3 * n]
        last[:, 3] = 1.0
        last[:n, 0:3], last[:n, 3] = lb[:, 7:10], lb[:, 0]
        last[n : 2 * n, 0:3] = lb[:, 1:4]
        last[2 * n : 3 * n, 0:3] = lb[:, 4:7]
        return img


def material_slice(fibre: Fibre, table: np.ndarray | None = None) -> Slice:
    """`fibre`'s slice of its (η, β_N) table (baked here when not given)."""
    if table is None:
        table = azimuthal_table(fibre.ior, fibre.radial_roughness)
    u = np.exp(-np.asarray(fibre.sigma_a, np.float64))
    per = [_lerp_u(table, uc) for uc in u]  # 3 x (θ x φ x 4)
    terms = np.zeros((TABLE_THETA, TABLE_PHI, SLICE_CHANNELS))
    terms[..., 0] = per[0][..., 0]  # N̄_R does not depend on σ_a
    for c in range(3):
        terms[..., 1 + c] = per[c][..., 1]
        terms[..., 4 + c] = per[c][..., 2]
        terms[..., 7 + c] = per[c][..., 3]
    dphi = math.pi / (TABLE_PHI - 1)
    w = np.full(TABLE_PHI, dphi)
    w[[0, -1]] *= 0.5
    lobes = np.empty((TABLE_THETA, SLICE_CHANNELS))
    lobes[:, :7] = 2.0 * np.einsum("tfk,f->tk", terms[..., :7], w)  # ∫ over (−π, π]: twice [0, π]
    lobes[:, 7:] = terms[:, 0, 7:]
    return Slice(fibre, terms, lobes)


def sample_terms(terms: np.ndarray, sin_o, cos_phi) -> np.ndarray:
    """Bilinear look-up of a slice's terms at |sinθ_o| and φ = acos(cos φ) (... -> ... x 10)."""
    x = np.clip(np.abs(np.asarray(sin_o, np.float64)), 0.0, 1.0) * (TABLE_THETA - 1)
    y = np.arccos(np.clip(np.asarray(cos_phi, np.float64), -1.0, 1.0)) * ((TABLE_PHI - 1) / math.pi)
    i = np.minimum(x.astype(int), TABLE_THETA - 2)
    j = np.minimum(y.astype(int), TABLE_PHI - 2)
    fx, fy = (x - i)[..., None], (y - j)[..., None]
    top = terms[i, j] * (1 - fy) + terms[i, j + 1] * fy
    bottom = terms[i + 1, j] * (1 - fy) + terms[i + 1, j + 1] * fy
    return top * (1 - fx) + bottom * fx


def sample_albedo(albedo: np.ndarray, sin_o) -> np.ndarray:
    """Linear look-up of a slice's albedo (or its lobes') at |sinθ_o| (... -> ... x channels)."""
    x = np.clip(np.abs(np.asarray(sin_o, np.float64)), 0.0, 1.0) * (TABLE_THETA - 1)
    i = np.minimum(x.astype(int), TABLE_THETA - 2)
    f = (x - i)[..., None]
    return albedo[i] * (1 - f) + albedo[i + 1] * f


def angles(t, l, v):
    """(sinθ_i, sinθ_o, cos φ) of unit light and view directions about unit
    tangents t (§1.1): φ between their projections across the fibre (1 where
    either runs along it)."""
    sin_i = np.clip(np.einsum("...i,...i->...", l, t), -1.0, 1.0)
    sin_o = np.clip(np.einsum("...i,...i->...", v, t), -1.0, 1.0)
    lp = l - sin_i[..., None] * t
    vp = v - sin_o[..., None] * t
    norm = np.linalg.norm(lp, axis=-1) * np.linalg.norm(vp, axis=-1)
    dot = np.einsum("...i,...i->...", lp, vp)
    cos_phi = np.where(norm > 1e-12, dot / np.where(norm > 1e-12, norm, 1.0), 1.0)
    return sin_i, sin_o, np.clip(cos_phi, -1.0, 1.0)


def bcsdf(piece: Slice, t, l, v, spread=0.0) -> np.ndarray:
    """S̄ (... x 3, RGB) at unit tangents, light and view directions: the
    slice's terms times the analytic M_p (the module's equation), the lobes
    widened by a tangent spread σ (radians, scalar or per point)."""
    sin_i, sin_o, cos_phi = angles(t, l, v)
    m = lobes_m(piece.fibre, sin_i, sin_o, spread)
    n = sample_terms(piece.terms, sin_o, cos_phi)
    return (
        m[..., 0:1] * n[..., 0:1]
        + m[..., 1:2] * n[..., 1:4]
        + m[..., 2:3] * n[..., 4:7]
        + m[..., 3:4] * n[..., 7:10] * (1.0 / (2.0 * math.pi))
    )


# --- the Principled Hair node's inputs ---------------------------------------------------------

PARAMETRIZATIONS = ("COLOR", "MELANIN", "ABSORPTION")


def _number(values: dict, name: str, notes: list, low=None, high=None, default=None) -> float:
    """values[name] as a finite float within [low, high]; what was taken instead said in `notes`."""
    x = values.get(name, default)
    try:
        x = float(x)
    except (TypeError, ValueError):
        notes.append(f"{name} = {x!r} is not a number: {default} is taken")
        return float(default)
    if not math.isfinite(x):
        notes.append(f"{name} = {x} is not finite: {default} is taken")
        return float(default)
    if low is not None and x < low:
        notes.append(f"{name} = {x:g} is below {low:g}, which Cycles does not take: {low:g} is taken")
        return float(low)
    if high is not None and x > high:
        notes.append(f"{name} = {x:g} is above {high:g}, which Cycles does not take: {high:g} is taken")
        return float(high)
    return x


def _colour(values: dict, name: str, notes: list, default, low=0.0) -> np.ndarray:
    raw = values.get(name, default)
    try:
        c = np.asarray(raw, np.float64).reshape(-1)[:3]
    except (TypeError, ValueError):
        c = np.zeros(0)
    if c.shape != (3,):
        notes.append(f"{name} = {raw!r} is not an RGB colour: {tuple(default)} is taken")
        return np.asarray(default, np.float64)
    if not np.all(np.isfinite(c)):
        notes.append(f"{name} holds NaN or Inf: {tuple(default)} is taken")
        return np.asarray(default, np.float64)
    if np.any(c < low):
        notes.append(f"{name} has a channel below {low:g}: it is taken at {low:g}")
        c = np.maximum(c, low)
    return c


NODE_DEFAULTS = {  # a new Principled Hair BSDF node's values in Blender 5.x (HAIR_SHADING §1.8)
    "Color": DEFAULT_COLOUR,
    "Melanin": 0.8,
    "Melanin Redness": 1.0,
    "Tint": (1.0, 1.0, 1.0),
    "Absorption Coefficient": (0.245531, 0.52, 1.365),
    "Roughness": 0.3,
    "Radial Roughness": 0.3,
    "Coat": 0.0,
    "IOR": 1.55,
    "Offset": math.radians(2.0),
    "Random Color": 0.0,
    "Random Roughness": 0.0,
    "Random": 0.0,
}


def from_node(values: dict, parametrization: str = "COLOR", random: float = 0.5) -> tuple[Fibre, list[str]]:
    """The Fibre Cycles' svm node makes of a Principled Hair's inputs (`values`,
    by the node's input names; missing ones at NODE_DEFAULTS) for a strand whose
    random number is `random` (the curve attribute "Random", hrir.curve_hash;
    0.5 gives the factors' centre, 1): Random Roughness scales Roughness and
    Radial Roughness by 1 + 2(ξ − ½)k, Random Color the Melanin by
    1 + 2(ξ − ½)clamp(k, 0, 1), then the parametrization's absorption (§1.7).
    Returns (fibre, notes): every value taken other than as typed is named."""
    notes: list[str] = []
    if parametrization not in PARAMETRIZATIONS:
        notes.append(f"parametrization {parametrization!r} is unknown: Direct Coloring is taken")
        parametrization = "COLOR"
    d = NODE_DEFAULTS
    xi = _number({"Random": random}, "Random", notes, 0.0, 1.0, 0.5)
    k_r = _number(values, "Random Roughness", notes, 0.0, 1.0, d["Random Roughness"])
    factor = 1.0 + 2.0 * (xi - 0.5) * k_r
    roughness = _number(values, "Roughness", notes, 0.0, 1.0, d["Roughness"]) * factor
    radial = _number(values, "Radial Roughness", notes, 0.0, 1.0, d["Radial Roughness"]) * factor
    beta_n = min(max(radial, MIN_ROUGHNESS), 1.0)
    if parametrization == "ABSORPTION":
        sigma = _colour(values, "Absorption Coefficient", notes, d["Absorption Coefficient"])
    elif parametrization == "MELANIN":
        k_c = _number(values, "Random Color", notes, 0.0, 1.0, d["Random Color"])
        melanin = _number(values, "Melanin", notes, 0.0, 1.0, d["Melanin"])
        redness = _number(values, "Melanin Redness", notes, 0.0, 1.0, d["Melanin Redness"])
        tint = _colour(values, "Tint", notes, d["Tint"])
        if np.any(tint > 1.0):
            notes.append("Tint has a channel above 1, which would add light: it is taken at 1")
            tint = np.minimum(tint, 1.0)
        sigma = absorption_from_melanin(melanin, redness, tint, beta_n, 1.0 + 2.0 * (xi - 0.5) * k_c)
    else:
        colour = _colour(values, "Color", notes, d["Color"])
        if np.any(colour > 1.0):
            notes.append("Color has a channel above 1, which would add light: it is taken at 1")
            colour = np.minimum(colour, 1.0)
        sigma = absorption_from_colour(colour, beta_n)
    fibre = Fibre(
        sigma_a=tuple(float(x) for x in sigma),
        roughness=roughness,
        radial_roughness=radial,
        coat=_number(values, "Coat", notes, 0.0, 1.0, d["Coat"]),
        ior=_number(values, "IOR", notes, 1.0, None, d["IOR"]),
        offset=_number(values, "Offset", notes, -math.pi / 2, math.pi / 2, d["Offset"]),
    )
    return fibre, notes
