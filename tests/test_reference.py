"""The exact reference renderer (hrir/reference.py): consistent crossings,
convergence, hard views, and the pipeline measured against it."""

import numpy as np
import pytest

from hrir import cluster, composite, groom, lighting, reference, satf, shells, synthetic
from hrir import db as hrir_db
from hrir.scene import Camera, Light


@pytest.fixture(scope="module")
def scene():
    g = synthetic.scalp_groom(300, 16, seed=3, radius=4e-4)  # 300 strands standing in for thousands
    fit = cluster.build(g, clusters=6)
    out = shells.build(fit)
    lo, hi = g.bounds()
    centre, size = (lo + hi) / 2, float(np.linalg.norm(hi - lo))
    camera = Camera.look_at(centre + np.array([0.0, -1.8 * size, 0.2 * size]), centre, width=40, height=40)
    return g, fit, out, camera, [Light("SUN", direction=[-0.3, 0.5, -1.0], strength=3.0)]


def test_a_crossing_integrates_the_gaussian_it_crosses():
    """The 16 steps through a strand give the opacity of its analytic line integral."""
    model = reference.Model(
        sigma=0.01, extinction=40.0, sector_size=0.2, k_diffuse=0.8, k_specular=0.4, phong_exponent=16
    )
    dist = np.array([0.0, 0.005, 0.01, 0.02])
    sin_t = np.array([1.0, 0.7, 1.0, 0.4])
    d = np.tile([1.0, 0.0, 0.0], (4, 1))
    t = np.column_stack([np.sqrt(1 - sin_t**2), sin_t, np.zeros(4)])  # sin of its angle to the ray: sin_t
    l = v = -d
    side = np.cross(t, d)
    q0 = dist[:, None] * side / np.linalg.norm(side, axis=1, keepdims=True)
    _, a = reference._through_strand(model, q0, sin_t, d, t, l, v)
    want = 1 - np.exp(-reference._optical_depth(model, dist, sin_t))
    np.testing.assert_allclose(a, want, rtol=0.03)


def test_the_reference_converges_and_stays_finite(scene, small_params):
    _, fit, out, camera, lights = scene
    img, info = reference.render(
        fit, out, small_params, camera, lights, tolerance_db=30.0, limit=3, say=lambda *_: None
    )
    assert info["converged"] and np.isfinite(img).all()
    assert (img[..., 3] >= 0).all() and (img[..., 3] <= 1).all() and img[..., 3].max() > 0.2


def test_looking_away_gives_the_background_and_a_light_inside_the_hair_is_refused(scene, small_params):
    g, fit, out, camera, lights = scene
    away = Camera.look_at(camera.position, 2 * camera.position, width=8, height=8)
    model = reference.model_of(out, small_params)
    img = reference.render_once(fit, out, model, away, lights, lighting.Appearance(), 2, 16, (0.1, 0.2, 0.3))
    np.testing.assert_allclose(img[..., :3], np.broadcast_to([0.1, 0.2, 0.3], img[..., :3].shape), atol=1e-6)
    lo, hi = g.bounds()
    with pytest.raises(ValueError, match="inside the hair"):
        reference.render_once(
            fit, out, model, camera, [Light("POINT", position=(lo + hi) / 2, name="In")], lighting.Appearance()
        )


def test_a_far_point_light_shadows_as_a_sun_does(scene, small_params):
    """The perspective shadow map of a point light far along a sun's direction
    gives the sun's optical depths (its rays are nearly parallel there)."""
    g, fit, out, _, lights = scene
    model = reference.model_of(out, small_params)
    seg = reference.segments_of(fit, out)
    lo, hi = (np.asarray(b, np.float64) for b in g.bounds())
    sun = lights[0]
    far = Light("POINT", position=(lo + hi) / 2 - sun.direction * 1e3 * np.linalg.norm(hi - lo), name="Far")
    points = seg.a[::7] + 0.5 * seg.t[::7] * seg.length[::7, None]
    tau_sun = reference._shadow_lookup(model, seg, sun, (lo, hi), 128, points)
    tau_far = reference._shadow_lookup(model, seg, far, (lo, hi), 128, points)
    assert tau_sun.mean() > 0.1  # there is a shadow to compare
    assert np.abs(tau_far - tau_sun).mean() < 0.05 * tau_sun.mean()
    near = Light("POINT", position=(lo + hi) / 2 - sun.direction * 2 * np.linalg.norm(hi - lo), name="Near")
    tau_near = reference._shadow_lookup(model, seg, near, (lo, hi), 128, points)
    assert np.isfinite(tau_near).all() and (tau_near >= 0).all() and tau_near.mean() > 0.1


