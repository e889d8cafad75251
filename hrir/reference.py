"""An exact renderer of the model the shells approximate (NOTES §3, §5, §7):
the strands' 3-D Gaussian density, the same opacity and local shading, and
self-shadowing toward each light, with no database and no layers.

The model, in world units. Each strand is a chain of segments with the
density ρ = exp(−r²/2σ²) around it, r the distance to its axis and
σ = strand_width × s, s the groom's median sector size (the shells' strand
width is in sector units, NOTES §3). The DB's opacity, c_α per grid step s/G
(eq. 5), is an extinction c_α G / s per unit length. Strands are far thinner
than a pixel, so rays are traced per sub-pixel and every ray–strand crossing
is integrated across the strand: 16 steps through its Gaussian along the ray,
each with α = 1 − exp(−extinction ρ Δ) and eq. 5's Phong reflectance with
n = −∇ρ/‖∇ρ‖ (the outward radial direction; flat density fades to k_d/π as
in the DB) and, as a record sees them, the light and view as their unit
directions in the plane ⟂ to the strand (eq. 4's azimuths: eq. 9's sin(t, l)
is the only place the angle to the strand enters), accumulated front to back into the crossing's (e, α) exactly as
a record is. The crossing is lit by eq. 8–11 with the strand's tangent and
its cluster's outward surface normal and shaded by eq. 13. Self-shadow: the
transmittance toward the light through every strand in between, from a deep
shadow map of the same crossings seen from the light (orthographic for a sun,
perspective from a point, spot or area light's position outside the hair), as
exp(−k_shadow Σ τ), the continuous form of eq. 12. Crossings are composited
front to back per sub-pixel (eq. 14 over every strand, not per layer) and
box-filtered to pixels.

Two approximations, both vanishing as σ → 0 relative to the strand's length
and curvature: a crossing is integrated as if the segment were an infinite
straight line, and sub-pixels sample the image. `render` doubles the
sub-pixels and the shadow map until two successive images differ by less
than the stated tolerance.
"""

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np

from . import lighting
from .composite import front_to_back
from .occluders import visibility
from .scene import Camera, Light
from .tracer import GRAD_FLOOR
from .world import directions

CROSS_STEPS = 16  # steps through one strand's Gaussian along a ray
REACH = 3.0  # a strand's Gaussian is cut at 3 σ


@dataclasses.dataclass(frozen=True)
class Model:
    sigma: float  # strand Gaussian σ, world units
    extinction: float  # per unit density per unit length
    sector_size: float  # s: the world size of one sector (the DB grid's unit)
    k_diffuse: float
    k_specular: float
    phong_exponent: float


def model_of(shells, db_params, radius: float | None = None) -> Model:
    """The reference model matching a groom's shells and a DB's parameters.

    With the strands' mean `radius`, a crossing's Gaussian is as opaque as the
    strand: over the offsets d of a ray at right angles, ∫τ(d) dd =
    extinction · 2π σ² is the width 2r the strand blocks (the shells' own
    optical depth, hrir.shells.optical_depth), so extinction = 2r / (2π σ²);
    without it, the DB's (c_α · grid / s)."""
    a, b = shells.section_profile[..., 0], shells.section_profile[..., 1]
    mean_radius = np.sqrt(a * b).ravel()
    radial = (1.0 - shells.v_core) * mean_radius / shells.layers
    arc = 2.0 * np.pi * (shells.v_core + 0.5 * (1.0 - shells.v_core)) * mean_radius / shells.sectors
    s = float(np.median(np.sqrt(radial * arc)))
    p, sigma = db_params, shells.strand_width * s
    extinction = p.c_alpha * p.grid / s if radius is None else 2.0 * radius / (2.0 * np.pi * sigma**2)
    return Model(sigma, extinction, s, p.k_diffuse, p.k_specular, p.phong_exponent)


@dataclasses.dataclass
class Segments:
    a: np.ndarray  # K x 3 start
    t: np.ndarray  # K x 3 unit direction
    length: np.ndarray  # K
    normal: np.ndarray  # K x 3: the cluster's outward surface normal there, ⟂ t
    strand: np.ndarray | None = None  # K: the strand each segment is part of


