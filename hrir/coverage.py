"""The shells' opacity made the strands' (issue 29): each sector's records show,
on the whole, what its strands of their own radius cover.

What the strands cover. A sector of layer j is a piece of the ring between
the radii R_i = v_j and R_o = v_{j+1} (in the cluster's radius), holding
strands whose optical depth straight through the ring is d
(hrir.shells.optical_depth: Σ 2r ρ Δv / area). A line at the azimuth φ to
the sector's arc (φ = π/2: along the radius, the face seen head on) meets
the face at R_o at the impact parameter p = R_o |cos φ| and runs through the
ring, on its side of the axis, for

    ℓ(φ) = R_o |sin φ| − √max(R_i² − p², 0)

(the chord between the two circles; all of it past p > R_i), in units of the
thickness R_o − R_i: `path` (1 head on, 0 at the rim). The strands at
independent places cover 1 − exp(−d ℓ(φ)) of that line (Beer–Lambert: the
expected coverage of a layer of strands of projected width 2r at n per unit
area over a length ℓ is 1 − exp(−2r n ℓ)), which is what Cycles and EEVEE
show of the curves. A face is seen over the width ∝ |sin φ| it projects to,
so what it shows of a view is α(φ) |sin φ|, and its **projected opacity**

    M = (1/2π) ∫ α(φ) |sin φ| dφ      (over every direction in its plane)

is the share of a view's picture it covers, averaged over the directions a
tube's faces take (a cluster seen from any side turns its faces through all
of them). For thin hair M = d (1 + κ)/2, κ = R_i / R_o: exactly the strands'
own projected area per unit face width, whatever φ. (`face_opacity`.)

What a record shows. A DB record's α at a view azimuth is eq. 5's trace of a
random sector (hrir.tracer): its own angular law (a ray crosses the unit
square's mean chord 1/(|cos φ| + |sin φ|), not the ring's), and an opacity set
by the sample's strands, not by any radius. Its M (`record_opacity`: the
pixels' mean α, linear between view bins as the blend reads it, times
|sin φ|, averaged) is what it shows the same way.

The match. Per sector, τ_a (the DB's mean density, its first look-up
feature) is chosen so that the records its DB neighbours blend show the
strands' M (`sector_records`: a bracketed search, τ_s and τ_t kept, so the
records still place the density where the strands are); where even the
faintest records near those centroids show more (a single thin strand: the
DB's strands are all at least sigma_min wide, unit peak), the neighbours'
weights are scaled down by M_strands / M_records, which scales the record's
α and e alike (α ∝ the weights in the blend; e / α, the reflectance, is
unchanged); where the DB's densest records show less, they are what shows.
No constant is tuned: the ring's geometry and the DB's own records give
every number. Mean α over a view then follows the strands' radius (checked
against strands drawn as ribbons of their radius: tests/test_coverage.py).
"""

from __future__ import annotations

import numpy as np

from .shells import Shells, layer_radii

AZIMUTHS = 2048  # quadrature points of M's integral over the circle (midpoints)
DEPTHS = np.concatenate([[0.0], np.geomspace(1e-6, 1e3, 768)])  # face_opacity's table in d
ITERATIONS = 6  # sector_records' search steps (each one DB neighbours call over the unsettled sectors)
SETTLED = 0.01  # a sector whose records show at most this share less than its M is settled
CURVE_BINS = 64  # the first guess's τ_a -> M curve: DB samples in this many bins of τ_a

_PHI = (np.arange(AZIMUTHS) + 0.5) * (2.0 * np.pi / AZIMUTHS)
_RECORDS: dict[tuple, tuple] = {}  # by the DB's parameters and checksum: (M per sample, guess curve)


def path(phi: np.ndarray, kappa: float) -> np.ndarray:
    """ℓ(φ) through a ring of radii κ and 1 on one side of its axis, in units
    of its thickness 1 − κ (see the module's text)."""
    s, c = np.abs(np.sin(phi)), np.cos(phi)
    return (s - np.sqrt(np.maximum(kappa * kappa - c * c, 0.0))) / (1.0 - kappa)


def face_opacity(depth: np.ndarray, kappa: float) -> np.ndarray:
    """M of a sector whose strands have the optical depth `depth` through its
    ring (inner over outer radius κ) at normal incidence (any shape; from a
    table over DEPTHS, linear between its points)."""
    depth = np.asarray(depth, np.float64)
    ell = path(_PHI, kappa)
    weight = np.abs(np.sin(_PHI)) / AZIMUTHS
    table = (-np.expm1(-DEPTHS[:, None] * ell[None, :])) @ weight
    return np.interp(np.minimum(depth, DEPTHS[-1]), DEPTHS, table)


def record_opacity(db) -> np.ndarray:
    """M of every DB sample's records (samples): the mean α over the pixels at
    each view bin (α is the same for every light, eq. 5), linear between the
    bins as hrir.db's blend reads them, times |sin φ|, averaged over φ."""
    return _of(db)[0]


