"""Strands grouped into clusters, each fitted by a generalized cylinder
H = {T, A, B, θ} (NOTES §1–2, eq. 1–2), and clusters that agree up to a rigid
motion grouped into macro-clusters.

The normal plane of T uses a rotation-minimizing frame (double reflection,
Wang et al. 2008) [choice, NOTES §2]: Frenet frames flip on straight and
inflecting curves. The ellipse comes from the second moments of the strands'
offsets in that plane: points spread uniformly over an ellipse of half-axes
A, B have variances A²/4 and B²/4 along its axes.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from . import bspline
from .groom import Groom

SAMPLES_T = 32  # samples along t for fitting
CTRL_T = 10  # control points of T
CTRL_PROFILE = 8  # control points of A, B and θ


def resample(groom: Groom, m: int = SAMPLES_T) -> np.ndarray:
    """Every strand at m points equally spaced in its own relative arc length: S x m x 3.

    Vectorized over all strands: with key = 2 x strand + relative arc length,
    the keys rise through the whole groom, so one searchsorted serves all."""
    pts = groom.points.astype(np.float64)
    off = groom.offsets
    seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    seg[off[1:-1] - 1] = 0.0  # no length across the jump between strands
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    start = np.repeat(cum[off[:-1]], np.diff(off))
    total = np.repeat(cum[off[1:] - 1] - cum[off[:-1]], np.diff(off))
    strand = np.repeat(np.arange(groom.strand_count), np.diff(off))
    key = 2.0 * strand + (cum - start) / total
    u = np.linspace(0.0, 1.0, m)
    want = (2.0 * np.arange(groom.strand_count)[:, None] + u[None, :]).ravel()
    hi = np.clip(np.searchsorted(key, want, side="left"), 1, len(key) - 1)
    hi = np.maximum(hi, np.repeat(off[:-1] + 1, m))  # stay inside the strand
    lo = hi - 1
    w = ((want - key[lo]) / np.maximum(key[hi] - key[lo], 1e-300)).clip(0.0, 1.0)
    out = pts[lo] * (1.0 - w)[:, None] + pts[hi] * w[:, None]
    return out.reshape(groom.strand_count, m, 3)


def _kmeans(x: np.ndarray, k: int, seed: int, iterations: int = 25) -> np.ndarray:
    """Labels of a seeded k-means++ (deterministic for a seed)."""
    rng = np.random.default_rng(seed)
    n = len(x)
    k = max(1, min(k, n))
    # k-means++ seeding on a random subsample of 8 k points: the same spread of
    # seeds at a fraction of the cost on large grooms
    pool = x[rng.choice(n, 8 * k, replace=False)] if n > 8 * k else x
    centres = [pool[rng.integers(len(pool))]]
    d2 = ((pool - centres[0]) ** 2).sum(1)
    for _ in range(1, k):
        total = d2.sum()
        pick = rng.choice(len(pool), p=d2 / total) if total > 0 else rng.integers(len(pool))
        centres.append(pool[pick])
        d2 = np.minimum(d2, ((pool - pool[pick]) ** 2).sum(1))
    c = np.array(centres)
    labels = np.zeros(n, int)
    for iteration in range(iterations):
        dist = (x * x).sum(1)[:, None] - 2 * x @ c.T + (c * c).sum(1)[None, :]
        new = dist.argmin(1)
        if iteration > 0 and np.array_equal(new, labels):
            break
        labels = new
        counts = np.bincount(labels, minlength=k)
        sums = np.stack([np.bincount(labels, weights=x[:, d], minlength=k) for d in range(x.shape[1])], axis=1)
        filled = counts > 0
        c[filled] = sums[filled] / counts[filled, None]
    # relabel densely in order of first appearance, dropping empty clusters
    _, first = np.unique(labels, return_index=True)
    order = np.argsort(first)
    remap = np.empty(labels.max() + 1, int)
    remap[np.unique(labels)[order]] = np.arange(len(order))
    return remap[labels]


def reference_normal(tangent: np.ndarray) -> np.ndarray:
    """A unit vector normal to `tangent`, from the world axis least aligned with it."""
    axis = np.eye(3)[np.argmin(np.abs(tangent))]
    r = np.cross(tangent, axis)
    return r / np.linalg.norm(r)


def rotation_minimizing_frames(points: np.ndarray, tangents: np.ndarray):
    """(r, s) along a curve by double reflection; no flips on straight or inflecting curves."""
    n = len(points)
    r = np.empty((n, 3))
    r[0] = reference_normal(tangents[0])
    for i in range(n - 1):
        v1 = points[i + 1] - points[i]
        c1 = v1 @ v1
        if c1 < 1e-30:
            r[i + 1] = r[i]
            continue
        rl = r[i] - (2 / c1) * (v1 @ r[i]) * v1
        tl = tangents[i] - (2 / c1) * (v1 @ tangents[i]) * v1
        v2 = tangents[i + 1] - tl
        c2 = v2 @ v2
        r[i + 1] = rl if c2 < 1e-30 else rl - (2 / c2) * (v2 @ rl) * v2
        r[i + 1] -= (r[i + 1] @ tangents[i + 1]) * tangents[i + 1]
        r[i + 1] /= np.linalg.norm(r[i + 1])
    s = np.cross(tangents, r)
    return r, s


@dataclasses.dataclass
class Cylinder:
    """One cluster's generalized cylinder, as B-spline control points over t ∈ [0, 1]."""

    trajectory: np.ndarray  # CTRL_T x 3
    half_a: np.ndarray  # CTRL_PROFILE
    half_b: np.ndarray  # CTRL_PROFILE
    twist: np.ndarray  # CTRL_PROFILE, radians: θ(t), the phase of eq. 1
    orientation: float = 0.0  # ψ: the ellipse's axes turned from the RMF, radians

    def frame(self, t):
        """Positions, unit tangents and the rotation-minimizing normals r, s at t."""
        t = np.atleast_1d(np.asarray(t, np.float64))
        dense = np.linspace(0, 1, max(64, 4 * len(t)))
        grid = np.union1d(dense, t)
        pos = bspline.evaluate(self.trajectory, grid)
        tan = np.gradient(pos, grid, axis=0)
        tan /= np.maximum(np.linalg.norm(tan, axis=1, keepdims=True), 1e-300)
        r, s = rotation_minimizing_frames(pos, tan)
        c, sn = np.cos(self.orientation), np.sin(self.orientation)
        r, s = c * r + sn * s, -sn * r + c * s
        at = np.searchsorted(grid, t)
        return pos[at], tan[at], r[at], s[at]

    def profile(self, t):
        """A(t), B(t), θ(t)."""
        return (
            bspline.evaluate(self.half_a, t)[:, 0],
            bspline.evaluate(self.half_b, t)[:, 0],
            bspline.evaluate(self.twist, t)[:, 0],
        )


