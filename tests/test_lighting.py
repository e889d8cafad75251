"""Lighting (NOTES §7.3, eq. 8 and 13 with the fibre of hrir/fibre.py): Y is
the fibre's S̄ times the light, the tangent spread widens the lobes as
jittered strands do, and hard directions stay finite and continuous."""

import dataclasses

import numpy as np
import pytest

from hrir import fibre, lighting, shading_settings, shadow

RNG = np.random.default_rng(7)


def unit(v):
    v = np.asarray(v, float)
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def test_colour_is_the_fibre_times_the_light():
    t, l, v = unit([1, 0, 0]), unit([0.2, 0.1, 1]), unit([-0.2, 0.1, 1])
    look = lighting.Appearance(fibre=fibre.Fibre(sigma_a=(0.2, 0.5, 1.0)))
    rgb = lighting.colour(t, l, v, (1.0, 0.5, 2.0), look)
    np.testing.assert_allclose(rgb, fibre.bcsdf(look.slice(), t, l, v) * [1.0, 0.5, 2.0])
    assert rgb[0] > rgb[1] > 0  # less absorbed red
    # not a function of the direction's length
    np.testing.assert_allclose(lighting.colour(3 * t, 2 * l, 5 * v, (1.0, 0.5, 2.0), look), rgb)


@pytest.mark.parametrize("case", ["t_parallel_l", "t_parallel_v", "t_antiparallel_l", "grazing", "l_equals_v"])
def test_hard_cases_are_finite_and_continuous(case):
    t = np.array([1.0, 0.0, 0.0])
    l = unit([0.3, 0.2, 0.9])
    v = unit([-0.2, 0.5, 0.8])
    if case == "t_parallel_l":
        l = t.copy()
    elif case == "t_parallel_v":
        v = t.copy()
    elif case == "t_antiparallel_l":
        l = -t
    elif case == "grazing":
        l, v = unit([0.0, 1.0, 1e-12]), unit([0.0, -1.0, 1e-12])
    else:
        l = v.copy()
    look = lighting.Appearance()
    base = lighting.colour(t, l, v, (1, 1, 1), look)
    assert np.isfinite(base).all() and (base >= 0).all()
    if case in ("t_parallel_l", "t_parallel_v", "t_antiparallel_l"):
        return  # φ is undefined there: its value is a choice (hrir.fibre.angles), not a limit
    for eps in (1e-6, 1e-8):
        d = unit(RNG.normal(size=(3, 3))) * eps
        moved = lighting.colour(unit(t + d[0]), unit(l + d[1]), unit(v + d[2]), (1, 1, 1), look)
        assert np.abs(moved - base).max() < 1e-3 * max(1.0, base.max())


def test_float32_and_float64_agree():
    t, l, v = (unit(RNG.normal(size=(1000, 3))) for _ in range(3))
    a = lighting.colour(t, l, v, (1, 1, 1))
    b = lighting.colour(*(x.astype(np.float32) for x in (t, l, v)), (1, 1, 1))
    np.testing.assert_allclose(a, b, atol=2e-5 * max(1.0, a.max()))


def test_absurd_appearance_is_refused_by_name():
    for kwargs, word in (
        ({"k_shadow": -1}, "k_shadow"),
        ({"kappa": np.nan}, "kappa"),
        ({"shadow_form": "max"}, "shadow_form"),
    ):
        with pytest.raises(ValueError, match=word):
            lighting.Appearance(**kwargs)
    with pytest.raises(ValueError, match="fibre"):
        lighting.Appearance(fibre=(0.1, 0.2, 0.3))


@pytest.mark.parametrize("tilt", [0.0, 0.15, 0.3])
def test_a_spread_lobe_is_the_mean_of_its_strands_lobes(tilt):
    """v + 4σ² against the mean response of 4·10⁴ tangents turned by σ per axis
    around one, at and off the R peak (a smooth fibre, where spread matters):
    within 5 % of the peak everywhere (in the far tail, 2.4 lobe widths off at
    0.3 rad, that is a third of the small value there)."""
    look = lighting.Appearance(fibre=fibre.Fibre(roughness=0.15, offset=0.0, sigma_a=(3.0, 3.0, 3.0)))
    sigma = 0.08
    t = np.array([np.sin(tilt), 0.0, np.cos(tilt)])
    l = unit([1.0, 0.2, 0.4])
    v = unit([1.0, -0.3, -0.4])
    rng = np.random.default_rng(0)
    jitter = t + sigma * (
        rng.normal(size=(40_000, 1)) * [np.cos(tilt), 0, -np.sin(tilt)] + rng.normal(size=(40_000, 1)) * [0, 1, 0]
    )
    jitter = unit(jitter)
    strands = lighting.colour(jitter, l, v, (1, 1, 1), look).mean(axis=0)[0]
    shell = lighting.colour(t, l, v, (1, 1, 1), look, spread=sigma)[0]
    bare = lighting.colour(t, l, v, (1, 1, 1), look)[0]
    peak = lighting.colour(unit([0.0, 0.0, 1.0]), l, v, (1, 1, 1), look, spread=sigma)[0]
    assert abs(shell - strands) < 0.05 * peak
    assert abs(bare - strands) > 0.1 * peak or abs(bare / strands - 1) > 0.3  # the spread matters here
    np.testing.assert_allclose(lighting.spread_variance(0.1, 0.0), 0.1)