def _of(db):
    key = (db.params.content_hash(), db.checksum)
    if key not in _RECORDS:
        rec = db.records()  # samples x views x lights x 2 x pixels
        alpha = rec[:, :, 0, 1].mean(axis=-1).astype(np.float64)  # samples x views
        del rec
        views = alpha.shape[1]
        x = _PHI * (views / (2.0 * np.pi))
        lo = np.floor(x).astype(np.int64) % views
        f = x - np.floor(x)
        weight = np.abs(np.sin(_PHI)) / AZIMUTHS
        masses = alpha[:, lo] @ ((1.0 - f) * weight) + alpha[:, (lo + 1) % views] @ (f * weight)
        tau_a = db.features()[:, 0].astype(np.float64)
        _RECORDS[key] = (masses, _guess_curve(tau_a, masses), float(tau_a.max(initial=0.0)))
    return _RECORDS[key]


def _guess_curve(tau_a: np.ndarray, masses: np.ndarray):
    """M's mean over the DB samples in CURVE_BINS bins of τ_a (equal counts),
    made non-decreasing, from (0, 0): the search's first guess of τ_a."""
    order = np.argsort(tau_a, kind="stable")
    parts = np.array_split(order, min(CURVE_BINS, max(1, len(order))))
    x = np.array([tau_a[p].mean() for p in parts if len(p)])
    y = np.maximum.accumulate(np.array([masses[p].mean() for p in parts if len(p)]))
    return np.concatenate([[0.0], x]), np.concatenate([[0.0], y])


def sector_targets(shells: Shells) -> np.ndarray:
    """M of every sector's strands (flat, C·L·S·U), from shells.optical_depth."""
    radii = layer_radii(shells.layers, shells.v_core)
    depth = shells.optical_depth.astype(np.float64)
    out = np.empty(depth.shape)
    for j in range(shells.layers):
        out[:, j] = face_opacity(depth[:, j], radii[j] / radii[j + 1])
    return out.ravel()


def _shown(db, tau: np.ndarray):
    """The DB neighbours of τ, their weights and the M their blend shows."""
    ids, w = db.neighbours(tau)
    masses = record_opacity(db)
    return ids, w, (w * np.where(ids >= 0, masses[np.maximum(ids, 0)], 0.0)).sum(axis=1)


def sector_records(db, tau: np.ndarray, target: np.ndarray):
    """τ (n x 3, float32) with τ_a searched so that the records of its DB
    neighbours show M = `target` (n), and the neighbours (ids, weights scaled
    down where the records show more; see the module's text). τ_a starts at
    the DB's mean M-for-τ_a curve and, where that shows less than the target,
    is searched up (bracketed: a step proportional to the shortfall, or
    halving); where it shows more the weights' scaling makes M exact, so the
    search runs only on the few sectors short of theirs. Sectors with no
    strands (target 0) keep τ_a = 0 and show nothing."""
    _, (curve_x, curve_y), top = _of(db)
    tau = np.array(tau, np.float64).reshape(-1, 3)
    target = np.asarray(target, np.float64).ravel()
    tau[:, 0] = np.where(target > 0.0, np.interp(target, curve_y, curve_x), 0.0)
    ids, w, shown = _shown(db, tau)
    # where the records show too much, their weights are scaled down (exact in M): search up only
    short = np.maximum(target - shown, 0.0)
    todo = np.flatnonzero(short > SETTLED * target)
    x, now, want = tau[todo, 0], shown[todo], target[todo]
    lo, hi = np.zeros(len(todo)), np.full(len(todo), max(top, 1e-12))
    best = short[todo]
    for _ in range(ITERATIONS):
        if not len(todo):
            break
        low = now < want
        lo, hi = np.where(low, x, lo), np.where(low, hi, x)
        guess = x * want / np.maximum(now, 1e-12)  # M is near proportional to τ_a where the hair is thin
        x = np.where((guess > lo) & (guess < hi), guess, 0.5 * (lo + hi))
        trial = tau[todo]
        trial[:, 0] = x
        t_ids, t_w, now = _shown(db, trial)
        error = np.maximum(want - now, 0.0)  # a trial that shows more is as good: its weights get scaled
        better = error < best
        take = todo[better]
        tau[take, 0], ids[take], w[take], shown[take] = x[better], t_ids[better], t_w[better], now[better]
        best = np.minimum(best, error)
        keep = best > SETTLED * want
        todo, x, now, want, lo, hi, best = (a[keep] for a in (todo, x, now, want, lo, hi, best))
    return tau.astype(np.float32), ids, _scaled(w, shown, target)


def blended_records(db, tau: np.ndarray, target: np.ndarray):
    """The neighbours of τ (n x 3) as they are, their weights scaled down
    where they show more than M = `target` (the HSVs' mean τ: no search)."""
    ids, w, shown = _shown(db, np.asarray(tau, np.float32))
    return ids, _scaled(w, shown, np.asarray(target, np.float64))


def _scaled(w: np.ndarray, shown: np.ndarray, target: np.ndarray) -> np.ndarray:
    """Weights times min(1, target / shown): the blend's α (and e) follow."""
    factor = np.where(shown > target, target / np.maximum(shown, 1e-300), 1.0)
    return w * factor[:, None]
