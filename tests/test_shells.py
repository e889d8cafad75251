"""Shell meshes, HSVs and sector features τ (NOTES §2–4): τ of a cluster's sector
equals the DB's τ of the same strands, the meshes are well formed, hard cases
stay finite."""

import numpy as np
import pytest

from hrir import cluster, groom, shells, synthetic, tracer
from hrir import db as hrir_db

DATA = __import__("pathlib").Path(__file__).resolve().parents[2] / "shared" / "data" / "tressfx"


def straight_clusters(offsets_xy, length=10.0, points=32, widths=None):
    """One straight cluster along +Z with hand-set A = B = 1, θ = 0 and strands at the
    given (x, y) offsets in its frame, so every strand's ellipse coordinates are known."""
    t = np.linspace(0.0, 1.0, points)
    ctrl = np.column_stack([np.zeros(cluster.CTRL_T), np.zeros(cluster.CTRL_T), np.linspace(0, length, cluster.CTRL_T)])
    cyl = cluster.Cylinder(
        ctrl, np.ones(cluster.CTRL_PROFILE), np.ones(cluster.CTRL_PROFILE), np.zeros(cluster.CTRL_PROFILE)
    )
    pos, _, r, s = cyl.frame(t)
    strands = np.array([pos + x * r + y * s for x, y in offsets_xy])
    g = groom.from_strands(list(strands))
    labels = np.zeros(len(strands), np.int64)
    return cluster.Clusters(g, labels, [cyl], np.zeros(1, np.int64), strands)


@pytest.mark.parametrize("index", [0, 3, 17, 250])
def test_tau_of_the_separable_sums_equals_the_db(small_params, index):
    density, _sigma, tau = hrir_db.sample(small_params, index)
    centres, widths = tracer.sample_strands(small_params, index)
    mine = shells.features_from_strands(
        small_params.grid, centres[:, 0], centres[:, 1], widths, np.zeros(len(widths), int), 1
    )
    np.testing.assert_allclose(mine[0], tau, rtol=2e-6, atol=1e-7)
    np.testing.assert_allclose(mine[0], tracer.features(density), rtol=2e-6, atol=1e-7)


@pytest.mark.parametrize("index", [1, 3, 9])
def test_a_db_sector_seen_in_a_cluster_gives_the_db_tau(small_params, index):
    """The strands of DB sample `index` placed in sector (layer 2, arc 5) of a cluster."""
    layers, sectors, v_core = 4, 8, 0.25
    _, _, tau = hrir_db.sample(small_params, index)
    centres, widths = tracer.sample_strands(small_params, index)
    assert len(centres), "pick a sample with strands"
    layer, arc = 2, 5
    u = (arc + centres[:, 0]) * 2 * np.pi / sectors
    v = (layer + centres[:, 1]) / layers  # before the ring map v -> v_core + (1 - v_core) v
    fit = straight_clusters(np.column_stack([v * np.cos(u), v * np.sin(u)]))
    out = shells.build(fit, layers=layers, sectors=sectors, v_core=v_core, strand_width=widths, grid=small_params.grid)
    got = out.tau[0, layer, :, arc]  # every section's (C x L x S x U, the geometry's order)
    np.testing.assert_allclose(got, np.broadcast_to(tau, got.shape), rtol=1e-5, atol=1e-6)
    assert (out.crossings[0, layer, :, arc] == len(centres)).all()
    empty = np.ones((layers, sectors), bool)
    empty[layer, arc] = False
    rest = out.tau[0].transpose(1, 0, 2, 3)[:, empty]  # S x (other sectors) x 3
    np.testing.assert_array_equal(rest, np.broadcast_to([0, 0.5, 0.5], rest.shape))


