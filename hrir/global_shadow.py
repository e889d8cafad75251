"""Shadows cast through the hair toward each light (NOTES §7.4: "global
shadows"), which eq. 12's layers cannot give: it darkens a layer by the layers
outside it, whatever the light, so hair lit from behind stays lit. The exact
reference (hrir/reference.py) showed the gap: ~22x too bright under a rim light.

The shells' own density stands in for the strands: every sector's mean
density τ_a, times the reference model's extinction (c_α G / s per unit
length, hrir.reference.model_of), is splatted into a coarse voxel grid once.
Per light the grid is resampled along the light, summed toward it (a
cumulative sum: the optical depth from the light down to every cell), and
read at the sector centres: T = exp(−k_shadow τ), the continuous form of eq. 12.
A point, spot or area light is taken as a direction, from it to the hair's
centre [choice: one resampling per light; a perspective grid is the next step].
"""

from __future__ import annotations

import numpy as np

from .reference import model_of
from .satf import SectorAxes, sector_axes
from .scene import Light
from .shells import Shells, layer_radii


def _trilinear(vol: np.ndarray, g: np.ndarray) -> np.ndarray:
    """vol at grid coordinates g (M x 3), clamped at the edges."""
    shape = np.array(vol.shape)
    g = np.clip(g, 0.0, shape - 1.0)
    base = np.minimum(g.astype(int), shape - 2)
    f = g - base
    out = np.zeros(len(g))
    for corner in range(8):
        off = np.array([(corner >> k) & 1 for k in range(3)])
        w = np.prod(np.where(off, f, 1.0 - f), axis=1)
        out += w * vol[base[:, 0] + off[0], base[:, 1] + off[1], base[:, 2] + off[2]]
    return out


class GlobalShadow:
    """The shells' extinction on a voxel grid (static while the hair is), and
    per light the transmittance toward it at every sector."""

    def __init__(self, shells: Shells, db_params, resolution: int = 24, axes: SectorAxes | None = None):
        model = model_of(shells, db_params)
        self.axes = axes or sector_axes(shells)
        centres = self.axes.centres.reshape(-1, 3)
        pts = shells.positions.reshape(-1, 3).astype(np.float64)
        lo, hi = pts.min(0), pts.max(0)
        pad = 0.05 * (hi - lo).max() + 1e-12
        self.lo, self.hi = lo - pad, hi + pad
        self.voxel = float((self.hi - self.lo).max()) / (resolution - 1)
        shape = np.maximum(2, np.ceil((self.hi - self.lo) / self.voxel).astype(int) + 1)
        # each sector's volume: radial thickness x arc x the section step along T
        radii = layer_radii(shells.layers, shells.v_core)
        a, b = shells.section_profile[..., 0], shells.section_profile[..., 1]
        mean_r = np.sqrt(a * b)[:, :, None, None]  # C x S x 1 x 1
        thick = (radii[1:] - radii[:-1])[None, None, :, None] * mean_r
        arc = (2 * np.pi / shells.sectors) * (0.5 * (radii[1:] + radii[:-1]))[None, None, :, None] * mean_r
        step = np.linalg.norm(np.gradient(shells.section_points, axis=1), axis=-1)[:, :, None, None]
        volume = np.broadcast_to(thick * arc * step, shells.tau.shape[:-1])
        mass = (model.extinction * shells.tau[..., 0] * volume).ravel()  # ∫ extinction over the sector
        grid = np.zeros(shape)
        g = (centres - self.lo) / self.voxel
        base = np.clip(np.floor(g).astype(int), 0, shape - 2)
        f = np.clip(g - base, 0.0, 1.0)
        for corner in range(8):
            off = np.array([(corner >> k) & 1 for k in range(3)])
            w = np.prod(np.where(off, f, 1.0 - f), axis=1)
            np.add.at(grid, tuple((base + off).T), w * mass)
        self.extinction = grid / self.voxel**3  # per unit length
        self.centres = centres
        self.shape = self.axes.centres.shape[:-1]

    def optical_depth(self, light: Light) -> np.ndarray:
        """τ toward `light` at every sector centre (C x S x L x U)."""
        centre = 0.5 * (self.lo + self.hi)
        towards = light.to_light(centre[None])[0]  # a sun's direction; else toward the light from the centre
        w = towards / np.linalg.norm(towards)
        u = np.cross(w, np.eye(3)[np.argmin(np.abs(w))])
        u /= np.linalg.norm(u)
        v = np.cross(w, u)
        half = 0.5 * float(np.linalg.norm(self.hi - self.lo))
        n = int(np.ceil(2 * half / self.voxel)) + 1
        ticks = np.linspace(-half, half, n)
        h = ticks[1] - ticks[0]
        uu, vv, ww = np.meshgrid(ticks, ticks, ticks, indexing="ij")
        world = centre + uu[..., None] * u + vv[..., None] * v + ww[..., None] * w
        kappa = _trilinear(self.extinction, ((world.reshape(-1, 3) - self.lo) / self.voxel)).reshape(n, n, n)
        kappa[(world < self.lo).any(-1) | (world > self.hi).any(-1)] = 0.0
        # optical depth from the light (high w) down to each cell, the cell itself half counted
        above = np.cumsum(kappa[:, :, ::-1], axis=2)[:, :, ::-1] - kappa
        tau_grid = (above + 0.5 * kappa) * h
        rel = self.centres - centre
        g = np.stack([rel @ u, rel @ v, rel @ w], axis=1)
        g = (g + half) / h
        # leave out the sector's own cell (its density is the layer's own α, eq. 13 already has it)
        own = 0.5 * _trilinear(kappa, g) * h
        return np.maximum(_trilinear(tau_grid, g) - own, 0.0).reshape(self.shape)

    def transmittance(self, light: Light, k_shadow: float) -> np.ndarray:
        return np.exp(-k_shadow * self.optical_depth(light))
