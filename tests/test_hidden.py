"""Sections hidden behind the hair in front (hrir/hidden.py, native/src/hidden.h;
issue 13: work only where it shows): the view buffer's arithmetic, the update
keeping the rows of hidden sections as they were and making every other row
as the full update does, and the estimate held to the compositor's own
transmittance (eq. 14's product of 1 − α in front of each fragment)."""

import numpy as np
import pytest

from hrir import cluster, composite, hidden, satf, shells, synthetic
from hrir import native as hrir_native
from hrir.scene import Camera, Light

pytestmark = pytest.mark.skipif(not hrir_native.AVAILABLE, reason="the view buffer is native")

SUN = Light("SUN", direction=[-0.3, 0.5, -1.0], name="Sun")
CAMERA = Camera.look_at([0.5, -0.6, 0.1], [0.0, 0.0, 0.0])


def ring(ax, ay, bx, by, half_width, depth):
    return [ax, ay, bx, by, half_width, depth]


def test_a_ring_reads_the_rings_drawn_before_it():
    """Hand-worked: a wide ring in front of a narrow one wholly inside it gives it its
    chord profile's depth at the cells the narrow one holds; the front one reads 0;
    a ring beside them reads 0; the order decides, and any thread count agrees."""
    front = ring(10, 16, 22, 16, 8.0, 2.0)  # a 12 x 16 cell rectangle about y = 16
    behind = ring(14, 16, 18, 16, 2.0, 1.0)  # 4 x 4 about the same line: |ρ| <= 2/8
    beside = ring(40, 40, 44, 40, 2.0, 1.0)
    rings = np.array([front, behind, beside], np.float64)
    out = hrir_native.hidden_depth(rings, np.array([0, 1, 2]), 64, 64, np.empty(3))
    rho = 1.5 / 8.0  # the narrow ring's cell centres farthest from the line: y = 14.5 or 17.5
    assert out[0] == 0.0 and out[2] == 0.0
    assert out[1] == pytest.approx(2.0 * 4 / np.pi * np.sqrt(1 - rho * rho))
    flipped = hrir_native.hidden_depth(rings, np.array([1, 0, 2]), 64, 64, np.empty(3))
    assert flipped[1] == 0.0 and flipped[0] == 0.0  # drawn first, it sees nothing; the wide one reads its least
    rng = np.random.default_rng(4)
    many = np.column_stack([rng.uniform(0, 200, (3000, 4)), rng.uniform(0, 6, 3000), rng.uniform(0, 2, 3000)])
    order = rng.permutation(3000)
    ones = hrir_native.hidden_depth(many, order, 200, 150, np.empty(3000), threads=1)
    for threads in (0, 2, 3):
        np.testing.assert_array_equal(hrir_native.hidden_depth(many, order, 200, 150, np.empty(3000), threads), ones)
    assert np.isfinite(ones).all() and (ones >= 0).all() and ones.max() > 0


@pytest.mark.parametrize(
    "rings, order, size, words",
    [
        ([ring(0, 0, 1, 1, 1, np.nan)], None, (8, 8), "not finite"),
        ([ring(0, 0, 1, 1, -1, 1)], None, (8, 8), "must be >= 0"),
        ([ring(0, 0, 1, 1, 1, 1)] * 2, [0, 0], (8, 8), "each of the 2 rings once"),
        ([ring(0, 0, 1, 1, 1, 1)], [5], (8, 8), "each of the 1 rings once"),
        ([ring(0, 0, 1, 1, 1, 1)], None, (0, 8), "width = 0"),
        ([ring(0, 0, 1, 1, 1, 1)], None, (8, 5000), "height = 5000"),
        ([ring(1e300, 0, 1, 1, 1, 1)], None, (8, 8), "beyond 1e9"),
    ],
)
def test_bad_rings_are_named(rings, order, size, words):
    rings = np.array(rings, np.float64)
    order = None if order is None else np.array(order, np.int64)
    with pytest.raises(ValueError, match=words):
        hrir_native.hidden_depth(rings, order, *size, np.empty(len(rings)))


@pytest.fixture(scope="module")
def small(online_db):
    fit = cluster.build(synthetic.scalp_groom(400, 16, seed=3), clusters=7)
    sh = shells.build(fit, layers=3, sections=9, sectors=6)
    return sh, satf.MapBuilder(sh, online_db)


