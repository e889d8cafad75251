"""The light model (hrir/lights.py) in Blender's units, and the native frame's copy
of it per kind (the material's copy is held to the compositor in test_render)."""

import numpy as np
import pytest

from hrir import composite, fibre, lighting, lights, satf
from hrir.scene import Camera, Light


def test_a_point_lamp_spreads_its_power_over_the_sphere():
    lamp = Light("POINT", position=[0, 0, 0], strength=100.0)
    assert lamp.irradiance(np.array([[0.0, 0.0, 2.0]]))[0] == pytest.approx(100.0 / (4 * np.pi * 4))
    wide = Light("POINT", position=[0, 0, 0], strength=100.0, radius=0.5)  # softer shadows, same light
    assert wide.irradiance(np.array([[0.0, 0.0, 2.0]]))[0] == lamp.irradiance(np.array([[0.0, 0.0, 2.0]]))[0]


def test_a_spot_cone_follows_cycles_smoothstep_and_a_zero_blend_is_a_hard_edge():
    half = np.radians(30.0)
    angles = np.radians([0.0, 20.0, 28.0, 29.9, 30.1, 40.0])
    pts = np.stack([np.sin(angles), np.zeros_like(angles), -np.cos(angles)], axis=1) * 2.0
    soft = Light("SPOT", direction=[0, 0, -1], spot_angle=2 * half, spot_blend=0.5, strength=10.0)
    hard = Light("SPOT", direction=[0, 0, -1], spot_angle=2 * half, spot_blend=0.0, strength=10.0)
    point = Light("POINT", strength=10.0).irradiance(pts)
    c = np.cos(angles)
    t = np.clip((c - np.cos(half)) / ((1 - np.cos(half)) * 0.5), 0, 1)
    np.testing.assert_allclose(soft.irradiance(pts), point * t * t * (3 - 2 * t))
    np.testing.assert_allclose(hard.irradiance(pts), point * (angles < half))


def test_an_area_lamp_is_a_lambertian_emitter_exact_on_a_disks_axis():
    """E on the axis of a disk of radius R at distance d, by integrating its radiance
    P / (π A) over the disk, against P cos / (π (d² + A/π)); and facing."""
    radius, d, power = 0.5, 1.5, 40.0
    area = lights.area_of("DISK", 2 * radius)
    lamp = Light("AREA", position=[0, 0, 0], direction=[0, 0, -1], strength=power, area=area)
    r = np.linspace(0, radius, 4001)
    radiance = power / (np.pi * area)
    exact = np.trapz(radiance * (d / np.sqrt(r * r + d * d)) ** 2 / (r * r + d * d) * 2 * np.pi * r, r)
    assert lamp.irradiance(np.array([[0.0, 0.0, -d]]))[0] == pytest.approx(exact, rel=1e-4)
    assert lamp.irradiance(np.array([[0.0, 0.0, d]]))[0] == 0.0  # behind it
    tiny = Light("AREA", direction=[0, 0, -1], strength=power)
    assert tiny.irradiance(np.array([[0.0, 0.0, -3.0]]))[0] == pytest.approx(power / (np.pi * 9.0))


def test_area_shapes():
    assert lights.area_of("SQUARE", 2.0) == 4.0
    assert lights.area_of("RECTANGLE", 2.0, 0.5) == 1.0
    assert lights.area_of("DISK", 2.0) == pytest.approx(np.pi)
    assert lights.area_of("ELLIPSE", 2.0, 1.0) == pytest.approx(np.pi / 2)
    with pytest.raises(ValueError, match="area shape"):
        lights.area_of("STAR", 1.0)


@pytest.mark.parametrize(
    "lamp",
    [
        Light("SPOT", position=[0.0, -1.2, 0.3], direction=[0, 1, -0.2], spot_angle=0.5, spot_blend=0.6, strength=30.0),
        Light("SPOT", position=[0.0, -1.2, 0.3], direction=[0, 1, -0.2], spot_angle=0.5, spot_blend=0.0, strength=30.0),
        Light("AREA", position=[0.0, -0.8, 0.6], direction=[0, 1, -0.5], area=0.3, strength=30.0),
        Light("POINT", position=[0.5, -0.8, 0.6], radius=0.2, strength=30.0, cutoff=5.0),
        Light("SUN", direction=[0.3, 0.8, -0.5], radius=0.1, strength=2.0),
    ],
    ids=lambda li: f"{li.kind}-{li.spot_blend}",
)
def test_the_native_frame_computes_each_kind_as_the_model_does(lamp, frame_groom):
    _, out, db, centre, _, _ = frame_groom
    camera = Camera.look_at(centre + np.array([0.2, -1.5, 0.3]), centre, width=40, height=32)
    maps = satf.maps(out, db, camera, [lamp])
    look = lighting.Appearance(fibre=fibre.Fibre(roughness=0.2))
    fast = composite.render(out, maps, camera, [lamp], look)
    slow = composite.render(out, maps, camera, [lamp], look, native=False)
    assert fast[..., :3].max() > 0
    np.testing.assert_allclose(fast, slow, atol=1e-5 * float(np.abs(slow).max()))
    assert len(lamp.packed()) == lights.PACKED


@pytest.mark.parametrize(
    "lamp",
    [
        Light("SPOT", spot_angle=np.pi, spot_blend=1.0, strength=5.0),
        Light("SPOT", spot_angle=0.0, spot_blend=0.0, strength=5.0),
        Light("AREA", area=0.0, strength=5.0),
        Light("POINT", strength=0.0),
    ],
    ids=["spot-pi", "spot-0", "area-0", "point-dark"],
)
def test_edge_lamps_stay_finite_and_non_negative(lamp):
    """A spot of size 0 or π, an area of size 0, a lamp of zero strength (the planner
    leaves the last out): finite, non-negative light everywhere, the lamp's own
    position included."""
    pts = np.concatenate([np.random.default_rng(1).normal(size=(200, 3)), [[0.0, 0.0, 0.0], [0.0, 0.0, -1.0]]])
    e = lamp.irradiance(pts)
    assert np.isfinite(e).all() and (e >= 0).all()
    assert np.isfinite(lamp.packed()).all()
