"""The fibre model (hrir/fibre.py, HAIR_SHADING §1): Cycles' parametrization,
the white furnace, the native bake against the numpy definition, the table
against a direct quadrature, the tilt's sign, the hard cases finite."""

import math

import numpy as np
import pytest

from hrir import fibre, fibre_cache, lighting, native

PRESETS = {"black": (0.95, 0.05), "brown": (0.65, 0.35), "blonde": (0.25, 0.60)}  # HAIR_SHADING §4.6


def sphere(n=300):
    """Light directions over the sphere about the tangent +x, and their solid angles."""
    th = (np.arange(n) + 0.5) / n * math.pi - math.pi / 2
    ph = (np.arange(2 * n) + 0.5) / (2 * n) * 2 * math.pi
    th, ph = np.meshgrid(th, ph, indexing="ij")
    l = np.stack([np.sin(th), np.cos(th) * np.cos(ph), np.cos(th) * np.sin(ph)], -1)
    return l, np.cos(th) * (math.pi / n) * (math.pi / n)


def response(piece, theta_o, spread=0.0):
    l, dw = sphere()
    v = np.broadcast_to([math.sin(theta_o), 0.0, math.cos(theta_o)], l.shape)
    t = np.broadcast_to([1.0, 0.0, 0.0], l.shape)
    return (fibre.bcsdf(piece, t, l, v, spread) * dw[..., None]).sum(axis=(0, 1))


@pytest.mark.parametrize("theta_o", [0.0, 0.35, 0.87, 1.4])
@pytest.mark.parametrize("offset", [0.0, math.radians(2), math.radians(10)])
def test_white_furnace(theta_o, offset):
    """σ_a = 0: the fibre's response integrates to 1 ± 0.01 over the sphere, in
    Cycles' units (no cos, no 1/π added), and the slice's albedo says 1."""
    piece = fibre_cache.slice_of(fibre.Fibre(sigma_a=(0, 0, 0), offset=offset))
    np.testing.assert_allclose(response(piece, theta_o), 1.0, atol=0.01)
    np.testing.assert_allclose(fibre.sample_albedo(piece.albedo, math.sin(theta_o)), 1.0, atol=1e-3)


def test_the_response_equals_the_albedo_for_coloured_hair():
    """What the world's light uses (the albedo) is what the lobes integrate to (within 2 %: Cycles' M, its
    I0 series truncated, integrates to 0.98-1.0 where the albedo takes 1)."""
    for melanin, redness in PRESETS.values():
        sigma = fibre.absorption_from_melanin(melanin, redness, (1, 1, 1), 0.3)
        piece = fibre_cache.slice_of(fibre.Fibre(sigma_a=tuple(sigma)))
        for theta_o in (0.0, 0.6):
            np.testing.assert_allclose(
                response(piece, theta_o), fibre.sample_albedo(piece.albedo, math.sin(theta_o)), rtol=0.02
            )


def test_cycles_parametrization():
    """A new node's three colour defaults map to HAIR_SHADING §1.8's absorption;
    the roughness mappings to §1.3–1.4's values."""
    np.testing.assert_allclose(
        fibre.absorption_from_colour(fibre.DEFAULT_COLOUR, 0.3), (0.472, 0.767, 1.104), atol=1e-3
    )
    np.testing.assert_allclose(
        fibre.absorption_from_melanin(0.8, 1.0, (1, 1, 1), 0.3), (0.552, 1.180, 3.097), atol=1e-3
    )
    assert fibre.variance(0.3) == pytest.approx(0.0846, abs=1e-4)
    assert fibre.logistic_scale(0.3) == pytest.approx(0.1172, abs=1e-4)
    # the inversion: a colour's σ_a gives back that colour through C = exp(−√σ P(β_N))
    c = np.array([0.3, 0.5, 0.9])
    back = np.exp(-np.sqrt(fibre.absorption_from_colour(c, 0.4)) * fibre._albedo_scale(0.4))
    np.testing.assert_allclose(back, c, rtol=1e-12)
    # Coat narrows R alone; Tint white adds nothing; black Tint absorbs all, finitely
    f = fibre.Fibre(coat=1.0)
    assert f.lobe_variances[0] == pytest.approx(float(fibre.variance(0.001)))
    assert f.lobe_variances[1] == pytest.approx(0.25 * float(fibre.variance(0.3)))
    black = fibre.absorption_from_melanin(0.5, 0.5, (0, 0, 0), 0.3)
    assert np.all(np.isfinite(black)) and np.all(black > 50)


