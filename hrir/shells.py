"""Layered shell meshes over the generalized cylinders, their hair shell volumes
(HSV) and the density features τ of every generalized sector (NOTES §2–4).

Sampling (eq. 3): `sections` cross sections t_i = i / (sections − 1), `sectors`
arcs u_k = 2πk / sectors, and the ring v ∈ [v_core, 1] split into `layers`
shells. Layer j's mesh is the tube at its outer radius v_{j+1} [choice: the
outermost shell is the cluster's surface v = 1]; every quad of it, between
t_i, t_{i+1} and u_k, u_{k+1}, is one HSV, whose two boundary sectors are the
layer-j arcs k of sections i and i + 1. The transparent core v < v_core gets no
mesh: eq. 14's background term is what shows through it.

Sector features τ follow the DB's definition exactly (`hrir.tracer.features`,
native `hrirdb_tau`): the mean and the density-weighted centroids along s and t
of the strands' Gaussians summed on a G x G grid at cell centres (i + 0.5)/G.
A Gaussian is separable, so the grid is never built: per strand the sums of
its 1-D factors along s and t give every moment exactly, in O(G) instead of
O(G²) (native and numpy agree to float rounding, tests/test_shells.py).
Clusters of one macro-cluster share their representative's τ (NOTES §1).

Each sector's optical depth comes from the strands' radii (`optical_depth`),
the opacity the curves themselves show; hrir.coverage makes the DB's records
show it. A strand crosses a cluster's sections up to its own tip (a
cluster's t runs along its longest strand, hrir.cluster._fit).
"""

from __future__ import annotations

import concurrent.futures
import dataclasses
import os

import numpy as np

from . import bspline, vectors
from .cluster import Clusters, frames, present

LAYERS = 4
SECTORS = 8
SECTIONS = 24  # cross sections along t (bench_study: 32 gave the same error for a third more HSVs)
V_CORE = 0.25
STRAND_WIDTH = 0.05  # Gaussian σ of a strand in sector units (s, t ∈ [0, 1])
GRID = 16
ENVELOPE = 0.0  # the share of a cluster's strands the outer shell encloses; 0: the fitted ellipse
STRAND_BLOCK = 1 << 13  # strands whose crossings are found at a time (sector_coordinates)
GEOMETRY_BLOCK = 256  # clusters whose vertices, tangents and normals are made at a time (_geometry)
GEOMETRY_THREADS = min(4, os.cpu_count() or 1)  # [choice] for _geometry (2 here: the 100 K build 4.47 vs 5.11 s)


@dataclasses.dataclass(eq=False)
class Shells:
    """Shell meshes (one tube per cluster and layer) and sector data, as arrays.

    Geometry arrays are C x L x S x (U + 1) x ...: cluster, layer (innermost
    first), section along t, vertex around u (the last repeats the first, so
    the UV seam has its own vertices). Faces are quads, one per HSV, ordered
    cluster, layer (innermost first), section, sector, wound outward."""

    layers: int
    sections: int
    sectors: int
    v_core: float
    strand_width: float  # the strands' mean Gaussian σ in sector units
    grid: int
    positions: np.ndarray  # float32 C x L x S x (U+1) x 3
    tangents: np.ndarray  # float32, unit hair direction (root to tip) at each vertex
    normals: np.ndarray  # float32, unit outward cluster-surface normal, ⟂ tangent
    uv: np.ndarray  # float32 HSVs x 4 x 2: atlas coordinates of each face corner (see hsv_texels)
    faces: np.ndarray  # int32 HSVs x 4 vertex indices into positions.reshape(-1, 3)
    tau: np.ndarray  # float32 C x L x S x U x 3: τ of every generalized sector (the geometry's axis order)
    crossings: np.ndarray  # int32 C x L x S x U: strands counted in each sector
    section_points: np.ndarray  # float64 C x S x 3: T(t_i)
    section_frames: np.ndarray  # float64 C x S x 3 x 3: tangent, r, s at t_i (rows)
    section_profile: np.ndarray  # float64 C x S x 3: A, B, θ at t_i
    atlas: tuple[int, int]  # (columns, rows) of cluster tiles in each layer plane of the map atlas
    clamped: int  # strand crossings outside the ellipse (v > 1), counted in the outer layer
    tangent_spread: np.ndarray | None = None  # float32 C: RMS angle of the strands to the shells' tangent, per axis
    # float32 C x L x S x U: each sector's optical depth through the layer at normal incidence, from the
    # strands' radii (see optical_depth); None where the groom has no radii (the DB's τ_a stands for it)
    optical_depth: np.ndarray | None = None
    face_clusters: np.ndarray | None = None  # int32 per face where the faces are not one HSV each (at_levels)
    face_layers: np.ndarray | None = None  # int32 per face, likewise

    @property
    def clusters(self) -> int:
        return self.positions.shape[0]

    @property
    def hsv_count(self) -> int:
        return len(self.faces)

    @property
    def vertex_count(self) -> int:
        return int(np.prod(self.positions.shape[:-1]))

    def face_cluster(self) -> np.ndarray:
        """The cluster of every face (HSV)."""
        if self.face_clusters is not None:
            return self.face_clusters
        per = self.layers * (self.sections - 1) * self.sectors
        return np.repeat(np.arange(self.clusters, dtype=np.int32), per)

    def face_layer(self) -> np.ndarray:
        """The layer (0 innermost) of every face (HSV)."""
        if self.face_layers is not None:
            return self.face_layers
        per = (self.sections - 1) * self.sectors
        return np.tile(np.repeat(np.arange(self.layers, dtype=np.int32), per), self.clusters)


