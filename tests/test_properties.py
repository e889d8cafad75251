"""Property-based tests (hypothesis) over the hrir stages and the native binding,
with the hard cases of NOTES: zero and saturated density, grazing and parallel
view/light/tangent, one-strand and coincident-strand clusters,
1e-4 and 1e4 scene scales, κ = 0 and κ huge, every fibre Cycles accepts.

Assertions: finite outputs, values inside their physical range ([0, 1] for α,
shadow and transmittance), continuity (a small input change gives a small
output change), float32 against float64 to a stated tolerance."""

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from hrir import cluster, composite, fibre, groom, lighting, satf, shadow, shells, tracer
from hrir import db as hrir_db
from hrir.scene import Camera, Light

FAST = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
SLOW = settings(
    max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large]
)

finite = st.floats(-1e3, 1e3, allow_nan=False, allow_infinity=False)
vec = st.tuples(finite, finite, finite).filter(lambda v: np.linalg.norm(v) > 1e-6)


def unit(v):
    v = np.asarray(v, np.float64)
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def near(v, which):
    """v, or v pushed to a hard case: parallel, antiparallel, or perpendicular to `which`."""
    return st.sampled_from(["free", "parallel", "anti", "perpendicular"]).map(
        lambda case: {
            "free": v,
            "parallel": which,
            "anti": -which,
            "perpendicular": unit(np.cross(which, [0.3, 0.7, 0.1])),
        }[case]
    )


# --- lighting (eq. 8 and 13, the fibre of hrir/fibre.py) ------------------------------

fibres = st.builds(
    fibre.Fibre,
    sigma_a=st.tuples(*[st.one_of(st.just(0.0), st.floats(0, 50), st.just(1e6))] * 3),
    roughness=st.one_of(st.just(0.001), st.just(1.0), st.floats(0.001, 1.0)),
    radial_roughness=st.one_of(st.just(0.001), st.just(1.0), st.floats(0.001, 1.0)),
    coat=st.floats(0, 1),
    ior=st.one_of(st.just(1.0), st.just(3.0), st.floats(1.0, 3.0)),
    offset=st.floats(-1.5707, 1.5707),
)


@SLOW
@given(t=vec, l=vec, v=vec, fib=fibres, spread=st.floats(0.0, 3.0), data=st.data())
def test_lighting_is_finite_and_non_negative(t, l, v, fib, spread, data):
    """Every fibre Cycles accepts, parallel and antiparallel directions, any spread."""
    t = unit(t)
    l = data.draw(near(unit(l), t))
    v = data.draw(near(unit(v), t))
    y = lighting.colour(t, l, v, (1.0, 1.0, 1.0), lighting.Appearance(fibre=fib), spread)
    assert np.isfinite(y).all() and (y >= 0).all()


@FAST
@given(t=vec, l=vec, v=vec, d=st.tuples(finite, finite, finite))
def test_lighting_is_continuous(t, l, v, d):
    """Away from the tangent (where φ is undefined), a small turn of a direction moves S̄ a little."""
    t, l, v = unit(t), unit(l), unit(v)
    if min(abs(1 - abs(t @ l)), abs(1 - abs(t @ v))) < 1e-3:
        return
    step = 1e-7 * unit(np.add(d, 1e-3))
    a = lighting.colour(t, l, v, (1, 1, 1))
    b = lighting.colour(unit(t + step), unit(l - step), v, (1, 1, 1))
    assert np.abs(a - b).max() < 1e-3 * max(1.0, a.max())


@FAST
@given(t=vec, l=vec, v=vec)
def test_lighting_in_float32_agrees_with_float64(t, l, v):
    args = [unit(x) for x in (t, l, v)]
    a = lighting.colour(*args, (1, 1, 1))
    b = lighting.colour(*(x.astype(np.float32) for x in args), (1, 1, 1))
    assert np.abs(a - b).max() <= 1e-4 * max(1.0, a.max())


# --- self-shadow (eq. 12) -----------------------------------------------------------


@FAST
@given(
    alpha=hnp.arrays(np.float32, (3 * 2, 5), elements=st.floats(-1, 2, width=32, allow_subnormal=False)),
    k=st.one_of(st.just(0.0), st.floats(0, 1e3)),
)
def test_self_shadow_stays_in_zero_one_and_the_product_never_darker(alpha, k):
    s = shadow.self_shadow(alpha, 3, k, "sum")
    p = shadow.self_shadow(alpha, 3, k, "product")
    for m in (s, p):
        assert np.isfinite(m).all() and (m >= 0).all() and (m <= 1).all()
    assert (p >= s - 1e-6).all()
    np.testing.assert_array_equal(shadow.by_layer(s, 3)[-1], 1.0)  # nothing outside the outermost


