"""Dual scattering's local term (hrir/dual_scattering.py, HAIR_SHADING §3.3):
Zinke's eq. 14, the lobe's energy and direction, the planner's decision, the
hard cases finite."""

import math

import numpy as np
import pytest

from hrir import dual_scattering, effects, fibre, fibre_cache, lighting
from hrir.scene import Light

from .test_fibre import PRESETS, response


def look_of(melanin, redness=0.5, **values):
    f, _ = fibre.from_node({**fibre.NODE_DEFAULTS, "Melanin": melanin, "Melanin Redness": redness, **values}, "MELANIN")
    return lighting.Appearance(fibre=f)


def test_back_albedo_is_zinke_eq_14():
    """Ā_b = ā_b ā_f²/(1 − ā_f²) + ā_b³ ā_f²/(1 − ā_f²)³, by hand at one value."""
    a_f, a_b = 0.6, 0.1
    by_hand = a_b * 0.36 / 0.64 + a_b**3 * 0.36 / 0.64**3
    np.testing.assert_allclose(dual_scattering.back_albedo(a_f, a_b), by_hand, rtol=1e-12)
    assert dual_scattering.back_albedo(0.0, 0.5) == 0.0  # nothing passed on forward: nothing comes back


def test_back_albedo_is_finite_where_the_series_diverges():
    """ā_f = 1, above 1, NaN, ±Inf and negatives: clamped to [0, A_MAX] first, finite."""
    bad = np.array([1.0, 1.5, np.nan, np.inf, -np.inf, -0.5])
    out = dual_scattering.back_albedo(bad, bad[::-1])
    assert np.isfinite(out).all() and (out >= 0).all()


@pytest.mark.parametrize("theta_o", [0.0, 0.6])
def test_the_local_lobe_holds_its_albedo(theta_o):
    """Blonde hair: what the local term adds to the fibre's response over the
    sphere is d_b Ā_b at θ_o (within 2 %: Cycles' M integrates to 0.98-1.0),
    what the world's light takes (the slice's albedo)."""
    look = look_of(*PRESETS["blonde"])
    single, dual = look.fibre_slice(), look.slice()
    assert dual is not single
    added = response(dual, theta_o) - response(single, theta_o)
    expected = fibre.sample_albedo(dual_scattering.local_albedo(single), math.sin(theta_o))
    assert expected[0] > expected[1] > expected[2] > 0  # blonde: red comes back most
    np.testing.assert_allclose(added, expected, rtol=0.02)
    np.testing.assert_allclose(dual.albedo - single.albedo, dual_scattering.local_albedo(single), atol=1e-12)


def test_the_back_scatter_leaves_on_the_lights_side():
    """The lobe's azimuth is the cardioid (1 + cos φ): most toward the light
    (φ = 0), none straight through (φ = π)."""
    look = look_of(*PRESETS["blonde"])
    t = np.array([1.0, 0.0, 0.0])
    l = np.array([0.0, 0.0, 1.0])
    back = fibre.bcsdf(look.slice(), t, l, l) - fibre.bcsdf(look.fibre_slice(), t, l, l)
    through = fibre.bcsdf(look.slice(), t, l, -l) - fibre.bcsdf(look.fibre_slice(), t, l, -l)
    assert (back > 0).all()
    np.testing.assert_allclose(through, 0.0, atol=1e-12)


def test_the_planner_runs_it_where_it_matters_and_says_so():
    """Black hair passes almost nothing forward: the term is left out (< 1 %),
    its slice the fibre's own; blonde gets it; Single Scattering turns it off;
    no light, no decision to make."""
    sun = [Light("SUN", direction=[0.0, 0.0, -1.0])]

    def decision(look, lights=sun):
        plan = effects.plan(lights, np.zeros(3), 1.0, look)
        return next(d for d in plan.decisions if d.effect == "dual scattering")

    black, blonde = look_of(*PRESETS["black"]), look_of(*PRESETS["blonde"])
    d = decision(black)
    assert not d.runs and "under 1%" in d.reason
    assert black.slice() is black.fibre_slice()
    d = decision(blonde)
    assert d.runs and "adds" in d.reason and blonde.slice() is not blonde.fibre_slice()
    single = lighting.Appearance(fibre=blonde.fibre, scattering="single")
    assert not decision(single).runs and single.slice() is single.fibre_slice()
    assert "no light" in decision(blonde, []).reason
    with pytest.raises(ValueError, match="scattering"):
        lighting.Appearance(scattering="triple")


def test_the_global_shadows_keep_the_fibres_own_forward_albedo():
    """The local term is back-scatter: what the strands pass on forward (the
    global shadows' k and the channels' powers) is the fibre's own."""
    blonde = look_of(*PRESETS["blonde"])
    single = lighting.Appearance(fibre=blonde.fibre, scattering="single")
    assert blonde.forward_k() == single.forward_k()
    np.testing.assert_array_equal(blonde.depth_tint(), single.depth_tint())


@pytest.mark.parametrize(
    "values",
    [
        {"Melanin": 0.0},
        {"Melanin": 1.0},
        {"Melanin": 0.0, "Roughness": 0.001, "Radial Roughness": 0.001},
        {"Melanin": 0.0, "Roughness": 1.0, "Radial Roughness": 1.0},
        {"Melanin": 0.0, "IOR": 1.0},
        {"Melanin": 0.0, "IOR": 3.0},
    ],
)
def test_hard_cases_stay_finite(values):
    """Melanin 0 and 1, roughness and radial roughness at 0.001 and 1, IOR 1 and
    3: the shading slice finite and never negative."""
    rest = {k: v for k, v in values.items() if k != "Melanin"}
    piece = look_of(values["Melanin"], **rest).slice()
    assert np.isfinite(piece.terms).all() and (piece.terms >= 0).all()
    assert np.isfinite(piece.lobes).all() and (piece.lobes >= 0).all()


def test_white_and_opaque_fibres_stay_finite():
    """Absorption 0 (ā_f near its clamp) and huge (nothing passed on): finite; the
    opaque fibre gets no local term."""
    white = fibre_cache.slice_of(fibre.Fibre(sigma_a=(0.0, 0.0, 0.0)))
    added = dual_scattering.local_albedo(white)
    assert np.isfinite(added).all() and (added > 0).all()
    opaque = fibre_cache.slice_of(fibre.Fibre(sigma_a=(1e6, 1e6, 1e6)))
    assert not dual_scattering.matters(opaque) and dual_scattering.with_local(opaque) is opaque
