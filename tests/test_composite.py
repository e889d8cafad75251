"""The CPU compositor (eq. 8–14): exact layer compositing, background, hard views."""

import dataclasses

import numpy as np
import pytest

from hrir import cluster, composite, fibre, groom, lighting, native, satf, shadow, shells
from hrir.scene import Camera, Light

FLAT = lighting.Appearance(fibre=fibre.Fibre(sigma_a=(0.0, 0.0, 0.0)))  # a white fibre: grey light
SIDE_SUN = Light("SUN", direction=[-1.0, 0.0, 0.0], shadow=False)  # l ⟂ t, toward the eye on +x
# what a layer emits per unit re under SIDE_SUN, seen from +x across the tube (t = +z): S̄ at θ_i = θ_o = φ = 0
Y0 = float(lighting.colour([0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 1.0, 1.0], FLAT)[0])


@pytest.fixture(scope="module")
def tube():
    """One straight cluster along +Z (A = B = 1), three layers."""
    ctrl = np.column_stack([np.zeros(cluster.CTRL_T), np.zeros(cluster.CTRL_T), np.linspace(0, 10, cluster.CTRL_T)])
    ones = np.ones(cluster.CTRL_PROFILE)
    cyl = cluster.Cylinder(ctrl, ones, ones, np.zeros(cluster.CTRL_PROFILE))
    t = np.linspace(0, 1, 8)
    pos, _, r, _ = cyl.frame(t)
    strands = np.array([pos + 0.5 * r])
    fit = cluster.Clusters(
        groom.from_strands(list(strands)), np.zeros(1, np.int64), [cyl], np.zeros(1, np.int64), strands
    )
    return shells.build(fit, layers=3, sections=8, sectors=24, v_core=0.25)


def layered_maps(out, alpha, re, pixels=4):
    width, height, _, _ = shells.hsv_texels(out, pixels)
    a = np.zeros((height, width), np.float32)
    e = np.zeros_like(a)
    for k in range(out.layers):
        shadow.by_layer(a, out.layers)[k] = alpha[k]
        shadow.by_layer(e, out.layers)[k] = re[k]
    return satf.Maps(a, [e], None, ["Sun"], 1.0, 0, {})


