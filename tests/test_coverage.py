"""The shells cover what their strands cover (issue 29, hrir/coverage.py): a
cylinder of straight strands of a known radius and density, seen from the
side, against the expected coverage of those strands; the shells reach the
tips of a cluster's longest strands; the definitions' limits."""

import numpy as np
import pytest

from hrir import cluster, coverage, groom, satf, shells
from hrir.scene import Camera, Light

RADIUS, HEIGHT = 1.0, 6.0  # the cylinder of roots and the strands' length, along +Z
# orthographic, from the side: 8 units over 96 pixels, the cylinder 12 pixels wide in the middle
CAMERA = Camera.look_at([0.0, -10.0, 3.0], [0.0, 0.0, 3.0], width=48, height=96, ortho_scale=8.0)
SUN = Light("SUN", direction=[0.0, 0.5, -1.0])
MIDDLE = slice(36, 60)  # pixel rows of z in [2, 4]: away from the roots and the tips


def cylinder(count, radius, lengths=None, seed=1, points=12):
    """`count` straight strands of `radius` up +Z from roots uniform over the disc of RADIUS."""
    rng = np.random.default_rng(seed)
    r, a = RADIUS * np.sqrt(rng.random(count)), rng.uniform(0.0, 2.0 * np.pi, count)
    length = np.full(count, HEIGHT) if lengths is None else lengths(rng, count)
    z = np.linspace(0.0, 1.0, points)[None, :] * length[:, None]
    xy = np.repeat(np.column_stack([r * np.cos(a), r * np.sin(a)])[:, None], points, axis=1)
    pts = np.concatenate([xy, z[..., None]], axis=2).reshape(-1, 3)
    return groom.from_arrays(pts, np.arange(count + 1) * points, radii=np.full(len(pts), radius))


def strands_cover(x, count, radius):
    """The expected coverage at x across the cylinder: strands of width 2r, count / (π R²) per unit
    area, crossed along the chord 2√(R² − x²): 1 − exp(−2r n chord)."""
    chord = 2.0 * np.sqrt(np.maximum(RADIUS**2 - x**2, 0.0))
    return 1.0 - np.exp(-2.0 * radius * count / (np.pi * RADIUS**2) * chord)


def shells_cover(sh, maps, camera, samples=4):
    """α = 1 − Π(1 − α_face) over every face, both sides, as eq. 14 and EEVEE's blending give it
    (α alone: order does not matter), per pixel from samples² sub-pixels; row 0 at the bottom."""
    width, height = camera.width * samples, camera.height * samples
    screen = camera.project(sh.positions.reshape(-1, 3).astype(np.float64))[0] * samples
    log_t = np.zeros((height, width))
    atlas_h, atlas_w = maps.alpha.shape
    for corners in ((0, 1, 2), (0, 2, 3)):
        for (p0, p1, p2), uv in zip(screen[sh.faces[:, corners]], sh.uv[:, corners].astype(np.float64), strict=True):
            area = (p1[0] - p0[0]) * (p2[1] - p0[1]) - (p2[0] - p0[0]) * (p1[1] - p0[1])
            lo = np.maximum(np.floor(np.minimum(np.minimum(p0, p1), p2)), 0).astype(int)
            hi = np.minimum(np.ceil(np.maximum(np.maximum(p0, p1), p2)), [width - 1, height - 1]).astype(int)
            if abs(area) < 1e-12 or (hi < lo).any():
                continue
            x, y = np.meshgrid(np.arange(lo[0], hi[0] + 1) + 0.5, np.arange(lo[1], hi[1] + 1) + 0.5)
            b1 = ((x - p0[0]) * (p2[1] - p0[1]) - (p2[0] - p0[0]) * (y - p0[1])) / area
            b2 = ((p1[0] - p0[0]) * (y - p0[1]) - (x - p0[0]) * (p1[1] - p0[1])) / area
            inside = (b1 >= 0) & (b2 >= 0) & (b1 + b2 <= 1)
            at = uv[0] + b1[inside, None] * (uv[1] - uv[0]) + b2[inside, None] * (uv[2] - uv[0])
            tx = np.clip(at[:, 0] * atlas_w - 0.5, 0, atlas_w - 1)
            ty = np.clip(at[:, 1] * atlas_h - 0.5, 0, atlas_h - 1)
            i, j = np.minimum(tx.astype(int), atlas_w - 2), np.minimum(ty.astype(int), atlas_h - 2)
            fx, fy = tx - i, ty - j
            a = maps.alpha
            alpha = (1 - fy) * ((1 - fx) * a[j, i] + fx * a[j, i + 1])
            alpha += fy * ((1 - fx) * a[j + 1, i] + fx * a[j + 1, i + 1])
            cells = (y[inside].astype(int), x[inside].astype(int))
            np.add.at(log_t, cells, np.log1p(-np.clip(alpha, 0.0, 1.0 - 1e-7)))
    return (1.0 - np.exp(log_t)).reshape(camera.height, samples, camera.width, samples).mean(axis=(1, 3))


def side_view(g, db):
    sh = shells.build(cluster.build(g, clusters=1))
    return sh, shells_cover(sh, satf.MapBuilder(sh, db).update(CAMERA, [SUN]), CAMERA)


