"""Shadows cast through the hair toward each light (NOTES §7.4: "global
shadows"), which eq. 12's layers cannot give: it darkens a layer by the layers
outside it, whatever the light, so hair lit from behind stays lit. The exact
reference (hrir/reference.py) showed the gap: ~22x too bright under a rim light.

The shells' own density stands in for the strands: every sector's mean
density τ_a, times the reference model's extinction (c_α G / s per unit
length, hrir.reference.model_of) and its volume, is its extinction mass. Per
light the masses are splatted (trilinear) into a grid aligned with the light,
summed toward it (a cumulative sum: the optical depth from the light down to
every cell) and read back (trilinear) at the sector centres:
T = exp(−k_shadow τ), the continuous form of eq. 12. Splatting in light space
costs two passes over the sectors and one over the grid: ~11 ms a light for
100 K sectors, 8x less than resampling a world-space grid along the light
(the first version), and one blur fewer. A point, spot or area light is taken
as a direction, from it to the hair's centre [choice: one grid per light; a
perspective grid is the next step].
"""

from __future__ import annotations

import numpy as np

from . import native as hrir_native
from .reference import model_of
from .scene import Light
from .sectors import SectorAxes, sector_axes
from .shells import Shells, layer_radii

KEEP = 4  # transmittances kept (one a light of the planner's simulated lights, MAX_SIMULATED_LIGHTS)


def _corners(g: np.ndarray, n: int):
    """Flat cell indices (8 x M) and trilinear weights (8 x M) of grid points g (M x 3) in an n³ grid."""
    g = np.clip(g, 0.0, n - 1.0)
    base = np.minimum(g.astype(np.int64), n - 2)
    f = g - base
    flat = (base[:, 0] * n + base[:, 1]) * n + base[:, 2]
    index = np.empty((8, len(g)), np.int64)
    weight = np.empty((8, len(g)))
    corner = 0
    for dx in (0, 1):
        wx = f[:, 0] if dx else 1.0 - f[:, 0]
        for dy in (0, 1):
            wxy = wx * (f[:, 1] if dy else 1.0 - f[:, 1])
            for dz in (0, 1):
                np.multiply(wxy, f[:, 2] if dz else 1.0 - f[:, 2], out=weight[corner])
                np.add(flat, (dx * n + dy) * n + dz, out=index[corner])
                corner += 1
    return index, weight


def sector_masses(shells: Shells, db_params) -> np.ndarray:
    """Every sector's extinction mass (C x L x S x U), ∫ extinction over the
    sector (m²: a grid cell of side h then holds the optical depth mass / h²
    per cell crossed).

    Where the shells know their strands' radii (Shells.optical_depth, the
    strands' Σ 2r ρ Δv / area straight through the ring), the extinction is
    the strands' own: strands of radius r at n per unit area block 2r n of a
    line per unit length (Beer–Lambert, hrir.shells.optical_depth), so the
    mass is the depth over the ring's thickness times the sector's volume,
    depth x arc x step: the strands' projected area in it, for light across
    them [choice: light along the strands, rare at a lamp, sees less; not
    taken]. Without radii, the DB's density stands in: τ_a times the
    reference model's extinction (hrir.reference.model_of) and the volume."""
    model = model_of(shells, db_params)
    radii = layer_radii(shells.layers, shells.v_core)
    a, b = shells.section_profile[..., 0], shells.section_profile[..., 1]
    mean_r = np.sqrt(a * b)[:, None, :, None]  # C x 1 x S x 1
    thick = (radii[1:] - radii[:-1])[None, :, None, None] * mean_r
    arc = (2 * np.pi / shells.sectors) * (0.5 * (radii[1:] + radii[:-1]))[None, :, None, None] * mean_r
    step = np.linalg.norm(np.gradient(shells.section_points, axis=1), axis=-1)[:, None, :, None]
    if shells.optical_depth is not None:
        return np.broadcast_to(arc * step, shells.tau.shape[:-1]) * shells.optical_depth.astype(np.float64)
    volume = np.broadcast_to(thick * arc * step, shells.tau.shape[:-1])
    return model.extinction * shells.tau[..., 0] * volume


