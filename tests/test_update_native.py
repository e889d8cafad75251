"""The native update (native/src/update.h) against the numpy oracle of
hrir.satf.MapBuilder: the same maps, bit for bit where eq. 6 decides the same,
on every lamp kind, shadow form, world and shadow share, and on the hard
cases of issue 13 (camera inside the hair, a view down a cluster's axis, an
orthographic view, every HSV uniform or none); bad input named, never a crash."""

import dataclasses

import numpy as np
import pytest

from hrir import cluster, composite, satf, shells, synthetic
from hrir import native as hrir_native
from hrir import world as hrir_world
from hrir.scene import Camera, Light


@pytest.fixture(scope="module")
def groom_shells():
    fit = cluster.build(synthetic.scalp_groom(400, 16, seed=3, radius=4e-4), clusters=7)
    return shells.build(fit, layers=3, sections=9, sectors=6)


@pytest.fixture(scope="module")
def builders(groom_shells, online_db):
    return satf.MapBuilder(groom_shells, online_db), satf.MapBuilder(groom_shells, online_db, backend="numpy")


CAMERA = Camera.look_at([0.5, -0.6, 0.1], [0.0, 0.0, 0.0])
SUN = Light("SUN", direction=[-0.3, 0.5, -1.0], name="Sun")
POINT = Light("POINT", position=[0.3, 0.4, 0.3], name="Point")
SPOT = Light("SPOT", position=[-0.4, -0.2, 0.5], direction=[0.4, 0.2, -0.5], spot_angle=1.2, name="Spot")
AREA = Light("AREA", position=[0.0, -0.5, 0.4], direction=[0.0, 0.5, -0.4], area=0.04, name="Area")


def assert_same_maps(a: satf.Maps, b: satf.Maps):
    assert (a.backend, b.backend) == ("native", "numpy")
    assert a.lights == b.lights and a.lookups == b.lookups and a.uniform == pytest.approx(b.uniform)
    for name in ("alpha", "shadow", "world"):
        x, y = getattr(a, name), getattr(b, name)
        assert (x is None) == (y is None), name
        if x is not None:
            assert np.isfinite(x).all(), name
            np.testing.assert_array_equal(x, y, err_msg=name)
    assert len(a.reflectance) == len(b.reflectance)
    for x, y in zip(a.reflectance, b.reflectance, strict=True):
        assert np.isfinite(x).all()
        np.testing.assert_array_equal(x, y)


def pick(builders, backend: str):
    """The builder of that backend (satf.BACKENDS) of the fixture's pair."""
    return dict(zip(satf.BACKENDS, builders, strict=True))[backend]


@pytest.mark.parametrize(
    "lights, settings",
    [
        ([SUN], {}),
        ([POINT], {"shadow_form": "product"}),
        ([SPOT, AREA], {"k_shadow": 0.9}),
        ([SUN, POINT, SPOT, AREA], {"kappa": 0.2}),
        ([], {}),
        ([SUN], {"shadow": False}),
        ([SUN], {"kappa": 0.0}),
        ([SUN], {"kappa": 1e9}),
    ],
)
def test_native_update_is_the_numpy_oracle(builders, lights, settings):
    fast, oracle = builders
    assert_same_maps(fast.update(CAMERA, lights, **settings), oracle.update(CAMERA, lights, **settings))


def test_shadow_shares_and_the_world_are_the_oracles(builders, groom_shells):
    fast, oracle = builders
    d, _ = hrir_world.equirect_directions(16, 32)
    sky = hrir_world.from_equirect(np.clip(0.3 + d[..., 2:3], 0.05, None) * np.array([0.6, 0.7, 1.0]))
    through = fast.global_shadow
    settings = {"through": through, "through_lights": frozenset({0}), "world": sky, "world_through": True}
    got = fast.update(CAMERA, [SUN, POINT], **settings)
    want = oracle.update(CAMERA, [SUN, POINT], **settings)
    assert_same_maps(got, want)
    assert got.world is not None and got.world.max() > 0