@pytest.mark.parametrize("radius", [5e-4, 2e-3, 6e-3])
def test_a_cylinder_of_strands_is_as_opaque_as_its_strands(online_db, radius):
    """Mean α across the cylinder's middle within 4 % of its 300 strands' expected coverage, from
    nearly clear (mean 0.07) to mostly opaque (0.4, ~0.9 at the axis): it follows the radius. The
    DB's τ_a of the strands' Gaussians alone gave the same α at every radius (3.3x too much at the
    thinnest, 0.8x at the thickest)."""
    count = 300
    _, image = side_view(cylinder(count, radius), online_db)
    x = (np.arange(CAMERA.width) + 0.5 - 0.5 * CAMERA.width) * CAMERA.ortho_scale / CAMERA.height
    ours, want = image[MIDDLE].mean(axis=0), strands_cover(x, count, radius)
    assert ours.mean() == pytest.approx(want.mean(), rel=0.04), (ours.mean(), want.mean())
    assert (ours[np.abs(x) > 1.2 * RADIUS] == 0).all()  # nothing outside the hair


def test_the_shells_reach_the_longest_strands_tips(online_db):
    """Strands of one cluster from half to the whole height: the shells end at the longest tips, not
    at the mean of the tips (the relative arc length's t = 1, 0.75 of the height), each section
    counts the strands that reach it, and the coverage thins toward the tips as the strands end."""
    g = cylinder(300, 2e-3, lengths=lambda rng, n: HEIGHT * rng.uniform(0.5, 1.0, n))
    sh, image = side_view(g, online_db)
    top = sh.positions[..., 2].max()
    assert top >= 0.97 * g.points[:, 2].max(), (top, g.points[:, 2].max())
    t = np.linspace(0.0, 1.0, sh.sections)

    def reaching(at):  # strands at least `at` of the longest long
        return (g.lengths()[:, None] >= at[None, :] * g.lengths().max()).sum(axis=0)

    counted = sh.crossings.sum(axis=(0, 1, 3))
    assert counted[0] == 300 and counted[-1] >= 1
    # tips found to half a sample step of the fit (cluster.tip_extent)
    assert (reaching(t) <= counted).all() and (counted <= reaching(t - 0.5 / (cluster.SAMPLES_T - 1))).all()
    rows = (np.arange(CAMERA.height) + 0.5 - 0.5 * CAMERA.height) * CAMERA.ortho_scale / CAMERA.height + 3.0
    band = image.mean(axis=1)  # mean α of each pixel row, at height `rows`
    low, high, tip = (band[np.abs(rows - z) < 0.25].mean() for z in (1.5, 4.5, 5.7))
    assert low > high > tip > 0.0, (low, high, tip)
    assert (band[rows > 1.02 * HEIGHT] == 0).all()


def test_a_face_shows_its_strands_projected_width_when_thin_and_saturates_when_thick():
    """M = d (1 + κ)/2 for thin strands (their projected width per unit of the face's width),
    2/π (|sin φ| averaged over the circle) for opaque ones; the ring's path is its thickness head
    on and nothing at its rim."""
    for kappa in (0.0, 0.5, 0.8125):
        assert coverage.path(np.array([np.pi / 2]), kappa)[0] == pytest.approx(1.0)
        assert coverage.path(np.array([0.0]), kappa)[0] == pytest.approx(0.0, abs=1e-12)
        assert coverage.face_opacity(1e-4, kappa) == pytest.approx(1e-4 * (1 + kappa) / 2, rel=1e-3)
        assert coverage.face_opacity(1e3, kappa) == pytest.approx(2 / np.pi, rel=1e-3)


def test_the_records_a_sector_shows_match_its_strands(online_db):
    """Every sector's blended records show (M) what its strands cover, where the DB holds records
    that opaque; none shows more."""
    sh = shells.build(cluster.build(cylinder(300, 2e-3), clusters=1))
    builder = satf.MapBuilder(sh, online_db)
    target = coverage.sector_targets(sh)
    masses = coverage.record_opacity(online_db)
    shown = (builder.sector_w * np.where(builder.sector_ids >= 0, masses[np.maximum(builder.sector_ids, 0)], 0)).sum(1)
    assert (shown <= target * (1 + 1e-6) + 1e-12).all()
    reachable = target < 0.9 * masses.max()
    assert shown[reachable].sum() == pytest.approx(target[reachable].sum(), rel=0.01)
    assert (shown[target == 0] == 0).all()


def test_without_radii_the_dbs_density_stands(online_db):
    """A groom with no radii keeps τ as the DB defines it (NOTES §4): the shells carry no optical
    depth and the builder looks up the shells' own τ."""
    g = cylinder(100, 2e-3)
    bare = groom.from_arrays(g.points, g.offsets)
    sh = shells.build(cluster.build(bare, clusters=1))
    assert sh.optical_depth is None
    builder = satf.MapBuilder(sh, online_db)
    ids, w = online_db.neighbours(sh.tau.reshape(-1, 3))
    np.testing.assert_array_equal(builder.sector_ids, ids)
    np.testing.assert_array_equal(builder.sector_w, w)
