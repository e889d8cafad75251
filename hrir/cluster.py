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

from . import bspline, checks, vectors
from .groom import Groom

SAMPLES_T = 32  # samples along t for fitting
CTRL_T = 10  # control points of T
CTRL_PROFILE = 8  # control points of A, B and θ


RESAMPLE_BLOCK = 1 << 13  # strands resampled at a time: their temporaries stay small and in cache


def resample(groom: Groom, m: int = SAMPLES_T, extent: np.ndarray | None = None, radii: bool = False):
    """Every strand at m points equally spaced in its own relative arc length: S x m x 3.

    `extent` (S, in (0, 1]): strand i is sampled at the relative arc lengths
    u / extent_i, u = 0..1 in m steps, so that a strand of extent e reaches
    its tip at u = e (see `present`, Clusters.extent); the sample past its
    tip, which the fit weighs in part (`reaching`), continues its last
    segment straight, the rest stay there. `radii` True returns (points,
    radii S x m, or None where the groom has none) at the same places.

    Vectorized over strands: with key = 2 x strand + relative arc length, the
    keys rise through the whole groom, so one searchsorted serves a block of
    strands; blocks of RESAMPLE_BLOCK keep each temporary a few MB (at 100 K
    strands whole-groom temporaries were ~1 GB of fresh pages, a third of the
    time). The arc lengths are one cumulative sum over the groom, as before."""
    pts = groom.points.astype(np.float64)
    off = groom.offsets
    seg = vectors.lengths(np.diff(pts, axis=0))
    seg[off[1:-1] - 1] = 0.0  # no length across the jump between strands
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    u = np.linspace(0.0, 1.0, m)
    out = np.empty((groom.strand_count, m, 3))
    rad = groom.radii.astype(np.float64) if radii and groom.radii is not None else None
    out_r = np.empty((groom.strand_count, m)) if rad is not None else None
    for first in range(0, groom.strand_count, RESAMPLE_BLOCK):
        last = min(first + RESAMPLE_BLOCK, groom.strand_count)
        o = off[first : last + 1]
        counts = np.diff(o)
        c = cum[o[0] : o[-1]]
        start = np.repeat(cum[o[:-1]], counts)
        total = np.repeat(cum[o[1:] - 1] - cum[o[:-1]], counts)
        strand = np.repeat(np.arange(first, last), counts)
        key = 2.0 * strand + (c - start) / total
        if extent is None:
            at = np.broadcast_to(u[None, :], (last - first, m))
        else:  # past the tip: one step on along the last segment, then held
            e = extent[first:last, None]
            at = np.minimum(u[None, :] / e, np.minimum(1.0 + 1.0 / ((m - 1) * e), 1.9))
        want = (2.0 * np.arange(first, last)[:, None] + at).ravel()
        hi = np.clip(np.searchsorted(key, want, side="left"), 1, len(key) - 1)
        hi = np.maximum(hi, np.repeat(o[:-1] - o[0] + 1, m))  # stay inside the strand
        hi = np.minimum(hi, np.repeat(o[1:] - o[0] - 1, m))
        lo = hi - 1
        w = ((want - key[lo]) / np.maximum(key[hi] - key[lo], 1e-300)).clip(0.0, None)  # > 1: past the tip
        p = pts[o[0] : o[-1]]
        out[first:last] = (p[lo] * (1.0 - w)[:, None] + p[hi] * w[:, None]).reshape(last - first, m, 3)
        if out_r is not None:
            r = rad[o[0] : o[-1]]
            out_r[first:last] = np.maximum(r[lo] * (1.0 - w) + r[hi] * w, 0.0).reshape(last - first, m)
    return (out, out_r) if radii else out