def grid_depth(points, mass, origin, basis, half: float, h: float, n: int, native: bool | None = None) -> np.ndarray:
    """The optical depth toward +w at `points` (M x 3) of their extinction
    `mass` (M) splatted into an n³ grid of cell h (a point p at
    ((p − origin) · basis + half) / h; basis' columns u, v, w), each point's
    own cell left out: native/src/global_shadow.h, or (`native` False, or no
    library) its numpy twin, bit for bit."""
    if hrir_native.AVAILABLE if native is None else native:
        out = np.empty(len(points))
        hrir_native.shadow_depth(points, mass, origin, basis, half, h, h**3, n, out)
        return out
    index, weight, above = depth_above(grid_coords(points, origin, basis, half, h), mass, n, h)
    return np.maximum((weight * above[index]).sum(0), 0.0)


def light_basis(towards: np.ndarray) -> np.ndarray:
    """A light-aligned grid's axes as columns u, v, w (w the unit direction toward the light)."""
    u = np.cross(towards, np.eye(3)[np.argmin(np.abs(towards))])
    u /= np.linalg.norm(u)
    return np.stack([u, np.cross(towards, u), towards], axis=1)


def grid_coords(points, origin, basis, half: float, h: float) -> np.ndarray:
    """Points (M x 3) in grid cells, ((p − origin) · basis + half) / h, the
    products summed one axis after another, as the native code does."""
    d = points - origin
    g = d[:, 0:1] * basis[0] + d[:, 1:2] * basis[1]
    g += d[:, 2:3] * basis[2]
    g += half
    g /= h
    return g


def depth_above(g: np.ndarray, mass, n: int, h: float):
    """The masses at grid points g splatted (trilinear) into the n³ grid: (their
    corners' indices, weights, and the optical depth from the light (high w)
    down to every cell, less the cell itself: its density is the layer's own α,
    eq. 13 already has it)."""
    index, weight = _corners(g, n)
    kappa = np.bincount(index.ravel(), (weight * mass).ravel(), n**3).reshape(n, n, n) / h**3
    above = (np.cumsum(kappa[:, :, ::-1], axis=2)[:, :, ::-1] - kappa).ravel() * h
    return index, weight, above


# _OWN_OUT: a sector's global shadow leaves its own cluster out: eq. 12's layers and the
# strands' own α shade a cluster by itself. At the grid's cells (about a cluster's width at
# the default 24) a cluster's mass spreads over the cells around it, so its near layers were
# shadowed by its own inner layers and far side, twice over with eq. 12 [measured on the
# TressFX ponytail, bench colour's sun behind the hair (which it then named "in front"), black /
# brown / blonde at 0.61 / 0.67 / 0.78 of Cycles' luminance, with the cluster left out 0.95 /
# 0.98 / 0.99, both under EEVEE's mipmaps, since gone (1.16 / 1.23 / 1.23 without them); leaving
# out only the sector's own radial column moved τ by under 0.1 where the cluster's share reached
# 2.5]. [choice: a cluster's near side then shades its own far side only as eq. 12 does. Put
# back exactly instead (the rings' chords toward the light, eq. 12 off), the Poisson depth made
# black hair 0.62 / 0.72 of Cycles' single scattering in front / behind, against 0.71 / 1.30
# left out and 0.65 / 0.99 through the grid: not taken.]


def own_depth(points, mass, per: int, origin, basis, half: float, h: float, n: int) -> np.ndarray:
    """The part of grid_depth's τ at each point that its own group's masses
    make, the groups runs of `per` points (a cluster's sectors): the same splat
    and read-back restricted to the group, each in the box of the grid's cells
    it covers (so grid_depth − own_depth is every other group's mass, exactly),
    the boxes padded to the largest and stacked: one bincount and one
    cumulative sum for all."""
    g = grid_coords(points, origin, basis, half, h)
    _, weight = _corners(g, n)  # its corners' order: dx, then dy, then dz, as below
    base = np.minimum(np.clip(g, 0.0, n - 1.0).astype(np.int64), n - 2)  # _corners' base cell
    count = len(points) // per
    lo = base.reshape(count, per, 3).min(axis=1)
    size = (base.reshape(count, per, 3).max(axis=1) - lo).max(axis=0) + 2  # a base cell and the one past it
    local = base - np.repeat(lo, per, axis=0)
    group = np.repeat(np.arange(count, dtype=np.int64), per)
    flat = ((group * size[0] + local[:, 0]) * size[1] + local[:, 1]) * size[2] + local[:, 2]
    steps = [(dx * size[1] + dy) * size[2] + dz for dx in (0, 1) for dy in (0, 1) for dz in (0, 1)]
    at = flat[None, :] + np.array(steps, np.int64)[:, None]  # 8 x M
    cells = count * int(np.prod(size))
    kappa = np.bincount(at.ravel(), (weight * mass).ravel(), cells).reshape(count, *size) / h**3
    above = (np.cumsum(kappa[..., ::-1], axis=-1)[..., ::-1] - kappa).ravel() * h
    return (weight * above[at]).sum(0)