def rows_of(sh, builder):
    """Atlas row of every (cluster, layer, section, sector): a section's row is the top row of the
    HSV it starts, the last section's the bottom row of the HSV that ends on it."""
    c, n, l, u = sh.clusters, sh.sections, sh.layers, sh.sectors
    top = (builder.texel // builder.width).reshape(c, l, n - 1, u)
    col = (builder.texel % builder.width).reshape(c, l, n - 1, u)
    rows = np.concatenate([top, top[:, :, -1:] + 1], axis=2)
    return rows, np.concatenate([col, col[:, :, -1:]], axis=2)


def kept_rows(mask: np.ndarray, kept: np.ndarray) -> np.ndarray:
    """update.h's rule: a level's row stays as it was where its section and the kept sections beside it are hidden."""
    h = np.pad(mask[:, kept], ((0, 0), (1, 1)), constant_values=True)
    return h[:, :-2] & h[:, 1:-1] & h[:, 2:]


@pytest.mark.parametrize("lod", [False, True])
def test_hidden_rows_keep_their_texels_and_the_rest_are_the_full_update(small, lod, monkeypatch):
    """With a hidden mask (here drawn at random) the update writes every row a seen section
    touches exactly as the full update does (eq. 6 decided the same) and leaves the others as
    they were, at a coarser level too; Maps.hidden counts the hidden sections."""
    sh, builder = small
    monkeypatch.setattr(satf, "FINE_SHARE", 0.0)  # look for them whatever the levels
    far = Camera.look_at([5.0, -6.0, 1.0], [0.0, 0.0, 0.0], width=64, height=64) if lod else CAMERA
    rng = np.random.default_rng(11)
    mask = rng.random((sh.clusters, sh.sections)) < 0.6
    mask[0] = True  # a cluster hidden whole
    full = builder.update(far, [SUN], lod=lod)
    before = builder.update(Camera.look_at([-0.6, 0.5, 0.3], [0.0, 0.0, 0.0]), [SUN])
    held = before.alpha.copy(), before.reflectance[0].copy(), before.shadow.copy()
    builder.hidden_sections = lambda camera: mask
    try:
        got = builder.update(far, [SUN], into=before, cull=True, lod=lod)
    finally:
        del builder.hidden_sections
    assert got.hidden == int(mask.sum()) and got.lookups < full.lookups
    rows, cols = rows_of(sh, builder)
    p = builder.db.params.pixels
    for c in range(sh.clusters):
        level = int(full.cluster_levels[c]) if lod else 0
        kept = shells.kept_sections(sh.sections, level)
        stale = kept_rows(mask[c : c + 1], kept)[0]
        for i in range(len(kept)):
            for name, old in zip(("alpha", "reflectance", "shadow"), held, strict=True):
                new = getattr(got, name) if name != "reflectance" else got.reflectance[0]
                want = old if stale[i] else (getattr(full, name) if name != "reflectance" else full.reflectance[0])
                for layer in range(sh.layers):
                    for u in range(sh.sectors):
                        y, x = rows[c, layer, i, u], cols[c, layer, i, u]
                        np.testing.assert_array_equal(new[y, x : x + p], want[y, x : x + p], err_msg=f"{name} {c} {i}")


def test_thin_hair_does_not_draw_the_buffer(small):
    """A groom whose mean depth over its bounding disc is far under HIDDEN_DEPTH hides
    nothing worth the buffer's time: no mask, the update as without it."""
    _, builder = small
    assert builder.hidden_sections(CAMERA) is None
    assert builder.update(CAMERA, [SUN], cull=True).hidden == 0


@pytest.fixture(scope="module")
def dense(online_db):
    """A dense head of hair (its mean depth past WORTH_DEPTH), small enough to composite. Its
    strands are 0.2 mm thick: the shells are as opaque as the strands are (issue 29), and 100 K
    puffed-out strands of a hair's 0.08 mm come to a mean depth of ~4."""
    fit = cluster.build(synthetic.scalp_groom(100000, 16, seed=5, radius=1e-4), clusters=600)
    sh = shells.build(fit, sections=12, sectors=6, layers=3)
    return sh, satf.MapBuilder(sh, online_db)


def fragment_transmittance(sh, maps, camera):
    """Per HSV, the most the compositor lets through to any of its fragments
    (eq. 14: Π (1 − α) of the fragments in front on its pixel)."""
    pos = sh.positions.reshape(-1, 3).astype(np.float64)
    tri_v, tri_c = composite._triangles(sh)
    pix, tri, bary = composite.fragments(camera, pos, tri_v, True)
    uv = np.einsum("fk,fki->fi", bary, sh.uv.reshape(-1, 2).astype(np.float64)[tri_c[tri]])
    where = np.einsum("fk,fki->fi", bary, pos[tri_v[tri]])
    alpha = np.clip(composite.sample(maps.alpha, uv), 0.0, 1.0)
    order = np.lexsort(((where - camera.position) @ camera.forward, pix))
    p, log_t = pix[order], np.log(np.maximum(1.0 - alpha[order], 1e-300))
    total = np.cumsum(log_t)
    start = np.r_[0, np.flatnonzero(np.diff(p)) + 1]
    first = np.repeat(start, np.diff(np.r_[start, len(p)]))
    seen = np.exp(total - log_t - (total[first] - log_t[first]))  # the product in front, this one left out
    most = np.zeros(len(sh.faces))
    np.maximum.at(most, tri[order] % len(sh.faces), seen)
    return most.reshape(sh.clusters, sh.layers, sh.sections - 1, sh.sectors).max(axis=(1, 3))  # C x (S - 1)


@pytest.mark.parametrize(
    "camera",
    [
        Camera.look_at([0.6, -0.6, 0.2], [0.0, 0.0, 0.0], width=160, height=160),
        Camera.look_at([-0.2, 0.8, -0.2], [0.0, 0.0, 0.05], width=160, height=120, fov=1.0),
    ],
    ids=["front", "below"],
)
def test_what_it_hides_the_compositor_lets_through_under_a_thousandth(dense, camera):
    """Every row the update keeps (hidden with the sections beside it) belongs to HSVs whose
    fragments the compositor lets at most 1e-3 of their light through to the camera, and it
    keeps a fair share of the rows."""
    sh, builder = dense
    mask = builder.hidden_sections(camera)
    assert mask is not None, builder._hidden.mean_depth
    maps = builder.update(camera, [SUN])
    most = fragment_transmittance(sh, maps, camera)
    stale = kept_rows(mask, np.arange(sh.sections))
    touching = np.zeros_like(stale, dtype=float)  # a row shows in the HSVs on either side of it
    touching[:, :-1] = most
    touching[:, 1:] = np.maximum(touching[:, 1:], most)
    assert stale.mean() > 0.1, stale.mean()
    assert touching[stale].max() < 1e-3, touching[stale].max()
    assert (hidden.HiddenSections(sh, builder.sector_alpha(), builder.db.params).depth(camera) >= 0).all()


def test_coarse_levels_do_not_look_for_hidden_sections(dense):
    """Where most clusters are at a coarser level the view buffer costs what the rows it keeps
    save (measured): update(cull=True, lod=True) does not draw it there; without the level of
    detail it does."""
    _, builder = dense
    far = Camera.look_at([3.0, -3.0, 1.0], [0.0, 0.0, 0.0], width=160, height=160)
    coarse = builder.update(far, [SUN], cull=True, lod=True)
    assert (coarse.cluster_levels == 0).mean() < satf.FINE_SHARE and coarse.hidden == 0
    assert builder.update(far, [SUN], cull=True).hidden > 0


@pytest.mark.parametrize(
    "camera",
    [
        Camera.look_at([0.0, 0.0, 0.02], [0.3, 0.0, 0.0], width=64, height=64),  # inside the hair
        Camera.look_at([0.6, -0.6, 0.2], [0.0, 0.0, 0.0], width=1, height=1),  # one pixel
        Camera.look_at([0.6, -0.6, 0.2], [0.0, 0.0, 0.0], width=1, height=300),  # one pixel wide
        Camera.look_at([0.6, -0.6, 0.2], [0.0, 0.0, 0.0], width=120, height=90, ortho_scale=0.8),
        Camera.look_at([0.6, -0.6, 0.2], [1.6, -1.6, 0.5], width=64, height=64),  # turned away
        Camera.look_at([0.0, 0.0, 3.0], [0.0, 0.0, 0.0], up=(0.0, 1.0, 0.0), width=4096, height=4096),
    ],
    ids=["inside", "one-pixel", "one-pixel-wide", "orthographic", "away", "huge"],
)
def test_hard_views_give_finite_depths_and_finite_maps(dense, camera):
    """The issue's hard cases through the view buffer: finite depths >= 0, a mask of the
    groom's shape, and finite maps from the update that uses it."""
    sh, builder = dense
    rings = builder._hidden or hidden.HiddenSections(sh, builder.sector_alpha(), builder.db.params)
    depth = rings.depth(camera)
    assert depth.shape == (sh.clusters, sh.sections) and np.isfinite(depth).all() and (depth >= 0).all()
    maps = builder.update(camera, [SUN], cull=True)
    assert np.isfinite(maps.alpha).all() and np.isfinite(maps.reflectance[0]).all()
    assert 0 <= maps.hidden <= sh.clusters * sh.sections
