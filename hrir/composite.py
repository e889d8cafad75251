"""A CPU compositor of the shell layers (NOTES §7.3–7.6, eq. 8–14): the
reference the EEVEE material is tested against, and a renderer for scripts
without Blender.

The shell quads are rasterized (two triangles each, attributes interpolated
perspective-correctly; both sides of every layer, or its near side only), the
maps sampled bilinearly at the fragment's UV exactly as a GPU samples a
texture with texel centres at (i + 0.5)/W, shaded per fragment by eq. 8–13,
and every pixel's fragments composited in depth order: near to far,
C = Σ_k Y_k α_k Π_{j nearer}(1 − α_j) + Y_bk Π_j (1 − α_j), which is eq. 14's
back-to-front sum, innermost layer first, for one cluster and its correct
generalization where clusters overlap.

Both sides [choice]: eq. 14 stacks one pass through the layers, the near
side of a cluster; a ray that passes the core meets the layers again on the
far side, where the hair is too. Drawing back faces (two_sided, the default)
doubles what a ray crosses and brought the study's coverage from 26 % below
the exact reference's to within 2 % of it (bench_study: "near side only",
−1.4 dB); its far side needs the shadow of its near side, which the planner
gives it (hrir.effects: global shadows). The EEVEE meshes carry a
reversed copy of each face for it (operators/shell_mesh.py).
"""

from __future__ import annotations

import numpy as np

from . import lighting
from .satf import Maps
from .scene import Camera, Light
from .shells import Shells

ALPHA_CEILING = 1.0 - 1e-6  # keeps log(1 − α) finite where a layer is opaque
EDGE_SLACK = 1e-9  # barycentric slack at triangle edges


def _triangles(shells: Shells):
    """Corner indices (T x 3) into the vertex arrays and into the face corners."""
    f = shells.faces
    tri_v = np.concatenate([f[:, [0, 1, 2]], f[:, [0, 2, 3]]])
    corner = np.arange(f.size).reshape(-1, 4)
    tri_c = np.concatenate([corner[:, [0, 1, 2]], corner[:, [0, 2, 3]]])
    return tri_v, tri_c