def _mean_paths(strands: np.ndarray, labels: np.ndarray) -> np.ndarray:
    """Per cluster the mean of its strands at each t (C x m x 3)."""
    m = strands.shape[1]
    count = labels.max() + 1
    key = (labels[:, None] * m + np.arange(m)[None, :]).ravel()  # (cluster, t) of every sample
    reached = np.bincount(key, None, count * m)
    total = [np.bincount(key, strands[..., d].ravel(), count * m) for d in range(3)]
    return (np.stack(total, axis=-1) / np.maximum(reached, 1e-300)[:, None]).reshape(count, m, 3)


def _followed(values: np.ndarray, here: np.ndarray, starts: np.ndarray) -> np.ndarray:
    """Per cluster (strands sorted by cluster, each starting at `starts`) the
    mean of `values` (S x m x k) at t = 0, then moved at each step by the mean
    step of the strands that reach the next t (weighed by `here`, S x m in
    [0, 1], `reaching`): C x m x k.
    Where a strand ends the mean does not jump toward the others, it goes on as
    they go on (a plain mean of the strands still there kinked the axis, and
    folded the shells, at every tip)."""
    first = _per_cluster(values[:, 0], starts) / _per_cluster(np.ones(len(values)), starts)[:, None]
    step = np.diff(values, axis=1) * here[:, 1:, None]  # a strand reaching t_{k+1} reached t_k
    moved = _per_cluster(step, starts) / np.maximum(_per_cluster(here[:, 1:], starts), 1e-300)[..., None]
    return np.concatenate([first[:, None], first[:, None] + np.cumsum(moved, axis=1)], axis=1)