def segments_of(clusters, shells) -> Segments:
    """Every strand segment, with the outward normal of its cluster's surface."""
    g = clusters.groom
    pts = g.points.astype(np.float64)
    inner = np.ones(len(pts) - 1, bool)
    inner[g.offsets[1:-1] - 1] = False
    i = np.flatnonzero(inner)
    a, b = pts[i], pts[i + 1]
    d = b - a
    length = np.linalg.norm(d, axis=1)
    keep = length > 0
    i, a, d, length = i[keep], a[keep], d[keep], length[keep]
    t = d / length[:, None]
    # the cluster axis at the segment's relative arc length: nearest section
    strand = np.searchsorted(g.offsets, i, side="right") - 1
    cum = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1) * np.r_[inner, False][:-1])])
    rel = (cum[i] - cum[g.offsets[strand]]) / np.maximum(g.lengths()[strand], 1e-300)
    section = np.clip(np.round(rel * (shells.sections - 1)).astype(int), 0, shells.sections - 1)
    c = clusters.labels[strand]
    axis = shells.section_points[c, section]
    out = a + 0.5 * d - axis
    out -= (out * t).sum(1, keepdims=True) * t
    norm = np.linalg.norm(out, axis=1, keepdims=True)
    fallback = np.cross(t, shells.section_frames[c, section, 1])
    normal = np.where(norm > 1e-12, out / np.maximum(norm, 1e-300), fallback)
    return Segments(a, t, length, normal, strand)


def _rays(camera: Camera, sx: np.ndarray, sy: np.ndarray):
    """Origins and unit directions of rays through screen points (pixels, y up)."""
    px = (sx - 0.5 * camera.width) / (0.5 * camera.height)
    py = (sy - 0.5 * camera.height) / (0.5 * camera.height)
    if camera.ortho_scale is None:
        k = math.tan(0.5 * camera.fov)
        d = camera.forward + (px * k)[..., None] * camera.right + (py * k)[..., None] * camera.up
        d /= np.linalg.norm(d, axis=-1, keepdims=True)
        return np.broadcast_to(camera.position, d.shape), d
    half = 0.5 * camera.ortho_scale
    o = camera.position + (px * half)[..., None] * camera.right + (py * half)[..., None] * camera.up
    return o, np.broadcast_to(camera.forward, o.shape)


