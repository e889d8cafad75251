"""Shadows cast onto the hair by other objects (issue 12 §2) [choice: NOTES has
the hair's own shadows only]: a head, a hat or a shoulder between a lamp and
the hair darkens that lamp's light on the hair, per sector.

Per light a depth map is rasterized from the light (orthographic along a sun,
perspective from a point, spot or area light's position toward the hair), with
the CPU compositor's rasterizer (hrir.composite), keeping the occluder surface
nearest the light in every texel; a sector centre farther from the light than
that surface (less a bias of two texels) is in its shadow. 3 x 3 taps around
the centre's texel (percentage-closer filtering) give a soft fraction in [0, 1],
which multiplies the light's reflectance in the maps as the global shadows do
(read where the taps' window holds an edge of the surface; elsewhere its least
or greatest depth says all nine at once).
A light inside the hair's bounds has no single frustum: it is left unoccluded
and the planner says so.
"""

from __future__ import annotations

import dataclasses
import hashlib

import numpy as np

from .composite import fragments  # the CPU compositor's rasterizer
from .scene import Camera, Light

RESOLUTION = 256  # depth-map texels a side
BIAS_TEXELS = 2.0  # a sector is shadowed only behind this many texels' depth of the surface


@dataclasses.dataclass(frozen=True, eq=False)
class Occluders:
    """World-space triangles of every mesh that casts shadows on the hair (T x 3 x 3)
    and the names of the objects they came from."""

    triangles: np.ndarray
    names: tuple = ()
    digest: bytes = b""  # a key its maker already has (one per object read); else the triangles' hash

    def __post_init__(self):
        tri = np.asarray(self.triangles, np.float64).reshape(-1, 3, 3)
        keep = np.isfinite(tri).all(axis=(1, 2))  # a NaN vertex drops its triangles, as the frame's do
        object.__setattr__(self, "triangles", np.ascontiguousarray(tri[keep]))

    def __len__(self) -> int:
        return len(self.triangles)

    def key(self) -> bytes:
        """A digest of the triangles: moved or deformed occluders change it (hashed
        once, on first use)."""
        if not self.digest:
            object.__setattr__(self, "digest", hashlib.blake2b(self.triangles.tobytes(), digest_size=16).digest())
        return self.digest


NONE = Occluders(np.zeros((0, 3, 3)))


def _view_from(light: Light, centre: np.ndarray, radius: float, occluders: Occluders):
    """A camera at the light looking at the hair, its frustum holding the hair's
    bounding sphere (None where the light is inside it)."""
    if light.kind == "SUN":
        toward = -light.direction
        reach = float(np.max((occluders.triangles.reshape(-1, 3) - centre) @ toward, initial=0.0))
        eye = centre + toward * (max(reach, radius) + 2.0 * radius + 1e-9)
        up = np.eye(3)[np.argmin(np.abs(toward))]
        return Camera(eye, -toward, up, width=RESOLUTION, height=RESOLUTION, ortho_scale=2.2 * radius)
    d = centre - light.position
    dist = float(np.linalg.norm(d))
    if dist <= radius * 1.05:
        return None
    up = np.eye(3)[np.argmin(np.abs(d / dist))]
    fov = 2.0 * np.arcsin(min(0.999, 1.05 * radius / dist))
    return Camera(light.position, d, up, fov=fov, width=RESOLUTION, height=RESOLUTION)


def depth_map(view: Camera, occluders: Occluders) -> np.ndarray:
    """Per texel the view depth of the occluder surface nearest the light (inf: none)."""
    pos = occluders.triangles.reshape(-1, 3)
    tri = np.arange(len(pos)).reshape(-1, 3)
    pixel, which, bary = fragments(view, pos, tri, two_sided=True)
    _, depth = view.project(pos)
    z = np.einsum("fk,fk->f", bary, depth[tri[which]])
    out = np.full(view.width * view.height, np.inf)
    np.minimum.at(out, pixel, z)
    return out.reshape(view.height, view.width)


def visibility(light: Light, points: np.ndarray, centre, radius: float, occluders: Occluders) -> np.ndarray:
    """The fraction of `light` that reaches each point (N x 3 -> N, in [0, 1])
    past the occluders; 1 everywhere without occluders or a frustum."""
    points = np.asarray(points, np.float64).reshape(-1, 3)
    ones = np.ones(len(points))
    if not len(occluders):
        return ones
    view = _view_from(light, np.asarray(centre, np.float64), float(radius), occluders)
    if view is None:
        return ones
    depth = depth_map(view, occluders)
    xy, z = view.project(points)
    texel = (view.ortho_scale if view.ortho_scale is not None else 2.0 * np.tan(0.5 * view.fov) * z) / view.height
    bias = BIAS_TEXELS * texel
    ix, iy = np.floor(xy[:, 0]).astype(np.int64), np.floor(xy[:, 1]).astype(np.int64)
    inside = (ix >= 0) & (ix < view.width) & (iy >= 0) & (iy < view.height) & (z > 0)
    out = ones.copy()
    at = np.flatnonzero(inside)
    x, y, behind = ix[at], iy[at], (z - bias)[at]
    # the taps' least and greatest depth around each texel decide most points with one read each:
    # all nine lit, or none; the nine taps are read only where the window holds the surface's edge
    flat = y * view.width + x
    lit = np.where(_window(depth, np.minimum).ravel()[flat] >= behind, 9.0, 0.0)
    edge = np.flatnonzero((lit == 0.0) & (_window(depth, np.maximum).ravel()[flat] >= behind))
    ex, ey, eb = x[edge], y[edge], behind[edge]
    taps = np.zeros(len(edge))
    for dy in (-1, 0, 1):
        for dx in (-1, 0, 1):
            taps += depth[np.clip(ey + dy, 0, view.height - 1), np.clip(ex + dx, 0, view.width - 1)] >= eb
    lit[edge] = taps
    out[at] = lit / 9.0
    return out


def _window(depth: np.ndarray, pick) -> np.ndarray:
    """`pick` (np.minimum or np.maximum) over each texel's 3 x 3 taps, the edges
    clamped as visibility's taps are."""
    padded = np.pad(depth, 1, mode="edge")
    h, w = depth.shape
    rows = pick(pick(padded[:, :-2], padded[:, 1:-1]), padded[:, 2:])  # (h + 2) x w
    return pick(pick(rows[:-2], rows[1:-1]), rows[2:])[:h, :w]