def test_the_pipeline_is_close_to_the_reference(scene, small_params):
    """A small DB and a small image: a loose floor here; the study measures the defaults."""
    _, fit, out, camera, lights = scene
    db = hrir_db.build(small_params)
    ours = composite.render(out, satf.maps(out, db, camera, lights), camera, lights)
    ref, _ = reference.render(fit, out, small_params, camera, lights, limit=2, say=lambda *_: None)
    assert reference.psnr(ours[..., :3], ref[..., :3]) > 18.0
    assert abs(ours[..., :3].mean() / ref[..., :3].mean() - 1.0) < 0.6  # the same brightness, not 4x apart


def test_the_lit_side_of_a_strand_is_the_side_the_ray_passes():
    """A ray passing a strand on the light's side sees more light than one on the far side."""
    model = reference.Model(
        sigma=0.01, extinction=40.0, sector_size=0.2, k_diffuse=0.8, k_specular=0.0, phong_exponent=16
    )
    d = np.array([[0.0, 1.0, 0.0]] * 2)  # rays along +y past a strand along z
    t = np.array([[0.0, 0.0, 1.0]] * 2)
    q0 = np.array([[0.012, 0.0, 0.0], [-0.012, 0.0, 0.0]])  # passing at +x and at -x
    light = np.array([[1.0, 0.0, 0.0]] * 2)  # from +x
    e, _ = reference._through_strand(model, q0, np.ones(2), d, t, light, -d)
    assert e[0] > 2 * e[1]


def test_segments_carry_their_clusters_outward_normal(scene):
    _, fit, out, _, _ = scene
    seg = reference.segments_of(fit, out)
    np.testing.assert_allclose(np.linalg.norm(seg.normal, axis=1), 1.0, atol=1e-9)
    np.testing.assert_allclose((seg.normal * seg.t).sum(1), 0.0, atol=1e-9)
    assert len(seg.a) == len(fit.groom.points) - fit.groom.strand_count
    assert isinstance(fit.groom, groom.Groom)


def test_a_crossing_is_shaded_by_the_azimuths_as_a_record_is():
    """Tilting the light or the view along the strand leaves a crossing's (e, α)
    as it was: a record depends on φ_l and φ_v only (eq. 4); eq. 9's sin(t, l)
    is where the angle to the strand enters. Before, the tilt darkened e too."""
    model = reference.Model(
        sigma=0.01, extinction=40.0, sector_size=0.2, k_diffuse=0.8, k_specular=0.4, phong_exponent=16
    )
    d = np.array([[0.0, 1.0, 0.0]] * 3)
    t = np.array([[0.0, 0.0, 1.0]] * 3)
    q0 = np.array([[0.004, 0.0, 0.0]] * 3)
    tilt = np.array([0.0, 0.8, 3.0])  # the light's component along the strand
    light = np.column_stack([np.full(3, 0.6), np.full(3, -0.8), tilt])
    light /= np.linalg.norm(light, axis=1, keepdims=True)
    view = -d + np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.5], [0.0, 0.0, -2.0]])
    view /= np.linalg.norm(view, axis=1, keepdims=True)
    e, a = reference._through_strand(model, q0, np.ones(3), d, t, light, view)
    np.testing.assert_allclose(e, e[0], rtol=1e-9)
    np.testing.assert_allclose(a, a[0], rtol=1e-9)
    assert e[0] > 0.01