def _along_axis(paths: np.ndarray, labels: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Where each point (S x 3) lies along its cluster's axis (`paths`, C x m x 3,
    a polyline over t = 0..1, continued straight past its end for as long
    again): the t of its closest point, up to 2."""
    m = paths.shape[1]
    end = paths[:, -1] + (paths[:, -1] - paths[:, -2]) * (m - 1)  # the last segment's direction, t up to 2
    line = np.concatenate([paths, end[:, None]], axis=1)  # C x (m + 1) x 3
    at = np.linspace(0.0, 1.0, m)
    at = np.concatenate([at, [2.0]])
    out = np.empty(len(points))
    for first in range(0, len(points), RESAMPLE_BLOCK):  # a block of strands: temporaries of a few MB
        k = slice(first, first + RESAMPLE_BLOCK)
        a, b = line[labels[k], :-1], line[labels[k], 1:]  # n x m x 3 segments
        d = b - a
        f = np.clip(np.einsum("nmi,nmi->nm", points[k, None] - a, d) / np.maximum((d * d).sum(-1), 1e-300), 0, 1)
        gap = ((a + f[..., None] * d - points[k, None]) ** 2).sum(-1)
        j = gap.argmin(axis=1)
        rows = np.arange(len(j))
        out[k] = at[j] + f[rows, j] * (at[j + 1] - at[j])
    return out


def tip_extent(groom: Groom, labels: np.ndarray, m: int, relative: np.ndarray | None = None) -> np.ndarray:
    """Where each strand ends along its cluster (S, in (0, 1]): the t of its
    tip on the cluster's axis over the furthest tip's (see Clusters.extent).

    The axis is the strands' mean path, every strand in its own relative arc
    length (`relative`, as the k-means had them); it ends at the mean of the
    tips, so it is continued straight past its end and each tip found on it
    [a second pass, on the axis of the strands so resampled, moved the
    extents by 0.8 % on average on the TressFX ponytail, as much as a third
    pass moved them again]. Found along the axis, not from the lengths
    alone: on a bend the outer strands are longer and still end in the same
    cross section (e = 1). A strand's length over its cluster's longest is a
    floor [a strand that curls back has its tip near the root, and is not a
    short one]; a tip within half a sample step of the furthest counts as
    reaching it, and e is rounded up to a quarter step [rigid copies, whose
    float32 points differ by rounding, get the same samples: resampled at
    tips a millionth apart, 25-long strands moved their fit by 2e-5]."""
    relative = resample(groom, m) if relative is None else relative
    lengths = groom.lengths()
    count = labels.max() + 1
    longest = np.zeros(count)
    np.maximum.at(longest, labels, lengths)
    reach = _along_axis(_mean_paths(relative, labels), labels, relative[:, -1])
    furthest = np.zeros(count)
    np.maximum.at(furthest, labels, reach)
    extent = np.maximum(reach / np.maximum(furthest[labels], 1e-300), lengths / np.maximum(longest[labels], 1e-300))
    extent = np.clip(extent, 1e-12, 1.0)
    extent[extent > 1.0 - 0.5 / (m - 1)] = 1.0
    grain = 4.0 * (m - 1)
    return np.minimum(np.ceil(extent * grain - 1e-6) / grain, 1.0)


def reaching(extent: np.ndarray, m: int) -> np.ndarray:
    """`present` at the m samples t = 0..1 as weights for the fit (S x m): 1 up
    to a strand's tip, then falling to 0 over one step [the sample past the
    tip (`resample` continues the strand one step there) counts by the share
    of that step the strand covers: all or nothing made the fit jump as a tip
    crossed a sample, which float32 rounding alone can do]."""
    t = np.linspace(0.0, 1.0, m)
    return np.clip(1.0 + (extent[:, None] - t[None, :]) * (m - 1), 0.0, 1.0)


def present(extent: np.ndarray | None, t: np.ndarray) -> np.ndarray | None:
    """Bool S x len(t): whether each strand reaches t along its cluster (t at
    most its extent, tip_extent); None where the extents are not known."""
    if extent is None:
        return None
    return np.asarray(t, np.float64)[None, :] <= extent[:, None] * (1.0 + 1e-9)


DIRECT_KMEANS = 400  # more clusters than this are found in two levels (_two_level_kmeans)


def _kmeans(x: np.ndarray, k: int, seed: int, iterations: int = 25) -> np.ndarray:
    """Labels of a seeded k-means++ (deterministic for a seed); above
    DIRECT_KMEANS clusters in two levels, whose cost grows with √k, not k."""
    if k > DIRECT_KMEANS and len(x) > k:
        return _two_level_kmeans(x, k, seed, iterations)
    return _direct_kmeans(x, k, seed, iterations)


def _two_level_kmeans(x: np.ndarray, k: int, seed: int, iterations: int) -> np.ndarray:
    """k-means in two levels [choice]: √k groups first, then each group split
    into clusters in proportion to its strands (at least one). Every level is
    the direct k-means; a cluster never spans two groups, which costs some
    within-cluster spread at the groups' borders (measured in bench_clusters)."""
    groups = _direct_kmeans(x, max(2, round(np.sqrt(k))), seed, iterations)
    sizes = np.bincount(groups)
    share = np.maximum(1, np.round(sizes * (k / len(x))).astype(int))
    labels = np.empty(len(x), int)
    start = 0
    for g in range(len(sizes)):
        members = np.flatnonzero(groups == g)
        inner = _direct_kmeans(x[members], int(min(share[g], len(members))), seed + 1 + g, iterations)
        labels[members] = start + inner
        start += inner.max() + 1
    return _dense(labels)


def _dense(labels: np.ndarray) -> np.ndarray:
    """Labels renumbered 0.. in order of first appearance, empty ones dropped."""
    present, first = np.unique(labels, return_index=True)
    order = np.argsort(first)
    remap = np.empty(labels.max() + 1, int)
    remap[present[order]] = np.arange(len(order))
    return remap[labels]