@FAST
@given(
    alpha=hnp.arrays(np.float32, (2 * 2, 3), elements=st.floats(0, 1, width=32, allow_subnormal=False)),
    k=st.floats(0, 5),
)
def test_self_shadow_is_monotone_in_the_outer_opacity(alpha, k):
    more = alpha.copy()
    shadow.by_layer(more, 2)[1] = np.minimum(1.0, shadow.by_layer(more, 2)[1] + 0.1)
    for form in ("sum", "product"):
        assert (shadow.self_shadow(more, 2, k, form) <= shadow.self_shadow(alpha, 2, k, form) + 1e-6).all()


# --- DB tracer and look-ups (eq. 5, §6) ----------------------------------------------


@pytest.fixture(scope="module")
def tiny_db():
    return hrir_db.build(hrir_db.DBParams(samples=60, view_bins=6, light_bins=6, pixels=8, grid=8))


@FAST
@given(
    density=hnp.arrays(
        np.float64, (8, 8), elements=st.one_of(st.just(0.0), st.just(1e6), st.floats(0, 50, allow_nan=False))
    ),
    phi_v=st.one_of(st.sampled_from([0.0, np.pi / 2, np.pi, 1.5 * np.pi]), st.floats(-100, 100)),
    phi_l=st.floats(-100, 100),
)
def test_traced_records_are_finite_and_alpha_in_zero_one(density, phi_v, phi_l):
    """Zero, flat, saturated density and rays exactly along a grid axis."""
    p = hrir_db.DBParams(samples=4, view_bins=4, light_bins=4, pixels=8, grid=8)
    e, a = hrir_db.trace(p, density, 0.05, phi_v, phi_l)
    assert np.isfinite(e).all() and np.isfinite(a).all()
    assert (a >= 0).all() and (a <= 1 + 1e-6).all() and (e >= -1e-6).all()
    tau = hrir_db.features_of(density)
    assert np.isfinite(tau).all() and 0 <= tau[1] <= 1 and 0 <= tau[2] <= 1


@FAST
@given(
    tau=hnp.arrays(np.float64, (7, 3), elements=st.floats(-1e30, 1e30)),
    phi=hnp.arrays(np.float64, (2, 7), elements=st.floats(-1e20, 1e20)),
)
def test_lookups_of_any_finite_query_are_finite(tiny_db, tau, phi):
    for mode in ("nearest", "blend"):
        e, a = tiny_db.lookup(tau, phi[0], phi[1], mode)
        assert np.isfinite(e).all() and np.isfinite(a).all() and (a >= 0).all() and (a <= 1).all()


@FAST
@given(
    tau=hnp.arrays(np.float32, (1, 3), elements=st.floats(0, 1, width=32)), phi=st.floats(0, 6.28), d=st.floats(-1, 1)
)
def test_blended_lookups_are_continuous_in_the_angles(tiny_db, tau, phi, d):
    a = tiny_db.lookup(tau, phi, phi)
    b = tiny_db.lookup(tau, phi + 1e-5 * d, phi - 1e-5 * d)
    assert np.abs(a[0] - b[0]).max() < 1e-3 and np.abs(a[1] - b[1]).max() < 1e-3


@FAST
@given(bad=st.sampled_from([np.nan, np.inf, -np.inf]), where=st.integers(0, 2))
def test_the_binding_refuses_non_finite_queries(tiny_db, bad, where):
    tau = np.full((2, 3), 0.5, np.float32)
    tau[1, where] = bad
    with pytest.raises(ValueError):
        tiny_db.lookup(tau, 0.0, 0.0)
    with pytest.raises(ValueError):
        tiny_db.neighbours(tau)


def test_sector_tau_in_float32_agrees_with_float64(small_params):
    """Separable τ sums from float32 strand positions against float64: 1e-5 relative."""
    for index in range(8):
        centres, widths = tracer.sample_strands(small_params, index)
        sector = np.zeros(len(widths), int)
        a = shells.features_from_strands(small_params.grid, centres[:, 0], centres[:, 1], widths, sector, 1)
        b = shells.features_from_strands(
            small_params.grid, *(x.astype(np.float32) for x in (centres[:, 0], centres[:, 1], widths)), sector, 1
        )
        np.testing.assert_allclose(a, b, rtol=1e-5, atol=1e-7)


# --- clusters, shells, maps, compositing --------------------------------------------