def test_packed_is_what_the_native_frame_reads():
    look = lighting.Appearance(fibre=fibre.Fibre(coat=0.5, offset=-0.1))
    p = lighting.packed(look, (0.1, 0.2, 0.3), (1.5, 1.0, 0.5))
    assert p.shape == (11,)
    np.testing.assert_allclose(p[:4], look.fibre.lobe_variances)
    np.testing.assert_allclose(p[4:], [-0.1, 1.5, 1.0, 0.5, 0.1, 0.2, 0.3])
    with pytest.raises(ValueError, match="NaN"):
        lighting.packed(look, (0, float("nan"), 0))


def test_appearance_is_the_declared_settings_with_their_defaults():
    """hrir/shading_settings.py is the settings' one home: Appearance's own
    fields are its SETTINGS in order, with their defaults, and each default
    passes its own check; the shadow form's choices are hrir.shadow's forms."""
    own = [f for f in dataclasses.fields(lighting.Appearance) if f.name != "fibre"]
    assert [f.name for f in own] == [s.name for s in shading_settings.SETTINGS]
    assert [f.default for f in own] == [s.default for s in shading_settings.SETTINGS]
    assert all(s.problem(s.default) is None for s in shading_settings.SETTINGS)
    assert tuple(c[0] for c in shading_settings.BY_NAME["shadow_form"].choices) == shadow.FORMS


def test_packed_follows_the_declared_order_and_ranges():
    """packed's floats are shading_values' in PACKED's order; the default
    look's lie in the ranges the native frame accepts; the material's Value
    nodes are the declared ones."""
    look = lighting.Appearance(fibre=fibre.Fibre(offset=0.05))
    values = lighting.shading_values(look, (0.1, 0.2, 0.3), (1.5, 1.0, 0.5))
    assert list(values) == [p.name for p in shading_settings.PACKED]
    np.testing.assert_array_equal(lighting.packed(look, (0.1, 0.2, 0.3), (1.5, 1.0, 0.5)), list(values.values()))
    assert all(p.accepts(values[p.name]) for p in shading_settings.PACKED)
    assert shading_settings.BY_NAME["kappa"].problem(0.0) is None  # the range holds its end
    assert "kappa" in shading_settings.BY_NAME["kappa"].problem(-1e-9)
    assert not shading_settings.PACKED[0].accepts(0.0)  # a lobe's variance is > 0 (frame.c)
    assert shading_settings.NODES == ("v_R", "v_TT", "v_TRT", "v_res", "offset", "tint_r", "tint_g", "tint_b")
    assert sum(n for _, n in shading_settings.FRAME_FIELDS) == len(shading_settings.PACKED)


@pytest.mark.parametrize("melanin", [0.0, 0.25, 0.65, 0.95, 1.0])
def test_each_channel_takes_the_light_its_strands_pass_on(melanin):
    """share^(k_c / k) is channel c's own Beer–Lambert exp(−k_c τ) from the
    map's exp(−k τ): brown hair's red passes deeper than its blue; 0 and 1
    (an object's shadow, a lit texel) stay themselves; finite at every melanin."""
    look = lighting.Appearance(fibre=fibre.from_node({**fibre.NODE_DEFAULTS, "Melanin": melanin}, "MELANIN")[0])
    k_c = 1.0 - np.clip(look.fibre_slice().forward_albedo, 0.0, 1.0)
    k = look.forward_k()
    tint = look.depth_tint()
    assert np.isfinite(tint).all() and (tint > 0).all()
    np.testing.assert_allclose(k, np.maximum(k_c, 0.0) @ lighting.LUMINANCE, rtol=1e-12)
    for tau in (0.0, 0.5, 3.0):
        np.testing.assert_allclose(lighting.tinted(np.exp(-k * tau), tint), np.exp(-np.maximum(k_c, 1e-6) * tau))
    np.testing.assert_array_equal(lighting.tinted(np.array([0.0, 1.0]), tint), [[0, 0, 0], [1, 1, 1]])
    if 0.2 < melanin < 0.9:
        assert tint[0] < 1.0 < tint[2]  # red passes on more than the mean, blue less


def test_the_shares_keep_one_colour_without_the_strands_radii():
    """Without radii the global shadows take k_shadow on the DB's density: no
    colour of their own (ones)."""
    from types import SimpleNamespace

    look = lighting.Appearance(fibre=fibre.from_node({**fibre.NODE_DEFAULTS, "Melanin": 0.65}, "MELANIN")[0])
    np.testing.assert_array_equal(lighting.share_tint(look, SimpleNamespace(optical_depth=None)), np.ones(3))
    np.testing.assert_allclose(lighting.share_tint(look, SimpleNamespace(optical_depth=np.ones(1))), look.depth_tint())