def fit_cylinder(strands: np.ndarray, floor: float) -> Cylinder:
    """Fit {T, A, B, θ} to strands resampled at the same t (k x m x 3), eq. 1–2.

    In eq. 1 the ellipse's axes lie along the normal-plane frame and θ is a
    phase: it turns each strand around the ellipse along t (the twist), which
    the cross sections alone cannot show. So A and B come from the variances
    along the frame, turned once by a constant `orientation` ψ to the section's
    mean principal axis [choice: a fixed rotated ellipse still fits], and θ(t)
    from the strands' mean angular advance in ellipse coordinates (θ(0) = 0,
    weighted by v² since strands near the axis have no reliable angle).
    `floor` is the smallest half-axis (one strand, or coincident strands,
    still get a thin tube)."""
    m = strands.shape[1]
    t = np.linspace(0.0, 1.0, m)
    ctrl = bspline.fit(t, strands.mean(axis=0), CTRL_T)
    cyl = Cylinder(ctrl, np.zeros(2), np.zeros(2), np.zeros(2))
    pos, _, r, s = cyl.frame(t)
    d = strands - pos[None]
    x = np.einsum("kmi,mi->km", d, r)
    y = np.einsum("kmi,mi->km", d, s)
    cxx, cyy, cxy = (x * x).mean(0), (y * y).mean(0), (x * y).mean(0)
    psi = 0.5 * np.arctan2(2 * cxy.sum(), (cxx - cyy).sum())
    c, sn = np.cos(psi), np.sin(psi)
    x, y = c * x + sn * y, -sn * x + c * y
    half_a = np.maximum(2 * np.sqrt((x * x).mean(0)), floor)
    half_b = np.maximum(2 * np.sqrt((y * y).mean(0)), floor)
    phase = np.arctan2(y / half_b, x / half_a)  # k x m
    advance = np.unwrap(phase - phase[:, :1], axis=1)
    weight = ((x / half_a) ** 2 + (y / half_b) ** 2).mean(1) + 1e-12
    theta = np.angle((weight[:, None] * np.exp(1j * advance)).sum(0))
    theta = np.unwrap(theta)
    return Cylinder(
        ctrl,
        bspline.fit(t, half_a, CTRL_PROFILE),
        bspline.fit(t, half_b, CTRL_PROFILE),
        bspline.fit(t, theta, CTRL_PROFILE),
        float(psi),
    )


