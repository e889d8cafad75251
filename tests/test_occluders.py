"""Shadows of other objects on the hair (hrir/occluders.py): a light's depth map of
the occluders, sectors behind them darkened, soft edges in [0, 1], and the maps."""

import numpy as np
import pytest

from hrir import cluster, occluders, satf, shells, synthetic
from hrir import db as hrir_db
from hrir.scene import Camera, Light


def quad(x0, x1, y0, y1, z):
    """Two triangles of an axis-aligned rectangle at height z."""
    a, b, c, d = [x0, y0, z], [x1, y0, z], [x1, y1, z], [x0, y1, z]
    return np.array([[a, b, c], [a, c, d]], np.float64)


POINTS = np.array([[-0.5, 0.0, 0.0], [0.5, 0.0, 0.0], [0.0, 0.0, 0.0], [-0.5, 0.3, 0.1]])


@pytest.mark.parametrize(
    "light",
    [
        Light("SUN", direction=[0.0, 0.0, -1.0]),
        Light("POINT", position=[0.0, 0.0, 6.0]),
        Light("SPOT", position=[0.0, 0.0, 6.0], direction=[0, 0, -1], spot_angle=1.0),
    ],
    ids=lambda li: li.kind,
)
def test_points_behind_an_occluder_are_in_its_shadow(light):
    """A plate over x < 0, between the light above and the points: those under it
    get none of the light, the others all of it."""
    plate = occluders.Occluders(quad(-2.0, -0.15, -2.0, 2.0, 1.0))
    vis = occluders.visibility(light, POINTS, np.zeros(3), 1.0, plate)
    np.testing.assert_allclose(vis, [0.0, 1.0, 1.0, 0.0], atol=1e-12)
    below = occluders.Occluders(quad(-2.0, 2.0, -2.0, 2.0, -1.0))  # behind the points: no shadow
    np.testing.assert_allclose(occluders.visibility(light, POINTS, np.zeros(3), 1.0, below), 1.0)


def test_edges_are_soft_and_bounded_and_bad_triangles_are_dropped():
    plate = quad(-2.0, 0.0, -2.0, 2.0, 1.0)
    bad = np.full((1, 3, 3), np.nan)
    occ = occluders.Occluders(np.concatenate([plate, bad]))
    assert len(occ) == 2
    xs = np.linspace(-0.1, 0.1, 41)
    pts = np.stack([xs, np.zeros_like(xs), np.zeros_like(xs)], axis=1)
    vis = occluders.visibility(Light("SUN", direction=[0, 0, -1]), pts, np.zeros(3), 1.0, occ)
    assert np.isfinite(vis).all() and (vis >= 0).all() and (vis <= 1).all()
    assert vis[0] == 0.0 and vis[-1] == 1.0 and np.all(np.diff(vis) >= 0)
    assert 0 < vis[len(xs) // 2] < 1  # a penumbra of a few texels at the edge


def nine_taps(light, points, centre, radius, occ):
    """Percentage-closer filtering as written first: every point reads its nine taps."""
    view = occluders._view_from(light, centre, radius, occ)
    depth = occluders.depth_map(view, occ)
    xy, z = view.project(points)
    texel = (view.ortho_scale if view.ortho_scale is not None else 2.0 * np.tan(0.5 * view.fov) * z) / view.height
    bias = occluders.BIAS_TEXELS * texel
    ix, iy = np.floor(xy[:, 0]).astype(np.int64), np.floor(xy[:, 1]).astype(np.int64)
    lit = np.zeros(len(points))
    for dy in (-1, 0, 1):
        for dx in (-1, 0, 1):
            lit += depth[np.clip(iy + dy, 0, view.height - 1), np.clip(ix + dx, 0, view.width - 1)] >= z - bias
    inside = (ix >= 0) & (ix < view.width) & (iy >= 0) & (iy < view.height) & (z > 0)
    return np.where(inside, lit / 9.0, 1.0)


@pytest.mark.parametrize("light", [Light("SUN", direction=[0.3, -0.2, -1.0]), Light("POINT", position=[0.4, 0.2, 5.0])])
def test_the_taps_window_gives_the_nine_taps_fraction_bit_for_bit(light):
    """visibility reads the nine taps only where their window holds an edge of the
    surface: the same fractions as reading them everywhere, at edges, corners of
    the map, points outside it and behind the light."""
    rng = np.random.default_rng(7)
    tri = np.concatenate([quad(-2.0, -0.1, -2.0, 0.3, 1.0), quad(0.2, 0.25, -0.4, 2.0, 0.6)])
    shards = rng.normal(0.0, 0.4, (40, 3, 3)) + np.array([0.0, 0.0, 1.5])
    tri = np.concatenate([tri, shards])
    occ = occluders.Occluders(tri)
    pts = np.concatenate([rng.uniform(-1.2, 1.2, (4000, 3)), [[0.0, 0.0, 9.0], [5.0, 5.0, 0.0]]])
    got = occluders.visibility(light, pts, np.zeros(3), 1.0, occ)
    np.testing.assert_array_equal(got, nine_taps(light, pts, np.zeros(3), 1.0, occ))
    assert 0 < np.count_nonzero((got > 0) & (got < 1)) < len(pts)  # edges were met, and most points were not


def test_no_occluders_or_a_light_inside_the_hair_leave_the_light_whole():
    vis = occluders.visibility(Light("SUN"), POINTS, np.zeros(3), 1.0, occluders.NONE)
    np.testing.assert_array_equal(vis, 1.0)
    inside = Light("POINT", position=[0.1, 0.0, 0.0])
    plate = occluders.Occluders(quad(-2.0, 2.0, -2.0, 2.0, 0.5))
    np.testing.assert_array_equal(occluders.visibility(inside, POINTS, np.zeros(3), 1.0, plate), 1.0)


def test_an_occluder_darkens_the_maps_of_the_hair_it_shadows_and_only_that():
    g = synthetic.scalp_groom(120, 10, seed=3)
    out = shells.build(cluster.build(g, clusters=6), layers=2, sections=8, sectors=6)
    db = hrir_db.build(hrir_db.PRESETS["draft"])
    lo, hi = g.bounds()
    centre = (lo + hi) / 2
    camera = Camera.look_at(centre + np.array([0, -3.0, 0.5]), centre, width=48, height=48)
    sun = Light("SUN", direction=[0.0, 0.0, -1.0], strength=2.0)
    mid = float(centre[0])
    plate = occluders.Occluders(quad(lo[0] - 1.0, mid, lo[1] - 1.0, hi[1] + 1.0, hi[2] + 0.5))
    builder = satf.MapBuilder(out, db)
    free = builder.update(camera, [sun])
    shaded = builder.update(camera, [sun], occluders=plate, occluded_lights=frozenset({0}))
    assert np.isfinite(shaded.reflectance[0]).all()
    np.testing.assert_array_equal(shaded.alpha, free.alpha)  # α does not depend on the light
    ratio = shaded.reflectance[0].sum() / free.reflectance[0].sum()
    assert 0.2 < ratio < 0.8  # about the half of the hair under the plate went dark
    vis = builder.occlusion(sun, plate).reshape(builder.axes.centres.shape[:-1])
    x = builder.axes.centres[..., 0]
    assert vis[x < mid - 0.05 * (hi[0] - lo[0])].max() == 0.0 and vis[x > mid + 0.05 * (hi[0] - lo[0])].min() == 1.0
    again = builder.update(camera, [sun], occluders=plate, occluded_lights=frozenset())
    np.testing.assert_array_equal(again.reflectance[0], free.reflectance[0])  # not planned: not applied
