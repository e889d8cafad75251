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
reversed copy of each face for it (operators/adapters/shell_mesh.py).

Multisampling [choice]: the exact reference box-filters each pixel, as EEVEE
and Cycles filter theirs, so one sample a pixel aliases the sub-pixel shells
(−0.6 dB against the reference in bench_study). `samples` s gives s x s
sub-samples a pixel for coverage and eq. 14, shading once per (pixel,
triangle) at the centroid of its covered sub-samples, as a GPU's MSAA does.
The frame runs natively (native/src/frame.c through hrir.native.frame, 5-20 ms
at the study's size); the numpy path below is the same arithmetic, kept as
the tests' oracle.
"""

from __future__ import annotations

import dataclasses
import itertools

import numpy as np

from . import lighting, native
from . import world as hrir_world
from .lights import PACKED
from .maps import Maps
from .scene import Camera, Light
from .shells import Shells, at_levels

ALPHA_CEILING = 1.0 - 1e-6  # keeps log(1 − α) finite where a layer is opaque
EDGE_SLACK = 1e-9  # barycentric slack at triangle edges
SAMPLES = 2  # sub-samples per pixel side (4 a pixel)
MAX_SAMPLES = 8


def _triangles(shells: Shells):
    """Corner indices (T x 3) into the vertex arrays and into the face corners."""
    f = shells.faces
    tri_v = np.concatenate([f[:, [0, 1, 2]], f[:, [0, 2, 3]]])
    corner = np.arange(f.size).reshape(-1, 4)
    tri_c = np.concatenate([corner[:, [0, 1, 2]], corner[:, [0, 2, 3]]])
    return tri_v, tri_c


def _bucket(extent: np.ndarray) -> np.ndarray:
    """The power of two at least `extent`: the candidate widths tried per axis."""
    return 2 ** np.ceil(np.log2(np.maximum(extent, 1))).astype(np.int64)


def fragments(camera: Camera, pos: np.ndarray, tri_v: np.ndarray, two_sided: bool = True):
    """Pixel ids, triangle ids and perspective-correct barycentrics of every
    covered pixel centre, of front faces (and back faces if two_sided).

    Each triangle tests the pixel centres of its bounding box, triangles
    grouped by the box's width and height (powers of two), with its edge functions
    as linear forms in the pixel offset: two multiply-adds a barycentric."""
    screen, depth = camera.project(pos)
    # per corner as contiguous 1-D arrays (strided T x 3 x 2 slices cost twice as much)
    (ax, bx, cx), (ay, by, cy) = ([screen[:, d][tri_v[:, i]] for i in range(3)] for d in range(2))
    lo_x = np.floor(np.minimum(np.minimum(ax, bx), cx) - 0.5).astype(np.int64) + 1
    hi_x = np.floor(np.maximum(np.maximum(ax, bx), cx) - 0.5).astype(np.int64)
    lo_y = np.floor(np.minimum(np.minimum(ay, by), cy) - 0.5).astype(np.int64) + 1
    hi_y = np.floor(np.maximum(np.maximum(ay, by), cy) - 0.5).astype(np.int64)
    np.maximum(lo_x, 0, out=lo_x)
    np.maximum(lo_y, 0, out=lo_y)
    np.minimum(hi_x, camera.width - 1, out=hi_x)
    np.minimum(hi_y, camera.height - 1, out=hi_y)
    # most triangles of a distant groom hold no pixel centre: drop them first
    ids = np.flatnonzero((hi_x >= lo_x) & (hi_y >= lo_y))
    ax, bx, cx, ay, by, cy = ax[ids], bx[ids], cx[ids], ay[ids], by[ids], cy[ids]
    e1x, e1y, e2x, e2y = bx - ax, by - ay, cx - ax, cy - ay
    area = e1x * e2y - e1y * e2x
    w = depth[tri_v[ids]]
    # counter-clockwise on screen (y up) is front-facing for outward-wound faces;
    # a back face's negative area keeps its barycentrics' signs right
    keep = ((area > 1e-12) | (two_sided & (area < -1e-12))) & (w[:, 0] > 1e-9) & (w[:, 1] > 1e-9) & (w[:, 2] > 1e-9)
    sel = np.flatnonzero(keep)
    if not len(sel):
        return np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros((0, 3))
    ids, area, w = ids[sel], area[sel], w[sel]
    ax, ay, e1x, e1y, e2x, e2y = ax[sel], ay[sel], e1x[sel], e1y[sel], e2x[sel], e2y[sel]
    lo = np.stack([lo_x[ids], lo_y[ids]], axis=1)
    extent = np.stack([hi_x[ids], hi_y[ids]], axis=1) - lo + 1
    # barycentrics of b and c as l = k0 + kx·i + ky·j at pixel centre (lo + (i, j) + 0.5)
    inv = 1.0 / area
    dx, dy = lo[:, 0] + 0.5 - ax, lo[:, 1] + 0.5 - ay
    k1x, k1y = e2y * inv, -e2x * inv
    k2x, k2y = -e1y * inv, e1x * inv
    k1 = k1x * dx + k1y * dy
    k2 = k2x * dx + k2y * dy
    wide, tall = _bucket(extent[:, 0]), _bucket(extent[:, 1])
    key = wide * 100003 + tall
    order = np.argsort(key, kind="stable")
    bounds = np.flatnonzero(np.r_[True, key[order][1:] != key[order][:-1], True])
    out_pix, out_tri, out_bary = [], [], []
    for g0, g1 in itertools.pairwise(bounds):
        group = order[g0:g1]
        gw, gh = int(wide[group[0]]), int(tall[group[0]])
        step = max(1, (1 << 21) // (gw * gh))
        gi = np.tile(np.arange(gw, dtype=np.float64), gh)
        gj = np.repeat(np.arange(gh, dtype=np.float64), gw)
        for start in range(0, len(group), step):
            t = group[start : start + step]
            l1 = k1[t, None] + k1x[t, None] * gi + k1y[t, None] * gj
            l2 = k2[t, None] + k2x[t, None] * gi + k2y[t, None] * gj
            # a hair's width of slack: a pixel centre on an edge shared by two
            # triangles is not lost to rounding (at worst it counts twice)
            inside = (l1 >= -EDGE_SLACK) & (l2 >= -EDGE_SLACK) & (l1 + l2 <= 1.0 + EDGE_SLACK)
            if gw > 1 or gh > 1:
                inside &= (gi < extent[t, 0, None]) & (gj < extent[t, 1, None])
            r, k = np.nonzero(inside)
            b1, b2 = l1[r, k], l2[r, k]
            bary = np.stack([1.0 - b1 - b2, b1, b2], axis=1)
            tr = t[r]
            # perspective-correct: weights / depth, renormalized
            bary = bary / w[tr]
            bary /= bary.sum(1, keepdims=True)
            x = lo[tr, 0] + gi[k].astype(np.int64)
            y = lo[tr, 1] + gj[k].astype(np.int64)
            out_pix.append(y * camera.width + x)
            out_tri.append(ids[tr])
            out_bary.append(bary)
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
    samples: int = SAMPLES,
    native: bool | None = None,
    threads: int = 0,
    world=None,
) -> np.ndarray:
    """The composited image, camera.height x camera.width x 4 (RGB and coverage
    α = 1 − Π(1 − α_k)), float32, top row first as image files are.
    `two_sided` False draws each layer's near side only, as eq. 14 does.
    `samples` per pixel side: coverage and eq. 14 per sub-sample, shading once
    per triangle and pixel (multisampling, as a GPU's MSAA does).
    `native` False runs the same arithmetic in numpy (4-17x slower, bench_frame), which
    the tests hold the native frame to (None: native where the library loaded); `threads` for the native frame (0: one
    a core; any count gives the same image). `world` (an hrir.world.World) adds
    the world's light, shadowed by the self-shadow map as a casting lamp is.
    Maps made with a level of detail are drawn on each cluster's level mesh
    (hrir.shells.at_levels), as Blender shows them."""
    look = look or lighting.Appearance()
    shells = at_levels(shells, maps.cluster_levels)
    if len(maps.reflectance) != len(lights):
        raise ValueError(f"the maps were made for {len(maps.reflectance)} lights, not {len(lights)}")
    if not (isinstance(samples, (int, np.integer)) and 1 <= samples <= MAX_SAMPLES):
        raise ValueError(f"samples = {samples!r} must be a whole number from 1 to {MAX_SAMPLES}")
    samples = int(samples)
    frame = _native_frame if (_native_by_default() if native is None else native) else _numpy_frame
    return frame(shells, maps, camera, lights, look, background, two_sided, samples, threads, world)


def _native_by_default() -> bool:
    """The native frame where the library loaded (hrir.native.AVAILABLE), numpy's elsewhere."""
    return native.AVAILABLE


def _numpy_frame(
    shells, maps, camera, lights, look, background, two_sided, samples, threads=0, world=None
) -> np.ndarray:
    """render() in numpy (`threads` unused): the arithmetic the native frame is held to."""
    pos = shells.positions.reshape(-1, 3).astype(np.float64)
    tri_v, tri_c = _triangles(shells)
    fine = camera
    if samples > 1:
        fine = dataclasses.replace(camera, width=camera.width * samples, height=camera.height * samples)
    sub, tri, bary = fragments(fine, pos, tri_v, two_sided)
    group = None
    if samples > 1:
        # one shading point per (pixel, triangle): the centroid of its covered sub-samples
        x, y = sub % fine.width, sub // fine.width
        pixel = (y // samples) * camera.width + x // samples
        keys, group = np.unique(pixel * len(tri_v) + tri, return_inverse=True)
        count = np.bincount(group, minlength=len(keys)).astype(np.float64)
        bary = (
            np.stack([np.bincount(group, bary[:, k], minlength=len(keys)) for k in range(3)], axis=1) / count[:, None]
        )
        tri = keys % len(tri_v)

    def interp(values, corners):
        return np.einsum("fk,fki->fi", bary, values[corners[tri]])

    where = interp(pos, tri_v)
    uv = interp(shells.uv.reshape(-1, 2).astype(np.float64), tri_c)
    t = interp(shells.tangents.reshape(-1, 3).astype(np.float64), tri_v)
    v = camera.to_eye(where)
    spread = 0.0
    if shells.tangent_spread is not None:
        spread = np.concatenate([shells.tangent_spread[shells.face_cluster()]] * 2)[tri].astype(np.float64)
    alpha = np.clip(sample(maps.alpha, uv), 0.0, 1.0)
    shade = sample(maps.shadow, uv) if maps.shadow is not None else None
    colour = np.zeros((len(tri), 3))
    piece = look.slice()
    tint = lighting.share_tint(look, shells)
    for light, re_map in zip(lights, maps.reflectance, strict=True):
        l = light.to_light(where)
        strength = light.irradiance(where)[:, None] * light.colour
        re = lighting.tinted(sample(re_map, uv), tint)
        y = lighting.colour(t, l, v, strength, look, spread, piece) * re
        if light.shadow and shade is not None:
            y *= shade[:, None]
        colour += y
    if world is not None and not world.dark:
        y = hrir_world.colour(world, t, v, piece)
        if shade is not None:
            y *= shade[:, None]
        if maps.world is not None:  # its global and other objects' shadows
            y *= lighting.tinted(sample(maps.world, uv), tint)
        colour += y
    depth = (where - camera.position) @ camera.forward
    contribution = colour * alpha[:, None]
    if group is not None:
        depth, alpha, contribution = depth[group], alpha[group], contribution[group]
    out = front_to_back(sub, depth, alpha, contribution, fine.width * fine.height, background)
    image = out.reshape(fine.height, fine.width, 4)[::-1]
    if samples > 1:
        image = image.reshape(camera.height, samples, camera.width, samples, 4).mean(axis=(1, 3))
    return np.ascontiguousarray(image, dtype=np.float32)


def _depth_order(pixel: np.ndarray, depth: np.ndarray) -> np.ndarray:
    """Fragments by pixel, then near to far: one sort of pixel + depth scaled
    into [0, 0.5) (a quarter of a lexsort of both keys' time at 10⁵ fragments;
    float64 leaves ~2⁻³⁶ of the depth range to tell fragments apart at 10⁵
    pixels; fragments at equal depth in one pixel, an edge counted twice, come
    in either order)."""
    if not len(pixel):
        return np.zeros(0, np.int64)
    lo, hi = float(depth.min()), float(depth.max())
    scale = 0.5 / (hi - lo) if hi > lo else 0.0
    return np.argsort(pixel + (depth - lo) * scale)


def _native_frame(
    shells, maps, camera, lights, look, background, two_sided, samples, threads, world=None
) -> np.ndarray:
    """render() by hrir.native.frame: the arrays packed as the native side reads them."""
    ortho = camera.ortho_scale is not None
    axes = [camera.position, camera.forward, camera.right, camera.up, [camera.pixels_per_unit]]
    cam = np.concatenate(axes).astype(np.float64)
    shading = lighting.packed(look, background, lighting.share_tint(look, shells))
    piece = look.slice()
    f32 = lambda a: np.ascontiguousarray(a, np.float32)  # noqa: E731
    spread = None
    if shells.tangent_spread is not None:
        spread = f32(shells.tangent_spread[shells.face_cluster()])
    mesh = (
        f32(shells.positions.reshape(-1, 3)),
        f32(shells.tangents.reshape(-1, 3)),
        f32(shells.normals.reshape(-1, 3)),
        np.ascontiguousarray(shells.faces, np.int64),
        f32(shells.uv),
        spread,
    )
    packed = np.array([li.packed() for li in lights], np.float64).reshape(-1, PACKED)
    shadow = None if maps.shadow is None else f32(maps.shadow)
    planes = (f32(maps.alpha), shadow, [f32(m) for m in maps.reflectance])
    lit = None if maps.world is None else f32(maps.world)
    out = np.empty((camera.height, camera.width, 4), np.float32)
    return native.frame(
        cam,
        (int(ortho), camera.width, camera.height, samples, int(two_sided), int(threads)),
        shading,
        mesh,
        planes,
        packed,
        out,
        None if world is None or world.dark else np.ascontiguousarray(world.sh, np.float64),
        lit,
        (piece.terms, piece.lobes),
    )


def front_to_back(pixel, depth, alpha, contribution, size, background, ceiling=ALPHA_CEILING) -> np.ndarray:
    """Eq. 14 for fragments in any order: per pixel near to far, each adds its
    contribution (colour already weighted by its α) times the transmittance in
    front of it, found by a segmented cumulative sum of log(1 − α); the
    background shows through what is left. Returns size x 4 (RGB, coverage)."""
    order = _depth_order(pixel, depth)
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