def test_regression_values_of_the_presets():
    """HAIR_SHADING §4.6's h-averaged attenuations at θ_o = 0: ⟨A_R⟩ 0.0748 for
    all, luminance ⟨A_TT⟩ 0.0177 / 0.207 / 0.577 and albedo 0.093 / 0.286 /
    0.681 for black / brown / blonde (derived there independently)."""
    want = {"black": (0.0177, 0.093), "brown": (0.207, 0.286), "blonde": (0.577, 0.681)}
    dphi = math.pi / (fibre.TABLE_PHI - 1)
    w = np.full(fibre.TABLE_PHI, dphi)
    w[[0, -1]] *= 0.5
    for name, (melanin, redness) in PRESETS.items():
        sigma = fibre.absorption_from_melanin(melanin, redness, (1, 1, 1), 0.3)
        piece = fibre_cache.slice_of(fibre.Fibre(sigma_a=tuple(sigma)))
        around = 2.0 * np.einsum("fk,f->k", piece.terms[0, :, :7], w)
        assert around[0] == pytest.approx(0.0748, abs=5e-4)
        assert around[1:4] @ fibre.LUMINANCE == pytest.approx(want[name][0], abs=1e-3)
        assert piece.albedo[0] @ fibre.LUMINANCE == pytest.approx(want[name][1], abs=2e-3)


@pytest.mark.parametrize(("ior", "beta_n"), [(1.55, 0.3), (1.0, 0.001), (3.0, 1.0), (1.55, 0.05)])
def test_the_native_bake_is_the_definition(ior, beta_n):
    if not native.AVAILABLE:
        pytest.skip(native.PROBLEM)
    baked = native.fibre_bake(fibre.TABLE_SIZES, ior, beta_n)
    oracle = fibre.azimuthal_table(ior, beta_n)
    assert np.all(np.isfinite(baked)) and np.all(baked >= 0)
    np.testing.assert_allclose(baked, oracle, atol=1e-12)


def test_the_table_against_direct_quadrature():
    """N̄_TT and N̄_TRT at a few nodes against the h-integral with 40 000 points
    and the logistic sampled (where a bin is narrow beside the lobe): < 1e-3."""
    ior, beta_n = 1.55, 0.5
    table = fibre.azimuthal_table(ior, beta_n)
    s = float(fibre.logistic_scale(beta_n))
    sin_os, us, phis = fibre.table_axes()
    h = -1 + (np.arange(40_000) + 0.5) * (2 / 40_000)
    for ti, ui, k in ((0, 31, 0), (10, 20, 64), (25, 5, 127), (16, 16, 90)):
        so, u, phi = sin_os[ti], us[ui], phis[k]
        co = math.sqrt(1 - so * so)
        ct = math.sqrt(1 - (so / ior) ** 2)
        sgt = h * co / math.sqrt(ior * ior - so * so)
        go, gt = np.arcsin(h), np.arcsin(sgt)
        f = fibre.fresnel(co * np.cos(go), ior)
        tr = u ** (2 * np.sqrt(1 - sgt * sgt) / ct)
        a = fibre.attenuations(f, tr)
        for p in (1, 2):
            x = phi - (2 * p * gt - 2 * go + p * math.pi)
            x = x - 2 * math.pi * np.floor((x + math.pi) / (2 * math.pi))
            e = np.exp(-np.abs(x) / s)
            n = e / (s * (1 + e) ** 2) / (1 - 2 / (1 + math.exp(math.pi / s)))
            direct = 0.5 * np.sum(a[:, p] * n) * (2 / len(h))
            assert table[ti, ui, k, p] == pytest.approx(direct, abs=1e-3)


def test_the_tilt_moves_the_r_highlight_toward_the_root():
    """With Offset α the R lobe's peak for a view across the fibre is at θ_i =
    −2α (toward the root, the tangent pointing to the tip): Cycles' sign."""
    f = fibre.Fibre(offset=math.radians(10), roughness=0.15)
    sin_i = np.linspace(-1, 1, 20001)
    peak = sin_i[np.argmax(fibre.lobes_m(f, sin_i, 0.0)[:, 0])]
    assert peak == pytest.approx(-math.sin(math.radians(20)), abs=0.01)  # the lobe's own skew: < 0.01
    tt = sin_i[np.argmax(fibre.lobes_m(f, sin_i, 0.0)[:, 1])]
    assert tt == pytest.approx(math.sin(math.radians(10)), abs=0.01)  # TT's tilt the other way, half
    untilted = fibre.Fibre(offset=0.0, roughness=0.15)
    assert abs(sin_i[np.argmax(fibre.lobes_m(untilted, sin_i, 0.0)[:, 0])]) < 1e-3