@pytest.mark.parametrize(
    "camera",
    [
        Camera.look_at([0.0, 0.0, 0.05], [0.3, 0.0, 0.05]),  # inside the hair
        Camera.look_at([0.0, 0.0, 0.6], [0.0, 0.0, 0.0], up=(0.0, 1.0, 0.0)),  # down onto the crown
        Camera(position=[0.0, -1.0, 0.0], forward=[0.0, 1.0, 0.0], up=[0.0, 0.0, 1.0], ortho_scale=0.5),
    ],
)
def test_hard_views_agree_and_stay_finite(builders, camera):
    fast, oracle = builders
    assert_same_maps(fast.update(camera, [SUN, POINT]), oracle.update(camera, [SUN, POINT]))


def test_a_view_along_a_clusters_axis_agrees(builders, groom_shells):
    fast, oracle = builders
    c = groom_shells.section_points[0]
    axis = c[-1] - c[0]
    camera = Camera.look_at(c[0] - 0.5 * axis, c[-1])
    assert_same_maps(fast.update(camera, [SUN]), oracle.update(camera, [SUN]))


def test_into_refills_the_same_arrays_and_keeps_the_padding(builders):
    fast, oracle = builders
    first = fast.update(CAMERA, [SUN, POINT])
    arrays = [first.alpha, first.shadow, *first.reflectance]
    again = fast.update(Camera.look_at([-0.5, 0.6, 0.2], [0.0, 0.0, 0.0]), [SUN, POINT], into=first)
    assert all(x is y for x, y in zip(arrays, [again.alpha, again.shadow, *again.reflectance], strict=True))
    assert_same_maps(again, oracle.update(Camera.look_at([-0.5, 0.6, 0.2], [0.0, 0.0, 0.0]), [SUN, POINT]))
    fewer = fast.update(CAMERA, [SUN], into=again)  # one light fewer, no shadow: still the oracle's
    assert_same_maps(fewer, oracle.update(CAMERA, [SUN]))


def test_path_length_runs_on_the_oracle(builders):
    fast, _ = builders
    assert fast.update(CAMERA, [SUN], path_length=True).backend == "numpy"


def test_bad_input_is_named_not_a_crash(builders, groom_shells, online_db):
    fast, _ = builders
    nan_camera = Camera.look_at([0.5, -0.6, 0.1], [0.0, 0.0, 0.0])
    object.__setattr__(nan_camera, "position", np.array([np.nan, 0.0, 0.0]))  # past Camera's own check
    with pytest.raises(ValueError, match="not finite"):
        fast.update(nan_camera, [SUN])
    with pytest.raises(ValueError, match="kappa"):
        fast.update(CAMERA, [SUN], kappa=float("nan"))
    broken = satf.MapBuilder(groom_shells, online_db)
    broken.sector_ids = broken.sector_ids.copy()
    broken.sector_ids[5, 0] = online_db.params.samples + 3
    with pytest.raises(ValueError, match="sector 5's DB neighbours"):
        broken.update(CAMERA, [SUN], kappa=0.0)
    broken = satf.MapBuilder(groom_shells, online_db)
    broken.texel = broken.texel.copy()
    broken.texel[2] = broken.width * broken.height
    with pytest.raises(ValueError, match="HSV 2's texel"):
        broken.update(CAMERA, [SUN])
    with pytest.raises(ValueError, match="holds"):
        hrir_native.update(
            online_db,
            layout=(1, 2, 1, 1),
            map_size=(6, 2),
            camera=(1, (0.0, 0.0, 1.0)),
            lights=[],
            reflectance=[],
            centres=np.zeros(3),
            e_s=np.zeros(3),
            e_t=np.zeros(3),
            sector_ids=np.zeros(4, np.int32),  # 2 sectors need 8
            sector_w=np.zeros(8),
            mean_ids=np.zeros(4, np.int32),
            mean_w=np.zeros(4),
            dtau2=np.zeros(1),
            texel=np.zeros(1, np.int64),
            alpha=np.zeros((2, 6), np.float32),
        )