def _direct_kmeans(x: np.ndarray, k: int, seed: int, iterations: int = 25) -> np.ndarray:
    """Labels of a seeded k-means++ over all of x (deterministic for a seed)."""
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
    # Lloyd's iterations on a subsample of at most max(8192, 16 k) points (16 per
    # centre), then every point assigned once: on the 20 K-strand synthetic groom
    # 3.3x faster than full iterations for a within-cluster spread 3.6 % larger.
    # float32 distances (argmin needs no |x|² term): twice the speed of float64;
    # stop once fewer than 1 in 1000 labels change (the tail moves almost nothing)
    limit = max(8192, 16 * k)
    fit = x[np.sort(rng.choice(n, limit, replace=False))] if n > limit else x
    fit32 = fit.astype(np.float32)

    def assign(points32, centres):
        c32 = centres.astype(np.float32)
        return ((c32 * c32).sum(1)[None, :] - 2.0 * (points32 @ c32.T)).argmin(1)

    labels = np.zeros(len(fit), int)
    for iteration in range(iterations):
        new = assign(fit32, c)
        changed = int((new != labels).sum())
        labels = new
        if iteration > 0 and changed * 1000 < len(fit):
            break
        counts = np.bincount(labels, minlength=k)
        # every dimension's sums in one bincount (key: label x dims + dimension), each summed in point order
        dims = x.shape[1]
        keys = (labels[:, None] * dims + np.arange(dims)[None, :]).ravel()
        sums = np.bincount(keys, weights=fit.ravel(), minlength=k * dims).reshape(k, dims)
        filled = counts > 0
        c[filled] = sums[filled] / counts[filled, None]
    if len(fit) < n:
        labels = assign(x.astype(np.float32), c)
    return _dense(labels)


def reference_normal(tangent: np.ndarray) -> np.ndarray:
    """Unit vectors normal to `tangent` (... x 3), from the world axis least aligned with each."""
    tangent = np.asarray(tangent, np.float64)
    axis = np.eye(3)[np.argmin(np.abs(tangent), axis=-1)]
    r = np.cross(tangent, axis)
    return r / vectors.lengths(r, keepdims=True)


def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.einsum("...i,...i->...", a, b)[..., None]


def rotation_minimizing_frames(points: np.ndarray, tangents: np.ndarray):
    """(r, s) along curves by double reflection (Wang et al. 2008); no flips on
    straight or inflecting curves. points, tangents: n x 3, or C x n x 3 for C
    curves at once (the loop runs along n, vectorized over the curves)."""
    points = np.asarray(points, np.float64)
    tangents = np.asarray(tangents, np.float64)
    single = points.ndim == 2
    if single:
        points, tangents = points[None], tangents[None]
    n = points.shape[1]
    r = np.empty_like(points)
    r[:, 0] = reference_normal(tangents[:, 0])
    for i in range(n - 1):
        v1 = points[:, i + 1] - points[:, i]
        c1 = _dot(v1, v1)
        moved = c1 >= 1e-30
        c1 = np.where(moved, c1, 1.0)
        rl = r[:, i] - (2 / c1) * _dot(v1, r[:, i]) * v1
        tl = tangents[:, i] - (2 / c1) * _dot(v1, tangents[:, i]) * v1
        v2 = tangents[:, i + 1] - tl
        c2 = _dot(v2, v2)
        turned = c2 >= 1e-30
        nxt = np.where(turned, rl - (2 / np.where(turned, c2, 1.0)) * _dot(v2, rl) * v2, rl)
        nxt = np.where(moved, nxt, r[:, i])
        nxt -= _dot(nxt, tangents[:, i + 1]) * tangents[:, i + 1]
        r[:, i + 1] = nxt / vectors.lengths(nxt, keepdims=True)
    s = np.cross(tangents, r)
    return (r[0], s[0]) if single else (r, s)