def layer_radii(layers: int, v_core: float) -> np.ndarray:
    """The L + 1 layer boundaries in v, from v_core to 1 (eq. 3's v_j on the ring)."""
    return np.linspace(v_core, 1.0, layers + 1)


def _check(layers: int, sections: int, sectors: int, v_core: float, strand_width: float, grid: int) -> None:
    problems = []
    if not 1 <= layers <= 64:
        problems.append(f"layers = {layers} is outside [1, 64]")
    if not 2 <= sections <= 1024:
        problems.append(f"sections = {sections} is outside [2, 1024]")
    if not 3 <= sectors <= 256:
        problems.append(f"sectors = {sectors} is outside [3, 256]")
    if not (np.isfinite(v_core) and 0.0 <= v_core < 1.0):
        problems.append(f"v_core = {v_core} is outside [0, 1)")
    if not (np.isfinite(strand_width) and 1e-3 <= strand_width <= 1.0):
        problems.append(f"strand_width = {strand_width} is outside [0.001, 1]")
    if not 2 <= grid <= 256:
        problems.append(f"grid = {grid} is outside [2, 256]")
    if problems:
        raise ValueError("; ".join(problems))


def _strands_at(resampled: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Resampled strands (S x m x 3, at m equal steps of t; or S x m values)
    linearly interpolated at t."""
    m = resampled.shape[1]
    x = t * (m - 1)
    lo = np.minimum(x.astype(int), m - 2)
    w = (x - lo).reshape(1, -1, *([1] * (resampled.ndim - 2)))
    return resampled[:, lo] * (1.0 - w) + resampled[:, lo + 1] * w


def _along(clusters: Clusters, t: np.ndarray):
    """Every cylinder at t: positions, tangents, the frame's r and s (each
    C x len(t) x 3) and A, B, θ (each C x len(t)); made once a build, for the
    meshes and the sector features alike."""
    cyl = clusters.cylinders
    orientations = np.array([c.orientation for c in cyl], np.float64)
    return (*frames(np.array([c.trajectory for c in cyl]), orientations, t), *_profiles(clusters, t))


def sector_coordinates(clusters: Clusters, t: np.ndarray, strands: np.ndarray | None = None, along=None):
    """Every strand's crossing of every cross section t_i in ellipse coordinates:
    (v, u) each strands x len(t), v = 1 on the ellipse, u ∈ [0, 2π) measured from
    the phase θ(t_i) as in eq. 1. `strands` limits it to those strand ids;
    `along`: _along(clusters, t), when the caller has it."""
    ids = np.arange(clusters.groom.strand_count) if strands is None else np.asarray(strands)
    pos, _, r, s, a, b, theta = _along(clusters, t) if along is None else along
    v, u = np.empty((len(ids), len(t))), np.empty((len(ids), len(t)))
    for at in range(0, len(ids), STRAND_BLOCK):  # a block of strands at a time: its temporaries stay a few MB
        k = slice(at, at + STRAND_BLOCK)
        labels = clusters.labels[ids[k]]
        d = _strands_at(clusters.resampled[ids[k]], t) - pos[labels]
        x = np.einsum("kmi,kmi->km", d, r[labels]) / a[labels]
        y = np.einsum("kmi,kmi->km", d, s[labels]) / b[labels]
        v[k] = np.hypot(x, y)
        u[k] = np.mod(np.arctan2(y, x) - theta[labels], 2.0 * np.pi)
    return v, u


def _profiles(clusters: Clusters, t: np.ndarray):
    """A, B, θ of every cluster at t: three C x len(t) arrays (one basis for all)."""
    cyl = clusters.cylinders
    m = bspline.basis(t, len(cyl[0].half_a))
    return tuple(np.array([getattr(c, name) for c in cyl]) @ m.T for name in ("half_a", "half_b", "twist"))


def gaussian_moments(grid: int, centre: np.ndarray, sigma: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Σ_i g(x_i) and Σ_i x_i g(x_i) of 1-D Gaussians (peak 1) at the cell centres
    x_i = (i + 0.5)/G: the factors of a separable strand Gaussian (NOTES §3)."""
    x = (np.arange(grid) + 0.5) / grid
    total, first = np.empty(len(centre)), np.empty(len(centre))
    rows = 1 << 16  # a block at a time: 100 K strands' crossings were two 300 MB temporaries
    for at in range(0, len(centre), rows):
        c, sg = centre[at : at + rows, None], sigma[at : at + rows, None]
        g = np.exp(-((x[None, :] - c) ** 2) / (2.0 * sg**2))
        total[at : at + rows], first[at : at + rows] = g.sum(1), g @ x
    return total, first


