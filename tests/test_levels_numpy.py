"""The numpy oracle's levels of detail, culling and hidden sections (issue 31,
defect 8): MapBuilder(backend="numpy").update with lod, coarser, shown, cull
and hidden sections gives the native update's maps, bit for bit, and the same
Maps fields, so the fallback renders what the native path renders."""

import numpy as np
import pytest

from hrir import cluster, composite, satf, shells, synthetic
from hrir import native as hrir_native
from hrir import world as hrir_world
from hrir.scene import Camera, Light

from .test_update_native import assert_same_maps

pytestmark = pytest.mark.skipif(not hrir_native.AVAILABLE, reason="compares with the native update")

SUN = Light("SUN", direction=[-0.3, 0.5, -1.0], name="Sun")
POINT = Light("POINT", position=[0.3, 0.4, 0.3], name="Point")
CAMERA = Camera.look_at([0.5, -0.6, 0.1], [0.0, 0.0, 0.0])
# 64² at this distance: the clusters take levels 1 and 2 (test_mixed_levels checks it)
MIXED = Camera.look_at([0.825, -0.99, 0.165], [0.0, 0.0, 0.0], width=64, height=64)
NEAR = Camera.look_at([0.5, -0.6, 0.1], [0.0, 0.0, 0.0], width=4096, height=4096)  # every cluster at level 0
ELSEWHERE = Camera.look_at([-0.6, 0.5, 0.3], [0.0, 0.0, 0.0])  # the view the maps held were made from


@pytest.fixture(scope="module")
def groom_shells():
    fit = cluster.build(synthetic.scalp_groom(400, 16, seed=3, radius=4e-4), clusters=7)
    return shells.build(fit, layers=3, sections=9, sectors=6)


@pytest.fixture
def builders(groom_shells, online_db):
    """Fresh builders each test: the update's kept state (eq. 6 flags, standing lights) starts alike."""
    return satf.MapBuilder(groom_shells, online_db), satf.MapBuilder(groom_shells, online_db, backend="numpy")


def assert_same(a: satf.Maps, b: satf.Maps):
    """The native maps `a` and the oracle's `b`: every map bit for bit
    (test_update_native's check), the same counts, culling and levels."""
    assert_same_maps(a, b)
    assert a.uniform == b.uniform
    assert (a.skipped, a.levels, a.hidden) == (b.skipped, b.levels, b.hidden)
    for name in ("cluster_levels", "culled"):
        x, y = getattr(a, name), getattr(b, name)
        assert (x is None) == (y is None), name
        if x is not None:
            np.testing.assert_array_equal(x, y, err_msg=name)


def both(builders, camera, lights, **settings):
    """The same update on each backend, each into its own earlier maps where `into` is asked for."""
    fast, oracle = builders
    into = settings.pop("into", None)
    if into == "held":  # maps of another view, so a texel kept is told from one made again
        held = fast.update(ELSEWHERE, lights), oracle.update(ELSEWHERE, lights)
        assert_same(*held)
    elif into == "images":
        held = (satf.Images.new(fast.height, fast.width) for _ in builders)
    else:
        held = (None, None)
    return [b.update(camera, lights, into=i, **settings) for b, i in zip(builders, held, strict=True)]


def test_mixed_levels(builders):
    fast, _ = builders
    levels = satf.lod_levels(MIXED, *fast.cluster_spheres, fast.section_lengths)
    assert set(levels.tolist()) == {1, 2}


def sky():
    d, _ = hrir_world.equirect_directions(16, 32)
    return hrir_world.from_equirect(np.clip(0.3 + d[..., 2:3], 0.05, None) * np.array([0.6, 0.7, 1.0]))