def test_the_tangent_spread_widens_the_lobes_as_jittered_tangents_do():
    """M with v + 4σ² against the mean over strands tilted by N(0, σ²) in θ."""
    rng = np.random.default_rng(3)
    f = fibre.Fibre(roughness=0.2, offset=0.0)
    sigma = 0.08
    theta_o = 0.3
    theta_i = np.linspace(-1.2, 0.6, 61)
    delta = rng.normal(0.0, sigma, 4000)
    jittered = np.mean(fibre.lobes_m(f, np.sin(theta_i[:, None] + delta), np.sin(theta_o + delta))[..., 0], axis=1)
    widened = fibre.lobes_m(f, np.sin(theta_i), math.sin(theta_o), sigma)[:, 0]
    assert np.max(np.abs(widened - jittered)) < 0.05 * jittered.max()
    assert np.max(np.abs(fibre.lobes_m(f, np.sin(theta_i), math.sin(theta_o))[:, 0] - jittered)) > 0.1 * jittered.max()


HARD = [
    {"roughness": 0.001},
    {"roughness": 1.0},
    {"radial_roughness": 0.001},
    {"radial_roughness": 1.0},
    {"ior": 1.0},
    {"ior": 3.0},
    {"offset": math.radians(90)},
    {"offset": math.radians(-90)},
    {"sigma_a": (0.0, 0.0, 0.0)},
    {"sigma_a": (1e6, 1e6, 1e6)},
    {"coat": 1.0},
]


@pytest.mark.parametrize("case", HARD, ids=lambda c: ",".join(f"{k}={v}" for k, v in c.items()))
def test_hard_cases_stay_finite(case):
    """Every extreme Cycles accepts: a finite, non-negative response everywhere,
    the numpy and native frames' inputs included."""
    piece = fibre_cache.slice_of(fibre.Fibre(**case))
    assert np.all(np.isfinite(piece.terms)) and np.all(piece.terms >= 0)
    assert np.all(np.isfinite(piece.albedo)) and np.all(piece.albedo >= 0)
    rng = np.random.default_rng(5)
    dirs = rng.normal(size=(3, 5000, 3))
    dirs /= np.linalg.norm(dirs, axis=-1, keepdims=True)
    dirs[0, :10] = dirs[1, :10]  # light along the view
    dirs[1, 10:20] = dirs[0, 10:20] * -1.0  # light against it
    dirs[2, 20:30] = dirs[1, 20:30]  # the tangent along the light
    y = fibre.bcsdf(piece, dirs[2], dirs[0], dirs[1], rng.uniform(0, 0.3, 5000))
    assert np.all(np.isfinite(y)) and np.all(y >= 0)
    assert np.all(np.isfinite(lighting.packed(lighting.Appearance(fibre=piece.fibre), (0, 0, 0))))


@pytest.mark.parametrize(
    "bad",
    [{"sigma_a": (np.nan, 0, 0)}, {"sigma_a": (-1, 0, 0)}, {"ior": 0.9}, {"roughness": np.nan}, {"offset": 2.0}],
)
def test_values_cycles_does_not_take_are_refused_by_name(bad):
    name = next(iter(bad))
    with pytest.raises(ValueError, match=name):
        fibre.Fibre(**bad)


def test_the_cache_keeps_a_table_on_disk_and_rebakes_a_bad_one(tmp_path):
    f = fibre.Fibre(ior=1.61, radial_roughness=0.27)
    fibre_cache._TABLES.clear()
    first = fibre_cache.table_of(f, tmp_path)
    path = tmp_path / fibre_cache.file_name(f.table_key())
    assert path.exists()
    fibre_cache._TABLES.clear()
    np.testing.assert_array_equal(fibre_cache.table_of(f, tmp_path), first)
    path.write_bytes(b"not a table")
    fibre_cache._TABLES.clear()
    np.testing.assert_array_equal(fibre_cache.table_of(f, tmp_path), first)
    assert fibre_cache._read(path) is not None  # written again, whole