def features_from_strands(grid: int, cs, ct, sigma, sector, sectors: int) -> np.ndarray:
    """τ (sectors x 3, float32) of strands at (cs, ct) of width sigma, each in its
    sector id: the same values as the DB's τ of the summed density grid."""
    cs, ct, sigma = (np.asarray(a, np.float64) for a in (cs, ct, sigma))
    g0s, g1s = gaussian_moments(grid, cs, sigma)
    g0t, g1t = gaussian_moments(grid, ct, sigma)
    total = np.bincount(sector, g0s * g0t, minlength=sectors)
    ms = np.bincount(sector, g1s * g0t, minlength=sectors)
    mt = np.bincount(sector, g0s * g1t, minlength=sectors)
    tau = np.empty((sectors, 3), np.float64)
    tau[:, 0] = total / grid**2
    full = total > 1e-12
    tau[:, 1] = np.where(full, ms / np.where(full, total, 1.0), 0.5)
    tau[:, 2] = np.where(full, mt / np.where(full, total, 1.0), 0.5)
    return tau.astype(np.float32)


def _envelopes(clusters, v, ids, quantile: float, here=None) -> np.ndarray:
    """Per cluster, how far out its strands reach in units of the fitted
    ellipse: the `quantile` of their radii v, at least 1 (one per cluster;
    macro members take their representative's). `here`: the crossings that
    exist (a strand ends before its cluster's t = 1)."""
    out = np.ones(clusters.count)
    if quantile <= 0:
        return out
    labels = clusters.labels[ids]
    order = np.argsort(labels, kind="stable")
    bounds = np.searchsorted(labels[order], np.arange(clusters.count + 1))
    reach = (v if here is None else np.where(here, v, 0.0)).max(axis=1)[order]  # a strand's furthest crossing
    for c in range(clusters.count):
        if bounds[c + 1] > bounds[c]:
            out[c] = max(1.0, float(np.quantile(reach[bounds[c] : bounds[c + 1]], quantile)))
    return out[clusters.macro]