def _fragments(camera: Camera, pos: np.ndarray, tri_v: np.ndarray, two_sided: bool = True):
    """Pixel ids, triangle ids and perspective-correct barycentrics of every
    covered pixel centre, of front faces (and back faces if two_sided)."""
    screen, depth = camera.project(pos)
    p = screen[tri_v]  # T x 3 x 2
    w = depth[tri_v]
    e1, e2 = p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]
    area = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]
    # counter-clockwise on screen (y up) is front-facing for outward-wound faces;
    # a back face's negative area keeps its barycentrics' signs right
    # (reductions over the 3 corners and 2 axes written out: numpy's reduce over
    # a short middle axis costs ~8 ms a frame at 100 K triangles)
    keep = ((area > 1e-12) | (two_sided & (area < -1e-12))) & (w[:, 0] > 1e-9) & (w[:, 1] > 1e-9) & (w[:, 2] > 1e-9)
    lo = np.floor(np.minimum(np.minimum(p[:, 0], p[:, 1]), p[:, 2]) - 0.5).astype(np.int64) + 1
    hi = np.floor(np.maximum(np.maximum(p[:, 0], p[:, 1]), p[:, 2]) - 0.5).astype(np.int64)
    lo = np.maximum(lo, 0)
    hi = np.minimum(hi, [camera.width - 1, camera.height - 1])
    keep &= (hi[:, 0] >= lo[:, 0]) & (hi[:, 1] >= lo[:, 1])
    ids = np.flatnonzero(keep)
    extent = (hi - lo + 1)[ids]
    size = np.maximum(extent[:, 0], extent[:, 1])
    out_pix, out_tri, out_bary = [], [], []
    edge = 1
    while len(ids):
        pick = size <= edge
        if pick.any() or edge >= 4096:
            t = ids[pick] if edge < 4096 else ids
            for start in range(0, len(t), max(1, (1 << 21) // (edge * edge))):
                chunk = t[start : start + max(1, (1 << 21) // (edge * edge))]
                gx, gy = np.meshgrid(np.arange(edge), np.arange(edge))
                x = lo[chunk, 0, None] + gx.ravel()[None, :]
                y = lo[chunk, 1, None] + gy.ravel()[None, :]
                cx, cy = x + 0.5, y + 0.5
                a, b, c = p[chunk, 0], p[chunk, 1], p[chunk, 2]
                inv = 1.0 / area[chunk, None]
                l1 = (
                    (cx - a[:, 0, None]) * (c[:, 1, None] - a[:, 1, None])
                    - (cy - a[:, 1, None]) * (c[:, 0, None] - a[:, 0, None])
                ) * inv
                l2 = (
                    (b[:, 0, None] - a[:, 0, None]) * (cy - a[:, 1, None])
                    - (b[:, 1, None] - a[:, 1, None]) * (cx - a[:, 0, None])
                ) * inv
                l0 = 1.0 - l1 - l2
                # a hair's width of slack: a pixel centre on an edge shared by two
                # triangles is not lost to rounding (at worst it counts twice)
                inside = (l0 >= -EDGE_SLACK) & (l1 >= -EDGE_SLACK) & (l2 >= -EDGE_SLACK)
                inside &= (x <= hi[chunk, 0, None]) & (y <= hi[chunk, 1, None])
                r, k = np.nonzero(inside)
                bary = np.stack([l0[r, k], l1[r, k], l2[r, k]], axis=1)
                # perspective-correct: weights / depth, renormalized
                bary = bary / w[chunk[r]]
                bary /= bary.sum(1, keepdims=True)
                out_pix.append(y[r, k] * camera.width + x[r, k])
                out_tri.append(chunk[r])
                out_bary.append(bary)
            ids, size = ids[~pick], size[~pick]
        edge *= 2
    if not out_pix:
        return np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros((0, 3))
    return np.concatenate(out_pix), np.concatenate(out_tri), np.concatenate(out_bary)


def sample(image: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """Bilinear sampling with clamped edges, texel centres at (i + 0.5)/size, row 0 at v = 0."""
    h, w = image.shape[:2]
    x = np.clip(uv[:, 0] * w - 0.5, 0.0, w - 1.0)
    y = np.clip(uv[:, 1] * h - 0.5, 0.0, h - 1.0)
    x0 = np.minimum(x.astype(np.int64), max(w - 2, 0))
    y0 = np.minimum(y.astype(np.int64), max(h - 2, 0))
    fx, fy = x - x0, y - y0
    x1, y1 = np.minimum(x0 + 1, w - 1), np.minimum(y0 + 1, h - 1)
    top = image[y0, x0] * (1 - fx) + image[y0, x1] * fx
    bottom = image[y1, x0] * (1 - fx) + image[y1, x1] * fx
    return top * (1 - fy) + bottom * fy


def render(
    shells: Shells,
    maps: Maps,
    camera: Camera,
    lights: list[Light],
    look: lighting.Appearance | None = None,
    background=(0.0, 0.0, 0.0),
    two_sided: bool = True,
) -> np.ndarray:
    """The composited image, camera.height x camera.width x 4 (RGB and coverage
    α = 1 − Π(1 − α_k)), float32, top row first as image files are.
    `two_sided` False draws each layer's near side only, as eq. 14 does."""
    look = look or lighting.Appearance()
    if len(maps.reflectance) != len(lights):
        raise ValueError(f"the maps were made for {len(maps.reflectance)} lights, not {len(lights)}")
    pos = shells.positions.reshape(-1, 3).astype(np.float64)
    tri_v, tri_c = _triangles(shells)
    pix, tri, bary = _fragments(camera, pos, tri_v, two_sided)

    def interp(values, corners):
        return np.einsum("fk,fki->fi", bary, values[corners[tri]])

    where = interp(pos, tri_v)
    uv = interp(shells.uv.reshape(-1, 2).astype(np.float64), tri_c)
    t = interp(shells.tangents.reshape(-1, 3).astype(np.float64), tri_v)
    n = interp(shells.normals.reshape(-1, 3).astype(np.float64), tri_v)
    v = camera.to_eye(where)
    spread = 0.0
    if shells.tangent_spread is not None:
        spread = np.concatenate([shells.tangent_spread[shells.face_cluster()]] * 2)[tri].astype(np.float64)
    alpha = np.clip(sample(maps.alpha, uv), 0.0, 1.0)
    shade = sample(maps.shadow, uv) if maps.shadow is not None else None
    colour = np.zeros((len(pix), 3))
    for light, re_map in zip(lights, maps.reflectance, strict=True):
        l = light.to_light(where)
        strength = light.irradiance(where)[:, None] * light.colour
        y = lighting.colour(t, n, l, v, strength, look, spread) * sample(re_map, uv)[:, None]
        if light.shadow and shade is not None:
            y *= shade[:, None]
        colour += y
    depth = (where - camera.position) @ camera.forward
    out = front_to_back(pix, depth, alpha, colour * alpha[:, None], camera.width * camera.height, background)
    image = out.reshape(camera.height, camera.width, 4)[::-1]
    return np.ascontiguousarray(image, dtype=np.float32)


def front_to_back(pixel, depth, alpha, contribution, size, background, ceiling=ALPHA_CEILING) -> np.ndarray:
    """Eq. 14 for fragments in any order: per pixel near to far, each adds its
    contribution (colour already weighted by its α) times the transmittance in
    front of it, found by a segmented cumulative sum of log(1 − α); the
    background shows through what is left. Returns size x 4 (RGB, coverage)."""
    order = np.lexsort((depth, pixel))
    pixel, alpha, contribution = pixel[order], alpha[order], contribution[order]
    log_t = np.log1p(-np.minimum(alpha, ceiling))
    run = np.cumsum(log_t)
    start = np.r_[True, pixel[1:] != pixel[:-1]] if len(pixel) else np.zeros(0, bool)
    group = np.cumsum(start) - 1
    before = np.r_[0.0, run][np.flatnonzero(start)][group]  # the run up to the pixel's first fragment
    front = np.exp(run - log_t - before)
    out = np.zeros((size, 4))
    for c in range(3):
        out[:, c] = np.bincount(pixel, contribution[:, c] * front, minlength=size)
    behind = np.exp(np.bincount(pixel, log_t, minlength=size))
    out[:, :3] += behind[:, None] * np.asarray(background, np.float64)
    out[:, 3] = 1.0 - behind
    return out