def frames(trajectories: np.ndarray, orientation: np.ndarray, t):
    """Positions, unit tangents and the normal-plane axes (r, s) of C trajectories
    (C x CTRL x 3 control points) at t: each C x len(t) x 3. The frame is
    rotation-minimizing, marched on a dense grid that contains t, then turned by
    each cylinder's orientation ψ."""
    t = np.atleast_1d(np.asarray(t, np.float64))
    dense = np.linspace(0, 1, max(64, 4 * len(t)))
    grid = np.union1d(dense, t)
    ctrl = np.asarray(trajectories, np.float64)
    pos = np.einsum("gk,ckd->cgd", bspline.basis(grid, ctrl.shape[1]), ctrl)
    tan = np.gradient(pos, grid, axis=1)
    tan /= np.maximum(vectors.lengths(tan, keepdims=True), 1e-300)
    at = np.searchsorted(grid, t)
    end = int(at.max()) + 1 if len(at) else 1  # marched only as far as t reaches (t = [0] needs no march)
    r, s = rotation_minimizing_frames(pos[:, :end], tan[:, :end])
    c = np.cos(orientation)[:, None, None]
    sn = np.sin(orientation)[:, None, None]
    r, s = r[:, at], s[:, at]
    return pos[:, at], tan[:, at], c * r + sn * s, -sn * r + c * s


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
        pos, tan, r, s = frames(self.trajectory[None], np.array([self.orientation]), t)
        return pos[0], tan[0], r[0], s[0]

    def profile(self, t):
        """A(t), B(t), θ(t)."""
        return (
            bspline.evaluate(self.half_a, t)[:, 0],
            bspline.evaluate(self.half_b, t)[:, 0],
            bspline.evaluate(self.twist, t)[:, 0],
        )


def _per_cluster(values: np.ndarray, starts: np.ndarray) -> np.ndarray:
    """Sums of per-strand values over each cluster (strands sorted by cluster, each starting at `starts`)."""
    return np.add.reduceat(values, starts, axis=0)


PROFILE_BLOCK = 256  # clusters whose profiles are fitted at a time (their strands' temporaries stay a few MB)


def _profiles_of(strands, labels, counts, starts, pos, r, s, floor, here=None):
    """ψ, A, B (C x m, before the spline fit) and θ of clusters whose strands
    (sorted by cluster, labels from 0) are given: fit_cylinders' arithmetic.
    `here` (S x m in [0, 1], `reaching`) weighs every sum, and θ follows the
    strands that reach each next t (see _followed); None: every strand
    everywhere."""
    d = strands - np.repeat(pos, counts, axis=0)
    x = np.einsum("kmi,kmi->km", d, np.repeat(r, counts, axis=0))
    y = np.einsum("kmi,kmi->km", d, np.repeat(s, counts, axis=0))
    partial = here is not None
    if here is None:
        here, reached = np.ones(x.shape), counts[:, None].astype(np.float64)
    else:
        reached = _per_cluster(here, starts)  # C x m, at least 1: a cluster's longest strand reaches every t
    moments = _per_cluster(np.stack([x * x, y * y, x * y], axis=2) * here[..., None], starts) / reached[..., None]
    cxx, cyy, cxy = moments[..., 0], moments[..., 1], moments[..., 2]
    psi = 0.5 * np.arctan2(2 * cxy.sum(1), (cxx - cyy).sum(1))
    c, sn = np.cos(psi)[labels, None], np.sin(psi)[labels, None]
    x, y = c * x + sn * y, -sn * x + c * y
    spread = _per_cluster(np.stack([x * x, y * y], axis=2) * here[..., None], starts) / reached[..., None]
    half_a = np.maximum(2 * np.sqrt(spread[..., 0]), floor)  # C x m
    half_b = np.maximum(2 * np.sqrt(spread[..., 1]), floor)
    xa, yb = x / half_a[labels], y / half_b[labels]
    phase = np.arctan2(yb, xa)  # S x m
    advance = np.unwrap(phase - phase[:, :1], axis=1)  # a strand's samples past its tip come last: no effect
    weight = ((xa**2 + yb**2) * here).sum(1) / here.sum(1) + 1e-12
    if partial:  # the mean turn from t to the next of the strands that reach it, summed (see _followed)
        turn = _per_cluster(weight[:, None] * here[:, 1:] * np.exp(1j * np.diff(advance, axis=1)), starts)
        theta = np.concatenate([np.zeros((len(turn), 1)), np.cumsum(np.angle(turn), axis=1)], axis=1)
    else:
        theta = np.unwrap(np.angle(_per_cluster(weight[:, None] * here * np.exp(1j * advance), starts)), axis=1)
    return psi, half_a, half_b, theta


