"""The numpy reference of the native HRIR tracer (NOTES §3–5).

Written for clarity, so that it can be read against the paper: one march a
view, vectorized over its P rays and over the lights (`_trace`: a ray's path
and opacity depend on the view alone), for one record (trace_record) or a
whole sector's (trace_sector, which a DB build without the native library
uses: hrir/fallback.py). The native tracer must agree with it to 1e-5
(tests/test_db_native.py); the `db_build` benchmark measures how much faster
the native one is.
"""

from __future__ import annotations

import math

import numpy as np

MASK64 = (1 << 64) - 1
GRAD_FLOOR = 1e-3  # below this gradient the normal fades to the diffuse mean


def _splitmix64(state: int) -> tuple[int, int]:
    """One step of splitmix64: (new state, output), as in native/src/sector.c."""
    state = (state + 0x9E3779B97F4A7C15) & MASK64
    z = state
    z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & MASK64
    z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & MASK64
    return state, z ^ (z >> 31)


def sample_strands(params, index: int) -> tuple[np.ndarray, np.ndarray]:
    """Strand centres (n x 2, in (s, t)) and widths (n) of random sector `index` (§6)."""
    state = (params.seed ^ ((index * 0xD1B54A32D192ED03) & MASK64)) & MASK64
    state, _ = _splitmix64(state)

    def uniform() -> float:
        nonlocal state
        state, z = _splitmix64(state)
        return (z >> 11) * (1.0 / 9007199254740992.0)

    count = min(int(uniform() * (params.max_strands + 1)), params.max_strands)
    centres, widths = [], []
    for _ in range(count):
        cs, ct = uniform(), uniform()
        widths.append(params.sigma_min + (params.sigma_max - params.sigma_min) * uniform())
        centres.append((cs, ct))
    return np.array(centres, float).reshape(-1, 2), np.array(widths, float)


def density_grid(grid: int, centres: np.ndarray, widths: np.ndarray) -> np.ndarray:
    """The sum of strand Gaussians (peak 1 each) at cell centres; row t, column s (§3)."""
    x = (np.arange(grid) + 0.5) / grid
    rho = np.zeros((grid, grid))
    for (cs, ct), sg in zip(centres, widths, strict=True):
        rho += np.exp(-((x[None, :] - cs) ** 2 + (x[:, None] - ct) ** 2) * (1.0 / (2.0 * sg * sg)))
    return rho


def sample_sector(params, index: int) -> tuple[np.ndarray, float]:
    """Density grid and mean strand width (0 when empty) of random sector `index`."""
    centres, widths = sample_strands(params, index)
    sigma = float(widths.mean()) if len(widths) else 0.0
    return density_grid(params.grid, centres, widths), sigma


def features(density: np.ndarray) -> np.ndarray:
    """τ = (mean density, centroid along s, centroid along t) (§4, [choice] centroid)."""
    grid = density.shape[0]
    x = (np.arange(grid) + 0.5) / grid
    total = density.sum()
    if total > 1e-12:
        cs = (density * x[None, :]).sum() / total
        ct = (density * x[:, None]).sum() / total
    else:
        cs = ct = 0.5
    return np.array([total / grid**2, cs, ct])


def _bilinear(grid: int, s: np.ndarray, t: np.ndarray):
    """Indices and fractions of cell-centred bilinear sampling, clamped at the edges."""
    u = np.clip(s * grid - 0.5, 0.0, grid - 1.0)
    v = np.clip(t * grid - 0.5, 0.0, grid - 1.0)
    i = np.minimum(u.astype(int), grid - 2)
    j = np.minimum(v.astype(int), grid - 2)
    return i, j, u - i, v - j


def _sample(a: np.ndarray, i, j, fx, fy) -> np.ndarray:
    return (1 - fy) * ((1 - fx) * a[j, i] + fx * a[j, i + 1]) + fy * ((1 - fx) * a[j + 1, i] + fx * a[j + 1, i + 1])


def _rays(pixels: int, phi_v: float):
    """Origins, direction, entry distance and length of the P rays of a view."""
    dx, dy = -math.cos(phi_v), -math.sin(phi_v)
    px, py = -dy, dx
    centre = 0.5 * (px + py)
    half = 0.5 * (abs(px) + abs(py))
    o = centre + half * (2.0 * (np.arange(pixels) + 0.5) / pixels - 1.0)
    ox, oy = o * px, o * py
    lo = np.full(pixels, -np.inf)
    hi = np.full(pixels, np.inf)
    for org, d in ((ox, dx), (oy, dy)):
        if abs(d) < 1e-12:
            lo[(org < 0.0) | (org > 1.0)] = np.inf
            continue
        t1, t2 = (0.0 - org) / d, (1.0 - org) / d
        lo = np.maximum(lo, np.minimum(t1, t2))
        hi = np.minimum(hi, np.maximum(t1, t2))
    ok = (hi > lo) & np.isfinite(lo)
    length = np.where(ok, hi - lo, 0.0)
    return ox, oy, dx, dy, np.where(ok, lo, 0.0), length


def _smooth(params, values: np.ndarray, phi_v: float, sigma_mean: float) -> np.ndarray:
    """The 1-D Gaussian of smooth_ratio x the strand width along the last axis
    (every row of a view at once), edges replicated (§5)."""
    extent = abs(math.cos(phi_v)) + abs(math.sin(phi_v))
    sigma_px = params.smooth_ratio * sigma_mean * params.pixels / extent
    if not sigma_px >= 0.05:
        return values
    radius = min(math.ceil(3.0 * sigma_px), math.ceil(3.0 * params.smooth_ratio * params.pixels) + 1)
    k = np.arange(-radius, radius + 1)
    kernel = np.exp(-0.5 * (k / sigma_px) ** 2)
    kernel /= kernel.sum()
    padded = np.pad(values, [(0, 0)] * (values.ndim - 1) + [(radius, radius)], mode="edge")
    return np.lib.stride_tricks.sliding_window_view(padded, 2 * radius + 1, axis=-1) @ kernel


