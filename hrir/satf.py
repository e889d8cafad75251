"""The on-line SATF maps (NOTES §7.1–7.2, eq. 4, 6, 7): per HSV the view and
light azimuths of its two boundary sectors, the uniformity test, one swept
record or two interpolated ones, assembled into reflectance and α atlases.

Directions are taken per sector, from the camera and from each light, so a
point or spot light near the hair lights each HSV from its own side. A
sector's plane is its cross section; its local axes are e_s along the arc
(increasing u) and e_t outward along the radius, as NOTES §2 sets (s, t), and
an azimuth is atan2(d·e_t, d·e_s) of the direction d toward the eye or light,
the DB's convention (hrir.tracer: rays run against the view azimuth).

Eq. 6's distance [choice]: ‖(w ⊙ Δτ, Δφ_v/π, Δφ_l/π)‖ with w the DB's own
feature weights (the scale its index measures τ in) and angle differences
wrapped to [−π, π]; the uniform record is looked up at the mean parameters
(angles averaged on the circle). Each sector's record fills one texel row,
which the HSVs on both sides of it share (hrir.shells.hsv_texels): an HSV
spans its two sectors' rows and bilinear filtering between them is eq. 7. A
uniform HSV sweeps its one record along itself [choice: the rows it shares
show it, so the neighbour beside it ends on it; those parameters differ from
the sector's own by less than κ, and where both neighbours of a row are
uniform the upper one's shows]: a sector is looked up only where neither
HSV beside it is uniform. With κ = 0 no HSV is uniform and every row is its
sector's own record (the study measured κ = 0 as accurate as the default).
"""

from __future__ import annotations

import copy
import dataclasses
import functools
import itertools
import time

import numpy as np

from . import coverage, native
from . import shadow as hrir_shadow
from . import world as hrir_world
from .global_shadow import GlobalShadow
from .hidden import HiddenSections
from .maps import IMAGE_LAYOUT, IMAGE_LIGHTS, Images, Maps  # noqa: F401 (IMAGE_LAYOUT: operators/live/online.py reads it here)
from .occluders import visibility
from .scene import Camera, Light
from .sectors import TWO_PI, azimuths, sector_axes
from .shading_settings import BY_NAME, SETTINGS
from .shells import Shells, hsv_texels, kept_sections

UPDATE_MAX_LIGHTS = native.UPDATE_MAX_LIGHTS  # lights one update takes (native/src/update.h; the fallback's the same)
BACKENDS = ("native", "numpy")


def _towards(source, centres: np.ndarray) -> np.ndarray:
    """Directions from the sector centres toward a camera or light; one for all
    when it is the same everywhere (sun, orthographic)."""
    from_point, towards = _source(source)
    if not from_point:
        return np.array(towards)
    return source.to_eye(centres) if isinstance(source, Camera) else source.to_light(centres)


def _wrap(d: np.ndarray) -> np.ndarray:
    """Angle differences wrapped to [−π, π]."""
    return d - TWO_PI * np.round(d * (1.0 / TWO_PI))


def _tau_distance2(tau_top, tau_bottom, weights) -> np.ndarray:
    """The τ part of eq. 6, squared, in the DB's weighted units."""
    dt = (np.asarray(tau_bottom, np.float64) - tau_top) * weights
    return (dt * dt).sum(-1)


def _angle_distance2(phi_top, phi_bottom) -> np.ndarray:
    """One angle's part of eq. 6, squared: the wrapped difference over π."""
    da = _wrap(np.asarray(phi_bottom, np.float64) - phi_top) * (1.0 / np.pi)
    return da * da


def uniformity(tau_top, tau_bottom, phi_top, phi_bottom, weights) -> np.ndarray:
    """Eq. 6's distance between the parameters of each HSV's two sectors
    (MapBuilder sums the same parts, the τ part found once).

    phi_*: (..., k) azimuths (view first, then the lights); weights: the DB's τ weights."""
    return np.sqrt(_tau_distance2(tau_top, tau_bottom, weights) + _angle_distance2(phi_top, phi_bottom).sum(-1))


ALPHA_FLOOR = 1e-6


def lit_texels(alpha: np.ndarray) -> np.ndarray:
    """A light's reflectance map before its shares: 1 where a record shows
    strands (α above ALPHA_FLOOR), 0 elsewhere (float32).

    Eq. 13's re_k is the light reaching layer k's strands. The fibre
    (hrir.fibre, through hrir.lighting) shades them for the light's direction
    about each strand, its azimuthal N_p the cylinder's own shading; a
    record's e (§5: a Phong of its cross section's density normals) is that
    shading once more, so it is not read (measured on the TressFX ponytail,
    black hair lit from the camera's side: e / α over its mean made the
    shells 4.5x Cycles' luminance before shadows). What dims a strand is the
    hair between it and the light: the global shadows' Beer–Lambert through
    the strands' own optical depth (hrir.global_shadow) and the other
    objects' (hrir.occluders), the shares the update multiplies in."""
    out = np.ones(np.shape(alpha), np.float32)
    out[np.asarray(alpha) <= ALPHA_FLOOR] = 0.0
    return out


def _hsv_pairs(a: np.ndarray):
    """C x L x S x U [x ...] per sector -> (top, bottom) per HSV in face order (C, L, S-1, U)."""
    return a[:, :, :-1].reshape(-1, *a.shape[4:]), a[:, :, 1:].reshape(-1, *a.shape[4:])