def crossings(camera: Camera, seg: Segments, sigma: float, sub: int):
    """Every (sub-pixel ray, segment) pair passing within REACH σ of the axis:
    ray index, segment index, ray parameter of closest approach, distance to
    the axis there, sin of the ray–strand angle, and the offset from the axis
    to the ray's closest point (which side of the strand the ray passes)."""
    a = seg.a
    b = seg.a + seg.t * seg.length[:, None]
    (pa, da), (pb, db) = camera.project(a), camera.project(b)
    depth = np.maximum(np.minimum(da, db), 1e-9)
    scale = (0.5 * camera.height / math.tan(0.5 * camera.fov)) if camera.ortho_scale is None else None
    pad = np.broadcast_to(
        REACH * sigma * (scale / depth if scale is not None else camera.height / camera.ortho_scale), depth.shape
    )
    front = (da > 1e-9) & (db > 1e-9)
    lo = np.floor((np.minimum(pa, pb) - pad[:, None]) * sub).astype(np.int64)
    hi = np.floor((np.maximum(pa, pb) + pad[:, None]) * sub).astype(np.int64)
    lo = np.maximum(lo, 0)
    hi = np.minimum(hi, [camera.width * sub - 1, camera.height * sub - 1])
    ok = front & (hi >= lo).all(1)
    ids = np.flatnonzero(ok)
    size = (hi - lo + 1)[ids]
    out = [[], [], [], [], [], []]
    edge = 1
    while len(ids):
        pick = (size <= edge).all(1) | (edge >= 1 << 14)
        s_ids = ids[pick]
        per = max(1, (1 << 20) // (edge * edge))
        gx, gy = np.meshgrid(np.arange(edge), np.arange(edge))
        gx, gy = gx.ravel(), gy.ravel()
        for start in range(0, len(s_ids), per):
            k = s_ids[start : start + per]
            x = lo[k, 0, None] + gx[None, :]
            y = lo[k, 1, None] + gy[None, :]
            valid = (x <= hi[k, 0, None]) & (y <= hi[k, 1, None])
            r, c = np.nonzero(valid)
            x, y, k = x[r, c], y[r, c], k[r]
            o, d = _rays(camera, (x + 0.5) / sub, (y + 0.5) / sub)
            w0 = o - seg.a[k]
            bt = (d * seg.t[k]).sum(1)
            dd = (d * w0).sum(1)
            ee = (seg.t[k] * w0).sum(1)
            denom = 1.0 - bt * bt
            par = denom > 1e-9
            s_ray = (bt * ee - dd) / np.where(par, denom, 1.0)
            u_seg = (ee - bt * dd) / np.where(par, denom, 1.0)
            q = o + d * s_ray[:, None] - seg.a[k] - seg.t[k] * u_seg[:, None]
            dist = np.linalg.norm(q, axis=1)
            hit = par & (u_seg >= 0) & (u_seg < seg.length[k]) & (s_ray > 0) & (dist < REACH * sigma)
            ray = y * (camera.width * sub) + x
            for lst, v in zip(out, (ray, k, s_ray, dist, np.sqrt(np.maximum(denom, 0.0)), q), strict=True):
                lst.append(v[hit])
        ids, size = ids[~pick], size[~pick]
        edge *= 2
    if not out[0]:
        return [np.zeros(0, np.int64)] * 2 + [np.zeros(0)] * 3 + [np.zeros((0, 3))]
    return [np.concatenate(v) for v in out]


def _through_strand(model: Model, q0, sin_t, d, t, l, v):
    """(e, α) of each crossing: CROSS_STEPS steps through the strand's Gaussian
    along the ray, front to back, as eq. 5 accumulates a record."""
    half = REACH * model.sigma / np.maximum(sin_t, 1e-3)
    n = len(q0)
    offs = (np.arange(CROSS_STEPS) + 0.5) / CROSS_STEPS * 2.0 - 1.0  # −1..1
    step = (2.0 * half / CROSS_STEPS)[:, None]
    # the offset from the axis along the ray: the closest point's offset plus the
    # part of the ray's advance that is ⟂ to the strand
    d_perp = d - (d * t).sum(1, keepdims=True) * t
    q = q0[:, None, :] + (offs[None, :] * half[:, None])[..., None] * d_perp[:, None, :]
    r2 = (q * q).sum(-1)
    rho = np.exp(-r2 / (2 * model.sigma**2))
    alpha = 1.0 - np.exp(-model.extinction * rho * step)
    nrm = q / np.maximum(np.sqrt(r2), 1e-30)[..., None]
    grad = rho * np.sqrt(r2) / model.sigma**2 * model.sector_size  # ‖∇ρ‖ in sector units
    gw = grad * grad / (grad * grad + GRAD_FLOOR**2)
    # eq. 5 shades in the sector's plane with the azimuths of l and v: their
    # directions in the plane ⟂ to the strand, of unit length
    l, v = _in_plane(l, t), _in_plane(v, t)
    ndl = (nrm * l[:, None, :]).sum(-1)
    refl = 2 * ndl[..., None] * nrm - l[:, None, :]
    rdv = np.clip((refl * v[:, None, :]).sum(-1), 0.0, 1.0)
    lit = gw * (model.k_diffuse * ndl + model.k_specular * rdv**model.phong_exponent)
    re = model.k_diffuse / np.pi * (1.0 - gw) + np.where(ndl > 0, lit, 0.0)
    trans = np.cumprod(np.concatenate([np.ones((n, 1)), 1.0 - alpha[:, :-1]], axis=1), axis=1)
    e = (trans * alpha * re).sum(1)
    a = 1.0 - trans[:, -1] * (1.0 - alpha[:, -1])
    return e, a


def _in_plane(d, t):
    """Unit directions of `d` in the plane ⟂ to `t` (zero where d ∥ t: an
    azimuth is then undefined and only the flat k_d/π term is left)."""
    p = d - (d * t).sum(1, keepdims=True) * t
    n = np.linalg.norm(p, axis=1, keepdims=True)
    return np.where(n > 1e-9, p / np.maximum(n, 1e-300), 0.0)


def _optical_depth(model: Model, dist, sin_t):
    """τ of a crossing: the Gaussian's line integral along the ray."""
    return (
        model.extinction
        * math.sqrt(2 * math.pi)
        * model.sigma
        * np.exp(-(dist**2) / (2 * model.sigma**2))
        / np.maximum(sin_t, 1e-3)
    )


def _light_camera(light: Light, bounds, resolution: int) -> Camera:
    """The camera of a light's deep shadow map over the hair's bounds: along a
    sun's direction (orthographic), else from the light's position at the
    hair's centre (perspective, the bounding sphere in view)."""
    lo, hi = bounds
    centre = 0.5 * (lo + hi)
    extent = float(np.linalg.norm(hi - lo))
    if light.kind == "SUN":
        return Camera(
            centre - light.direction * extent * 2,
            light.direction,
            _any_up(light.direction),
            width=resolution,
            height=resolution,
            ortho_scale=extent * 1.05,
        )
    towards = centre - light.position
    dist = float(np.linalg.norm(towards))
    if dist <= 0.5 * extent * 1.05:
        raise ValueError(
            f"light '{light.name}' is inside the hair's bounds: the reference's shadow map needs it outside"
        )
    fov = 2.0 * math.asin(0.5 * extent * 1.05 / dist)
    return Camera(light.position, towards, _any_up(towards), fov=fov, width=resolution, height=resolution)


def _shadow_lookup(
    model, seg, light: Light, bounds, resolution: int, points: np.ndarray, on: np.ndarray | None = None
) -> np.ndarray:
    """Optical depth toward a light from `points`, through a deep shadow map of
    the strands seen from it (resolution² texels over the hair). `on`: the
    segment each point lies on; that segment and its neighbours on the same
    strand do not shadow it (their density is the crossing's own α, and a
    texel's ray passing beside the point would otherwise count them)."""
    cam = _light_camera(light, bounds, resolution)
    extent = float(np.linalg.norm(bounds[1] - bounds[0])) + float(np.linalg.norm(cam.position - bounds[0]))
    ray, k, s_ray, dist, sin_t, _ = crossings(cam, seg, model.sigma, 1)
    tau = _optical_depth(model, dist, sin_t)
    order = np.lexsort((s_ray, ray))
    ray, k, s_ray, tau = ray[order], k[order], s_ray[order], tau[order]
    cum = np.cumsum(tau)
    screen, depth = cam.project(points)
    if cam.ortho_scale is None:  # a ray's parameter is the distance from the light, not the view depth
        depth = np.linalg.norm(points - cam.position, axis=1)
    x = np.clip(np.floor(screen[:, 0]).astype(np.int64), 0, resolution - 1)
    y = np.clip(np.floor(screen[:, 1]).astype(np.int64), 0, resolution - 1)
    q_ray = y * resolution + x
    # entries of the same texel nearer the light than the point (2 σ in front of it)
    key = ray.astype(np.float64) * (8 * extent) + s_ray
    qkey = q_ray.astype(np.float64) * (8 * extent) + depth - 2 * model.sigma
    start = np.searchsorted(ray, q_ray, side="left")
    upto = np.searchsorted(key, qkey, side="right")
    total = np.where(
        upto > start, cum[np.maximum(upto - 1, 0)] - np.where(start > 0, cum[np.maximum(start - 1, 0)], 0.0), 0.0
    )
    if on is not None and len(ray):
        # one entry at most per (texel, segment): find the point's own ones and take them out
        n_seg = len(seg.a)
        pair = ray * n_seg + k
        by_pair = np.argsort(pair)
        pairs = pair[by_pair]
        for off in (-1, 0, 1):
            own = np.clip(on + off, 0, n_seg - 1)
            same = (on + off >= 0) & (on + off < n_seg)
            if seg.strand is not None:
                same &= seg.strand[own] == seg.strand[on]
            want = q_ray * n_seg + own
            at = np.minimum(np.searchsorted(pairs, want), len(pairs) - 1)
            entry = by_pair[at]
            counted = same & (pairs[at] == want) & (s_ray[entry] <= depth - 2 * model.sigma)
            total = total - np.where(counted, tau[entry], 0.0)
    return np.maximum(total, 0.0)


def _any_up(direction):
    axis = np.eye(3)[np.argmin(np.abs(direction))]
    return np.cross(direction, np.cross(axis, direction))


WORLD_DIRECTIONS = 64  # the world's light as this many directions (a Fibonacci quadrature of its sphere)


def world_as_lights(world, count: int = WORLD_DIRECTIONS) -> list[Light]:
    """The world's light as `count` suns, one per equal share of the sphere (4π /
    count steradians each, irradiance its radiance there times that share): what
    the reference integrates the world with, each direction shadowed exactly as a
    lamp is. Not exact for a sharp highlight (the lobe falls between directions);
    the study reads it with that in mind."""
    dirs, _ = directions(world, count)
    radiance = np.maximum(world.radiance(dirs), 0.0)  # count x 3
    peak = radiance.max(axis=1)
    share = 4.0 * np.pi / count
    return [
        Light("SUN", direction=-d, colour=r / m, strength=float(m) * share, name=f"world {k}")
        for k, (d, r, m) in enumerate(zip(dirs, radiance, peak, strict=True))
        if m > 0
    ]


def render_once(
    clusters,
    shells,
    model,
    camera,
    lights,
    look,
    sub=4,
    shadow_resolution=256,
    background=(0, 0, 0),
    world=None,
    occluders=None,
):
    """One image with `sub` x `sub` rays per pixel (see `render` for the converged
    one). `world` (hrir.world.World) adds the world's light as WORLD_DIRECTIONS
    suns; `occluders` (hrir.occluders.Occluders) shadow every light they block,
    per crossing."""
    seg = segments_of(clusters, shells)
    ray, k, s_ray, _, sin_t, q0 = crossings(camera, seg, model.sigma, sub)
    o, d = _rays(camera, ((ray % (camera.width * sub)) + 0.5) / sub, ((ray // (camera.width * sub)) + 0.5) / sub)
    o = np.ascontiguousarray(np.broadcast_to(o, d.shape))
    t = seg.t[k]
    where = o + d * s_ray[:, None]
    v = -d
    bounds = clusters.groom.bounds()
    bounds = (np.asarray(bounds[0], np.float64), np.asarray(bounds[1], np.float64))
    colour = np.zeros((len(ray), 3))
    alpha = None
    piece = look.slice()
    if world is not None and not world.dark:
        lights = [*lights, *world_as_lights(world)]
    centre = 0.5 * (bounds[0] + bounds[1])
    radius = 0.5 * float(np.linalg.norm(bounds[1] - bounds[0]))
    for light in lights:
        l = light.to_light(where)
        _, a = _through_strand(model, q0, sin_t, d, t, l, v)
        alpha = a if alpha is None else alpha
        strength = light.irradiance(where)[:, None] * light.colour
        y = lighting.colour(t, l, v, strength, look, 0.0, piece) * a[:, None]  # each strand its own tangent
        if light.shadow and look.k_shadow > 0:
            tau = _shadow_lookup(model, seg, light, bounds, shadow_resolution, where, on=k)
            y *= np.exp(-look.k_shadow * tau)[:, None]
        if occluders is not None and len(occluders) and light.shadow:
            y *= visibility(light, where, centre, radius, occluders)[:, None]
        colour += y
    if alpha is None:
        alpha = _through_strand(model, q0, sin_t, d, t, v, v)[1]
    # per sub-pixel, near to far; Y above is already weighted by the crossing's α
    n_rays = camera.width * sub * camera.height * sub
    out = front_to_back(ray, s_ray, alpha, colour, n_rays, background, ceiling=1.0 - 1e-9)
    img = out.reshape(camera.height, sub, camera.width, sub, 4).mean(axis=(1, 3))
    return np.ascontiguousarray(img[::-1], dtype=np.float32)


def psnr(a: np.ndarray, b: np.ndarray, peak: float | None = None) -> float:
    peak = peak or float(max(np.abs(a).max(), np.abs(b).max(), 1e-12))
    mse = float(((np.asarray(a, np.float64) - b) ** 2).mean())
    return float("inf") if mse == 0 else 10 * math.log10(peak * peak / mse)


def render(
    clusters,
    shells,
    db_params,
    camera,
    lights,
    look=None,
    tolerance_db=35.0,
    sub=2,
    limit=3,
    say=print,
    world=None,
    occluders=None,
):
    """The converged reference: sub-pixels per side and the shadow map double
    until two successive RGB images are within `tolerance_db` PSNR (or after
    `limit` doublings). Returns (image, info)."""
    look = look or lighting.Appearance()
    radii = clusters.groom.radii
    radius = float(np.mean(radii)) if shells.optical_depth is not None and radii is not None else None
    model = model_of(shells, db_params, radius)
    history, prev, img = [], None, None
    shadow_res = 2 * max(camera.width, camera.height)
    for _ in range(limit + 1):
        started = time.perf_counter()
        img = render_once(
            clusters, shells, model, camera, lights, look, sub, shadow_res, world=world, occluders=occluders
        )
        seconds = time.perf_counter() - started
        change = psnr(img[..., :3], prev[..., :3]) if prev is not None else None
        history.append({"sub": sub, "shadow_resolution": shadow_res, "seconds": seconds, "psnr_vs_previous": change})
        say(
            f"reference: {sub}x{sub} rays per pixel, shadow map {shadow_res}², {seconds:.1f} s"
            + (f", {change:.1f} dB from the last" if change is not None else "")
        )
        if change is not None and change >= tolerance_db:
            break
        prev, sub, shadow_res = img, sub * 2, shadow_res * 2
    info = {
        "model": dataclasses.asdict(model),
        "levels": history,
        "tolerance_db": tolerance_db,
        "converged": bool(
            history[-1]["psnr_vs_previous"] is not None and history[-1]["psnr_vs_previous"] >= tolerance_db
        ),
        "seconds": sum(h["seconds"] for h in history),
        "final_seconds": history[-1]["seconds"],
    }
    return img, info