def _sector_features(clusters, t, layers, sectors, v_core, width, grid, quantile=0.0, along=None):
    """τ (C x L x S x U x 3), crossing counts, the count of crossings beyond the
    envelope, the envelope (C): the shells' outer radius in units of the
    fitted ellipse (`_envelopes`), the crossings (strand ids, v within the
    envelope, u, and where they exist or None) that tangent_spread reuses, and
    per sector the sum of its strands' diameters 2r where they cross it (C x
    L x S x U, or None without radii; `optical_depth` makes it a depth).
    A strand crosses the sections up to its own tip (cluster.present).

    A strand's radius v ∈ [0, 1] is mapped linearly onto the ring [v_core, 1]
    [choice: the core is empty by construction (NOTES §2), and squeezing the
    inner strands outward keeps every strand's density instead of dropping
    it]; crossings outside the fitted ellipse (v > 1) count at the outer
    boundary. A strand counts in the one sector its centre falls in, as in the
    DB, whose sectors hold only the strands centred in them. `along` as
    sector_coordinates'."""
    count, sections = clusters.count, len(t)
    reps = np.flatnonzero(clusters.macro == np.arange(count))
    ids = np.flatnonzero(np.isin(clusters.labels, reps))
    v, u = sector_coordinates(clusters, t, ids, along)
    here = present(None if clusters.extent is None else clusters.extent[ids], t)
    envelope = _envelopes(clusters, v, ids, quantile, here)
    v = v / envelope[clusters.labels[ids]][:, None]
    clamped = int(((v > 1.0) if here is None else (v > 1.0) & here).sum())
    ring = v_core + (1.0 - v_core) * np.minimum(v, 1.0)
    dv = (1.0 - v_core) / layers
    radial = np.clip((ring - v_core) / dv, 0.0, layers - 1e-9)
    layer = radial.astype(int)
    around = u / (2.0 * np.pi) * sectors
    arc = np.minimum(around.astype(int), sectors - 1)
    sector = (
        (clusters.labels[ids][:, None] * layers + layer) * sections + np.arange(sections)[None, :]
    ) * sectors + arc
    n = count * sections * layers * sectors
    width = np.repeat(np.broadcast_to(width, (clusters.groom.strand_count,))[ids], sections)
    keep = slice(None) if here is None else here.ravel()
    sector_k = sector.ravel()[keep]
    tau = features_from_strands(
        grid, (around - arc).ravel()[keep], (radial - layer).ravel()[keep], width[keep], sector_k, n
    )
    crossings = np.bincount(sector_k, minlength=n).astype(np.int32)
    shape = (count, layers, sections, sectors)
    tau, crossings = tau.reshape(*shape, 3), crossings.reshape(shape)
    tau, crossings = tau[clusters.macro], crossings[clusters.macro]  # members share their representative's
    diameters = None
    if clusters.radii is not None:
        two_r = 2.0 * _strands_at(clusters.radii[ids], t)  # each crossing's strand diameter
        diameters = np.bincount(sector_k, two_r.ravel()[keep], minlength=n).reshape(shape)[clusters.macro]
    return tau, crossings, clamped, envelope, (ids, v, u, here), diameters


def optical_depth(diameters, a, b, theta, layers: int, sectors: int, v_core: float) -> np.ndarray:
    """Each sector's optical depth through its layer at normal incidence (C x L
    x S x U, float32), from the sum of its strands' diameters 2r (`diameters`)
    and the shells' ellipses A, B, θ at each section (C x S).

    Strands of radius r at n per unit area of the cross section, crossed by a
    line, are met 2r n times per unit length (a strand is hit where the line
    passes within r of its centre), so a path ℓ through them has the optical
    depth Σ 2r_i ℓ / area and, strands at independent places, the coverage
    1 − exp(−that) (Beer–Lambert; what the curves show when rendered). A
    sector is its layer's ring between v_j and v_{j+1} over one arc of the
    ellipse: area A B (v_{j+1}² − v_j²) Δu / 2 (x = A v cos, y = B v sin has
    the Jacobian A B v), and the path at normal incidence its thickness
    ρ(u) (v_{j+1} − v_j), ρ(u) the ellipse's radius at the sector's middle,
    so depth = Σ 2r_i ρ (v_{j+1} − v_j) / area. The strands are counted in
    the ring, where the shells put them (`_sector_features`). A layer's mesh
    is flat quads, each the chord 2 sin(Δu/2) of an arc Δu, so a face holds
    its arc's strands over a width shorter by sin(Δu/2) / (Δu/2) (0.974 at
    8 sectors): the depth is the arc's times (Δu/2) / sin(Δu/2), the same
    strands over the face's width. hrir.coverage turns it into the records
    the sectors show."""
    radii = layer_radii(layers, v_core)
    v_in, v_out = radii[:-1][None, :, None, None], radii[1:][None, :, None, None]
    du = 2.0 * np.pi / sectors
    phase = theta[:, None, :, None] + (np.arange(sectors) + 0.5)[None, None, None, :] * du  # C x 1 x S x U
    a, b = a[:, None, :, None], b[:, None, :, None]
    rho = np.hypot(a * np.cos(phase), b * np.sin(phase))
    area = a * b * (v_out**2 - v_in**2) * (0.5 * du)
    chord = (0.5 * du) / np.sin(0.5 * du)
    return (diameters * rho * (v_out - v_in) * chord / np.maximum(area, 1e-300)).astype(np.float32)


