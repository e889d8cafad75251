"""The exact reference renderer (hrir/reference.py): consistent crossings,
convergence, hard views, and the pipeline measured against it."""

import numpy as np
import pytest

from hrir import cluster, composite, groom, lighting, reference, satf, shells, synthetic
from hrir import db as hrir_db
from hrir.scene import Camera, Light


@pytest.fixture(scope="module")
def scene():
    g = synthetic.scalp_groom(300, 16, seed=3)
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


def test_looking_away_gives_the_background_and_point_shadows_are_refused(scene, small_params):
    _, fit, out, camera, lights = scene
    away = Camera.look_at(camera.position, 2 * camera.position, width=8, height=8)
    model = reference.model_of(out, small_params)
    img = reference.render_once(fit, out, model, away, lights, lighting.Appearance(), 2, 16, (0.1, 0.2, 0.3))
    np.testing.assert_allclose(img[..., :3], np.broadcast_to([0.1, 0.2, 0.3], img[..., :3].shape), atol=1e-6)
    with pytest.raises(ValueError, match="suns"):
        reference.render_once(
            fit, out, model, camera, [Light("POINT", position=camera.position)], lighting.Appearance()
        )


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