@pytest.mark.parametrize(
    "lights, settings",
    [
        ([SUN], {}),
        ([SUN, POINT], {"shadow_form": "product", "into": "held"}),
        ([], {"kappa": 0.0}),
        ([SUN], {"kappa": 1e9, "into": "images"}),
        ([SUN, POINT], {"world": "sky", "through": True, "through_lights": frozenset({0})}),
    ],
    ids=["sun", "two-lights-product-into", "no-light", "all-uniform-images", "world-and-shadows"],
)
def test_levels_1_and_2_are_the_natives(builders, lights, settings):
    """lod=True where the clusters take levels 1 and 2: each cluster's records at every 2nd or 4th
    section, in its tile's first rows; the rows after keep what they held (the held maps' or the
    fresh arrays' fill); the world's light and the global shadows' shares go the same way."""
    if settings.get("world") == "sky":
        settings = {**settings, "world": sky(), "through": builders[0].global_shadow}
    got, want = both(builders, MIXED, lights, lod=True, **settings)
    assert_same(got, want)
    assert got.levels[0] == 0 and got.levels[1] > 0 and got.levels[2] > 0


@pytest.mark.parametrize("coarser", [1, 2])
def test_coarser_is_the_natives(builders, groom_shells, coarser):
    """coarser (the viewport while its view moves) raises every level: from level 0, to 1 or 2."""
    got, want = both(builders, NEAR, [SUN], lod=True, kappa=0.0, coarser=coarser, into="held")
    assert_same(got, want)
    assert got.levels[coarser] == groom_shells.clusters
    got, want = both(builders, MIXED, [SUN, POINT], lod=True, coarser=coarser)
    assert_same(got, want)


@pytest.mark.parametrize(
    "camera, coarser, shown",
    [
        (NEAR, satf.MOVING_COARSER, "zeros"),  # records at level 2 fill level 0's rows: lerped between
        (MIXED, 0, "zeros"),  # levels 1 and 2 on the fine meshes
        (NEAR, satf.MOVING_COARSER, "mixed"),  # level 2's records on meshes of levels 0, 1 and 2
        (MIXED, 0, "coarsest"),  # shown coarser than the view's levels: the records follow it
    ],
)
def test_shown_is_the_natives(builders, groom_shells, camera, coarser, shown):
    """shown (the meshes' levels): records at no finer a level, the rows of the mesh shown between
    two record sections their lerp (eq. 7), in float32 as the native lerp rounds it."""
    c_n = groom_shells.clusters
    mesh = {
        "zeros": np.zeros(c_n, np.uint8),
        "mixed": np.arange(c_n, dtype=np.uint8) % satf.LEVELS,
        "coarsest": np.full(c_n, satf.LEVELS - 1, np.uint8),
    }[shown]
    for into in ("held", "images"):
        got, want = both(builders, camera, [SUN, POINT], lod=True, coarser=coarser, shown=mesh, into=into)
        assert_same(got, want)
        np.testing.assert_array_equal(want.cluster_levels, mesh)
    if shown == "zeros" and camera is NEAR:  # a lerped row is neither record section's
        fine = builders[1].update(NEAR, [SUN, POINT], kappa=0.0)
        assert not np.array_equal(want.alpha, fine.alpha)