def test_at_production_scale_the_native_path_agrees_on_a_sample():
    """At an artist's scale and settings, not the fixtures': 10 K strands (400 clusters,
    ~290 K HSVs at the default shells), the default DB (16-pixel records, 16 x 16 angle
    bins: the whole texels go four at a time), a sky, an object shadowing part of the
    hair, a sun and a point lamp, into the session's Images: the oracle's maps."""
    from hrir import db as hrir_db
    from hrir.occluders import Occluders

    db = hrir_db.build()
    sh = shells.build(cluster.build(synthetic.scalp_groom(10000, 32, seed=5)), db_params=db.params)
    fast, oracle = satf.MapBuilder(sh, db), satf.MapBuilder(sh, db, backend="numpy")
    d, _ = hrir_world.equirect_directions(16, 32)
    sky = hrir_world.from_equirect(np.clip(0.3 + d[..., 2:3], 0.05, None) * np.array([0.6, 0.7, 1.0]))
    lo, hi = sh.positions.reshape(-1, 3).min(0), sh.positions.reshape(-1, 3).max(0)
    mid, top = 0.5 * (lo[0] + hi[0]), hi[2] + 0.5  # a plate over half the hair, between it and the sun
    plate = np.array(
        [
            [[lo[0] - 1, lo[1] - 1, top], [mid, lo[1] - 1, top], [mid, hi[1] + 1, top]],
            [[lo[0] - 1, lo[1] - 1, top], [mid, hi[1] + 1, top], [lo[0] - 1, hi[1] + 1, top]],
        ]
    )
    settings = {"world": sky, "occluders": Occluders(plate), "occluded_lights": frozenset({0})}
    images = satf.Images.new(fast.height, fast.width)
    got = fast.update(CAMERA, [SUN, POINT], into=images, **settings)
    want = oracle.update(CAMERA, [SUN, POINT], **settings)
    assert 0.0 < want.uniform < 1.0  # uniform HSVs beside others: the shared rows' rule is exercised
    assert 0.0 < fast.occlusion(SUN, settings["occluders"]).mean() < 1.0  # the plate shadows part of it
    np.testing.assert_array_equal(images.opacity[..., 0], want.alpha)
    np.testing.assert_array_equal(images.opacity[..., 1], want.shadow)
    np.testing.assert_array_equal(images.opacity[..., 3], want.reflectance[0])
    np.testing.assert_array_equal(images.reflectance[..., 0], want.reflectance[1])
    np.testing.assert_array_equal(got.world, want.world)
    assert_same_maps(fast.update(CAMERA, [SUN, POINT], **settings), want)
    # the global shadows at this size: the native grid is the numpy path's, bit for bit
    for light in (SUN, POINT):
        depth = fast.global_shadow.optical_depth(light, native=True)
        assert depth.shape == sh.tau.shape[:-1] and depth.max() > 0
        np.testing.assert_array_equal(depth, fast.global_shadow.optical_depth(light, native=False))


def test_images_hold_the_maps_as_their_channels(builders):
    """into=Images: the maps written straight into the material's RGBA layout,
    the same values as the oracle's arrays, channels no longer written back at
    their defaults when the lights, the shadow or the world go."""
    fast, oracle = builders
    images = satf.Images.new(fast.height, fast.width)
    fast.update(CAMERA, [SUN], into=images)
    assert images.reflectance is None  # one light: the opacity image holds it all
    d, _ = hrir_world.equirect_directions(16, 32)
    sky = hrir_world.from_equirect(np.full(d.shape, 0.5))
    got = fast.update(CAMERA, [SUN, POINT], world=sky, into=images)
    want = oracle.update(CAMERA, [SUN, POINT], world=sky)
    assert got.images is images
    np.testing.assert_array_equal(images.opacity[..., 0], want.alpha)
    np.testing.assert_array_equal(images.opacity[..., 1], want.shadow)
    np.testing.assert_array_equal(images.opacity[..., 3], want.reflectance[0])  # slot 0 beside α
    np.testing.assert_array_equal(images.reflectance[..., 0], want.reflectance[1])
    np.testing.assert_array_equal(got.world, want.world)
    assert (images.reflectance[..., 1:] == 0).all()
    fast.update(CAMERA, [SUN], shadow=False, into=images)
    assert (images.reflectance == 0).all() and (images.opacity[..., 1:3] == 1).all()
    np.testing.assert_array_equal(images.opacity[..., 3], oracle.update(CAMERA, [SUN]).reflectance[0])
    with pytest.raises(ValueError, match="lights"):
        fast.update(CAMERA, [SUN] * 5, into=images)