# _SHARED: where eq. 12 does not run (effects.plan: every shadow-casting light and the world go
# through the global shadows), the grid keeps every cluster, a sector's own too, and the light's
# ray is read from the end of the stretch it shares with the eye's: a fragment is drawn only where
# the eye's ray reaches it, through the layers' α, and where the two rays run through the same
# cells the light's finds the way the eye's found. Two rays from one point at the angle ψ (< 90°)
# are d = s sin ψ apart a distance s along the light's, and two points d apart along one axis
# share a cell of side h with the chance 1 − d / h, so the stretch shared is ∫ (1 − s sin ψ / h) ds
# = h / (2 sin ψ); at ψ ≥ 90° the eye's ray leaves the other way and d = s, h / 2. The grid's read
# already leaves each point's own cell out (grid_depth: half a cell on average), so what is skipped
# beyond it is h / 2 (1 / sin ψ − 1) in front, none behind, the same at 90° [measured on the TressFX
# ponytail against the strands themselves, 1 500 points on strands, the rays intersected with every
# strand's cylinders: of the points the eye sees, a sun 31° from the eye lights 0.61, behind the
# hair 0.13; the own cluster left out (eq. 12 not counted) gave 0.42 / 0.19, every cluster kept
# and this stretch skipped 0.57 / 0.15. In EEVEE, black hair (bench colour's suns) ÷ Cycles' single
# scattering: 0.71 / 1.30 with the own cluster left out and eq. 12, 0.96 / 0.99 so].


def shared_stretch(towards: np.ndarray, view: np.ndarray, cell: float, reach: float) -> np.ndarray:
    """The length of the ray toward the light (unit `towards`) that the ray toward
    the eye (unit `view`, ... x 3) shares at each point through cells of side
    `cell`, beyond the half cell the grid's read leaves out already:
    cell / 2 (1 / sin ψ − 1) where ψ < 90°, at most `reach`; 0 elsewhere (_SHARED)."""
    cos = np.einsum("...i,i->...", view, towards)
    sin = np.sqrt(np.maximum(1.0 - cos * cos, 0.0))
    ahead = 0.5 * cell * (1.0 / np.maximum(sin, 1e-12) - 1.0)
    return np.where(cos > 0.0, np.clip(ahead, 0.0, reach), 0.0)