def test_cull_keeps_the_clusters_out_of_view_as_the_native_update(builders, groom_shells):
    """cull=True from a close-up of one cluster: the clusters out of view keep the held maps'
    texels, on either backend; Maps.skipped and Maps.culled say which."""
    fast, _ = builders
    c = groom_shells.section_points[0, groom_shells.sections // 2]
    close = Camera.look_at(c + np.array([0.0, -0.02, 0.0]), c, fov=np.radians(30))
    seen = close.sees_spheres(*fast.cluster_spheres)
    assert 0 < seen.sum() < groom_shells.clusters
    for lod in (False, True):
        for into in ("held", "images", None):
            got, want = both(builders, close, [SUN, POINT], cull=True, lod=lod, into=into)
            assert_same(got, want)
            assert want.skipped == int((~seen).sum())
            np.testing.assert_array_equal(want.culled, ~seen)
    away = Camera.look_at([0.5, -0.6, 0.1], [1.5, -1.8, 0.3])  # nothing in view: nothing blended
    got, want = both(builders, away, [SUN], cull=True, into="held")
    assert_same(got, want)
    assert want.lookups == 0 and want.skipped == groom_shells.clusters and want.uniform == 1.0
    held = builders[1].update(ELSEWHERE, [SUN])
    np.testing.assert_array_equal(want.alpha, held.alpha)


@pytest.mark.parametrize("lod", [False, True])
def test_hidden_sections_are_kept_as_the_native_update_keeps_them(builders, groom_shells, lod, monkeypatch):
    """A hidden mask (drawn at random, one cluster hidden whole) on both backends: the rows whose
    section and the mesh's sections beside it are hidden keep their texels, the others are made;
    Maps.hidden, the records blended and eq. 6's share (untested HSVs not uniform, a cluster hidden
    whole included) are the native update's."""
    monkeypatch.setattr(satf, "FINE_SHARE", 0.0)  # look for them whatever the levels
    rng = np.random.default_rng(11)
    mask = rng.random((groom_shells.clusters, groom_shells.sections)) < 0.6
    mask[0] = True
    for b in builders:
        b.update(CAMERA, [SUN], kappa=1e9)  # eq. 6 passed everywhere last time: none of it may stay
        monkeypatch.setattr(b, "hidden_sections", lambda camera: mask)
    for camera in (MIXED, CAMERA):
        got, want = both(builders, camera, [SUN, POINT], cull=True, lod=lod, into="held")
        assert_same(got, want)
        assert want.hidden == int(mask.sum())
        if want.levels is None or want.levels[0] == groom_shells.clusters:  # full detail: eq. 6 is tested
            assert 0.0 < want.uniform < 1.0
    shown = np.zeros(groom_shells.clusters, np.uint8)
    got, want = both(builders, MIXED, [SUN], cull=True, lod=True, shown=shown, into="images")
    assert_same(got, want)


def test_the_session_views_into_images_are_the_natives(builders):
    """What the session asks (operators/live/online.py: into its Images, cull, lod, and while the view
    moves coarser records on the meshes shown): the same images on either backend."""
    fast = builders[0]
    shown = fast.update(MIXED, [SUN], lod=True).cluster_levels
    images = [satf.Images.new(fast.height, fast.width) for _ in builders]
    for camera, coarser, mesh in ((MIXED, 0, None), (CAMERA, satf.MOVING_COARSER, shown), (MIXED, 0, None)):
        views = {"cull": True, "lod": True, "coarser": coarser, "shown": mesh}
        got = [b.update(camera, [SUN, POINT], into=i, **views) for b, i in zip(builders, images, strict=True)]
        assert_same(*got)
        assert got[1].images is images[1]
        np.testing.assert_array_equal(images[0].opacity, images[1].opacity)
        np.testing.assert_array_equal(images[0].reflectance, images[1].reflectance)


def test_the_frame_at_default_settings_with_lod_is_the_natives(builders, groom_shells):
    """A default 64² frame with the level of detail on (the session's cull too): the numpy
    backend's maps draw the native backend's frame, bit for bit on either compositor; the numpy
    compositor is the native one's within its own rounding (tests/test_composite.py's bound)."""
    maps = [b.update(MIXED, [SUN], lod=True, cull=True) for b in builders]
    assert_same(*maps)
    assert maps[1].levels[1] > 0 and maps[1].levels[2] > 0
    frames = {
        (backend, frame): composite.render(groom_shells, m, MIXED, [SUN], native=frame)
        for backend, m in zip(("native", "numpy"), maps, strict=True)
        for frame in (True, False)
    }
    assert frames["numpy", True][..., 3].max() > 0.1  # the groom is seen
    for frame in (True, False):
        np.testing.assert_array_equal(frames["native", frame], frames["numpy", frame])
    slow = frames["numpy", False]
    np.testing.assert_allclose(frames["native", True], slow, rtol=0, atol=1e-5 * float(np.abs(slow).max()))