def test_sees_spheres_is_the_frustum():
    cam = Camera.look_at([0.0, -1.0, 0.0], [0.0, 0.0, 0.0], fov=np.radians(60), width=200, height=100)
    centres = np.array([[0, 0, 0], [0, -2, 0], [3, 0, 0], [1.1, 0, 0], [0, 0, 0.7], [0, 0, 0.5], [0, -1, 0]], float)
    radii = np.array([0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.01])
    # centre; behind; far right; just inside the wide side; above the top; inside the top; at the eye
    assert cam.sees_spheres(centres, radii).tolist() == [True, False, False, True, False, True, True]
    assert cam.sees_spheres(centres[[1]], [1.5]).tolist() == [True]  # behind, but reaching past the eye
    ortho = Camera(position=[0.0, -1.0, 0.0], forward=[0.0, 1.0, 0.0], up=[0.0, 0.0, 1.0], ortho_scale=1.0)
    assert ortho.sees_spheres(np.array([[0.4, 0, 0], [0.7, 0, 0], [0.0, -2.0, 0.0]]), np.full(3, 0.1)).tolist() == [
        True,
        False,
        False,
    ]


@pytest.mark.parametrize("backend", satf.BACKENDS)
def test_cull_keeps_the_texels_of_clusters_out_of_view(builders, groom_shells, backend):
    """A close-up of one cluster: the others keep their last maps (no work), the
    seen ones are the oracle's."""
    fast = pick(builders, backend)  # the rules hold on either backend
    oracle = builders[1]
    first = fast.update(CAMERA, [SUN])
    kept = first.alpha.copy()
    c = groom_shells.section_points[0, groom_shells.sections // 2]
    close = Camera.look_at(c + np.array([0.0, -0.02, 0.0]), c, fov=np.radians(30))
    seen = close.sees_spheres(*fast.cluster_spheres)
    assert 0 < seen.sum() < groom_shells.clusters
    got = fast.update(close, [SUN], into=first, cull=True)
    want = oracle.update(close, [SUN])
    assert got.skipped == int((~seen).sum()) and got.lookups < want.lookups
    _, _, x0, y0 = shells.hsv_texels(groom_shells, fast.db.params.pixels)
    cluster = groom_shells.face_cluster()
    p = fast.db.params.pixels
    for h in range(groom_shells.hsv_count):
        rows, cols = slice(y0[h], y0[h] + 2), slice(x0[h], x0[h] + p)
        expected = want.alpha if seen[cluster[h]] else kept
        np.testing.assert_array_equal(got.alpha[rows, cols], expected[rows, cols])


@pytest.mark.parametrize("backend", satf.BACKENDS)
def test_no_cluster_in_view_keeps_every_texel(builders, groom_shells, backend):
    """0 visible HSVs (the camera turned away): nothing blended, every texel as it was, finite."""
    fast = pick(builders, backend)  # the rules hold on either backend
    first = fast.update(CAMERA, [SUN])
    kept = first.alpha.copy(), first.reflectance[0].copy()
    away = Camera.look_at([0.5, -0.6, 0.1], [1.5, -1.8, 0.3])
    got = fast.update(away, [SUN], into=first, cull=True)
    assert got.skipped == groom_shells.clusters and got.lookups == 0 and got.uniform == 1.0
    np.testing.assert_array_equal(got.alpha, kept[0])
    np.testing.assert_array_equal(got.reflectance[0], kept[1])


@pytest.mark.parametrize("backend", satf.BACKENDS)
def test_level_of_detail_follows_the_screen(builders, groom_shells, backend):
    """Far away (sections a pixel or two long on screen) a cluster gets records for every 4th
    section (and the last) only, written in order to its tile's first rows, where its level mesh
    samples them (hrir.shells.level_mesh); the rows after them keep what they held; near, the
    full maps."""
    fast = pick(builders, backend)  # the rules hold on either backend
    near = Camera.look_at([0.5, -0.6, 0.1], [0.0, 0.0, 0.0], width=4096, height=4096)
    assert not satf.lod_levels(near, *fast.cluster_spheres, fast.section_lengths).any()
    full = fast.update(near, [SUN])
    same = fast.update(near, [SUN], lod=True)
    assert same.levels == (groom_shells.clusters, 0, 0)
    np.testing.assert_array_equal(same.alpha, full.alpha)
    far = Camera.look_at([5.0, -6.0, 1.0], [0.0, 0.0, 0.0], width=64, height=64)
    levels = satf.lod_levels(far, *fast.cluster_spheres, fast.section_lengths)
    assert (levels == 2).all()
    exact = fast.update(far, [SUN], kappa=0.0)  # every sector its own record
    before = fast.update(near, [SUN])
    held = before.alpha.copy(), before.reflectance[0].copy()
    coarse = fast.update(far, [SUN], lod=True, into=before)
    assert coarse.levels == (0, 0, groom_shells.clusters) and coarse.uniform == 0.0
    assert (coarse.cluster_levels == levels).all() and coarse.culled is None  # what the meshes follow
    assert coarse.lookups < exact.lookups
    assert np.isfinite(coarse.alpha).all() and np.isfinite(coarse.reflectance[0]).all()
    _, _, x0, y0 = shells.hsv_texels(groom_shells, fast.db.params.pixels)
    p, n = fast.db.params.pixels, groom_shells.sections
    top = y0.reshape(groom_shells.clusters, groom_shells.layers, n - 1, groom_shells.sectors)
    cols = x0.reshape(top.shape)

    def row(i, maps, c=0, layer=1, u=2):  # texel row i of cluster c's tile, layer, sector column u
        y = top[c, layer, i, u] if i < n - 1 else top[c, layer, n - 2, u] + 1
        return maps[y, cols[c, layer, 0, u] : cols[c, layer, 0, u] + p]

    kept = shells.kept_sections(n, 2)  # the rule the level's mesh spans (hrir.shells.level_mesh)
    assert list(kept) == [0, 4, 8]
    for c in range(groom_shells.clusters):
        for layer in range(groom_shells.layers):
            for u in range(groom_shells.sectors):
                for got, own, old in zip(
                    (coarse.alpha, coarse.reflectance[0]), (exact.alpha, exact.reflectance[0]), held, strict=True
                ):
                    for i in range(n):
                        want = row(kept[i], own, c, layer, u) if i < len(kept) else row(i, old, c, layer, u)
                        np.testing.assert_array_equal(row(i, got, c, layer, u), want)


@pytest.mark.parametrize("backend", satf.BACKENDS)
def test_the_compositor_draws_lod_maps_on_the_level_meshes(builders, groom_shells, backend):
    """A frame of maps made at a coarser level, drawn as Blender shows them (each cluster's level
    mesh over its compact rows), is the full frame but for the detail between kept sections; drawn
    on the fine meshes (the wrong rows) it is not."""
    fast = pick(builders, backend)  # the rules hold on either backend
    far = Camera.look_at([0.55, -0.66, 0.11], [0.0, 0.0, 0.0], width=64, height=64)
    coarse = fast.update(far, [SUN], lod=True)
    assert coarse.levels == (0, groom_shells.clusters, 0)  # every 2nd section's records
    full = fast.update(far, [SUN])
    want = composite.render(groom_shells, full, far, [SUN])
    got = composite.render(groom_shells, coarse, far, [SUN])
    wrong = composite.render(groom_shells, dataclasses.replace(coarse, cluster_levels=None), far, [SUN])
    assert np.isfinite(got).all()
    err, err_wrong = np.abs(got - want).mean(), np.abs(wrong - want).mean()
    assert err < 0.5 * err_wrong and err < 0.2 * np.abs(want).mean(), (err, err_wrong)  # measured: 0.14, 0.54


def test_the_numpy_backend_fills_images_as_the_native_one(builders):
    """into=Images on the numpy backend (the fallback's session): the same channels, one home for the layout."""
    fast, oracle = builders
    d, _ = hrir_world.equirect_directions(16, 32)
    sky = hrir_world.from_equirect(np.full(d.shape, 0.5))
    mine, theirs = (satf.Images.new(fast.height, fast.width) for _ in range(2))
    for lights, world in (([SUN, POINT], sky), ([SUN], None)):
        got = oracle.update(CAMERA, lights, world=world, into=mine)
        fast.update(CAMERA, lights, world=world, into=theirs)
        assert got.images is mine and got.backend == "numpy"
        np.testing.assert_array_equal(mine.opacity, theirs.opacity)
        np.testing.assert_array_equal(mine.reflectance, theirs.reflectance)


def test_a_standing_lights_azimuths_are_kept_and_give_the_same_maps(groom_shells, online_db):
    """A light that stands as it did in the last update has its azimuths made once
    (native.azimuths) and kept: the maps are bit for bit those made without; a
    light that moves every update gets none kept, and moving the hair drops them."""
    fresh = satf.MapBuilder(groom_shells, online_db, backend="numpy")
    kept = satf.MapBuilder(groom_shells, online_db)
    views = [CAMERA, Camera.look_at([-0.4, -0.7, 0.3], [0.0, 0.0, 0.05]), Camera.look_at([0.1, 0.8, 0.0], [0, 0, 0])]
    for n, view in enumerate(views):
        maps = kept.update(view, [SUN, POINT])
        assert len(kept._light_phi) == (0 if n == 0 else 2)  # made on the second update, when they stood
        assert_same_maps(maps, fresh.update(view, [SUN, POINT]))
    key = satf._source(SUN)
    np.testing.assert_allclose(  # the same angles as the oracle's (its dot products round in another order)
        kept._light_phi[key].reshape(fresh.axes.centres.shape[:-1]),
        satf.azimuths(fresh.axes, np.array(key[1])),
        rtol=0,
        atol=1e-12,
    )
    for n in range(3):  # dragged: a new direction every update
        dragged = dataclasses.replace(SUN, direction=np.array([-0.3, 0.6 + 0.1 * n, -1.0]))
        assert_same_maps(kept.update(CAMERA, [dragged]), fresh.update(CAMERA, [dragged]))
        assert kept._light_phi == {}
    kept.update(CAMERA, [SUN]), kept.update(CAMERA, [SUN])
    assert kept._light_phi and kept.moved(groom_shells)._light_phi == {}
    with pytest.raises(ValueError, match="not finite"):
        hrir_native.azimuths((0, (np.nan, 0.0, 1.0)), *(np.zeros((2, 3)) for _ in range(3)), np.empty(2))


def test_coarser_raises_every_level_and_checks_the_texels_it_writes(builders, groom_shells, online_db):
    """`coarser` (the viewport while its view moves): every cluster that many levels down, at most the
    coarsest, the maps those levels make; its texel check covers the rows it writes; bad values named."""
    fast, _ = builders
    near = Camera.look_at([0.5, -0.6, 0.1], [0.0, 0.0, 0.0], width=4096, height=4096)
    far = Camera.look_at([5.0, -6.0, 1.0], [0.0, 0.0, 0.0], width=64, height=64)
    full = fast.update(near, [SUN], lod=True, kappa=0.0)
    assert full.levels == (groom_shells.clusters, 0, 0)
    one = fast.update(near, [SUN], lod=True, kappa=0.0, coarser=1)
    assert one.levels == (0, groom_shells.clusters, 0) and one.uniform == 0.0
    moving = fast.update(near, [SUN], lod=True, kappa=0.0, coarser=5)
    assert moving.levels == (0, 0, groom_shells.clusters)
    assert moving.lookups < one.lookups < full.lookups
    already = fast.update(far, [SUN], lod=True)  # at the coarsest already: coarser changes nothing
    np.testing.assert_array_equal(fast.update(far, [SUN], lod=True, coarser=1).alpha, already.alpha)
    for bad in (-1, 0.5, 1.5):
        with pytest.raises(ValueError, match="coarser"):
            fast.update(near, [SUN], lod=True, coarser=bad)
    with pytest.raises(ValueError, match="needs lod"):
        fast.update(near, [SUN], coarser=1)
    broken = satf.MapBuilder(groom_shells, online_db)
    broken.texel = broken.texel.copy()
    broken.texel[1] = broken.width * broken.height  # layer 0, section 0: a row every level writes
    with pytest.raises(ValueError, match="HSV 1's texel"):
        broken.update(near, [SUN], lod=True, coarser=2)


@pytest.mark.parametrize("backend", satf.BACKENDS)
def test_coarse_records_fill_the_rows_of_the_mesh_shown(builders, groom_shells, backend):
    """`shown` (the meshes' levels): records at the coarser level, each row of the mesh shown between
    two record sections their lerp at its place (eq. 7), the record sections' rows those records; so
    the fine meshes draw the coarse maps without a change of mesh (Maps.cluster_levels is `shown`)."""
    fast = pick(builders, backend)  # the rules hold on either backend
    near = Camera.look_at([0.5, -0.6, 0.1], [0.0, 0.0, 0.0], width=4096, height=4096)
    c_n = groom_shells.clusters
    exact = fast.update(near, [SUN], kappa=0.0)
    fine = np.zeros(c_n, np.uint8)
    moving = fast.update(near, [SUN], kappa=0.0, lod=True, coarser=satf.MOVING_COARSER, shown=fine)
    assert moving.levels == (0, 0, c_n) and (moving.cluster_levels == 0).all()
    assert np.isfinite(moving.alpha).all() and np.isfinite(moving.shadow).all()
    _, _, x0, y0 = shells.hsv_texels(groom_shells, fast.db.params.pixels)
    p, n = fast.db.params.pixels, groom_shells.sections
    top = y0.reshape(c_n, groom_shells.layers, n - 1, groom_shells.sectors)
    cols = x0.reshape(top.shape)

    def row(i, maps, c, layer, u):
        y = top[c, layer, i, u] if i < n - 1 else top[c, layer, n - 2, u] + 1
        return maps[y, cols[c, layer, 0, u] : cols[c, layer, 0, u] + p]

    kept = list(shells.kept_sections(n, satf.LEVELS - 1))
    assert kept == [0, 4, 8]
    for c in range(c_n):
        for layer in range(groom_shells.layers):
            for u in range(groom_shells.sectors):
                for got, own in ((moving.alpha, exact.alpha), (moving.reflectance[0], exact.reflectance[0])):
                    for s in range(n):
                        s0 = max(k for k in kept if k <= s)
                        s1 = min(k for k in kept if k >= s)
                        if s0 == s:
                            want = row(s, own, c, layer, u)
                        else:
                            f = np.float32(s - s0) / np.float32(s1 - s0)
                            want = (np.float32(1) - f) * row(s0, own, c, layer, u) + f * row(s1, own, c, layer, u)
                        np.testing.assert_array_equal(row(s, got, c, layer, u), want)
    # shown at the records' own level: the compact rows of the level meshes, as without it
    far = Camera.look_at([5.0, -6.0, 1.0], [0.0, 0.0, 0.0], width=64, height=64)
    coarse = fast.update(far, [SUN], lod=True)
    same = fast.update(far, [SUN], lod=True, shown=np.full(c_n, 2, np.uint8))
    np.testing.assert_array_equal(same.alpha, coarse.alpha)
    np.testing.assert_array_equal(same.shadow, coarse.shadow)
    # the CPU compositor on the fine meshes: near the full frame, nearer than the compact rows drawn there
    small = dataclasses.replace(near, width=96, height=96)
    want = composite.render(groom_shells, exact, small, [SUN])
    got = composite.render(groom_shells, moving, small, [SUN])
    compact = fast.update(near, [SUN], kappa=0.0, lod=True, coarser=satf.MOVING_COARSER)
    wrong = composite.render(groom_shells, dataclasses.replace(compact, cluster_levels=None), small, [SUN])
    err, err_wrong = np.abs(got - want).mean(), np.abs(wrong - want).mean()
    assert err < 0.5 * err_wrong and err < 0.2 * np.abs(want).mean(), (err, err_wrong)
    for bad in (np.full(c_n, 3), np.zeros(c_n + 1), np.full(c_n, -1), np.zeros(c_n, np.float32)):
        with pytest.raises(ValueError, match="shown"):
            fast.update(near, [SUN], lod=True, shown=bad)
    with pytest.raises(ValueError, match="shown"):
        fast.update(near, [SUN], shown=fine)