def tangent_spread(clusters: Clusters, t, tangents, v_core: float, crossed) -> np.ndarray:
    """Per cluster, the RMS angle (radians, per axis: sin²/2 averaged) between
    its strands' tangents and the shells' tangent where they cross each section.

    The shells give every strand of a cluster its surface's one tangent, so a
    highlight is as sharp as one strand's; the strands around it turn by this
    much, which spreads it (hrir.lighting.terms). Macro members take their
    representative's, as they take its τ. `crossed`: (strand ids, v, u, and
    where the crossings exist or None) of every crossing, as
    _sector_features found them."""
    ids, v, u, here = crossed
    count = clusters.count
    out = np.zeros(count)
    if len(ids) == 0:
        return out
    pts = _strands_at(clusters.resampled[ids], t)
    along = np.gradient(pts, t, axis=1)
    along /= np.maximum(vectors.lengths(along, keepdims=True), 1e-300)
    layers, sections, ring = tangents.shape[1], tangents.shape[2], tangents.shape[3]
    ring_v = v_core + (1.0 - v_core) * np.minimum(v, 1.0)
    layer = np.clip(np.round((ring_v - v_core) / (1.0 - v_core) * layers - 0.5).astype(int), 0, layers - 1)
    vertex = np.round(u / (2.0 * np.pi) * (ring - 1)).astype(int) % (ring - 1)
    labels = clusters.labels[ids]
    shell = tangents[labels[:, None], layer, np.arange(sections)[None, :], vertex]
    cos = np.clip(np.einsum("kmi,kmi->km", along, shell), -1.0, 1.0)
    if here is None:
        per_axis = 0.5 * (1.0 - cos * cos).mean(axis=1)  # per strand
    else:  # over the sections a strand reaches (its root's always)
        per_axis = 0.5 * ((1.0 - cos * cos) * here).sum(axis=1) / np.maximum(here.sum(axis=1), 1)
    total = np.bincount(labels, per_axis, minlength=count)
    n = np.bincount(labels, minlength=count)
    out = np.sqrt(np.where(n > 0, total / np.maximum(n, 1), 0.0))
    return out[clusters.macro]


def _atlas(count: int) -> tuple[int, int]:
    cols = int(np.ceil(np.sqrt(count)))
    return cols, int(np.ceil(count / cols))


