"""The sections of a groom the camera cannot see (issue 13: work only where it
shows). On a 100 K-strand head some 25 clusters lie behind one another on
every pixel the hair covers; the maps of those behind the first few are never
seen, and the update need not make them.

Per view every section's ring is a footprint on screen: the rectangle of its
outer shell's width about the stretch of the cluster's axis it stands for
(halfway to the sections beside it). Its depth across it is what its shells
show: a ray side-on crosses every shell within its offset twice, each time
through −ln(1 − α) of the shell's records (their mean over views, lights and
pixels), whatever the view's angle (a record is traced across the hair, so a
cluster seen along its axis is no more opaque, only smaller; and a cluster
denser than the DB's densest sample is no more opaque than that sample), and
at most its strands' extinction mass over its side-on area. The
rings are drawn front to back into a coarse screen buffer of depths
(native/src/hidden.h): each reads the least depth over the cells it holds,
then adds its own there (a cylinder's chord profile). How far that estimate
may be trusted was measured, not derived (HIDDEN_DEPTH).
A section is hidden where the hair in front of it is deeper than
HIDDEN_DEPTH, or where its ring is outside the view frustum. Rings closer to
the camera than twice their reach are neither drawn nor hidden; without the
native library only the frustum hides.
"""

from __future__ import annotations

import numpy as np

from . import native as hrir_native
from .global_shadow import sector_masses
from .scene import Camera
from .shells import Shells

# [choice, measured] the depth in front past which a section is not updated: against the
# compositor's own transmittance (as tests/test_hidden.py measures it) the rows kept at 20 let
# through at most 1.5e-4 of their light on three views of scalp_groom(100000, 32) at 256² (23-35 %
# of the rows kept) and 9e-5 on a groom of 166 strands a cluster (40-49 %); at 16, a few tips
# behind tips let 5e-2 through
HIDDEN_DEPTH = 20.0
# [choice, measured] the buffer's cell follows the rings: their median half width is this many
# cells (as measured: 100 K strands at 256², 1 px cells; at 2 cells a half width tips showed
# through rows kept at HIDDEN_DEPTH), the buffer at most MAX_BUFFER cells a side; rings thinner
# than LEAST_CELLS cells at that size are not judged
CELLS_PER_HALF_WIDTH = 4.0
MAX_BUFFER = 1024
LEAST_CELLS = 3.0
# [choice, measured] the view buffer is drawn only for hair whose mean depth over its bounding disc
# is at least this: scalp_groom(20000, 32) (2.8) keeps < 1 % of its rows at HIDDEN_DEPTH, 50 K
# strands 5.2, 100 K (8.8) a quarter to a third
WORTH_DEPTH = 0.25 * HIDDEN_DEPTH


