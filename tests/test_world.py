"""The world's light (hrir/world.py): the SH projection, the Funk–Hecke lobes against
brute-force integration over the sphere, rotations, and bad environment images."""

import math

import numpy as np
import pytest

from hrir import fibre, fibre_cache, world


def sphere(height=256, width=512):
    d, solid = world.equirect_directions(height, width)
    return d.reshape(-1, 3), solid.ravel()


def smooth_env(d):
    """A degree-2 radiance field (exactly representable), positive everywhere."""
    x, y, z = d[..., 0], d[..., 1], d[..., 2]
    base = 1.0 + 0.5 * z + 0.3 * x * y - 0.2 * x + 0.25 * (3 * z * z - 1)
    return np.stack([base, 0.8 * base, 0.5 + 0.0 * base], axis=-1)


def test_the_basis_is_orthonormal_on_the_sphere():
    d, solid = sphere()
    y = world.basis(d)
    gram = (y * solid[:, None]).T @ y
    np.testing.assert_allclose(gram, np.eye(9), atol=2e-3)


def test_a_colour_world_is_that_radiance_everywhere():
    w = world.from_colour((0.2, 0.4, 0.8), strength=2.0)
    d, _ = sphere(16, 32)
    np.testing.assert_allclose(w.radiance(d), np.broadcast_to([0.4, 0.8, 1.6], d.shape), atol=1e-12)
    assert world.BLACK.dark and not w.dark


def test_an_image_projects_back_to_its_field():
    d, _ = world.equirect_directions(128, 256)
    w = world.from_equirect(smooth_env(d))
    probe, _ = sphere(8, 16)
    np.testing.assert_allclose(w.radiance(probe), smooth_env(probe), atol=5e-3)
    flat = world.from_equirect(np.full((64, 128, 3), 0.5))
    np.testing.assert_allclose(flat.sh, world.from_colour((0.5, 0.5, 0.5)).sh, atol=2e-3)


@pytest.mark.parametrize("tangent", [(0, 0, 1), (1, 0, 0), (0.6, 0.0, 0.8), (0.3, -0.5, 0.81)])
def test_the_diffuse_lobe_is_the_integral_of_sin_t_omega(tangent):
    t = np.asarray(tangent, np.float64)
    t /= np.linalg.norm(t)
    d, solid = sphere()
    w = world.from_equirect(smooth_env(world.equirect_directions(128, 256)[0]))
    sin_t = np.sqrt(np.maximum(0.0, 1.0 - (d @ t) ** 2))
    exact = (w.radiance(d) * (sin_t * solid)[:, None]).sum(0)
    np.testing.assert_allclose(world.diffuse(w, t), exact, rtol=2e-3)


BROWN = tuple(fibre.absorption_from_melanin(0.65, 0.35, (1, 1, 1), 0.3))


@pytest.mark.parametrize("sigma", [(0.0, 0.0, 0.0), BROWN])
@pytest.mark.parametrize("angle", [20.0, 60.0, 100.0, 150.0])
def test_the_world_on_the_fibre_against_brute_force(sigma, angle):
    """∫ L(ω) S̄(ω) dω by brute force on a fine sphere vs hrir.world.colour: exact
    for the uniform part (the blue channel here, and the white furnace), and
    within the bound its docstring states for the directional part."""
    piece = fibre_cache.slice_of(fibre.Fibre(sigma_a=sigma))
    t = np.array([0.3, -0.5, 0.81]) / np.linalg.norm([0.3, -0.5, 0.81])
    a = math.radians(angle)
    v = np.array([math.sin(a), 0.0, math.cos(a)])
    d, solid = sphere(512, 1024)
    w = world.from_equirect(smooth_env(world.equirect_directions(128, 256)[0]))
    s = fibre.bcsdf(piece, np.broadcast_to(t, d.shape), d, np.broadcast_to(v, d.shape))
    exact = (w.radiance(d) * s * solid[:, None]).sum(0)
    got = world.colour(w, t, v, piece)
    assert got[2] == pytest.approx(exact[2], rel=0.015)  # the uniform channel
    np.testing.assert_allclose(got[:2], exact[:2], rtol=world.DIRECTIONAL_ERROR)
    white = world.from_colour((1.0, 1.0, 1.0))
    if sigma == (0.0, 0.0, 0.0):
        np.testing.assert_allclose(world.colour(white, t, v, piece), 1.0, atol=2e-3)  # the furnace


def test_a_mapping_rotation_turns_the_light_with_it():
    """The texture looked up at R·ω lights ω (a Mapping node of type Point): a bright
    band toward +x in the image lights −y after a +90° turn about z."""
    d, _ = world.equirect_directions(128, 256)
    img = np.where(d[..., :1] > 0.7, 5.0, 0.1) * np.ones(3)
    turned = world.from_equirect(img, rotation=world.euler_matrix((0.0, 0.0, math.pi / 2)))
    plain = world.from_equirect(img)
    assert plain.radiance(np.array([1.0, 0, 0]))[0] > 3 * plain.radiance(np.array([0, 1.0, 0]))[0]
    np.testing.assert_allclose(
        turned.radiance(np.array([0, -1.0, 0])), plain.radiance(np.array([1.0, 0, 0])), atol=1e-6
    )


@pytest.mark.parametrize(
    ("image", "message"),
    [
        (np.full((4, 8, 3), np.nan), "NaN or Inf"),
        (np.zeros((0, 0, 3)), "must be H x W x 3"),
        (np.zeros((4, 8)), "must be H x W x 3"),
    ],
)
def test_bad_environment_images_are_refused_by_name(image, message):
    """(Negative pixels, which real HDRIs such as Blender's forest.exr carry, are no light.)"""
    with pytest.raises(world.WorldError, match=message):
        world.from_equirect(image, source="texture 'sky.exr'")
    with pytest.raises(world.WorldError, match="colour"):
        world.from_colour((1.0, -1.0, 0.0))


def test_negative_pixels_are_no_light():
    img = np.full((8, 16, 3), 0.5)
    img[2, 3] = -4.0
    clean = img.copy()
    clean[2, 3] = 0.0
    np.testing.assert_allclose(world.from_equirect(img).sh, world.from_equirect(clean).sh)


@pytest.mark.parametrize("strength", [-3.0, float("nan"), float("inf")])
def test_every_world_source_refuses_a_strength_that_is_not_light(strength):
    """One check for the colour and the environment image alike (issue 31: −3 on an
    image made SH of −21, black hair and no message)."""
    sky = np.full((8, 16, 3), 0.5)
    with pytest.raises(world.WorldError, match=r"Background strength .* must be finite and not negative"):
        world.from_equirect(sky, strength)
    with pytest.raises(world.WorldError, match=r"Background strength .* must be finite and not negative"):
        world.from_colour((0.0, 0.0, 0.0), strength)
    assert world.from_equirect(sky, 0.0).dark and world.from_colour((1, 1, 1), 1e9).sh[0, 0] > 0