class MapBuilder:
    """The on-line phase for one groom and DB. What does not change while the
    hair does not is found once here: sector centres and axes, each HSV's two
    sectors, the τ part of eq. 6, the texels, and the DB neighbours of every
    sector's τ and of every HSV's mean τ (hrir.db.HRIRDB.neighbours), so an
    update only finds angles, tests eq. 6 and blends records. Where the shells
    know their strands' optical depth, τ_a and the neighbours' weights are
    those that make each sector's records show what its strands cover
    (hrir.coverage); `tau` holds the τ looked up, the same for eq. 6."""

    def __init__(self, shells: Shells, db, backend: str | None = None):
        backend = backend or ("native" if native.AVAILABLE else "numpy")
        if backend not in BACKENDS:
            raise ValueError(f"backend {backend!r} is not one of {BACKENDS}")
        self.shells, self.db, self.backend = shells, db, backend
        self.axes = sector_axes(shells)
        n_sectors = shells.tau[..., 0].size
        # 32-bit sector numbers and DB ids (at most 2^31 sectors, 2^20 samples): at 100 K strands
        # (3 M sectors) the 64-bit ones held ~115 MB more, and the update reads the ids every time
        sector = np.arange(n_sectors, dtype=np.int32).reshape(shells.tau.shape[:-1])
        self.id_top, self.id_bot = _hsv_pairs(sector)
        tau = shells.tau.reshape(-1, 3)
        if shells.optical_depth is None:  # no radii: τ_a, the DB's own density, as it is
            ids, self.sector_w = db.neighbours(tau)
            mean_ids, self.mean_w = db.neighbours(0.5 * (tau[self.id_top] + tau[self.id_bot]))
            self._shown_density = None
        else:
            target = coverage.sector_targets(shells)
            tau, ids, self.sector_w = coverage.sector_records(db, tau, target)
            mean_ids, self.mean_w = coverage.blended_records(
                db, 0.5 * (tau[self.id_top] + tau[self.id_bot]), 0.5 * (target[self.id_top] + target[self.id_bot])
            )
            # τ_a as the records show it (a weight scaled down thins it as much): the shadows' density
            self._shown_density = (tau[:, 0] * self.sector_w.sum(axis=1)).reshape(shells.tau.shape[:-1])
        self.tau = tau.reshape(shells.tau.shape)
        weights = db.feature_weights().astype(np.float64)
        self.dtau2 = _tau_distance2(tau[self.id_top], tau[self.id_bot], weights)
        self.sector_ids = ids.astype(np.int32)
        self.mean_ids = mean_ids.astype(np.int32)
        self.width, self.height, x0, y0 = hsv_texels(shells, db.params.pixels)
        self.texel = (y0 * self.width + x0).astype(np.int64)  # each HSV's top row's first texel
        self.cluster_spheres = _bounding_spheres(shells)
        self.section_lengths = _section_lengths(shells)
        self._uniform = None  # the native update's eq. 6 flags, reused
        self._gather = {}  # reused gather buffers by shape
        self._through = None  # the global shadow, made when the plan first needs it
        self._world_lit = None  # (key, per-sector share of the world's light), see world_visibility
        self._occlusion = {}  # per lamp: the share of it past the occluders, see occlusion
        self._hair_sphere = None  # (centre, radius) of the shells' vertices' box, see occlusion
        self._hidden = None  # hrir.hidden.HiddenSections, made when a culled update first needs it
        self._light_phi = {}  # per standing light (its _source): every sector's azimuth of it, see _standing
        self._last_lights = frozenset()  # the lights (their _source) of the last native update

    def moved(self, shells: Shells) -> MapBuilder:
        """The same groom moved rigidly (same τ, same layout): only the sector
        centres and axes are found again; the DB neighbours are kept."""
        new = copy.copy(self)
        new.shells, new.axes, new._gather, new._uniform = shells, sector_axes(shells), {}, None
        new.cluster_spheres, new.section_lengths = _bounding_spheres(shells), _section_lengths(shells)
        new._world_lit, new._occlusion, new._through = None, {}, None  # the hair moved: its shadows did too
        new._hair_sphere, new._hidden = None, None
        new._light_phi, new._last_lights = {}, frozenset()  # the sectors turned: their azimuths did too
        return new

    @property
    def global_shadow(self):
        """The groom's hrir.global_shadow.GlobalShadow, made on first use and kept
        while the hair is (`moved` drops it): the planner's global shadows read it."""
        if self._through is None:
            self._through = GlobalShadow(self._density_shells(), self.db.params, axes=self.axes)
        return self._through

    def _density_shells(self) -> Shells:
        """The shells with τ_a as the records show it (hrir.coverage), for what
        reads the density itself (the global shadow, the hidden sections)."""
        if self._shown_density is None:
            return self.shells
        tau = self.shells.tau.copy()
        tau[..., 0] = self._shown_density
        return dataclasses.replace(self.shells, tau=tau)

    def sector_alpha(self) -> np.ndarray:
        """Each sector's mean record α over every view, light and pixel, at its DB
        neighbours (C x L x S x U): how opaque its shell shows it, on the whole."""
        rec = self.db.records()  # samples x views x lights x 2 x pixels
        sample_alpha = rec[:, :, :, 1].mean(axis=(1, 2, 3))
        a = np.zeros(len(self.sector_ids))
        for k in range(self.sector_ids.shape[1]):  # a neighbour at a time: no K-wide temporaries at 3 M sectors
            a += self.sector_w[:, k] * sample_alpha[np.maximum(self.sector_ids[:, k], 0)]  # ids -1 weigh 0
        return a.reshape(self.shells.tau.shape[:-1])

    def hidden_sections(self, camera: Camera) -> np.ndarray | None:
        """Bool C x S: the sections the camera cannot see through the hair in
        front (hrir.hidden), or None where the hair is too thin for the view
        buffer to pay (HiddenSections.worth_drawing)."""
        if self._hidden is None:
            self._hidden = HiddenSections(self._density_shells(), self.sector_alpha(), self.db.params)
        return self._hidden.hidden(camera) if self._hidden.worth_drawing else None

    def update_planned(
        self,
        camera: Camera,
        plan,
        through=None,
        occluders=None,
        into=None,
        cull=False,
        lod=False,
        coarser=0,
        shown=None,
    ) -> Maps:
        """update() as an hrir.effects.Plan decided it: its lights, its
        appearance's κ, k_shadow and shadow form, its self-shadow decision and
        the lights it gives global shadows (`through`, an
        hrir.global_shadow.GlobalShadow; the builder's own when not given)
        and the other objects' shadows (`occluders`, for the lights in plan.occluded);
        `into`, `cull`, `lod`, `coarser` and `shown` as update's. One mapping for the operators, the study and
        the tests."""
        if through is None and (plan.through or plan.world_through):
            through = self.global_shadow
        settings = _planned_settings(plan, through, occluders)
        # eq. 12 off: every cluster in the grid, the stretch shared with the eye's ray skipped
        # (hrir.global_shadow._SHARED)
        settings["shared"] = bool(through is not None and through.own_out and not plan.shadow)
        settings["through_k"] = self.through_k(plan.appearance)
        views = {"into": into, "cull": cull, "lod": lod, "coarser": coarser, "shown": shown}
        return self.update(camera, plan.lights, **views, **settings)

    def through_k(self, look) -> float:
        """The global shadows' k in T = exp(−k τ) for the appearance `look`.

        With the strands' radii, τ is their own optical depth toward the light
        (hrir.global_shadow.sector_masses), the mean number of strands a ray
        crosses on its way in; each passes on the share ā_f of what reaches it
        (hrir.fibre.Slice.forward_albedo, Zinke et al. 2008), so over a
        Poisson count of crossings the light that arrives is
        E[ā_f^n] = exp(−τ (1 − ā_f)): k = 1 − ā_f, its luminance (Rec. 709
        weights; hrir.lighting.Appearance.forward_k) [choice: Zinke's spread
        factor d_f not taken; one k for the three channels, so the light deep
        in the hair keeps the light's colour: a channel's own k is not yet
        carried by the maps].
        Without radii, the paper's k_shadow on the DB's density."""
        if self.shells.optical_depth is None:
            return float(look.k_shadow)
        return look.forward_k()

    def world_visibility(self, world, through, occluders, k_shadow: float, shared: bool = False) -> np.ndarray:
        """How much of the world's light reaches each sector centre (flat, in
        [0, 1]): over directions weighted by where the world's light comes from
        (hrir.world.directions), the hair's global shadow and the occluders'.
        Kept while the world, the hair, the occluders and k_shadow are the same
        (a camera move does not change it)."""
        key = (world.key(), id(through), shared, occluders.key() if occluders is not None else b"", float(k_shadow))
        if self._world_lit is not None and self._world_lit[0] == key:
            return self._world_lit[1]
        dirs, weights = hrir_world.directions(world)
        lit = np.zeros(self.axes.centres[..., 0].size)
        for d, w in zip(dirs, weights, strict=True):
            if w <= 0:
                continue
            sun = Light("SUN", direction=-d, name="world")
            seen = np.ones_like(lit)
            if through is not None:
                seen *= through.transmittance(sun, k_shadow, keep=False, shared=shared).ravel()  # the sum is kept
            if occluders is not None and len(occluders):
                seen *= self.occlusion(sun, occluders)
            lit += w * seen
        self._world_lit = (key, lit)
        return lit

    def occlusion(self, light: Light, occluders) -> np.ndarray:
        """The fraction of `light` past the occluders at every sector centre (flat);
        kept per lamp while it, the occluders and the hair are the same (a camera
        move does not rasterize them again)."""
        key = (light.kind, *np.round(np.concatenate([light.position, light.direction]), 9), occluders.key())
        cache = self._occlusion
        if key in cache:
            return cache[key]
        if self._hair_sphere is None:  # the hair's bounds, once: a min and a max over every vertex
            pts = self.shells.positions.reshape(-1, 3)
            lo, hi = pts.min(0), pts.max(0)
            self._hair_sphere = (0.5 * (lo + hi), 0.5 * float(np.linalg.norm(hi - lo)))
        if len(cache) > 4 * 16 + 8:  # the lamps and the world's directions of a few scenes
            cache.clear()
        cache[key] = visibility(light, self.axes.centres.reshape(-1, 3), *self._hair_sphere, occluders)
        return cache[key]

    def _longer_paths(self, alpha, camera, top_u, bot_u, need):
        """α of a view that crosses the hair obliquely: a record is traced in the
        sector's plane, ⟂ to the hair, but a ray at angle θ to the strands runs
        1/sin θ longer through the layer, so α' = 1 − (1 − α)^(1/sin θ), sin θ
        floored at 0.2. Off by default: against the exact reference it gained
        ≤ 0.1 dB (the study's groom, two views x two suns), and it costs a
        power over every record's pixels each update."""
        tan = np.broadcast_to(self.shells.section_frames[:, None, :, None, 0], self.axes.centres.shape).reshape(-1, 3)
        v = _towards(camera, self.axes.centres)
        v = np.broadcast_to(v, self.axes.centres.shape).reshape(-1, 3)
        sin = np.sqrt(np.maximum(0.0, 1.0 - np.einsum("ij,ij->i", tan, v) ** 2))
        power = 1.0 / np.maximum(sin, 0.2)
        per_query = np.concatenate([0.5 * (power[top_u] + power[bot_u]), power[need]])
        return (1.0 - np.power(np.clip(1.0 - alpha, 0.0, 1.0), per_query[:, None])).astype(np.float32)

    def _atlas(self, records: np.ndarray, of_sector: np.ndarray) -> np.ndarray:
        """Records into the atlas: gathered per sector as (cluster, layer,
        section, sector, pixel) into a reused buffer, then one transposed copy to
        the planes' row-major order (layer, tile row, section, tile column,
        sector, pixel)."""
        sh = self.shells
        cols, rows = sh.atlas
        p = records.shape[1]
        shape = (rows * cols, sh.layers, sh.sections, sh.sectors, p)
        if shape not in self._gather:
            self._gather[shape] = np.zeros(shape, np.float32)  # the padding clusters stay 0
        gather = self._gather[shape]
        flat = gather.reshape(-1, p)
        np.take(records, of_sector, axis=0, out=flat[: len(of_sector)], mode="clip")
        grid = gather.reshape(rows, cols, sh.layers, sh.sections, sh.sectors, p)
        out = np.empty((sh.layers, rows, sh.sections, cols, sh.sectors, p), np.float32)
        np.copyto(out, grid.transpose(2, 0, 3, 1, 4, 5))
        return out.reshape(self.height, -1)  # -1: the width, or width / P for one value a record

    def update(
        self,
        camera: Camera,
        lights: list[Light],
        kappa: float = BY_NAME["kappa"].default,
        k_shadow: float = BY_NAME["k_shadow"].default,
        shadow_form: str = BY_NAME["shadow_form"].default,
        shadow: bool | None = None,
        through=None,
        through_lights: frozenset = frozenset(),
        through_k: float | None = None,
        shared: bool = False,
        path_length: bool = False,
        occluders=None,
        occluded_lights: frozenset = frozenset(),
        world=None,
        world_through: bool = False,
        into: Maps | Images | None = None,
        cull: bool = False,
        lod: bool = False,
        coarser: int = 0,
        shown: np.ndarray | None = None,
    ) -> Maps:
        """Reflectance (per light), α and self-shadow atlases for this camera and
        these lights (NOTES §7.1–7.4). With no light only α is made (φ_l = 0).
        `shadow` (default: whether any light casts shadows) asks for eq. 12.
        `through` (an hrir.global_shadow.GlobalShadow) darkens the reflectance
        of the lights numbered in `through_lights` by the hair between each
        sector and the light, exp(−`through_k` τ) (None: k_shadow; MapBuilder.through_k);
        `shared` (where eq. 12 does not run, update_planned's choice): τ through
        every cluster, read past the stretch each light's ray shares with the
        eye's (hrir.global_shadow.GlobalShadow.transmittance);
        `occluders` (hrir.occluders.Occluders) those numbered in
        `occluded_lights` by the other objects between them. With a `world`
        (hrir.world.World) the world atlas holds how much of its light reaches
        each texel (world_visibility).
        `into`: an earlier Maps of this builder whose arrays the update fills
        again (no new memory to fault in; that Maps then shows the new maps),
        or Images of the atlas' size to write the maps into as channels
        (at most IMAGE_LIGHTS lights). `cull`: clusters the camera cannot see
        (Camera.sees_spheres on their bounding spheres) keep their texels as
        they are, `into`'s last maps (Maps.skipped counts them, Maps.culled
        names them), and so do the rows of sections hidden behind the
        hair in front with those beside them (hidden_sections; Maps.hidden;
        looked for where FINE_SHARE of the clusters keep every section).
        `lod`: a cluster whose sections are a few pixels long on screen gets
        records for every 2nd or 4th section only, written in order to its
        tile's first rows, where its level mesh samples them
        (lod_levels, hrir.shells.level_mesh; Maps.levels counts the clusters at
        each, Maps.cluster_levels names them); `coarser` raises
        every cluster's level by that many, at most to the coarsest (the
        viewport's maps while its view moves, operators/live/viewport.py); `shown`
        (uint8 per cluster, with lod: the level of the mesh each cluster
        shows) has the maps fill that level's rows, records made at no finer
        a level and lerped between (eq. 7), so no mesh need change
        (Maps.cluster_levels is `shown`). The backend is the builder's (`backend`):
        both make the same maps of the same rows (the numpy oracle's
        arithmetic, _numpy_maps); `path_length` is the numpy oracle's alone,
        and runs there."""
        if problem := BY_NAME["kappa"].problem(kappa):
            raise ValueError(problem)
        if len(lights) > UPDATE_MAX_LIGHTS:
            raise ValueError(f"{len(lights)} lights: the maps take at most {UPDATE_MAX_LIGHTS}")
        shown = self._checked_levels(lod, coarser, shown)
        form = None
        if shadow if shadow is not None else any(light.shadow for light in lights):
            form = shadow_form
            if form not in hrir_shadow.FORMS:
                raise ValueError(f"shadow form {form!r} is not one of {hrir_shadow.FORMS}")
            if problem := BY_NAME["k_shadow"].problem(k_shadow):
                raise ValueError(problem)
        start = time.perf_counter()
        k_through = k_shadow if through_k is None else through_k
        if not (np.isfinite(k_through) and k_through >= 0):
            raise ValueError(f"through_k = {through_k} must be a finite value >= 0")
        view = None
        if through is not None and shared and not coarser:
            # the stretch of each light's ray the eye's shares (a moving view's coarse maps take the
            # centres' kept transmittance: ~31 ms a light at 307 K sectors spared while it moves)
            view = camera.to_eye(self.axes.centres)
        shares = [
            self._share(n, light, k_through, through, through_lights, occluders, occluded_lights, view, shared)
            for n, light in enumerate(lights)
        ]
        world_lit = None
        if world is not None and not world.dark:
            shading = through if world_through else None
            world_lit = self.world_visibility(world, shading, occluders, k_through, shared)
        seconds = {"shadows_of_objects": time.perf_counter() - start}
        args = (camera, lights, float(kappa), shares, world_lit, form, float(k_shadow))
        skip = ~camera.sees_spheres(*self.cluster_spheres) if cull else None
        levels = self._record_levels(camera, coarser, shown) if lod else None
        # [measured] hidden rows pay for the view buffer where the clusters keep every section:
        # at 1080p (all at level 0) 100 K strands' update 344 vs 371 ms; at 256², half at level 1,
        # 333 vs 304; coarser records filling level 0's rows (a moving view's), 214 vs 218
        fine = levels is None or float((levels == 0).mean()) >= FINE_SHARE
        hidden = self.hidden_sections(camera) if cull and fine else None
        views = (into, skip, levels, hidden, shown)  # both backends: the same rows, the same maps
        if self.backend == "native" and not path_length:
            maps = self._native_maps(*args, *views)
        else:
            maps = self._numpy_maps(*args, *views, path_length=path_length)
        maps.seconds = {**seconds, **maps.seconds}
        return maps

    def _checked_levels(self, lod: bool, coarser, shown):
        """update's `coarser` and `shown` checked (a whole number >= 0; one level
        a cluster; both need lod); `shown` as uint8, or None."""
        if not (isinstance(coarser, int | np.integer) and coarser >= 0) or (coarser and not lod):
            raise ValueError(f"coarser = {coarser!r}: a whole number of levels >= 0, and it needs lod")
        if shown is None:
            return None
        shown = np.asarray(shown)
        ok = lod and shown.shape == (self.shells.clusters,) and shown.dtype.kind in "iub"
        if not ok or (len(shown) and not 0 <= shown.min() <= shown.max() < LEVELS):
            raise ValueError(f"shown must be one level (0 to {LEVELS - 1}) a cluster, with lod")
        return shown.astype(np.uint8)

    def _record_levels(self, camera: Camera, coarser: int, shown) -> np.ndarray:
        """Each cluster's level for its records in this view: lod_levels',
        `coarser` levels down (at most the coarsest), and no finer than the
        rows it fills (`shown`)."""
        levels = lod_levels(camera, *self.cluster_spheres, self.section_lengths)
        if coarser:
            levels = np.minimum(levels.astype(np.int64) + coarser, LEVELS - 1).astype(np.uint8)
        return levels if shown is None else np.maximum(levels, shown)

    def _share(self, n, light, k_shadow, through, through_lights, occluders, occluded_lights, view=None, shared=False):
        """The share of light n past the hair (global shadows; `view` the unit
        directions from the sectors to the eye) and the other objects at every
        sector (flat), or None where nothing shadows it."""
        lit = None
        if through is not None and n in through_lights:
            lit = through.transmittance(light, k_shadow, view=view, shared=shared).ravel()
        if occluders is not None and n in occluded_lights:
            seen = self.occlusion(light, occluders)
            lit = seen if lit is None else lit * seen
        return lit

    def _outputs(self, lights, form, world_lit, into):
        """The arrays the native update writes, as (Maps fields, binding arguments):
        `into`'s where they fit (an earlier Maps' arrays, or the channels of
        Images), new ones otherwise (the atlas padding keeps their fill)."""
        shape = (self.height, self.width)
        if isinstance(into, Images):
            if into.opacity.shape[:2] != shape or len(lights) > IMAGE_LIGHTS:
                raise ValueError(f"images of {into.opacity.shape[:2]} for {len(lights)} lights: the atlas is {shape}")
            into.ready_for(len(lights), form is not None, world_lit is not None)
            op, slots = into.opacity, [into.channel(n) for n in range(len(lights))]
            fields = (op[..., 0], [b[..., c] for b, c in slots], op[..., 1] if form else None)
            fields += (op[..., 2] if world_lit is not None else None,)
            args = {"stride": 4, "whole_texels": True, "alpha": (op, 0), "reflectance": slots}
            args.update(shadow=(op, 1) if form else None, world=(op, 2) if world_lit is not None else None)
            return fields, args
        old = into if isinstance(into, Maps) and into.alpha.shape == shape and into.images is None else None

        def buffer(array, fill):
            if array is not None and array.shape == shape:
                return array
            return np.full(shape, fill, np.float32)  # the atlas padding keeps this

        alpha = buffer(old.alpha if old else None, 0.0)
        olds = old.reflectance if old else []
        reflectance = [buffer(olds[n] if n < len(olds) else None, 0.0) for n in range(len(lights))]
        shade = buffer(old.shadow if old else None, 1.0) if form else None
        world_map = buffer(old.world if old else None, 0.0) if world_lit is not None else None
        args = {"alpha": alpha, "reflectance": reflectance, "shadow": shade, "world": world_map}
        return (alpha, reflectance, shade, world_map), args

    def _native_maps(
        self,
        camera,
        lights,
        kappa,
        shares,
        world_lit,
        form,
        k_shadow,
        into,
        skip=None,
        levels=None,
        hidden=None,
        mesh_level=None,
    ):
        """The update by the native code (native/src/update.h): one cluster a
        work unit on every core, the same arithmetic."""
        clock = time.perf_counter()
        (alpha, reflectance, shade, world_map), outputs = self._outputs(lights, form, world_lit, into)
        if self._uniform is None:
            self._uniform = np.empty(self.shells.hsv_count, np.uint8)
        if hidden is not None:  # a cluster hidden whole gets no eq. 6 (untested: not uniform), not the last update's
            self._uniform.fill(0)
        sh = self.shells
        sources = [_source(light) for light in lights]
        lookups = native.update(
            self.db,
            layout=(sh.clusters, sh.sections, sh.layers, sh.sectors),
            map_size=(self.width, self.height),
            camera=_source(camera),
            lights=sources,
            lit=shares,
            light_phi=self._standing(sources),
            kappa=kappa,
            shadow_form=-1 if form is None else hrir_shadow.FORMS.index(form),
            k_shadow=k_shadow,
            threads=0,
            centres=self.axes.centres,
            e_s=self.axes.e_s,
            e_t=self.axes.e_t,
            sector_ids=self.sector_ids,
            sector_w=self.sector_w,
            mean_ids=self.mean_ids,
            mean_w=self.mean_w,
            dtau2=self.dtau2,
            texel=self.texel,
            world_lit=world_lit,
            uniform=self._uniform,
            skip=None if skip is None else skip.astype(np.uint8),
            hidden=None if hidden is None else hidden.astype(np.uint8),
            level=levels,
            mesh_level=mesh_level,
            **outputs,
        )
        computed = self._uniform if skip is None else self._uniform.reshape(sh.clusters, -1)[~skip].ravel()
        return Maps(
            alpha,
            reflectance,
            shade,
            [light.name for light in lights],
            float(computed.mean()) if len(computed) else 1.0,
            int(lookups),
            {"native": time.perf_counter() - clock},
            world_map,
            backend="native",
            images=into if isinstance(into, Images) else None,
            **_view_fields(skip, levels, hidden, mesh_level),
        )

    def _standing(self, sources) -> list:
        """Each light's azimuth at every sector where the light stands as it did
        in the last update (made once, native.azimuths, and kept while it
        stands), else None (the update finds those it needs): orbiting the view
        under standing lights finds only the camera's. A light that moves every
        update (dragged) gets none made. [measured] one sun, side by side: the
        update 6–9 % less at 300 K HSVs (bench/bench_online.py:
        production_update_ms against production_update_ms_light_moved)."""
        kept = {}
        for key in sources:
            if key in self._light_phi:
                kept[key] = self._light_phi[key]
            elif key in self._last_lights:
                a = self.axes
                n = a.centres.size // 3
                flat = (x.reshape(n, 3) for x in (a.centres, a.e_s, a.e_t))
                kept[key] = native.azimuths(key, *flat, np.empty(n))
        self._light_phi, self._last_lights = kept, frozenset(sources)
        return [kept.get(key) for key in sources]

    def _numpy_maps(
        self,
        camera,
        lights,
        kappa,
        shares,
        world_lit,
        form,
        k_shadow,
        into=None,
        skip=None,
        levels=None,
        hidden=None,
        mesh_level=None,
        path_length=False,
    ) -> Maps:
        """The numpy oracle of the update, stage by stage: the rows of every
        cluster's tile this view writes and what each shows (_tiles: levels of
        detail, culling, hidden sections), angles, eq. 6 and the records those
        rows need, the blended records into the atlases (a row between two
        record sections their lerp, eq. 7), eq. 12; the rows not written keep
        `into`'s texels (_kept)."""
        clock = {"start": time.perf_counter()}
        tiles = self._tiles(skip, levels, hidden, mesh_level)
        phis = self._angles(camera, lights)
        clock["azimuths"] = time.perf_counter()
        rows = self._records_needed(phis, kappa, tiles)
        clock["uniformity"] = time.perf_counter()
        alpha, reflectance, world_map = None, [], None
        for n in range(max(1, len(lights)) if len(rows.ids) else 0):  # no record: no row written
            _, a = self.db.blend(rows.ids, rows.weights, rows.angle(phis[0]), rows.angle(phis[1 + n]))
            if alpha is None:
                if path_length:
                    a = self._longer_paths(a, camera, rows.top_u, rows.bot_u, rows.need)
                alpha = self._atlas(rows.shown(a), rows.of_row)  # α does not depend on the light (eq. 5)
            if lights:
                re = lit_texels(a)
                if shares[n] is not None:
                    re *= rows.per_row(shares[n])[:, None]
                reflectance.append(self._atlas(rows.shown(re), rows.of_row))
        if world_lit is not None and alpha is not None:
            # one value a record, each repeated over its P pixels (the innermost axis)
            world = rows.shown(rows.per_row(world_lit))[:, None]
            world_map = np.repeat(self._atlas(world, rows.of_row), self.db.params.pixels, 1)
        clock["lookups_and_maps"] = time.perf_counter()
        shade = None
        if form and alpha is not None:
            shade = hrir_shadow.self_shadow(alpha, self.shells.layers, k_shadow, form)
        clock["shadow"] = time.perf_counter()
        made = (alpha, reflectance, shade, world_map)
        alpha, reflectance, shade, world_map = self._kept(lights, form, world_lit, into, tiles.written, made)
        clock["kept"] = time.perf_counter()
        stages = list(clock)
        uniform = rows.uniform if skip is None else rows.uniform.reshape(self.shells.clusters, -1)[~skip]
        return Maps(
            alpha,
            reflectance,
            shade,
            [light.name for light in lights],
            float(uniform.mean()) if uniform.size else 1.0,
            len(rows.ids) * max(1, len(lights)),
            {b: clock[b] - clock[a] for a, b in itertools.pairwise(stages)},
            world_map,
            backend="numpy",
            images=into if isinstance(into, Images) else None,
            **_view_fields(skip, levels, hidden, mesh_level),
        )

    def _angles(self, camera, lights) -> list[np.ndarray]:
        """φ per sector (flat) toward the camera, then each light (one of 0 with none)."""
        centres = self.axes.centres
        phis = [azimuths(self.axes, _towards(source, centres)).ravel() for source in (camera, *lights)]
        if not lights:
            phis.append(np.zeros_like(phis[0]))
        return phis

    def _tiles(self, skip, levels, hidden, mesh_level) -> _Tiles:
        """The rows of every cluster's tile an update writes, and what each shows
        (native/src/update.c: level_step, layout_step, cluster_rows): records at
        the cluster's level (hrir.shells.kept_sections), rows at its mesh's
        (`mesh_level`, no finer than its level; its level's without one: the
        mesh's kept sections in order in the tile's first rows, _level_rows);
        not written are the rows past those, a row whose section and the
        mesh's sections beside it are all `hidden` (C x S), and every row of a
        `skip`ped cluster."""
        sh = self.shells
        level = np.zeros(sh.clusters, np.uint8) if levels is None else levels
        mesh = level if mesh_level is None else np.minimum(mesh_level, level)
        *rows, keeps_all = _level_table(sh.sections)  # per (level, mesh level): the same rows in every cluster
        shows, s0, s1, f, has = (r[level, mesh] for r in rows)
        written = has.copy()
        if hidden is not None:  # a row is seen where its section or one beside it in the mesh is
            hid = np.take_along_axis(np.asarray(hidden, bool), shows, 1) | ~has  # past the mesh's rows: none seen
            h = np.pad(hid, ((0, 0), (1, 1)), constant_values=True)
            written &= ~(h[:, :-2] & h[:, 1:-1] & h[:, 2:])
        if skip is not None:
            written &= ~skip[:, None]
        full = keeps_all[level]
        own = np.where(full[:, None], written, False)  # full detail: the rows written, before eq. 6
        c, i = np.nonzero(written & ~full[:, None])  # coarser: the record sections about the rows written
        own[c, s0[c, i]] = own[c, s1[c, i]] = True
        return _Tiles(full, written, own, s0, s1, f)

    def _records_needed(self, phis, kappa, tiles: _Tiles) -> _Rows:
        """Eq. 6 and the record each tile row shows. At full detail, a uniform
        HSV's record at its mean parameters on the rows it spans (its top row
        before its bottom, where two uniform HSVs meet), elsewhere the
        sector's own; eq. 6 is tested where an HSV touches a row written. At a
        coarser level no HSV is uniform: each record section's sectors have
        their own, and a row between two record sections shows their lerp."""
        sh = self.shells
        shape = (sh.clusters, sh.layers, sh.sections, sh.sectors)

        def per_sector(rows):  # per cluster and tile row -> per sector (or HSV): the same on every layer and sector
            return np.broadcast_to(rows[:, None, :, None], (*shape[:2], rows.shape[1], shape[3])).ravel()

        d2 = self.dtau2.copy()
        for phi in phis:
            d2 += _angle_distance2(phi[self.id_top], phi[self.id_bot])
        tested = per_sector((tiles.written[:, :-1] | tiles.written[:, 1:]) & tiles.full[:, None])
        uniform = tested & (d2 < kappa * kappa)
        u_idx = np.flatnonzero(uniform)
        n_uniform = len(u_idx)
        own = per_sector(tiles.own).copy()
        own[self.id_top[u_idx]] = own[self.id_bot[u_idx]] = False
        need = np.flatnonzero(own)
        of_sector = np.zeros(own.size, np.int64)  # the record each sector's row shows (at its own place)
        of_sector[need] = n_uniform + np.arange(len(need))
        of_sector[self.id_bot[u_idx]] = np.arange(n_uniform)
        of_sector[self.id_top[u_idx]] = np.arange(n_uniform)  # a uniform HSV's top row before one's bottom
        ids = np.concatenate([self.mean_ids[u_idx], self.sector_ids[need]])
        weights = np.concatenate([self.mean_w[u_idx], self.sector_w[need]])
        # a tile row shows the record of its own sector's row at full detail; at a coarser level those
        # of the record sections about the section it shows, below and above, and between them their lerp
        of_row = of_sector.copy()
        coarse = np.flatnonzero(~tiles.full)
        sector = np.arange(own.size).reshape(shape)[coarse]  # where their rows lie (flat, the sectors' order)
        below, above = (
            of_sector[np.take_along_axis(sector, s[coarse, None, :, None], 2)] for s in (tiles.s0, tiles.s1)
        )
        row_f = np.broadcast_to(tiles.f[coarse, None, :, None], sector.shape)
        between = (row_f > 0) & tiles.written[coarse, None, :, None]
        of_row[sector] = below
        of_row[sector[between]] = len(ids) + np.arange(int(between.sum()))
        return _Rows(
            uniform, self.id_top[u_idx], self.id_bot[u_idx], need, ids, weights,
            of_row, below[between], above[between], row_f[between],
        )  # fmt: skip

    def _kept(self, lights, form, world_lit, into, written, made):
        """The maps made (alpha, reflectance, shadow, world), as the native update
        leaves them: in `into`'s arrays where they fit (_outputs), the texels of
        the tile rows written (C x S) the new maps', every other as it was;
        without an `into`, where every row is written, the new arrays."""
        if into is None and made[0] is not None and written.all():
            return made
        fields, _ = self._outputs(lights, form, world_lit, into)
        if made[0] is not None:
            texels = self._texels(written)
            (alpha, reflectance, shade, world_map), (new_alpha, new_reflectance, new_shade, new_world) = fields, made
            olds, news = (alpha, *reflectance, shade, world_map), (new_alpha, *new_reflectance, new_shade, new_world)
            for old, new in zip(olds, news, strict=True):
                if old is not None:
                    np.copyto(old, new, where=texels)
        return fields

    def _texels(self, rows: np.ndarray) -> np.ndarray:
        """Per cluster and tile row (C x S, bool) -> per atlas texel (H x W), as
        hsv_texels lays the tiles out: a row is every layer's and sector's; the
        padding tiles False."""
        sh = self.shells
        cols, tile_rows = sh.atlas
        grid = np.zeros((tile_rows * cols, sh.sections), bool)
        grid[: sh.clusters] = rows
        plane = grid.reshape(tile_rows, cols, sh.sections).transpose(0, 2, 1)  # tile row, section, tile column
        texels = (sh.layers, tile_rows, sh.sections, cols, self.width // cols)
        return np.broadcast_to(plane[None, ..., None], texels).reshape(self.height, self.width)


@dataclasses.dataclass(eq=False)
class _Tiles:
    """The rows of the cluster tiles one update writes (numpy oracle, MapBuilder._tiles)."""

    full: np.ndarray  # per cluster: every section has records of its own (its level keeps them all)
    written: np.ndarray  # C x S: tile row i is written (on every layer and sector)
    own: np.ndarray  # C x S: the sections whose sectors get their own records, before eq. 6 takes some
    s0: np.ndarray  # C x S: the record sections s0 <= s <= s1 about the section s that tile row i shows
    s1: np.ndarray
    f: np.ndarray  # C x S float32: s's place between them, (s − s0) / (s1 − s0), 0 at a record section


@dataclasses.dataclass(eq=False)
class _Rows:
    """The records one update blends (numpy oracle): uniform HSVs' first, then
    the needed sectors', and which record each tile row shows, a row between
    two record sections (a coarser level) one more: their lerp."""

    uniform: np.ndarray  # per HSV: eq. 6 passed
    top_u: np.ndarray  # the top and bottom sectors of the uniform HSVs
    bot_u: np.ndarray
    need: np.ndarray  # the sectors whose own record their row shows
    ids: np.ndarray  # records x KMAX DB neighbours
    weights: np.ndarray
    of_row: np.ndarray  # per tile row (C x L x S x U, where its sector's row lies): the record it shows (`shown`)
    lerp_below: np.ndarray  # per row between two record sections: their records and its place f
    lerp_above: np.ndarray
    lerp_f: np.ndarray

    def angle(self, phi) -> np.ndarray:
        """Per sector -> per record: a uniform HSV's mean angle (on the circle), a needed sector's own."""
        top, bot = phi[self.top_u], phi[self.bot_u]
        return np.concatenate([top + 0.5 * _wrap(bot - top), phi[self.need]]).astype(np.float32)

    def per_row(self, values) -> np.ndarray:
        """Per sector -> per record: a uniform HSV's mean, a needed sector's own."""
        return np.concatenate([0.5 * (values[self.top_u] + values[self.bot_u]), values[self.need]]).astype(np.float32)

    def shown(self, records: np.ndarray) -> np.ndarray:
        """Per record -> per record and row between two record sections: after
        the records, those rows' (1 − f)·below + f·above (eq. 7), in float32
        as native/src/update.c's lerp rounds it."""
        if not len(self.lerp_f):
            return records
        f = self.lerp_f.reshape(-1, *[1] * (records.ndim - 1))
        between = (np.float32(1) - f) * records[self.lerp_below] + f * records[self.lerp_above]
        return np.concatenate([records, between])


def _level_rows(sections: int, level: int, mesh_level: int):
    """A cluster tile's rows with records at `level` and the mesh at
    `mesh_level` (no finer than `level`; native/src/update.c): row i shows the
    mesh's i-th kept section s (hrir.shells.kept_sections), as the records of
    the record sections s0 <= s <= s1 about it, s at f = (s − s0) / (s1 − s0)
    between them (0 where s is one; float32, as the native lerp divides).
    Per tile row (`sections` of them): the section it shows, s0, s1, f, and
    whether the mesh has row i."""
    records, rows = kept_sections(sections, level), kept_sections(sections, mesh_level)
    shows = np.full(sections, sections - 1, np.int64)
    shows[: len(rows)] = rows
    s0 = records[np.searchsorted(records, shows, "right") - 1]
    s1 = records[np.searchsorted(records, shows, "left")]
    f = (shows - s0).astype(np.float32) / np.maximum(s1 - s0, 1).astype(np.float32)
    return shows, s0, s1, f, np.arange(sections) < len(rows)


@functools.lru_cache(maxsize=8)
def _level_table(sections: int) -> tuple:
    """_level_rows of every (level, mesh level), as five arrays indexed [level,
    mesh level, tile row], and per level whether it keeps every section (no
    HSV of it is then coarser than the mesh's): made once per section count,
    read-only."""
    pairs = [[_level_rows(sections, n, m) for m in range(LEVELS)] for n in range(LEVELS)]
    table = [np.array([[rows[k] for rows in by_mesh] for by_mesh in pairs]) for k in range(5)]
    table.append(np.array([len(kept_sections(sections, n)) == sections for n in range(LEVELS)]))
    for a in table:
        a.flags.writeable = False
    return tuple(table)


def _view_fields(skip, levels, hidden, mesh_level) -> dict:
    """The Maps fields that say what an update's culling and levels did (both backends')."""
    return {
        "skipped": 0 if skip is None else int(skip.sum()),
        "levels": None if levels is None else tuple(np.bincount(levels, minlength=LEVELS).tolist()),
        "cluster_levels": levels if mesh_level is None else mesh_level,
        "culled": skip,
        "hidden": 0 if hidden is None else int((hidden if skip is None else hidden[~skip]).sum()),
    }


FINE_SHARE = 0.9  # [choice] of the clusters at level 0 for update(cull=True) to look for hidden sections
LOD_PIXELS = (4.0, 2.0)  # a section's length on screen under which a cluster drops to level 1, to level 2
LEVELS = len(LOD_PIXELS) + 1  # levels of detail: 0 (every section) to 2 (every 4th; shells.kept_sections)
# [choice] levels the viewport's maps drop while its view moves (operators/live/viewport.py): every cluster
# at the coarsest, made at its own levels once the view rests
MOVING_COARSER = LEVELS - 1


def lod_levels(camera: Camera, centres: np.ndarray, radii: np.ndarray, section_length: np.ndarray) -> np.ndarray:
    """Each cluster's level of detail for this view (uint8: 0 full, 1 every 2nd
    section's records, 2 every 4th) from how long one section of it is on
    screen at its bounding sphere's centre [choice: LOD_PIXELS, so a kept
    section still spans a few pixels; a sphere the camera is inside or behind
    stays at 0]."""
    if camera.ortho_scale is not None:
        pixels = section_length * camera.pixels_per_unit
    else:
        depth = (centres - camera.position) @ camera.forward
        pixels = np.where(depth > radii, section_length * camera.pixels_per_unit / np.maximum(depth, 1e-300), np.inf)
    return sum((pixels < p).astype(np.uint8) for p in LOD_PIXELS).astype(np.uint8)


def _section_lengths(shells: Shells) -> np.ndarray:
    """Each cluster's mean distance between consecutive sections along its axis."""
    steps = np.linalg.norm(np.diff(shells.section_points, axis=1), axis=-1)  # C x S-1
    return steps.mean(1)


def _bounding_spheres(shells: Shells) -> tuple[np.ndarray, np.ndarray]:
    """Each cluster's shells in a sphere: the centre of its vertices' box, the farthest vertex."""
    pts = shells.positions.reshape(shells.clusters, -1, 3).astype(np.float64)
    centres = 0.5 * (pts.min(1) + pts.max(1))
    return centres, np.sqrt(((pts - centres[:, None]) ** 2).sum(-1).max(1))


def _source(source) -> tuple[int, tuple]:
    """A camera or light as the sectors see it (the native update takes it so,
    _towards reads it): (from_point, xyz), the direction toward it everywhere
    (a sun, an orthographic view) or its position."""
    if isinstance(source, Light) and source.kind == "SUN":
        return 0, tuple(float(x) for x in -source.direction)
    if isinstance(source, Camera) and source.ortho_scale is not None:
        return 0, tuple(float(x) for x in -source.forward)
    return 1, tuple(float(x) for x in source.position)


def _planned_settings(plan, through, occluders=None) -> dict:
    look = plan.appearance
    return {
        **{s.name: getattr(look, s.name) for s in SETTINGS if s.maps},  # MapBuilder.update's names
        "shadow": plan.shadow,
        "through": through,
        "through_lights": plan.through,
        "occluders": occluders,
        "occluded_lights": plan.occluded,
        "world": plan.world,
        "world_through": plan.world_through,
    }


def maps(shells: Shells, db, camera: Camera, lights: list[Light], **settings) -> Maps:
    """One on-line update from scratch (MapBuilder(shells, db).update(...)); keep a
    MapBuilder to update the same groom again without redoing the static part."""
    return MapBuilder(shells, db).update(camera, lights, **settings)