def trace_record(params, density: np.ndarray, sigma_mean: float, phi_v: float, phi_l: float):
    """One HRIR record (e[P], alpha[P]) of a sector by planar ray tracing (eq. 5)."""
    e, alpha, _ = trace_counted(params, density, sigma_mean, phi_v, phi_l)
    return e, alpha


def trace_counted(params, density: np.ndarray, sigma_mean: float, phi_v: float, phi_l: float):
    """trace_record, plus the number of ray steps marched (for throughput figures)."""
    out, steps = _trace(params, density, sigma_mean, np.array([phi_v], float), np.array([phi_l], float))
    return out[0, 0, 0], out[0, 0, 1], steps


def _trace(params, density: np.ndarray, sigma_mean: float, phi_v: np.ndarray, phi_l: np.ndarray):
    """Records of one sector for every view in phi_v and light in phi_l (V x L x 2 x P)
    and the ray steps marched, counted per record. A ray's path and opacity
    depend on its view alone (eq. 5), so the march runs once a view, every
    light's reflectance beside it."""
    grid, pixels = params.grid, params.pixels
    step = 1.0 / grid
    grad_s = np.gradient(density, step, axis=1)
    grad_t = np.gradient(density, step, axis=0)
    rays = [_rays(pixels, float(p)) for p in phi_v]
    ox, oy, enter, length = (np.stack([r[k] for r in rays]) for k in (0, 1, 4, 5))
    dx, dy = (np.array([r[k] for r in rays])[:, None] for k in (2, 3))
    max_steps = math.ceil(1.5 * grid) + 4
    n = np.minimum(np.floor(length / step + 0.5).astype(int), max_steps)
    vx, vy = np.cos(phi_v)[:, None, None], np.sin(phi_v)[:, None, None]
    lx, ly = np.cos(phi_l)[None, :, None], np.sin(phi_l)[None, :, None]
    e = np.zeros((len(phi_v), len(phi_l), pixels))
    alpha_r = np.zeros((len(phi_v), pixels))
    live = np.ones((len(phi_v), pixels), bool)
    steps = 0
    for k in range(int(n.max(initial=0))):
        active = live & (k < n)
        steps += int(active.sum())
        along = enter + (k + 0.5) * step
        i, j, fx, fy = _bilinear(grid, ox + along * dx, oy + along * dy)
        a = np.clip(params.c_alpha * _sample(density, i, j, fx, fy), 0.0, 1.0)
        active &= a > 0.0
        gs = _sample(grad_s, i, j, fx, fy)
        gt = _sample(grad_t, i, j, fx, fy)
        g2 = gs * gs + gt * gt
        gn = np.sqrt(g2)
        safe = np.where(gn > 0.0, gn, 1.0)
        nx = np.where(gn > 0.0, -gs / safe, 0.0)[:, None, :]
        ny = np.where(gn > 0.0, -gt / safe, 0.0)[:, None, :]
        gw = (g2 / (g2 + GRAD_FLOOR**2))[:, None, :]
        ndl = nx * lx + ny * ly
        rdv = np.clip((2.0 * ndl * nx - lx) * vx + (2.0 * ndl * ny - ly) * vy, 0.0, 1.0)
        lit = gw * (params.k_diffuse * ndl + params.k_specular * rdv**params.phong_exponent)
        re = params.k_diffuse / math.pi * (1.0 - gw) + np.where(ndl > 0.0, lit, 0.0)
        w = np.where(active, (1.0 - alpha_r) * a, 0.0)
        e += w[:, None, :] * re
        alpha_r += w
        live &= ~(active & (alpha_r >= 1.0 - params.epsilon))
    alpha_r = np.minimum(alpha_r, 1.0)
    out = np.empty((len(phi_v), len(phi_l), 2, pixels))
    for v, angle in enumerate(phi_v):
        out[v, :, 0] = _smooth(params, e[v], float(angle), sigma_mean)
        out[v, :, 1] = _smooth(params, alpha_r[v : v + 1], float(angle), sigma_mean)
    return out, steps * len(phi_l)


def build_records(params, samples=None) -> np.ndarray:
    """Records of the given sample indices (default all): S x V x L x 2 x P (§6)."""
    indices = range(params.samples) if samples is None else samples
    out = np.zeros((len(indices), params.view_bins, params.light_bins, 2, params.pixels))
    for n, index in enumerate(indices):
        density, sigma = sample_sector(params, index)
        for bv in range(params.view_bins):
            phi_v = 2.0 * math.pi * bv / params.view_bins
            for bl in range(params.light_bins):
                phi_l = 2.0 * math.pi * bl / params.light_bins
                out[n, bv, bl] = trace_record(params, density, sigma, phi_v, phi_l)
    return out


def trace_sector(params, density: np.ndarray, sigma_mean: float) -> tuple[np.ndarray, int]:
    """All V x L records of one sector at the DB's angle bins (V x L x 2 x P) and
    the ray steps marched: what a DB build needs without the native library
    (hrir/fallback.py), the same arithmetic as trace_record's."""
    phi_v = 2.0 * math.pi * np.arange(params.view_bins) / params.view_bins
    phi_l = 2.0 * math.pi * np.arange(params.light_bins) / params.light_bins
    return _trace(params, density, sigma_mean, phi_v, phi_l)