def fit_cylinders(strands: np.ndarray, labels: np.ndarray, floor: float, here=None) -> list[Cylinder]:
    """Fit {T, A, B, θ} (eq. 1–2) to every cluster at once; strands resampled at
    the same t (S x m x 3), labels dense from 0. `here` (S x m in [0, 1],
    `reaching`): where each strand reaches; every moment at t is over the strands that
    reach t, and T and θ move as those strands move (`_followed`; None: every
    strand everywhere).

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
    order = np.argsort(labels, kind="stable")
    strands, labels = strands[order], labels[order]  # sorted by cluster: sums read runs, no gathers
    counts = np.bincount(labels)
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    if here is not None and np.all(here):
        here = None
    if here is None:
        paths = _per_cluster(strands, starts) / counts[:, None, None]
    else:
        here = np.asarray(here, np.float64)[order]
        paths = _followed(strands, here, starts)
    ctrl = bspline.fit(t, paths.transpose(1, 0, 2), CTRL_T).transpose(1, 0, 2)  # C x CTRL x 3
    pos, _, r, s = frames(ctrl, np.zeros(len(ctrl)), t)
    psi = np.empty(len(ctrl))
    half_a, half_b, theta = (np.empty((len(ctrl), m)) for _ in range(3))
    for c0 in range(0, len(ctrl), PROFILE_BLOCK):  # whole clusters a block: their sums are the same runs
        k = slice(c0, min(c0 + PROFILE_BLOCK, len(ctrl)))
        first, last = starts[c0], starts[k.stop] if k.stop < len(ctrl) else len(strands)
        psi[k], half_a[k], half_b[k], theta[k] = _profiles_of(
            strands[first:last],
            labels[first:last] - c0,
            counts[k],
            starts[k] - first,
            pos[k],
            r[k],
            s[k],
            floor,
            None if here is None else here[first:last],
        )
    fits = [bspline.fit(t, v.T, CTRL_PROFILE).T for v in (half_a, half_b, theta)]  # each C x CTRL_PROFILE
    # control points at least `floor`: a B-spline lies in its control points' hull, so A, B >= floor
    # everywhere (the least squares undershot below 0 where a cluster's strands end and A, B drop fast)
    fits[0], fits[1] = np.maximum(fits[0], floor), np.maximum(fits[1], floor)
    return [Cylinder(ctrl[k], fits[0][k], fits[1][k], fits[2][k], float(psi[k])) for k in range(len(ctrl))]


def fit_cylinder(strands: np.ndarray, floor: float) -> Cylinder:
    """The generalized cylinder of one cluster's strands (k x m x 3): fit_cylinders for one."""
    return fit_cylinders(strands, np.zeros(len(strands), np.int64), floor)[0]


@dataclasses.dataclass
class Clusters:
    groom: Groom
    labels: np.ndarray  # strand -> cluster
    cylinders: list[Cylinder]
    macro: np.ndarray  # cluster -> macro-cluster (the index of its representative cluster)
    resampled: np.ndarray  # S x m x 3 strands at common t (each over t ∈ [0, its extent], see resample)
    # S: the t where each strand ends along its cluster, 1 the furthest tip (tip_extent, present); None: all 1
    extent: np.ndarray | None = None
    radii: np.ndarray | None = None  # S x m: the strands' radii where `resampled` samples them; None: none known

    @property
    def count(self) -> int:
        return len(self.cylinders)

    def members(self, c: int) -> np.ndarray:
        return np.flatnonzero(self.labels == c)