@dataclasses.dataclass
class Clusters:
    groom: Groom
    labels: np.ndarray  # strand -> cluster
    cylinders: list[Cylinder]
    macro: np.ndarray  # cluster -> macro-cluster (the index of its representative cluster)
    resampled: np.ndarray  # S x m x 3 strands at common t

    @property
    def count(self) -> int:
        return len(self.cylinders)

    def members(self, c: int) -> np.ndarray:
        return np.flatnonzero(self.labels == c)


def _macro_groups(clusters: list[np.ndarray], tolerance: float) -> np.ndarray:
    """Clusters whose mean paths agree after the best rigid motion (Kabsch) share a
    macro id: the index of the first such cluster. A rigid motion keeps each
    sample's distance to the path's centroid, so only clusters whose distance
    profiles already agree are aligned."""
    paths = np.array([c.mean(axis=0) for c in clusters])
    centred = paths - paths.mean(axis=1, keepdims=True)
    profile = np.linalg.norm(centred, axis=2)
    lengths = np.linalg.norm(np.diff(paths, axis=1), axis=2).sum(1)
    sizes = np.array([len(c) for c in clusters])
    macro = np.arange(len(paths))
    reps: list[int] = []
    for i in range(len(paths)):
        if reps:
            r = np.array(reps)
            limit = tolerance * np.maximum(lengths[r], 1e-300)
            close = r[(sizes[r] == sizes[i]) & (np.abs(profile[r] - profile[i]).max(1) < 2 * limit)]
            for j in close:
                u, _, vt = np.linalg.svd(centred[i].T @ centred[j])
                rot = u @ np.diag([1, 1, np.sign(np.linalg.det(u @ vt))]) @ vt
                if np.sqrt(((centred[i] @ rot - centred[j]) ** 2).sum(1).mean()) < tolerance * lengths[j]:
                    macro[i] = j
                    break
        if macro[i] == i:
            reps.append(i)
    return macro


def build(
    groom: Groom,
    clusters: int | None = None,
    strands_per_cluster: int | None = None,
    seed: int = 0,
    shape_weight: float = 0.5,
    macro_tolerance: float = 0.01,
) -> Clusters:
    """Cluster a groom by root position and shape, and fit each cluster (eq. 1–2).

    By default about 50 strands a cluster (at most 400 clusters). Deterministic
    for a seed."""
    n = groom.strand_count
    if clusters is not None and strands_per_cluster is not None:
        raise ValueError("give clusters or strands_per_cluster, not both")
    if clusters is None:
        per = strands_per_cluster or 50
        if per < 1:
            raise ValueError(f"strands_per_cluster = {per} must be at least 1")
        clusters = min(400, max(1, round(n / per)))
    if clusters < 1:
        raise ValueError(f"clusters = {clusters} must be at least 1")
    res = resample(groom)
    lo, hi = groom.bounds()
    scale = float(np.max(hi - lo)) or 1.0
    roots = (res[:, 0] - lo) / scale
    shape = (res[:, :: max(1, SAMPLES_T // 8)] - res[:, :1]).reshape(n, -1) / scale
    features = np.hstack([roots, shape_weight * shape / np.sqrt(shape.shape[1] / 3)])
    labels = _kmeans(features, clusters, seed)
    groups = [res[labels == c] for c in range(labels.max() + 1)]
    lengths = groom.lengths()
    radius = float(np.median(groom.radii)) if groom.radii is not None else 0.0
    floor = max(radius, 1e-3 * float(np.median(lengths)))
    cylinders = [fit_cylinder(g, floor) for g in groups]
    return Clusters(groom, labels, cylinders, _macro_groups(groups, macro_tolerance), res)
