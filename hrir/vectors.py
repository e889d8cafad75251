"""Lengths and bounds of arrays of 3-vectors, bit for bit what numpy's general
routines give, at a fraction of their time on the groom-sized arrays the fit
and the shells make: np.linalg.norm(axis=-1) on ... x 3 reduces a 3-long axis
(5x slower than the three products summed, measured on 3.2 M vectors), and
min(axis=0) on n x 3 walks it with a stride (16x slower than per column)."""

import numpy as np


def lengths(v: np.ndarray, keepdims: bool = False) -> np.ndarray:
    """|v| over the last axis (length 3): (x² + y²) + z², summed in the order
    numpy's norm sums them (its reduce adds a 3-long axis in turn), so equal bits."""
    x, y, z = v[..., 0], v[..., 1], v[..., 2]
    out = np.sqrt(x * x + y * y + z * z)
    return out[..., None] if keepdims else out


def bounds(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(min, max) of n x 3 points per coordinate, as points.min(0), points.max(0)
    (NaN wins in both)."""
    cols = points.T
    lo = np.array([cols[i].min() for i in range(3)], points.dtype)
    hi = np.array([cols[i].max() for i in range(3)], points.dtype)
    return lo, hi