def _optical_depth_brute_force(model, seg, points, light, on):
    """Σ over every strand segment the line from each point to the light passes
    (beyond 2 σ of the point, but the point's own and its strand neighbours) of
    its Gaussian's line integral."""
    out = np.zeros(len(points))
    for i, p in enumerate(points):
        own = np.zeros(len(seg.a), bool)
        for off in (-1, 0, 1):
            if 0 <= on[i] + off < len(seg.a) and seg.strand[on[i] + off] == seg.strand[on[i]]:
                own[on[i] + off] = True
        to = light.to_light(p[None])[0]
        reach = np.inf if light.kind == "SUN" else float(np.linalg.norm(light.position - p))
        w0 = p - seg.a
        bt = seg.t @ to
        dd = w0 @ to
        ee = (seg.t * w0).sum(1)
        denom = np.maximum(1.0 - bt * bt, 1e-12)
        s_ray = (bt * ee - dd) / denom
        u_seg = (ee - bt * dd) / denom
        q = p + np.outer(s_ray, to) - seg.a - seg.t * u_seg[:, None]
        dist = np.linalg.norm(q, axis=1)
        hit = (s_ray > 2 * model.sigma) & (s_ray < reach) & (u_seg >= 0) & (u_seg < seg.length)
        hit &= (dist < reference.REACH * model.sigma) & ~own
        out[i] = reference._optical_depth(model, dist[hit], np.sqrt(denom[hit])).sum()
    return out


@pytest.mark.parametrize("kind", ["SUN", "POINT"])
def test_the_shadow_map_gives_the_optical_depth_toward_the_light(scene, small_params, kind):
    """Against every strand but the point's own summed along the line to the
    light, on average over points on the hair (before the map left out the
    point's own strand, a texel's ray passing beside it counted it: +14 % here)."""
    g, fit, out, _, lights = scene
    model = reference.model_of(out, small_params)
    seg = reference.segments_of(fit, out)
    lo, hi = (np.asarray(b, np.float64) for b in g.bounds())
    sun = lights[0]
    light = sun if kind == "SUN" else Light("POINT", position=(lo + hi) / 2 - sun.direction * np.linalg.norm(hi - lo))
    on = np.arange(len(seg.a))[::23]
    points = seg.a[on] + 0.5 * seg.t[on] * seg.length[on, None]
    mapped = reference._shadow_lookup(model, seg, light, (lo, hi), 512, points, on)
    exact = _optical_depth_brute_force(model, seg, points, light, on)
    assert exact.mean() > 0.1
    assert mapped.mean() == pytest.approx(exact.mean(), rel=0.1)


def test_the_world_as_directions_sums_to_its_light():
    """The quadrature's suns carry the world's irradiance: a uniform world of radiance L
    gives Σ E_k = 4π L, and each sun's colour is the world's there."""
    from hrir import world as hrir_world

    sky = hrir_world.from_colour((0.2, 0.4, 0.8))
    suns = reference.world_as_lights(sky, 64)
    assert len(suns) == 64
    total = sum(s.strength * s.colour for s in suns)
    np.testing.assert_allclose(total, 4 * np.pi * np.array([0.2, 0.4, 0.8]), rtol=1e-6)
    assert reference.world_as_lights(hrir_world.BLACK) == []


def test_the_reference_sees_the_world_and_other_objects_shadows(scene, small_params):
    """A world lights the hair with no lamp; a plate between the sun and the hair
    darkens it; both stay finite."""
    from hrir import occluders
    from hrir import world as hrir_world

    g, fit, out, camera, lights = scene
    model = reference.model_of(out, small_params)
    look = lighting.Appearance()
    sky = hrir_world.from_colour((0.3, 0.3, 0.3))
    lit = reference.render_once(fit, out, model, camera, [], look, 2, 32, world=sky)
    assert np.isfinite(lit).all() and lit[..., :3].max() > 0
    lo, hi = (np.asarray(b, np.float64) for b in g.bounds())
    sun = lights[0]
    size = float(np.linalg.norm(hi - lo))
    centre = (lo + hi) / 2 - sun.direction * size  # a plate across the sun's way to the hair
    u = np.cross(sun.direction, np.eye(3)[np.argmin(np.abs(sun.direction))])
    u /= np.linalg.norm(u)
    w = np.cross(sun.direction, u)
    a, b, c, d = (centre + 3 * size * (x * u + y * w) for x, y in ((-1, -1), (1, -1), (1, 1), (-1, 1)))
    plate = occluders.Occluders(np.array([[a, b, c], [a, c, d]]))
    free = reference.render_once(fit, out, model, camera, [sun], look, 2, 32)
    shaded = reference.render_once(fit, out, model, camera, [sun], look, 2, 32, occluders=plate)
    assert np.isfinite(shaded).all() and shaded[..., :3].sum() < 0.05 * free[..., :3].sum()