def _macro_groups(paths: np.ndarray, sizes: np.ndarray, tolerance: float):
    """Clusters whose mean paths (C x m x 3) agree after the best rigid motion
    (Kabsch) share a macro id: the index of the first such cluster. Returns the
    ids and, per member, the rotation R with (path_rep − c_rep)·Rᵀ + c_member ≈
    path_member. A rigid motion keeps each sample's distance to the path's
    centroid, so only clusters whose distance profiles already agree are aligned."""
    centroid = paths.mean(axis=1, keepdims=True)
    centred = paths - centroid
    profile = vectors.lengths(centred)
    lengths = vectors.lengths(np.diff(paths, axis=1)).sum(1)
    macro = np.arange(len(paths))
    motions: dict[int, np.ndarray] = {}
    reps: dict[int, list[int]] = {}  # representatives by strand count: only equal counts can match
    for i in range(len(paths)):
        same = reps.setdefault(int(sizes[i]), [])
        if same:
            r = np.array(same)
            limit = tolerance * np.maximum(lengths[r], 1e-300)
            close = r[np.abs(profile[r] - profile[i]).max(1) < 2 * limit]
            for j in close:
                u, _, vt = np.linalg.svd(centred[i].T @ centred[j])
                rot = u @ np.diag([1, 1, np.sign(np.linalg.det(u @ vt))]) @ vt
                if np.sqrt(((centred[i] @ rot - centred[j]) ** 2).sum(1).mean()) < tolerance * lengths[j]:
                    macro[i] = j
                    motions[i] = rot
                    break
        if macro[i] == i:
            same.append(i)
    return macro, motions


def _share_fits(cylinders: list[Cylinder], macro: np.ndarray, motions: dict, centroid: np.ndarray) -> None:
    """Replace each macro member's cylinder by its representative's moved rigidly
    onto it (NOTES §1: one fit per macro-cluster). Control points move with the
    motion; the frame's start normal comes from world axes, so ψ becomes the
    angle from the member's own start normal to the moved one (the rest of the
    RMF moves with the curve). All members at once."""
    if not motions:
        return
    members = np.array(sorted(motions))
    reps = macro[members]
    rots = np.array([motions[i] for i in members])
    ctrl = np.array([cylinders[j].trajectory for j in reps])
    shift = centroid[members] - np.einsum("cd,ced->ce", centroid[reps], rots)
    moved = np.einsum("ckd,ced->cke", ctrl, rots) + shift[:, None]
    _, _, r0, s0 = frames(moved, np.zeros(len(members)), [0.0])
    orient = np.array([cylinders[j].orientation for j in reps])
    _, _, want, _ = frames(ctrl, orient, [0.0])
    w = np.einsum("cd,ced->ce", want[:, 0], rots)
    delta = np.arctan2(np.einsum("ci,ci->c", w, s0[:, 0]), np.einsum("ci,ci->c", w, r0[:, 0]))
    for n, (i, j) in enumerate(zip(members, reps, strict=True)):
        rep = cylinders[j]
        cylinders[i] = Cylinder(moved[n], rep.half_a, rep.half_b, rep.twist, float(delta[n]))


STRANDS_PER_CLUSTER = 25  # bench_study: against 50, +1.3 dB (fanning strands made fat clusters) at 2x the HSVs
MAX_CLUSTERS = 400  # the default cap: 294 K HSVs at the default shells; None lifts it (the panel shows the cost)


def cluster_count(
    strands: int, clusters: int | None = None, strands_per_cluster: int | None = None, max_clusters=MAX_CLUSTERS
) -> int:
    """How many clusters `build` makes for a groom of `strands` (the panel shows
    the cost of a setting with it before anything is built)."""
    if clusters is None:
        per = STRANDS_PER_CLUSTER if strands_per_cluster is None else strands_per_cluster
        per = checks.whole("strands_per_cluster", per, 1)
        clusters = max(1, round(strands / per))
        if max_clusters is not None:
            clusters = min(checks.whole("max_clusters", max_clusters, 1), clusters)
    return checks.whole("clusters", clusters, 1)