def hsv_texels(shells: Shells, pixels: int):
    """Where every HSV's texels sit in the map atlas, for records of `pixels`.

    The atlas is L layer planes stacked bottom to top (layer 0 first); in each
    plane the cluster tiles lie on the `atlas` grid (columns, rows), so the
    same (u, t) of every layer is the same place in its plane, one plane apart
    (what eq. 12 reads), and each plane is one contiguous block of memory. A
    tile is sectors x pixels texels wide and `sections` tall: each sector owns
    one texel row, its record, and an HSV spans the rows of its two sectors,
    b⊤ (its top row) and b⊥ (the next row up, which the HSV above starts on);
    the UVs put the HSV's ends on those rows' centres, so bilinear filtering
    across the HSV is eq. 7's linear interpolation [choice: rows shared with
    the neighbours, not two of its own, halve the atlas; hrir.satf says what
    a uniform HSV shows]. Returns (width, height, x0, y0): the atlas size and,
    per HSV in face order, its first texel (its top row's)."""
    cols, rows = shells.atlas
    c, j, i, k = np.unravel_index(
        np.arange(shells.hsv_count), (shells.clusters, shells.layers, shells.sections - 1, shells.sectors)
    )
    tile_w, tile_h = shells.sectors * pixels, shells.sections
    x0 = (c % cols) * tile_w + k * pixels
    y0 = (j * rows + c // cols) * tile_h + i
    return cols * tile_w, shells.layers * rows * tile_h, x0, y0


def _corner_uv(count, layers, sections, sectors, atlas) -> np.ndarray:
    """UVs of the four corners of every HSV (see hsv_texels): HSVs x 4 x 2, float32.
    u depends on the cluster's tile column and the sector, v on the layer, the
    tile row and the section: found on those axes and broadcast."""
    cols, rows = atlas
    c = np.arange(count)
    du = 1.0 / (cols * sectors)
    tile_h = sections
    dv = 1.0 / (layers * rows * tile_h)
    u0 = ((c % cols)[:, None] * sectors + np.arange(sectors)[None, :]) / (cols * sectors)  # C x U
    v0 = (
        (np.arange(layers)[None, :, None] * rows + (c // cols)[:, None, None]) * tile_h
        + np.arange(sections - 1)[None, None, :]
        + 0.5
    ) / (layers * rows * tile_h)  # C x L x S-1
    corner_u = np.stack([u0, u0 + du, u0 + du, u0], axis=-1).astype(np.float32)  # C x U x 4
    corner_v = np.stack([v0, v0, v0 + dv, v0 + dv], axis=-1).astype(np.float32)  # C x L x S-1 x 4
    out = np.empty((count, layers, sections - 1, sectors, 4, 2), np.float32)
    out[..., 0] = corner_u[:, None, None, :, :]  # one pass a coordinate
    out[..., 1] = corner_v[:, :, :, None, :]
    return out.reshape(-1, 4, 2)


def build(
    clusters: Clusters,
    layers: int = LAYERS,
    sections: int = SECTIONS,
    sectors: int = SECTORS,
    v_core: float = V_CORE,
    strand_width: float = STRAND_WIDTH,
    grid: int = GRID,
    db_params=None,
    envelope: float = ENVELOPE,
) -> Shells:
    """Shell meshes, HSVs and sector features of every cluster (NOTES §2–4).

    `strand_width` is the strands' Gaussian σ in sector units, one for all or
    one per strand: it shapes the density whose centroids τ_s, τ_t place a
    sector's strands [choice: a width in the DB's units keeps look-ups inside
    the range it was built on]. How opaque a sector is comes from the
    strands' own radii where the groom has them (`optical_depth`; issue 29:
    the curves render with their radius, and τ_a of σ-wide Gaussians made
    the shells 0.63 as opaque as the TressFX ponytail's curves at one
    radius and 2.7x as opaque at a thirtieth of it); without radii τ_a, the
    DB's own density, stands for it. With `db_params` (hrir.db.DBParams) the
    grid is the DB's and the width is clamped to its [sigma_min, sigma_max].

    `envelope` (0 < q < 1) widens each cluster's shells to enclose that share
    of its strands; 0 keeps the fitted ellipse (2 standard deviations), which
    leaves real clusters' outliers outside. Measured against the exact
    reference (bench_study): q = 0.95 brings the coverage within 5 % but costs
    ~1.5 dB (sparser sectors), q = 0.8 is even, so the default is the ellipse."""
    width, grid = _strand_width(clusters, strand_width, db_params, grid)
    for w in (width.min(), width.max()):
        _check(layers, sections, sectors, v_core, float(w), grid)
    t = np.linspace(0.0, 1.0, sections)
    along = _along(clusters, t)
    pos, tan, r, s, a, b, theta = along
    tau, crossings, clamped, reach, crossed, diameters = _sector_features(
        clusters, t, layers, sectors, v_core, width, grid, envelope, along
    )
    a, b = a * reach[:, None], b * reach[:, None]
    depth = None if diameters is None else optical_depth(diameters, a, b, theta, layers, sectors, v_core)
    points32, tangents, tangents32, normals = _geometry(pos, tan, r, s, a, b, theta, t, layers, sectors, v_core)
    atlas = _atlas(clusters.count)
    out = Shells(
        layers=layers,
        sections=sections,
        sectors=sectors,
        v_core=float(v_core),
        strand_width=float(width.mean()),
        grid=int(grid),
        positions=points32,
        tangents=tangents32,
        normals=normals,
        uv=_corner_uv(clusters.count, layers, sections, sectors, atlas),
        faces=_faces(clusters.count, layers, sections, sectors),
        tau=tau,
        crossings=crossings,
        section_points=pos,
        section_frames=np.stack([tan, r, s], axis=2),
        section_profile=np.stack([a, b, theta], axis=2),
        atlas=atlas,
        clamped=clamped,
        tangent_spread=tangent_spread(clusters, t, tangents, v_core, crossed).astype(np.float32),
        optical_depth=depth,
    )
    _check_finite(out)
    return out


def _strand_width(clusters: Clusters, strand_width, db_params, grid: int):
    """The strands' widths (one, or one per strand) and the grid, the DB's when given
    (its grid, widths clamped to its [sigma_min, sigma_max])."""
    width = np.asarray(strand_width, np.float64)
    if width.ndim and width.shape != (clusters.groom.strand_count,):
        raise ValueError(
            f"strand_width: one value or one per strand ({clusters.groom.strand_count}), not {width.shape}"
        )
    if db_params is not None:
        grid = db_params.grid
        width = np.clip(width, db_params.sigma_min, db_params.sigma_max)
    return width, grid


def _geometry(pos, tan, r, s, a, b, theta, t, layers: int, sectors: int, v_core: float):
    """Vertices, hair tangents (float64, which tangent_spread reads, and
    float32 for the Shells), and normals of every cluster, C x L x S x (U+1)
    x 3: (vertices32, tangents, tangents32, normals32). A block of clusters at
    a time: whole-groom temporaries were ~80 MB each at 100 K strands."""
    count = len(pos)
    shape = (count, layers, len(t), sectors + 1, 3)
    points, tangents = np.empty(shape), np.empty(shape)
    points32, tangents32, normals = (np.empty(shape, np.float32) for _ in range(3))
    blocks = [slice(i, min(i + GEOMETRY_BLOCK, count)) for i in range(0, count, GEOMETRY_BLOCK)]
    rings = {}

    def place(k):
        points[k], *rings[k.start] = _vertices(pos[k], r[k], s[k], a[k], b[k], theta[k], layers, sectors, v_core)

    def orient(k):
        tangents[k] = _tangents(points[k], t, tan[k], scale)
        normals[k] = _normals(*rings.pop(k.start), a[k], b[k], r[k], s[k], tangents[k])
        points32[k], tangents32[k] = points[k], tangents[k]  # the Shells' copies, made on the threads

    # the blocks on a few threads (numpy's loops let go of the GIL); each writes its own clusters
    with concurrent.futures.ThreadPoolExecutor(GEOMETRY_THREADS) as pool:
        list(pool.map(place, blocks))
        scale = max(points.max(), -points.min()) if count else 0.0  # the largest |coordinate|, no temporary
        list(pool.map(orient, blocks))
    return points32, tangents, tangents32, normals


def _vertices(pos, r, s, a, b, theta, layers: int, sectors: int, v_core: float):
    """Shell vertices C x L x S x (U+1) x 3 on each layer's ellipse (eq. 3), and the
    cos, sin of their phase (the normals need them)."""
    v = layer_radii(layers, v_core)[1:]
    u = np.linspace(0.0, 2.0 * np.pi, sectors + 1)
    phase = theta[:, None, :, None] + u[None, None, None, :]  # C x 1 x S x U+1
    cos, sin = np.cos(phase), np.sin(phase)
    x = a[:, None, :, None] * v[None, :, None, None] * cos
    y = b[:, None, :, None] * v[None, :, None, None] * sin
    points = pos[:, None, :, None] + x[..., None] * r[:, None, :, None] + y[..., None] * s[:, None, :, None]
    return points, cos, sin


def _tangents(points, t, tan, scale: float):
    """The hair tangent at each vertex: along t at fixed (u, v), the way the
    strands run (twist included); where that line runs more across the hair
    than along it (a fold at a tight bend, a profile changing faster than the
    cluster advances) or has no length (against `scale`, the groom's largest
    |coordinate|), the trajectory's own tangent stands in."""
    along = np.gradient(points, t, axis=2)
    norm = vectors.lengths(along, keepdims=True)
    axis = np.broadcast_to(tan[:, None, :, None], points.shape)
    unit = along / np.maximum(norm, 1e-300)
    ok = (norm > 1e-12 * (1.0 + scale)) & (np.einsum("...i,...i->...", unit, axis)[..., None] > 0.25)
    return np.where(ok, unit, axis)


def _normals(cos, sin, a, b, r, s, tangents):
    """The outward normal of the ellipse (gradient of x²/A² + y²/B²), made ⟂ to the tangent."""
    grad = (cos / a[:, None, :, None])[..., None] * r[:, None, :, None] + (sin / b[:, None, :, None])[..., None] * s[
        :, None, :, None
    ]
    grad = grad - np.einsum("...i,...i->...", grad, tangents)[..., None] * tangents
    return grad / np.maximum(vectors.lengths(grad, keepdims=True), 1e-300)


def _faces(count: int, layers: int, sections: int, sectors: int) -> np.ndarray:
    """One quad per HSV, wound (u, t) -> (u + du, t) -> (u + du, t + dt) -> (u, t + dt): outward."""
    ring = sectors + 1
    base = (
        np.arange(count * layers, dtype=np.int32)[:, None, None] * (sections * ring)
        + np.arange(sections - 1, dtype=np.int32)[None, :, None] * ring
        + np.arange(sectors, dtype=np.int32)[None, None, :]
    ).ravel()
    return base[:, None] + np.array([0, 1, 1 + ring, ring], np.int32)


def kept_sections(sections: int, level: int) -> np.ndarray:
    """The sections a level of detail gives records of their own: every
    2**level-th and the last (the step at most sections - 1, as
    native/src/update.c's lod_step). The update writes their records in order
    to a cluster tile's first rows, and a level's mesh spans them (level_mesh)."""
    most = sections - 1
    step = 1 if level <= 0 else 1 << min(int(level), 8)
    if step >= most:
        step = most if most > 1 else 1
    return np.union1d(np.arange(0, sections, step), [most]).astype(np.int64)


def level_mesh(shells: Shells, cluster: int, level: int):
    """One cluster's mesh at a level of detail, as quads over the kept sections'
    rings [choice: the triangle count follows the screen as the update's work
    does]. A quad spans two kept sections, its corners the fine mesh's vertices
    there; its UVs are the fine mesh's i-th HSV's, for the update writes the
    kept sections' rows to the tile's first rows in order (native/src/update.c
    flush_tile), so bilinear filtering across the quad is eq. 7 between the two
    kept sections. Returns (vertices: indices into the cluster's
    positions.reshape(-1, 3), faces into those, uv, layer per face); level 0
    is the shells' own mesh."""
    n_l, n_s, n_u = shells.layers, shells.sections, shells.sectors
    kept = kept_sections(n_s, level)
    per = n_l * (n_s - 1) * n_u
    ring = np.arange(n_u + 1)
    faces = shells.faces[cluster * per : (cluster + 1) * per].reshape(n_l, n_s - 1, n_u, 4)
    faces = faces - cluster * n_l * n_s * len(ring)
    faces = np.concatenate([faces[:, kept[:-1], :, :2], faces[:, kept[1:] - 1, :, 2:]], axis=-1).reshape(-1, 4)
    uv = shells.uv[cluster * per : (cluster + 1) * per].reshape(n_l, n_s - 1, n_u, 4, 2)[:, : len(kept) - 1]
    vertices = ((np.arange(n_l)[:, None, None] * n_s + kept[None, :, None]) * len(ring) + ring).ravel()
    index = np.full(n_l * n_s * len(ring), -1, np.int32)
    index[vertices] = np.arange(len(vertices), dtype=np.int32)
    layer = np.repeat(np.arange(n_l, dtype=np.int32), (len(kept) - 1) * n_u)
    return vertices, index[faces], np.ascontiguousarray(uv.reshape(-1, 4, 2)), layer


def at_levels(shells: Shells, levels) -> Shells:
    """The shells as the level meshes show them, cluster c at levels[c] (None or
    all 0: the shells themselves): the same vertices, each cluster's faces and
    UVs at its level, in cluster order (the CPU compositor draws these). The
    clusters of one level share their mesh's shape: made once a level, offset
    and given each cluster's UVs."""
    if levels is None or not np.any(levels):
        return shells
    levels = np.asarray(levels)
    nv = shells.layers * shells.sections * (shells.sectors + 1)
    uv = shells.uv.reshape(shells.clusters, shells.layers, shells.sections - 1, shells.sectors, 4, 2)
    parts = []  # (clusters, faces, uv, layer) a level
    for level in np.unique(levels):
        at = np.flatnonzero(levels == level)
        vertices, f, _, layer = level_mesh(shells, int(at[0]), int(level))
        f = vertices[f].astype(np.int32)  # the mesh's shape, into one cluster's vertices
        spans = len(layer) // (shells.layers * shells.sectors)
        parts.append((at, f[None] + (at * nv).astype(np.int32)[:, None, None], uv[at, :, :spans], layer))
    order = np.argsort(np.concatenate([np.repeat(at, len(layer)) for at, _, _, layer in parts]), kind="stable")
    return dataclasses.replace(
        shells,
        faces=np.concatenate([f.reshape(-1, 4) for _, f, _, _ in parts])[order],
        uv=np.ascontiguousarray(np.concatenate([u.reshape(-1, 4, 2) for _, _, u, _ in parts])[order]),
        face_clusters=np.concatenate([np.repeat(at, len(layer)) for at, _, _, layer in parts]).astype(np.int32)[order],
        face_layers=np.concatenate([np.tile(layer, len(at)) for at, _, _, layer in parts])[order],
    )


def _check_finite(out: Shells) -> None:
    """No NaN or Inf leaves the stage."""
    for name in ("positions", "tangents", "normals", "uv", "tau", "tangent_spread", "optical_depth"):
        if getattr(out, name) is not None and not np.isfinite(getattr(out, name)).all():
            raise FloatingPointError(f"shells: non-finite {name} (a cluster's fit is degenerate)")


def transformed(shells: Shells, delta: np.ndarray) -> Shells:
    """The shells' arrays moved by a 4 x 4 matrix (the hair object moved, its
    curves did not): points transformed, directions turned and renormalized,
    half-axes scaled by the mean scale; τ and the layout stay."""
    lin, shift = delta[:3, :3], delta[:3, 3]
    scale = abs(np.linalg.det(lin)) ** (1.0 / 3.0)

    def turn(v):
        w = v @ lin.T
        return w / np.maximum(vectors.lengths(w, keepdims=True), 1e-30)

    profile = shells.section_profile.copy()
    profile[..., :2] *= scale
    return dataclasses.replace(
        shells,
        positions=(shells.positions @ lin.T + shift).astype(np.float32),
        tangents=turn(shells.tangents).astype(np.float32),
        normals=turn(shells.normals).astype(np.float32),
        section_points=shells.section_points @ lin.T + shift,
        section_frames=turn(shells.section_frames),
        section_profile=profile,
    )