def test_meshes_are_well_formed():
    g = synthetic.scalp_groom(600, 24, seed=3)
    fit = cluster.build(g, clusters=60)  # thin enough not to fold where the hair bends down
    out = shells.build(fit, layers=3, sections=16, sectors=6)
    c, lay, s, u = 60, 3, 16, 6
    assert out.positions.shape == (c, lay, s, u + 1, 3) and out.hsv_count == c * lay * (s - 1) * u
    assert out.tau.shape == (c, lay, s, u, 3) and out.faces.max() == out.vertex_count - 1  # one axis order
    for name in ("tangents", "normals"):
        np.testing.assert_allclose(np.linalg.norm(getattr(out, name), axis=-1), 1, atol=1e-5)
    np.testing.assert_allclose(np.einsum("...i,...i->...", out.tangents, out.normals), 0, atol=1e-5)
    # faces are wound outward: their geometric normal agrees with the vertex normals
    p = out.positions.reshape(-1, 3).astype(np.float64)
    f = out.faces
    geo = np.cross(p[f[:, 1]] - p[f[:, 0]], p[f[:, 3]] - p[f[:, 0]])
    nrm = out.normals.reshape(-1, 3)[f].mean(1)
    assert (np.einsum("ij,ij->i", geo, nrm) > 0).mean() > 0.99
    # tangents run root to tip, within 76° of the cluster's trajectory
    tan = out.section_frames[:, None, :, None, 0]
    assert (np.einsum("...i,...i->...", out.tangents, tan) >= 0.25 - 1e-6).all()
    # the outermost shell is the fitted ellipse, the innermost lies inside it
    d = out.positions[:, :, :, :-1].astype(np.float64) - out.section_points[:, None, :, None]
    x = np.einsum("clsui,csi->clsu", d, out.section_frames[:, :, 1])
    y = np.einsum("clsui,csi->clsu", d, out.section_frames[:, :, 2])
    a, b = out.section_profile[..., 0][:, None, :, None], out.section_profile[..., 1][:, None, :, None]
    level = np.sqrt((x / a) ** 2 + (y / b) ** 2)
    np.testing.assert_allclose(level[:, -1], 1, atol=1e-4)
    np.testing.assert_allclose(level[:, 0], shells.layer_radii(3, out.v_core)[1], atol=1e-4)
    # each HSV's corners sit on the centres of its own two texel rows, at its sector's edges;
    # layer planes are one plane apart, so eq. 12 reads the same texel of every layer
    pixels = 5
    width, height, x0, y0 = shells.hsv_texels(out, pixels)
    uv = out.uv.astype(np.float64)
    assert uv.shape == (out.hsv_count, 4, 2) and (uv >= 0).all() and (uv <= 1).all()
    np.testing.assert_allclose(uv[:, 0, 0] * width, x0, atol=1e-3)
    np.testing.assert_allclose(uv[:, 1, 0] * width, x0 + pixels, atol=1e-3)
    np.testing.assert_allclose(uv[:, 0, 1] * height, y0 + 0.5, atol=1e-3)
    np.testing.assert_allclose(uv[:, 3, 1] * height, y0 + 1.5, atol=1e-3)
    per_layer = (s - 1) * u
    np.testing.assert_array_equal(x0[per_layer : 2 * per_layer], x0[:per_layer])
    np.testing.assert_array_equal(y0[per_layer : 2 * per_layer] - y0[:per_layer], height // lay)
    texels = (y0[:, None] * width + x0[:, None] + np.arange(pixels)).ravel()
    assert len(np.unique(texels)) == len(texels) and texels.max() < width * height  # no HSV overlaps another
    # every strand of a representative cluster is counted once per section it reaches (issue 29: the
    # scalp's strands differ in length, a short one ends before its cluster's last sections)
    reps = fit.macro == np.arange(fit.count)
    reach = cluster.present(fit.extent, np.linspace(0.0, 1.0, s))
    want = np.stack([np.bincount(fit.labels, reach[:, i], fit.count) for i in range(s)], axis=1)
    assert (out.crossings[reps].sum(axis=(1, 3)) == want[reps]).all()
    assert (want[:, 0] == np.bincount(fit.labels)).all() and (want[:, -1] >= 1).all()  # all at the root, one at the tip
    assert np.isfinite(out.tau).all() and (out.tau[..., 1:] >= 0).all() and (out.tau[..., 1:] <= 1).all()


def test_face_cluster_and_layer_follow_the_face_order():
    out = shells.build(cluster.build(synthetic.scalp_groom(200, 12), clusters=3), layers=2, sections=5, sectors=4)
    per_layer = 4 * 4
    assert out.face_layer()[:per_layer].tolist() == [0] * per_layer
    assert out.face_layer()[per_layer : 2 * per_layer].tolist() == [1] * per_layer
    assert out.face_cluster().tolist() == sorted(out.face_cluster().tolist())
    assert len(out.face_cluster()) == len(out.face_layer()) == out.hsv_count


def test_macro_members_share_their_representatives_tau():
    fit = cluster.build(groom.from_strands(synthetic.rigid_copies(3)), clusters=3)
    assert fit.macro.tolist() == [0, 0, 0]
    out = shells.build(fit)
    np.testing.assert_array_equal(out.tau[1], out.tau[0])
    np.testing.assert_array_equal(out.tau[2], out.tau[0])


@pytest.mark.parametrize("scale", [1e-4, 1.0, 1e4])
def test_degenerate_clusters_stay_finite(scale):
    line = np.column_stack([np.zeros(20), np.zeros(20), np.linspace(0, 1, 20)]) * scale
    for strands, k in (([line], 1), ([line] * 5, 1), ([line + np.array([i * scale, 0, 0]) for i in range(4)], 4)):
        out = shells.build(cluster.build(groom.from_strands(strands), clusters=k))
        for name in ("positions", "tangents", "normals", "uv", "tau"):
            assert np.isfinite(getattr(out, name)).all(), name
    u = np.linspace(0, np.pi, 30)
    turn = np.column_stack([np.cos(u), np.sin(u), 0 * u]) * scale
    out = shells.build(cluster.build(groom.from_strands([turn * (1 + 0.01 * k) for k in range(8)]), clusters=1))
    assert np.isfinite(out.positions).all() and np.isfinite(out.tau).all()


def test_absurd_settings_are_refused_by_name():
    fit = cluster.build(synthetic.scalp_groom(50, 8), clusters=2)
    for kwargs, word in (
        ({"layers": 0}, "layers"),
        ({"sections": 1}, "sections"),
        ({"sectors": 2}, "sectors"),
        ({"v_core": 1.0}, "v_core"),
        ({"v_core": float("nan")}, "v_core"),
        ({"strand_width": float("inf")}, "strand_width"),
        ({"strand_width": np.ones(3)}, "strand_width"),
        ({"grid": 1}, "grid"),
    ):
        with pytest.raises(ValueError, match=word):
            shells.build(fit, **kwargs)


def test_db_params_set_the_grid_and_clamp_the_width(small_params):
    fit = cluster.build(synthetic.scalp_groom(100, 8), clusters=2)
    out = shells.build(fit, strand_width=0.5, db_params=small_params)
    assert out.grid == small_params.grid and out.strand_width == small_params.sigma_max


@pytest.mark.skipif(not DATA.is_dir(), reason="../shared/data is absent")
def test_a_real_groom_becomes_shells():
    g = groom.load(DATA / "ponytail_tail.tfx")
    out = shells.build(cluster.build(g))
    assert out.hsv_count == out.clusters * shells.LAYERS * (shells.SECTIONS - 1) * shells.SECTORS
    assert np.isfinite(out.positions).all() and np.isfinite(out.tau).all()
    assert (out.crossings > 0).mean() > 0.3  # the strands fill the shells, not just a few sectors


def test_an_envelope_widens_the_shells_to_enclose_the_strands():
    fit = cluster.build(synthetic.scalp_groom(300, 12, seed=2), clusters=4)
    tight = shells.build(fit)
    wide = shells.build(fit, envelope=0.95)
    ratio = wide.section_profile[..., 0] / tight.section_profile[..., 0]
    assert (ratio >= 1 - 1e-9).all() and ratio.max() > 1.0
    assert wide.clamped < tight.clamped  # fewer strands outside the outer shell
    assert wide.crossings.sum() == tight.crossings.sum()  # every strand still counted once a section


def test_the_tangent_spread_is_how_far_the_strands_turn_from_the_shells():
    """Strands along the cluster: no spread; strands tilted by ±0.1 rad in
    alternate directions about one axis: RMS 0.1 / √2 per axis."""
    rng = np.random.default_rng(2)
    offsets = rng.uniform(-0.5, 0.5, (40, 2))
    parallel = shells.build(straight_clusters(offsets), layers=3)
    assert parallel.tangent_spread.shape == (1,) and parallel.tangent_spread[0] < 2e-3
    fit = straight_clusters(offsets)
    tilted = np.array(fit.resampled)
    tilted[:, :, 0] += np.where(np.arange(40) % 2, 1.0, -1.0)[:, None] * np.tan(0.1) * (tilted[:, :, 2] - 5.0)
    fit = cluster.Clusters(groom.from_strands(list(tilted)), fit.labels, fit.cylinders, fit.macro, tilted)
    spread = shells.build(fit, layers=3).tangent_spread[0]
    assert spread == pytest.approx(np.sin(0.1) / np.sqrt(2), rel=0.02)


@pytest.fixture(scope="module")
def lod_shells():
    fit = cluster.build(synthetic.scalp_groom(400, 16, seed=3), clusters=7)
    return shells.build(fit, layers=3, sections=9, sectors=6)


def test_a_levels_mesh_spans_the_kept_sections_over_the_tiles_first_rows(lod_shells):
    """A level's mesh (the triangle count following the screen): quads over the kept sections'
    rings only, each corner the fine mesh's vertex there; span i's UVs are the fine mesh's i-th
    HSV's, the tile's rows i and i + 1, where the update writes the kept sections' records in
    order (tests/test_update_native.py), so each quad filters between its two kept sections."""
    sh = lod_shells
    per = sh.layers * (sh.sections - 1) * sh.sectors
    for level in (1, 2):
        kept = shells.kept_sections(sh.sections, level)
        spans = len(kept) - 1
        for c in range(sh.clusters):
            vertices, faces, uv, layer = shells.level_mesh(sh, c, level)
            assert len(faces) == sh.layers * spans * sh.sectors == per // 2**level
            assert (np.bincount(layer) == spans * sh.sectors).all()
            ring = sh.positions[c].reshape(-1, 3)[vertices].reshape(sh.layers, len(kept), sh.sectors + 1, 3)
            np.testing.assert_array_equal(ring, sh.positions[c][:, kept])  # no other vertex
            fine_faces = sh.faces[c * per : (c + 1) * per] - c * sh.layers * sh.sections * (sh.sectors + 1)
            fine_faces = fine_faces.reshape(sh.layers, sh.sections - 1, sh.sectors, 4)
            coarse_faces = vertices[faces].reshape(sh.layers, spans, sh.sectors, 4)
            np.testing.assert_array_equal(coarse_faces[..., :2], fine_faces[:, kept[:-1], :, :2])
            np.testing.assert_array_equal(coarse_faces[..., 2:], fine_faces[:, kept[1:] - 1, :, 2:])
            fine_uv = sh.uv[c * per : (c + 1) * per].reshape(sh.layers, sh.sections - 1, sh.sectors, 4, 2)
            np.testing.assert_array_equal(uv.reshape(sh.layers, spans, sh.sectors, 4, 2), fine_uv[:, :spans])


def test_the_shells_at_levels_are_each_clusters_level_mesh(lod_shells):
    """What the CPU compositor draws for maps made with a level of detail: cluster c's faces and
    UVs at levels[c], into the same vertex arrays, with each face's cluster and layer."""
    sh = lod_shells
    assert shells.at_levels(sh, None) is sh and shells.at_levels(sh, np.zeros(sh.clusters, np.uint8)) is sh
    levels = np.arange(sh.clusters, dtype=np.uint8) % 3
    mixed = shells.at_levels(sh, levels)
    nv = sh.layers * sh.sections * (sh.sectors + 1)
    at = 0
    for c in range(sh.clusters):
        vertices, faces, uv, layer = shells.level_mesh(sh, c, int(levels[c]))
        got = slice(at, at + len(faces))
        np.testing.assert_array_equal(mixed.faces[got], vertices[faces] + c * nv)
        np.testing.assert_array_equal(mixed.uv[got], uv)
        assert (mixed.face_cluster()[got] == c).all() and (mixed.face_layer()[got] == layer).all()
        at += len(faces)
    assert at == len(mixed.faces) < len(sh.faces)


@pytest.mark.parametrize(
    "sections, level, kept", [(9, 1, [0, 2, 4, 6, 8]), (8, 2, [0, 4, 7]), (3, 2, [0, 2]), (2, 3, [0, 1])]
)
def test_kept_sections_on_odd_counts_and_level_0_is_the_shells_own_mesh(lod_shells, sections, level, kept):
    """Every 2**level-th section and the last, as native/src/update.c's lod_step keeps them."""
    assert list(shells.kept_sections(sections, level)) == kept
    assert list(shells.kept_sections(sections, 0)) == list(range(sections))
    sh = lod_shells
    per = sh.layers * (sh.sections - 1) * sh.sectors
    vertices, faces, uv, layer = shells.level_mesh(sh, 3, 0)
    np.testing.assert_array_equal(vertices, np.arange(sh.layers * sh.sections * (sh.sectors + 1)))
    np.testing.assert_array_equal(faces, sh.faces[3 * per : 4 * per] - 3 * len(vertices))
    np.testing.assert_array_equal(uv, sh.uv[3 * per : 4 * per])
    np.testing.assert_array_equal(layer, sh.face_layer()[3 * per : 4 * per])