class GlobalShadow:
    """The sectors' extinction masses (static while the hair is), and per light
    the transmittance toward it at every sector."""

    def __init__(self, shells: Shells, db_params, resolution: int = 24, axes: SectorAxes | None = None):
        if resolution < 2:
            raise ValueError(f"resolution = {resolution}: a grid needs at least 2 cells a side")
        self.axes = axes or sector_axes(shells)
        self.centres = self.axes.centres.reshape(-1, 3)
        pts = shells.positions.reshape(-1, 3).astype(np.float64)
        lo, hi = pts.min(0), pts.max(0)
        self.centre = 0.5 * (lo + hi)
        # a light-aligned cube around the hair's bounding sphere, its cell the
        # size a `resolution`-cell grid over the hair's longest side would have
        self.half = 0.5 * float(np.linalg.norm(hi - lo)) * 1.05 + 1e-12
        voxel = 1.05 * float((hi - lo).max()) / (resolution - 1) + 1e-12
        self.cells = max(2, int(np.ceil(2 * self.half / voxel)) + 1)
        self.mass = sector_masses(shells, db_params).ravel()
        self.shape = self.axes.centres.shape[:-1]
        self.own_out = shells.optical_depth is not None  # a cluster's shadow on itself is eq. 12's (_OWN_OUT)
        self._kept = {}  # (direction, k_shadow, shared) -> transmittance, oldest first
        self._grids = {}  # direction -> (basis, the optical depth above every cell), oldest first

    def optical_depth(self, light: Light, native: bool | None = None) -> np.ndarray:
        """τ toward `light` at every sector centre (C x L x S x U). `native` False
        runs the numpy path the native one (native/src/global_shadow.h, ~10x
        faster) is held to bit for bit (None: native where the library loaded)."""
        basis = light_basis(self._towards(light))  # columns: u, v, w (w toward the light)
        n = self.cells
        h = 2 * self.half / (n - 1)
        tau = grid_depth(self.centres, self.mass, self.centre, basis, self.half, h, n, native)
        if self.own_out:
            per = len(self.centres) // self.shape[0]  # a cluster's sectors, in a run
            tau = np.maximum(tau - own_depth(self.centres, self.mass, per, self.centre, basis, self.half, h, n), 0.0)
        return tau.reshape(self.shape)

    def _above(self, light: Light):
        """(basis, h, n, τ above every cell toward the light, less the cell's own): every
        cluster's masses splatted once a direction and kept for the last KEEP (_SHARED)."""
        key = tuple(np.round(self._towards(light), 12).tolist())
        got = self._grids.pop(key, None)
        if got is None:
            basis, n = light_basis(self._towards(light)), self.cells
            h = 2 * self.half / (n - 1)
            _, _, above = depth_above(grid_coords(self.centres, self.centre, basis, self.half, h), self.mass, n, h)
            got = (basis, h, n, above)
        self._grids[key] = got
        while len(self._grids) > KEEP:
            self._grids.pop(next(iter(self._grids)))
        return got

    def seen_depth(self, light: Light, view=None) -> np.ndarray:
        """τ toward `light` at every sector (C x L x S x U) through every cluster,
        read where the ray leaves the stretch it shares with the ray toward the eye
        (`view`: unit directions, C x L x S x U x 3; None: at the centres) (_SHARED)."""
        basis, h, n, above = self._above(light)
        points = self.centres
        if view is not None:
            w = basis[:, 2]
            points = points + shared_stretch(w, np.reshape(view, (-1, 3)), h, 2 * self.half)[:, None] * w
        index, weight = _corners(grid_coords(points, self.centre, basis, self.half, h), n)
        return np.maximum((weight * above[index]).sum(0), 0.0).reshape(self.shape)

    def transmittance(
        self, light: Light, k_shadow: float, keep: bool = True, view=None, shared: bool = False
    ) -> np.ndarray:
        """exp(−k_shadow τ) toward `light` at every sector centre (C x L x S x U),
        read-only: kept for the last KEEP directions and k_shadow, so an update
        for a new view (an orbit, the viewport) does not splat the same light
        again; `keep` False for a one-off (the world's directions, whose sum is
        kept instead), which then pushes no lamp's out. `shared` (where eq. 12
        does not run): τ through every cluster, a sector's own too, read past the
        stretch the light's ray shares with the eye's (`view`; at the centres
        without one) (_SHARED); else each sector's own cluster left out (_OWN_OUT)."""
        if shared and view is not None:  # the stretch shared with the eye's ray skipped: found each view
            return np.exp(-k_shadow * self.seen_depth(light, view))
        key = (tuple(np.round(self._towards(light), 12).tolist()), float(k_shadow), bool(shared))  # to 1e-12
        kept = self._kept.get(key)
        if kept is None:
            kept = np.exp(-k_shadow * (self.seen_depth(light) if shared else self.optical_depth(light)))
            kept.setflags(write=False)
        if not keep:
            return kept
        self._kept.pop(key, None)
        self._kept[key] = kept  # the newest last
        while len(self._kept) > KEEP:
            self._kept.pop(next(iter(self._kept)))
        return kept

    def forget(self) -> None:
        """Drop the kept transmittances: the next one is splatted again (what a new light costs)."""
        self._kept.clear()
        self._grids.clear()

    def _towards(self, light: Light) -> np.ndarray:
        """The unit direction the light's grid is aligned with: a sun's, else from the hair's centre to the light."""
        towards = light.to_light(self.centre[None])[0]
        return towards / np.linalg.norm(towards)