class HiddenSections:
    """A groom's section rings as the view buffer needs them (static while the
    hair is): their axis points, the stretch of axis each stands for, their
    reach (the outer shell's radius) and their depth side-on as the shells show it."""

    def __init__(self, shells: Shells, sector_alpha: np.ndarray, db_params):
        """`sector_alpha` (C x L x S x U): each sector's mean record α over every
        view, light and pixel (MapBuilder's, from its DB neighbours); `db_params`
        for the sectors' extinction masses."""
        c, n = shells.clusters, shells.sections
        self.shape = (c, n)
        pts = shells.section_points.astype(np.float64)
        self.points = pts.reshape(-1, 3)
        axis = pts.astype(np.float32)[:, :, None]
        radius = np.stack(  # each shell vertex from the axis, C x L x S x U (a layer at a time: less memory)
            [np.linalg.norm(shells.positions[:, k, :, : shells.sectors] - axis, axis=-1) for k in range(shells.layers)],
            axis=1,
        ).astype(np.float64)
        outer = radius[:, -1].max(-1)  # C x S
        self.reach = outer.ravel()
        # side-on, a ray at offset ρ crosses each shell within |ρ| twice: the mean depth across the
        # ring is Σ over shells of (its radius / the reach) x 2 x −ln(1 − its mean α)
        depth = -np.log(np.clip(1.0 - np.asarray(sector_alpha, np.float64).mean(-1), 1e-6, 1.0))  # C x L x S
        share = radius.mean(-1) / np.maximum(outer[:, None], 1e-300)
        shown = (2.0 * share * depth).sum(1).ravel()
        step = np.linalg.norm(np.gradient(pts, axis=1), axis=-1).ravel()  # the masses' step along T
        # and no deeper than its strands' extinction over its side-on area (the records' mean α
        # overstates a few tips'): the lesser of the two, so neither's failure hides a row
        mass = sector_masses(shells, db_params).sum(axis=(1, 3)).ravel()
        self.ring_depth = np.minimum(shown, mass / np.maximum(2.0 * self.reach * step, 1e-300))
        lo, hi = self.points.min(0), self.points.max(0)
        disc = 0.5 * float(np.linalg.norm(hi - lo)) + float(self.reach.max(initial=0.0))
        # the rings' depth times their side-on area over the hair's bounding disc
        self.mean_depth = float((self.ring_depth * 2.0 * self.reach * step).sum()) / (np.pi * disc * disc + 1e-300)

    @property
    def worth_drawing(self) -> bool:
        """Whether the hair is deep enough for the view buffer to hide much (WORTH_DEPTH)."""
        return hrir_native.AVAILABLE and self.mean_depth >= WORTH_DEPTH

    def depth(self, camera: Camera, seen: np.ndarray | None = None) -> np.ndarray:
        """The optical depth of the hair in front of each section's ring where it
        is least (C x S); 0 where it is not judged
        (too close to the camera, outside the frustum, no native library).
        `seen`: camera.sees_spheres of the rings, when the caller has it."""
        out = np.zeros(len(self.points))
        if seen is None:
            seen = camera.sees_spheres(self.points, self.reach)
        z = (self.points - camera.position) @ camera.forward
        drawn = np.flatnonzero(seen & (z > 2.0 * self.reach))  # in front, and far enough for the projection
        if not hrir_native.AVAILABLE or len(drawn) == 0:
            return out.reshape(self.shape)
        zd = z[drawn]
        px_per_unit = camera.pixels_per_unit / (zd if camera.ortho_scale is None else 1.0)  # at each ring
        typical = float(np.median(self.reach[drawn] * px_per_unit))  # a ring's half width, pixels
        cell = max(typical / CELLS_PER_HALF_WIDTH, max(camera.width, camera.height) / MAX_BUFFER)  # pixels a cell
        if typical < LEAST_CELLS * cell:
            return out.reshape(self.shape)  # rings too thin on screen for the buffer to judge
        width, height = int(np.ceil(camera.width / cell)), int(np.ceil(camera.height / cell))
        rings = np.empty((len(drawn), 6))
        rings[:, 0:4] = self._stretches(camera, z)[drawn] / cell
        half_width = self.reach[drawn] * px_per_unit / cell
        rings[:, 4] = half_width
        rings[:, 5] = self.ring_depth[drawn]
        # front to back, the depths in 65 536 steps: numpy sorts 16-bit keys by radix (~10x a float sort);
        # rings within a step of one another are drawn in index order
        span = max(float(zd.max() - zd.min()), 1e-300)
        order = np.argsort(((zd - zd.min()) * (65535.0 / span)).astype(np.uint16), kind="stable")
        out[drawn] = hrir_native.hidden_depth(rings, order, width, height, np.empty(len(drawn)))
        return out.reshape(self.shape)

    def _stretches(self, camera: Camera, z: np.ndarray) -> np.ndarray:
        """Every ring's stretch of axis on screen (C S x 4 pixels: start, end), halfway
        to the projected sections beside it (one projection of the section points;
        a neighbour at under half the ring's depth lends it none of its half)."""
        c, n = self.shape
        p = camera.project(self.points)[0].reshape(c, n, 2)
        zz = z.reshape(c, n)
        out = np.empty((c, n, 4))
        out[..., 0:2], out[..., 2:4] = p, p
        before = zz[:, :-1] > 0.5 * zz[:, 1:]  # section s - 1 usable for s
        after = zz[:, 1:] > 0.5 * zz[:, :-1]  # section s + 1 usable for s
        mid = 0.5 * (p[:, 1:] + p[:, :-1])
        out[:, 1:, 0:2] = np.where(before[..., None], mid, p[:, 1:])
        out[:, :-1, 2:4] = np.where(after[..., None], mid, p[:, :-1])
        return out.reshape(c * n, 4)

    def hidden(self, camera: Camera) -> np.ndarray:
        """Bool C x S: the sections the camera cannot see (outside the frustum,
        or behind more than HIDDEN_DEPTH of hair)."""
        seen = camera.sees_spheres(self.points, self.reach)
        return ~seen.reshape(self.shape) | (self.depth(camera, seen) > HIDDEN_DEPTH)