@st.composite
def grooms(draw):
    """Small grooms: random walks, possibly coincident strands, at a scale of 1e-4 to 1e4."""
    scale = draw(st.sampled_from([1e-4, 1.0, 1e4]))
    count = draw(st.integers(1, 12))
    points = draw(st.integers(2, 10))
    seed = draw(st.integers(0, 2**16))
    rng = np.random.default_rng(seed)
    base = np.cumsum(rng.normal(size=(count, points, 3)) + np.array([0, 0, 1.0]), axis=1)
    if draw(st.booleans()):
        base[:] = base[0]  # all coincident
    return groom.from_strands(list(base * scale)), scale


@SLOW
@given(g=grooms(), layers=st.integers(1, 4), sectors=st.integers(3, 8))
def test_clusters_and_shells_of_any_small_groom_are_finite(g, layers, sectors):
    gr, scale = g
    fit = cluster.build(gr, clusters=max(1, gr.strand_count // 3))
    out = shells.build(fit, layers=layers, sections=6, sectors=sectors)
    for name in ("positions", "tangents", "normals", "uv", "tau"):
        assert np.isfinite(getattr(out, name)).all(), name
    assert (out.tau[..., 0] >= 0).all() and (out.tau[..., 1:] >= 0).all() and (out.tau[..., 1:] <= 1).all()
    np.testing.assert_allclose(np.linalg.norm(out.tangents, axis=-1), 1, atol=1e-4)
    assert np.abs(out.positions).max() < 1e3 * scale * 100  # nothing thrown far away


@SLOW
@given(g=grooms(), kappa=st.sampled_from([0.0, 0.05, 1e12]), form=st.sampled_from(["sum", "product"]))
def test_maps_and_the_compositor_stay_in_range(tiny_db, g, kappa, form):
    gr, scale = g
    out = shells.build(cluster.build(gr, clusters=1), layers=2, sections=5, sectors=4)
    lo, hi = gr.bounds()
    centre = (lo + hi) / 2
    size = float(np.linalg.norm(hi - lo)) or scale
    camera = Camera.look_at(centre + np.array([0, -3 * size, 0.5 * size]), centre, width=24, height=24)
    lights = [
        Light("SUN", direction=[0.3, 0.4, -1.0]),
        Light("POINT", position=centre + np.array([size, 0, 0]), strength=10.0),
    ]
    maps = satf.maps(out, tiny_db, camera, lights, kappa=kappa, shadow_form=form)
    for m in (maps.alpha, maps.shadow, *maps.reflectance):
        assert np.isfinite(m).all() and (m >= 0).all()
    assert (maps.alpha <= 1).all() and (maps.shadow <= 1).all()
    image = composite.render(out, maps, camera, lights)
    assert np.isfinite(image).all() and (image[..., 3] >= 0).all() and (image[..., 3] <= 1 + 1e-6).all()
    # the native frame is the numpy path's arithmetic (float32 fragments)
    slow = composite.render(out, maps, camera, lights, native=False)
    np.testing.assert_allclose(image, slow, atol=1e-5 * max(1.0, float(np.abs(slow).max())))


@FAST
@given(
    a=hnp.arrays(np.float64, (4, 3), elements=st.floats(0, 1)),
    b=hnp.arrays(np.float64, (4, 3), elements=st.floats(0, 1)),
    ang=hnp.arrays(np.float64, (2, 4, 2), elements=st.floats(-50, 50)),
)
def test_the_uniformity_distance_is_finite_symmetric_and_wraps(a, b, ang):
    w = np.array([1.0, 2.0, 3.0])
    d = satf.uniformity(a, b, ang[0], ang[1], w)
    assert np.isfinite(d).all() and (d >= 0).all()
    np.testing.assert_allclose(d, satf.uniformity(b, a, ang[1], ang[0], w), atol=1e-12)
    np.testing.assert_allclose(d, satf.uniformity(a, b, ang[0] + 2 * np.pi, ang[1], w), atol=1e-9)


# --- groom readers on arbitrary bytes ----------------------------------------------


@FAST
@given(data=st.binary(max_size=600), suffix=st.sampled_from([".hair", ".tfx"]))
def test_groom_readers_on_any_bytes_give_a_groom_or_a_groom_error(tmp_path_factory, data, suffix):
    path = tmp_path_factory.mktemp("fuzz") / f"x{suffix}"
    path.write_bytes(data)
    try:
        g = groom.load(path)
    except groom.GroomError:
        return
    assert np.isfinite(g.points).all() and g.offsets[-1] == len(g.points)