def build(
    groom: Groom,
    clusters: int | None = None,
    strands_per_cluster: int | None = None,
    seed: int = 0,
    shape_weight: float = 0.5,
    macro_tolerance: float = 0.01,
    max_clusters: int | None = MAX_CLUSTERS,
) -> Clusters:
    """Cluster a groom by root position and shape, and fit each cluster (eq. 1–2).

    By default about STRANDS_PER_CLUSTER strands a cluster, at most
    `max_clusters` (None: no cap; an explicit `clusters` is never capped).
    Deterministic for a seed."""
    n = groom.strand_count
    if clusters is not None and strands_per_cluster is not None:
        raise ValueError("give clusters or strands_per_cluster, not both")
    seed = checks.whole("seed", seed, 0)
    shape_weight = checks.real("shape_weight", shape_weight, 0.0)
    macro_tolerance = checks.real("macro_tolerance", macro_tolerance, 0.0)
    clusters = cluster_count(n, clusters, strands_per_cluster, max_clusters)
    res = resample(groom)
    lo, hi = groom.bounds()
    scale = float(np.max(hi - lo)) or 1.0
    roots = (res[:, 0] - lo) / scale
    shape = (res[:, :: max(1, SAMPLES_T // 8)] - res[:, :1]).reshape(n, -1) / scale
    features = np.hstack([roots, shape_weight * shape / np.sqrt(shape.shape[1] / 3)])
    labels = _kmeans(features, clusters, seed)
    return _fit(groom, res.shape[1], labels, macro_tolerance, res)


def _fit(groom: Groom, m: int, labels: np.ndarray, macro_tolerance: float, relative=None) -> Clusters:
    """Cylinders of the labelled strands, then macro-clusters sharing one fit.

    A cluster's t runs to its furthest tip [issue 29: with every strand in
    its own relative arc length, as the k-means compares shapes, t = 1 was
    the mean of the strands' tips, so the shells ended where the average
    strand does, short of the long ones: 6 px of 128 on the TressFX
    ponytail, whose strands in a cluster differ by 19 % in length]: a strand
    ending at e along its cluster (`tip_extent`) is sampled in its relative
    arc length over t ∈ [0, e] and counts where it reaches (`present`), so
    the cylinder follows the strands still there and ends at the furthest
    tip, and the sections past a short strand's tip cross it no more
    (hrir.shells: the opacity thins toward the tips as the strands end).
    `relative`: the strands resampled in their own arc length, if made."""
    lengths = groom.lengths()
    radius = float(np.median(groom.radii)) if groom.radii is not None else 0.0
    floor = max(radius, 1e-3 * float(np.median(lengths)))
    extent = tip_extent(groom, labels, m, relative)
    res, radii = resample(groom, m, None if (extent == 1.0).all() else extent, radii=True)
    cylinders = fit_cylinders(res, labels, floor, reaching(extent, m))
    paths = np.array([cyl.trajectory for cyl in cylinders])  # affine-equivariant stand-in for the mean paths
    paths = np.einsum("mk,ckd->cmd", bspline.basis(np.linspace(0, 1, res.shape[1]), CTRL_T), paths)
    macro, motions = _macro_groups(paths, np.bincount(labels), macro_tolerance)
    _share_fits(cylinders, macro, motions, paths.mean(axis=1))
    return Clusters(groom, labels, cylinders, macro, res, extent, radii)


def refit(previous: Clusters, groom: Groom, macro_tolerance: float = 0.01) -> Clusters:
    """The same strands moved or deformed (an animated groom): keep the clusters'
    membership and fit only the cylinders again, skipping the k-means, which is
    most of `build`'s time. Raises ValueError when the strand count changed."""
    if groom.strand_count != previous.groom.strand_count:
        raise ValueError(
            f"refit: the groom has {groom.strand_count} strands, the clusters were made for "
            f"{previous.groom.strand_count}; build them again"
        )
    return _fit(groom, previous.resampled.shape[1], previous.labels, macro_tolerance)
