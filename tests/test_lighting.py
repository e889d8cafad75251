"""Lighting (NOTES §7.3, eq. 8–11): highlights on the specular cone, shifted toward
tip and root by ξ, and finite, continuous values at the hard cases."""

import itertools

import numpy as np
import pytest

from hrir import lighting

RNG = np.random.default_rng(7)


def unit(v):
    v = np.asarray(v, float)
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def test_the_highlight_peaks_on_the_specular_cone():
    """For fixed t and l the v that maximizes KK satisfies t·v = −t·l."""
    v = unit(RNG.normal(size=(200_000, 3)))
    for _ in range(5):
        t, l = unit(RNG.normal(size=3)), unit(RNG.normal(size=3))
        best = v[np.argmax(lighting.kk(t, l, v))]
        assert abs(best @ t + l @ t) < 0.02
        assert lighting.kk(t, l, best) > 0.999


def peak_along_strand(xi1=0.0, xi2=0.0, which=1):
    """A straight strand from root x = −1 to tip x = +1, normal +z, eye and light at
    (0, 0, 1): where along it the highlight peaks."""
    x = np.linspace(-1.0, 1.0, 4001)
    p = np.column_stack([x, 0 * x, 0 * x])
    to = unit(np.array([0.0, 0.0, 1.0]) - p)
    t = np.broadcast_to([1.0, 0, 0], p.shape)
    n = np.broadcast_to([0.0, 0, 1.0], p.shape)
    look = lighting.Appearance(xi1=xi1, xi2=xi2, k_h=20.0)
    return x[np.argmax(lighting.terms(t, n, to, to, look)[which])]


def test_the_primary_moves_toward_the_tip_and_the_secondary_toward_the_root():
    assert abs(peak_along_strand()) < 1e-3  # unshifted: the mirror point under the eye
    prim = [peak_along_strand(xi1=xi, which=1) for xi in (0.0, 0.1, 0.3, 0.6)]
    sec = [peak_along_strand(xi2=xi, which=2) for xi in (0.0, 0.1, 0.3, 0.6)]
    assert all(b > a for a, b in itertools.pairwise(prim))  # toward the tip (+x)
    assert all(b < a for a, b in itertools.pairwise(sec))  # toward the root (−x)
    np.testing.assert_allclose(prim[2], 0.3, atol=1e-3)  # at x = ξ h, h = 1: where t' ⟂ v


@pytest.mark.parametrize("case", ["t_parallel_l", "t_parallel_v", "t_antiparallel_l", "grazing", "shift_cancels"])
def test_hard_cases_are_finite_and_continuous(case):
    t = np.array([1.0, 0.0, 0.0])
    n = np.array([0.0, 0.0, 1.0])
    l = unit([0.3, 0.2, 0.9])
    v = unit([-0.2, 0.5, 0.8])
    xi = 0.2
    if case == "t_parallel_l":
        l = t.copy()
    elif case == "t_parallel_v":
        v = t.copy()
    elif case == "t_antiparallel_l":
        l = -t
    elif case == "grazing":
        l, v = unit([0.0, 1.0, 1e-12]), unit([0.0, -1.0, 1e-12])
    else:  # t + ξ1 n = 0 (a normal not ⟂ t: a degenerate input)
        n = -t / xi
    look = lighting.Appearance(xi1=xi, xi2=xi)
    base = np.array(lighting.terms(t, n, l, v, look))
    assert np.isfinite(base).all() and (base >= 0).all()
    # a small change of every input gives a small change of every term
    for eps in (1e-6, 1e-8):
        d = unit(RNG.normal(size=(4, 3))) * eps
        moved = np.array(lighting.terms(unit(t + d[0]), n + d[1], unit(l + d[2]), unit(v + d[3]), look))
        assert np.abs(moved - base).max() < 1e-3


def test_float32_and_float64_agree():
    t, n, l, v = (unit(RNG.normal(size=(1000, 3))) for _ in range(4))
    a = np.array(lighting.terms(t, n, l, v))
    b = np.array(lighting.terms(*(x.astype(np.float32) for x in (t, n, l, v))))
    np.testing.assert_allclose(a, b, atol=2e-5)


def test_colours_follow_eq_8():
    t, n, l, v = unit([1, 0, 0]), unit([0, 0, 1]), unit([0.2, 0.1, 1]), unit([-0.2, 0.1, 1])
    look = lighting.Appearance(hair_colour=(0.5, 0.25, 0.1))
    dif, spe1, spe2 = lighting.terms(t, n, l, v, look)
    rgb = lighting.colour(t, n, l, v, (1.0, 0.5, 2.0), look)
    np.testing.assert_allclose(rgb, ((dif + spe2) * np.array([0.5, 0.25, 0.1]) + spe1) * [1.0, 0.5, 2.0])
    off = lighting.terms(t, n, l, v, lighting.Appearance(k_spe2=0.0))[2]
    assert off == 0.0


def test_absurd_appearance_is_refused_by_name():
    for kwargs, word in (({"k_h": -1}, "k_h"), ({"xi1": np.nan}, "xi1"), ({"shadow_form": "max"}, "shadow_form")):
        with pytest.raises(ValueError, match=word):
            lighting.Appearance(**kwargs)


@pytest.mark.parametrize("tilt", [0.0, 0.1, 0.2])
def test_a_spread_highlight_is_the_mean_of_its_strands_highlights(tilt):
    """exponent k/q and weight 1/√q (q = 1 + 4kσ²) against the mean KK^k of
    10⁵ tangents turned by σ per axis around one: at the peak and off it."""
    k, sigma, b = 40.0, 0.1, 0.6
    t = np.array([np.sin(tilt), 0.0, np.cos(tilt)])  # tilted off the peak by `tilt`
    l = np.array([np.cos(b), 0.0, np.sin(b)])
    v = np.array([np.cos(b) * np.cos(0.4), np.cos(b) * np.sin(0.4), -np.sin(b)])  # on t = z's cone
    rng = np.random.default_rng(0)
    jitter = t + sigma * (
        rng.normal(size=(100_000, 1)) * [np.cos(tilt), 0, -np.sin(tilt)] + rng.normal(size=(100_000, 1)) * [0, 1, 0]
    )
    jitter /= np.linalg.norm(jitter, axis=1, keepdims=True)
    strands = (lighting.kk(jitter, l, v) ** k).mean()
    exponent, weight = lighting.spread_lobe(k, sigma)
    shell = weight * lighting.kk(t, l, v) ** exponent
    assert shell == pytest.approx(strands, rel=0.05)  # within 2 % here
    if tilt != 0.1:  # at 0.1 rad the two lobes cross; at 0 and 0.2 the strands give 0.63x and 4.1x the unspread one
        assert abs(strands / lighting.kk(t, l, v) ** k - 1.0) > 0.3
    assert lighting.spread_lobe(k, 0.0) == (k, 1.0)  # no spread: eq. 10–11 as printed
