"""A procedural groom: strands grown from a spherical scalp cap, hanging under
gravity with a gentle wave. Deterministic for a seed.

Used where a real groom is not at hand (benchmarks at a chosen size, the demo
when `../shared/data` is absent) and by tests that need many strands quickly.
"""

from __future__ import annotations

import numpy as np

from .groom import Groom, from_arrays


def scalp_groom(
    strands: int = 20000,
    points: int = 32,
    seed: int = 0,
    head_radius: float = 0.1,
    length: float = 0.25,
    wave: float = 0.01,
    radius: float = 4e-5,
) -> Groom:
    """strands x points hairs on the upper half of a sphere of `head_radius` (metres, Z up),
    each of `radius` (a human hair's; the shells are as opaque as the strands, hrir.coverage)."""
    if strands < 1 or points < 2:
        raise ValueError(f"strands = {strands}, points = {points}: need at least 1 strand of 2 points")
    rng = np.random.default_rng(seed)
    # roots uniform over the cap z > 0.2 r (area-uniform: z uniform)
    z = rng.uniform(0.2, 1.0, strands)
    phi = rng.uniform(0.0, 2.0 * np.pi, strands)
    ring = np.sqrt(1.0 - z * z)
    normal = np.column_stack([ring * np.cos(phi), ring * np.sin(phi), z])
    roots = head_radius * normal
    t = np.linspace(0.0, 1.0, points)[None, :, None]
    hair_length = length * rng.uniform(0.8, 1.0, strands)[:, None, None]
    # out along the normal first, then bending down: the direction blends from
    # the normal to -Z along the strand
    down = np.array([0.0, 0.0, -1.0])
    bend = np.clip(2.0 * t, 0.0, 1.0)
    direction = (1.0 - bend) * normal[:, None, :] + bend * (0.3 * normal[:, None, :] + down)
    direction /= np.linalg.norm(direction, axis=2, keepdims=True)
    step = hair_length / (points - 1)
    path = np.cumsum(direction * step, axis=1) - direction[:, :1] * step
    side = np.cross(normal, down)
    side /= np.maximum(np.linalg.norm(side, axis=1, keepdims=True), 1e-9)
    phase = rng.uniform(0.0, 2.0 * np.pi, strands)[:, None]
    sway = wave * np.sin(6.0 * np.pi * t[..., 0] + phase)[..., None] * t
    pts = roots[:, None, :] + path + sway * side[:, None, :]
    offsets = np.arange(strands + 1, dtype=np.int64) * points
    radii = np.full(strands * points, radius, np.float32)
    return from_arrays(pts.reshape(-1, 3).astype(np.float32), offsets, radii=radii, source="synthetic scalp")


def turn_z(angle: float) -> np.ndarray:
    """The rotation by `angle` radians about +Z."""
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rigid_copies(copies: int, strands: int = 10, points: int = 16, seed: int = 0) -> list[np.ndarray]:
    """One random bundle of strands repeated `copies` times, copy k turned by k
    radians about Z and moved 100 k along X: clusters that agree up to a rigid
    motion (NOTES §1, macro-clusters)."""
    base = np.cumsum(np.random.default_rng(seed).normal(size=(strands, points, 3)), axis=1)
    return [s for k in range(copies) for s in base @ turn_z(k).T + [100.0 * k, 0.0, 0.0]]
