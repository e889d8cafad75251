"""Generalized sectors' centres and local axes (NOTES §2), and the azimuths of
directions in their planes: what the map update, the global shadows and the
hidden sections all place their sectors by."""

from __future__ import annotations

import dataclasses

import numpy as np

from .shells import Shells, layer_radii

TWO_PI = 2.0 * np.pi


@dataclasses.dataclass(eq=False)
class SectorAxes:
    """Centres and local axes of every generalized sector: C x L x S x U x 3 (the geometry's axis order)."""

    centres: np.ndarray
    e_s: np.ndarray
    e_t: np.ndarray


def sector_axes(shells: Shells) -> SectorAxes:
    """Sector centres (mid radius of the layer, mid arc) and their (s, t) axes."""
    radii = layer_radii(shells.layers, shells.v_core)
    v = 0.5 * (radii[:-1] + radii[1:])  # L
    u = (np.arange(shells.sectors) + 0.5) * TWO_PI / shells.sectors  # U
    a, b, theta = (shells.section_profile[..., i][:, None, :, None] for i in range(3))  # C x 1 x S x 1
    phase = theta + u[None, None, None, :]
    cos, sin = np.cos(phase), np.sin(phase)
    tan, r, s = (shells.section_frames[:, :, i][:, None, :, None, :] for i in range(3))
    radial = (a * cos)[..., None] * r + (b * sin)[..., None] * s  # C x 1 x S x U x 3
    centres = shells.section_points[:, None, :, None, :] + v[None, :, None, None, None] * radial
    e_t = radial / np.maximum(np.linalg.norm(radial, axis=-1, keepdims=True), 1e-300)
    e_s = np.cross(tan, e_t)
    e_s /= np.maximum(np.linalg.norm(e_s, axis=-1, keepdims=True), 1e-300)
    shape = (*centres.shape[:-1], 3)
    return SectorAxes(
        centres, np.ascontiguousarray(np.broadcast_to(e_s, shape)), np.ascontiguousarray(np.broadcast_to(e_t, shape))
    )


def azimuths(axes: SectorAxes, towards: np.ndarray) -> np.ndarray:
    """φ ∈ (−π, π] of unit directions in each sector's plane: one per sector
    (C x L x S x U x 3), or one direction (3,) for all (a sun, an orthographic view)."""
    if np.ndim(towards) == 1:
        x, y = axes.e_s @ towards, axes.e_t @ towards
    else:
        x = np.einsum("...i,...i->...", towards, axes.e_s)
        y = np.einsum("...i,...i->...", towards, axes.e_t)
    return np.arctan2(y, x)  # the look-ups take any angle