def centre_pixel(img):
    h, w = img.shape[:2]
    return img[h // 2, w // 2]


def test_layers_composite_as_eq_14(tube):
    # looking at the axis between two sector edges, so the centre pixel meets each shell once
    camera = Camera.look_at([30.0, 0.06, 5.0], [0.0, 0.06, 5.0], width=33, height=33, fov=np.radians(10))
    near = {"two_sided": False}
    # innermost emits Y0, the two outside it 0, each at α 0.5: Y0 · 0.5 · (1 − 0.5)² = 0.125 Y0
    img = composite.render(tube, layered_maps(tube, [0.5] * 3, [1, 0, 0]), camera, [SIDE_SUN], FLAT, **near)
    np.testing.assert_allclose(centre_pixel(img)[:3], 0.125 * Y0, rtol=2e-3)
    np.testing.assert_allclose(centre_pixel(img)[3], 1 - 0.5**3, rtol=1e-4)
    img = composite.render(tube, layered_maps(tube, [0.5] * 3, [0, 0, 1]), camera, [SIDE_SUN], FLAT, **near)
    np.testing.assert_allclose(centre_pixel(img)[:3], 0.5 * Y0, rtol=2e-3)  # the outermost, unhidden
    # the background shows through what the layers leave
    img = composite.render(
        tube, layered_maps(tube, [0.5] * 3, [0, 0, 0]), camera, [SIDE_SUN], FLAT, (0.0, 1.0, 0.0), **near
    )
    np.testing.assert_allclose(centre_pixel(img)[:3], [0, 0.125, 0], atol=1e-3)
    corner = img[0, 0]
    np.testing.assert_allclose(corner, [0, 1, 0, 0])  # no hair there


def test_both_sides_composite_far_to_near(tube):
    """Two-sided, the centre ray crosses the three near-side layers (outer
    first), the core, then the far side's (inner first): six in all."""
    camera = Camera.look_at([30.0, 0.06, 5.0], [0.0, 0.06, 5.0], width=33, height=33, fov=np.radians(10))
    img = composite.render(tube, layered_maps(tube, [0.5] * 3, [0, 0, 0]), camera, [SIDE_SUN], FLAT, (0.0, 1.0, 0.0))
    np.testing.assert_allclose(centre_pixel(img)[3], 1 - 0.5**6, rtol=1e-4)
    np.testing.assert_allclose(centre_pixel(img)[:3], [0, 0.5**6, 0], atol=1e-4)
    # the innermost layer emits 1 on both sides: 0.5 · 0.5² (near) + 0.5 · 0.5³ (far, behind the near three)
    img = composite.render(tube, layered_maps(tube, [0.5] * 3, [1, 0, 0]), camera, [SIDE_SUN], FLAT)
    np.testing.assert_allclose(centre_pixel(img)[:3], (0.125 + 0.0625) * Y0, rtol=3e-3)


def test_opaque_layers_and_empty_views_stay_finite(tube):
    camera = Camera.look_at([30.0, 0.0, 5.0], [0.0, 0.0, 5.0], width=17, height=17, fov=np.radians(10))
    img = composite.render(tube, layered_maps(tube, [1.0] * 3, [1, 1, 1]), camera, [SIDE_SUN], FLAT)
    assert np.isfinite(img).all() and centre_pixel(img)[3] > 0.999
    away = Camera.look_at([30.0, 0.0, 5.0], [60.0, 0.0, 5.0], width=17, height=17)
    img = composite.render(tube, layered_maps(tube, [0.5] * 3, [1, 1, 1]), away, [SIDE_SUN], FLAT, (0.2, 0.2, 0.2))
    np.testing.assert_allclose(img[..., :3], 0.2)


def test_multisampling_covers_edges_a_sub_sample_at_a_time(tube):
    """samples=2: coverage in quarters at the silhouette, and the same coverage
    as the image rendered at twice the size with one sample and averaged."""
    at = {"position": [30.0, 0.06, 5.0], "target": [0.0, 0.06, 5.0], "fov": np.radians(20)}
    maps = layered_maps(tube, [1.0] * 3, [1, 1, 1])
    one = composite.render(tube, maps, Camera.look_at(**at, width=33, height=33), [SIDE_SUN], FLAT, samples=1)
    two = composite.render(tube, maps, Camera.look_at(**at, width=33, height=33), [SIDE_SUN], FLAT, samples=2)
    big = composite.render(tube, maps, Camera.look_at(**at, width=66, height=66), [SIDE_SUN], FLAT, samples=1)
    assert set(np.unique(one[..., 3].round(4))) <= {0.0, 1.0}
    partial = two[..., 3][(two[..., 3] > 0.01) & (two[..., 3] < 0.99)]
    assert len(partial) >= 20  # the tube's two long edges
    np.testing.assert_allclose(partial * 4, np.round(partial * 4), atol=1e-3)
    np.testing.assert_allclose(two[..., 3], big[..., 3].reshape(33, 2, 33, 2).mean(axis=(1, 3)), atol=1e-5)


@pytest.mark.parametrize("samples", [0, 9, 2.5, "2"])
def test_sample_counts_outside_one_to_eight_are_refused(tube, samples):
    camera = Camera.look_at([30.0, 0.0, 5.0], [0.0, 0.0, 5.0], width=9, height=9)
    with pytest.raises(ValueError, match="samples"):
        composite.render(tube, layered_maps(tube, [0.5] * 3, [1, 1, 1]), camera, [SIDE_SUN], FLAT, samples=samples)


def test_the_native_frame_is_the_numpy_arithmetic(frame_groom):
    """Every light kind, perspective and orthographic, one or both sides,
    1 to 3 samples, a background: the native frame against the numpy path."""
    _, out, db, centre, size, _ = frame_groom
    eye = centre + np.array([0.3 * size, -2.0 * size, 0.4 * size])
    lights = [
        Light("SUN", direction=[0.3, 0.8, -0.5], strength=2.0),
        Light(
            "POINT",
            position=centre + np.array([size, -size, size]),
            strength=40.0,
            colour=[1.0, 0.5, 0.2],
            shadow=False,
        ),
        Light(
            "SPOT", position=centre + np.array([0, -2 * size, 0]), direction=[0, 1, 0], strength=30.0, spot_angle=0.6
        ),
        Light(
            "AREA", position=centre + np.array([0, 0, 2 * size]), direction=[0, 0, -1], strength=30.0, cutoff=2.5 * size
        ),
    ]
    look = lighting.Appearance()
    for camera in (
        Camera.look_at(eye, centre, width=40, height=32),
        Camera.look_at(eye, centre, width=32, height=40, ortho_scale=1.5 * size),
    ):
        maps = satf.maps(out, db, camera, lights)
        for samples, two_sided in ((1, True), (2, False), (3, True)):
            kw = {"samples": samples, "two_sided": two_sided, "background": (0.1, 0.2, 0.3)}
            fast = composite.render(out, maps, camera, lights, look, **kw)
            slow = composite.render(out, maps, camera, lights, look, native=False, **kw)
            assert fast[..., 3].max() > 0.1  # the groom is in view
            np.testing.assert_allclose(fast, slow, atol=1e-5 * float(np.abs(slow).max()))
            for threads in (1, 3):  # chunks land on threads in any order: the same image, bit for bit
                np.testing.assert_array_equal(
                    composite.render(out, maps, camera, lights, look, threads=threads, **kw), fast
                )


def test_the_native_frame_refuses_bad_meshes(tube):
    camera = Camera.look_at([30.0, 0.0, 5.0], [0.0, 0.0, 5.0], width=9, height=9)
    maps = layered_maps(tube, [0.5] * 3, [1, 1, 1])
    bad = dataclasses.replace(tube, faces=tube.faces.copy())
    bad.faces[3, 2] = tube.positions.reshape(-1, 3).shape[0]
    with pytest.raises(ValueError, match="names vertex"):
        composite.render(bad, maps, camera, [SIDE_SUN], FLAT)
    bad = dataclasses.replace(tube, normals=tube.normals.copy())
    bad.normals.reshape(-1, 3)[5] = np.nan
    with pytest.raises(ValueError, match="normal holds NaN"):
        composite.render(bad, maps, camera, [SIDE_SUN], FLAT)
    # NaN positions drop their triangles, nothing else
    bad = dataclasses.replace(tube, positions=tube.positions.copy())
    bad.positions.reshape(-1, 3)[7] = np.nan
    img = composite.render(bad, maps, camera, [SIDE_SUN], FLAT)
    assert np.isfinite(img).all() and img[..., 3].max() > 0.5


@pytest.mark.parametrize("kind", [4.0, -1.0, 1.5, 1e30, np.nan])
def test_the_native_frame_refuses_light_kinds_it_does_not_know(kind):
    """The binding reads a light's kind from a float row: one outside 0..3 is refused by name."""
    f32 = np.float32
    camera = np.array([0, 0, 10, 0, 0, -1, 1, 0, 0, 0, 1, 0, 1.0])
    look = lighting.packed(FLAT, (0.0, 0.0, 0.0))
    piece = FLAT.slice()
    mesh = (np.zeros((4, 3), f32), np.zeros((4, 3), f32), np.zeros((4, 3), f32), np.array([[0, 1, 2, 3]]))
    mesh += (np.zeros((1, 4, 2), f32), None)
    maps = (np.ones((2, 2), f32), None, [np.ones((2, 2), f32)])
    light = np.array([[kind, 0, 0, 0, 0, 0, 0, -1, 1, 1, 1, 1, 0.5, -1, 0, 0]])
    with pytest.raises(ValueError, match="kind"):
        native.frame(
            camera,
            (1, 4, 4, 1, 1, 1),
            look,
            mesh,
            maps,
            light,
            np.empty((4, 4, 4), f32),
            fibre=(piece.terms, piece.lobes),
        )


def test_maps_and_lights_must_agree(tube):
    camera = Camera.look_at([30.0, 0.0, 5.0], [0.0, 0.0, 5.0], width=9, height=9)
    with pytest.raises(ValueError, match="lights"):
        composite.render(tube, layered_maps(tube, [0.5] * 3, [1, 1, 1]), camera, [], FLAT)


def test_texture_sampling_is_bilinear_between_texel_centres():
    img = np.array([[0.0, 1.0], [2.0, 3.0]])
    uv = np.array([[0.25, 0.25], [0.75, 0.25], [0.5, 0.25], [0.5, 0.5], [0.0, 0.0], [1.0, 1.0]])
    np.testing.assert_allclose(composite.sample(img, uv), [0.0, 1.0, 0.5, 1.5, 0.0, 3.0])


def test_the_native_frame_releases_its_buffers_when_it_refuses_threads():
    """A bad thread count is refused after camera and look are held: both are released
    (an array.array that still exported a buffer could not grow)."""
    import array

    f32 = np.float32
    camera = array.array("d", [0, 0, 10, 0, 0, -1, 1, 0, 0, 0, 1, 0, 1.0])
    look = array.array("d", [0.1, 0.1, 0.1, 0.1, 0.0, 1.0, 1.0, 1.0, 0.0, 0.0, 0.0])
    mesh = (np.zeros((4, 3), f32), np.zeros((4, 3), f32), np.zeros((4, 3), f32), np.array([[0, 1, 2, 3]]))
    mesh += (np.zeros((1, 4, 2), f32), None)
    maps = (np.ones((2, 2), f32), None, [np.ones((2, 2), f32)])
    light = np.array([[0, 0, 0, 0, 0, 0, 0, -1, 1, 1, 1, 1, 0.5, -1, 0, 0]], np.float64)
    with pytest.raises(ValueError, match="threads"):
        native.frame(camera, (1, 4, 4, 1, 1, -1), look, mesh, maps, light, np.empty((4, 4, 4), f32))
    camera.append(0.0)  # BufferError if the frame still held it
    look.append(0.0)


@pytest.mark.parametrize("melanin", [None, 0.25])
def test_the_world_light_in_the_native_frame_is_the_numpy_arithmetic(frame_groom, melanin):
    """The world's SH light (hrir/world.py) alone and with a lamp, shadowed by the
    self-shadow map: native and numpy agree, and a world lights hair no lamp reaches;
    with the node's default fibre and a blonde one whose slice holds dual
    scattering's local term (hrir.dual_scattering)."""
    from hrir import world as hrir_world

    _, out, db, _, _, camera = frame_groom
    d, _ = hrir_world.equirect_directions(32, 64)
    sky = np.clip(0.3 + d[..., 2:3], 0.05, None) * np.array([0.6, 0.7, 1.0])  # brighter above
    sky_world = hrir_world.from_equirect(sky, strength=2.0)
    look = lighting.Appearance()
    if melanin is not None:
        look = lighting.Appearance(fibre=fibre.from_node({"Melanin": melanin}, "MELANIN")[0])
        assert look.slice() is not look.fibre_slice()  # it holds the local term
    for lights in ([], [Light("SUN", direction=[0.3, 0.8, -0.5], strength=2.0)]):
        maps = satf.maps(out, db, camera, lights, shadow=True)
        fast = composite.render(out, maps, camera, lights, look, world=sky_world)
        slow = composite.render(out, maps, camera, lights, look, world=sky_world, native=False)
        np.testing.assert_allclose(fast, slow, atol=1e-5 * float(np.abs(slow).max()))
        dark = composite.render(out, maps, camera, lights, look)
        lit = fast[..., 3] > 0.2
        assert (fast[..., :3].sum(-1)[lit] > dark[..., :3].sum(-1)[lit]).all()
    bad = hrir_world.World(np.zeros((9, 3)))
    object.__setattr__(bad, "sh", np.full((9, 3), np.nan))
    with pytest.raises(ValueError, match="world's light holds NaN"):
        composite.render(out, maps, camera, lights, look, world=bad)


def test_the_worlds_shadows_reach_the_frame_natively_as_in_numpy(frame_groom):
    """The world atlas (its global and occluders' shadows): in [0, 1], below 1 on
    the whole (the hair's own shadow), darker under a plate above the hair, and
    the native frame samples it as the numpy path does."""
    from hrir import global_shadow, occluders
    from hrir import world as hrir_world

    g, out, db, _, _, camera = frame_groom
    hi = g.bounds()[1]
    d, _ = hrir_world.equirect_directions(32, 64)
    sky = hrir_world.from_equirect(np.clip(0.2 + d[..., 2:3], 0.05, None) * np.ones(3))
    builder = satf.MapBuilder(out, db)
    through = global_shadow.GlobalShadow(out, db.params, axes=builder.axes)
    lid = np.array([[[-9, -9, 0], [9, -9, 0], [9, 9, 0]], [[-9, -9, 0], [9, 9, 0], [-9, 9, 0]]], float)
    lid[..., 2] = hi[2] + 0.2
    plate = occluders.Occluders(lid)
    free = builder.update(camera, [], shadow=True, world=sky, world_through=True, through=through)
    covered = builder.update(camera, [], shadow=True, world=sky, world_through=True, through=through, occluders=plate)
    lit = free.alpha > 0.05
    assert free.world.min() >= 0 and free.world.max() <= 1 + 1e-6 and free.world[lit].mean() < 1
    assert covered.world[lit].mean() < 0.8 * free.world[lit].mean()  # the sky above is blocked
    look = lighting.Appearance()
    fast = composite.render(out, covered, camera, [], look, world=sky)
    slow = composite.render(out, covered, camera, [], look, world=sky, native=False)
    np.testing.assert_allclose(fast, slow, atol=1e-5 * float(np.abs(slow).max()))
