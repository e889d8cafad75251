"""Index and batched look-ups: exact nearest equals brute force, blending is smooth."""

import math

import numpy as np
import pytest

from hrir import db


def brute_nearest(features, weights, queries):
    f = features.astype(np.float64) * weights.astype(np.float64)
    q = queries.astype(np.float64) * weights.astype(np.float64)
    d = ((q[:, None, :] - f[None, :, :]) ** 2).sum(axis=2)
    return d.argmin(axis=1), d


@pytest.fixture(scope="module")
def mid_db():
    return db.build(db.DBParams(samples=500, view_bins=8, light_bins=8, pixels=8, grid=8))


def random_queries(d, n, seed=0):
    rng = np.random.default_rng(seed)
    top = d.features()[:, 0].max()
    return np.column_stack([rng.uniform(0, top * 1.2, n), rng.random(n), rng.random(n)]).astype(np.float32)


def test_nearest_equals_brute_force(mid_db):
    q = random_queries(mid_db, 5000)
    q[:50] = mid_db.features()[:50]  # exact hits
    got = mid_db.nearest(q)
    best, d = brute_nearest(mid_db.features(), mid_db.feature_weights(), q)
    rows = np.arange(len(q))
    # identical, or a tie in distance (then the lower index, as documented)
    assert np.all((got == best) | np.isclose(d[rows, got], d[rows, best], rtol=1e-12, atol=0))
    assert np.array_equal(got[:50], np.arange(50)) or np.all(d[rows[:50], got[:50]] == 0)


def test_coincident_samples_break_ties_to_the_lower_index():
    d = db.build(db.DBParams(samples=64, max_strands=0, pixels=2, grid=2, view_bins=1, light_bins=1))
    assert (d.features() == d.features()[0]).all()  # every sample empty: all tied
    assert (d.nearest(np.zeros((10, 3), np.float32)) == 0).all()


def test_nearest_mode_returns_the_stored_record(mid_db):
    p = mid_db.params
    rec = mid_db.records()
    q = mid_db.features()[[3, 17, 250]]
    bv, bl = np.array([0, 5, 7]), np.array([7, 2, 0])
    phi_v = 2 * np.pi * bv / p.view_bins + np.array([0.01, -0.01, 4 * np.pi])
    phi_l = 2 * np.pi * bl / p.light_bins - np.array([2 * np.pi, 0.0, -0.02])
    e, a = mid_db.lookup(q, phi_v, phi_l, mode="nearest")
    idx = mid_db.nearest(q)
    for k in range(3):
        assert np.array_equal(e[k], rec[idx[k], bv[k], bl[k], 0])
        assert np.array_equal(a[k], rec[idx[k], bv[k], bl[k], 1])


def test_blend_interpolates_between_angle_bins(mid_db):
    p = mid_db.params
    rec = mid_db.records()
    q = mid_db.features()[[9]]
    step = 2 * math.pi / p.view_bins
    e, a = mid_db.lookup(q, 2.25 * step, 0.0, mode="blend")
    expect = 0.75 * rec[9, 2, 0] + 0.25 * rec[9, 3, 0]
    # the exact sample dominates the inverse-square weights
    np.testing.assert_allclose(e[0], expect[0], atol=1e-4)
    np.testing.assert_allclose(a[0], expect[1], atol=1e-4)


def test_blend_is_continuous(mid_db):
    """A small change of any input gives a small change of the record."""
    q = random_queries(mid_db, 200, seed=1)
    phi = np.linspace(0, 2 * np.pi, 200, dtype=np.float32)
    e0, a0 = mid_db.lookup(q, phi, phi[::-1])
    e1, a1 = mid_db.lookup(q, phi + 1e-4, phi[::-1] - 1e-4)
    assert np.abs(e1 - e0).max() < 1e-2 and np.abs(a1 - a0).max() < 1e-2
    # across the 2 pi seam
    e2, a2 = mid_db.lookup(q[:1], 2 * np.pi - 1e-5, 0.3)
    e3, a3 = mid_db.lookup(q[:1], 1e-5, 0.3)
    assert np.abs(e2 - e3).max() < 1e-3 and np.abs(a2 - a3).max() < 1e-3


def test_threaded_lookup_equals_single_thread(mid_db):
    q = random_queries(mid_db, 20000, seed=2)
    phi = np.random.default_rng(3).uniform(-20, 20, (2, len(q))).astype(np.float32)
    one = mid_db.lookup(q, phi[0], phi[1], threads=1)
    two = mid_db.lookup(q, phi[0], phi[1], threads=2)
    assert np.array_equal(one[0], two[0]) and np.array_equal(one[1], two[1])
    assert np.isfinite(one[0]).all() and ((one[1] >= 0) & (one[1] <= 1)).all()


@pytest.mark.parametrize(
    ("tau", "phi_v", "message"),
    [
        ([[np.nan, 0.5, 0.5]], 0.0, "NaN"),
        ([[0.1, np.inf, 0.5]], 0.0, "NaN or Inf"),
        ([[0.1, 0.5, 0.5]], np.nan, "phi_v"),
        ([[0.1, 0.5]], 0.0, "n x 3"),
    ],
)
def test_bad_queries_are_refused(mid_db, tau, phi_v, message):
    with pytest.raises(ValueError, match=message):
        mid_db.lookup(tau, phi_v, 0.0)


def test_binding_checks_dtypes_shapes_and_contiguity(mid_db):
    native = mid_db._native
    tau = np.zeros((4, 3), np.float32)
    out = np.zeros(4, np.int64)
    with pytest.raises(ValueError, match="float32"):
        native.nearest(tau.astype(np.float64), out)
    with pytest.raises(ValueError, match="axis 0"):
        native.nearest(tau, np.zeros(3, np.int64))
    with pytest.raises(ValueError, match="contiguous"):
        native.nearest(np.zeros((4, 6), np.float32)[:, ::2], out)
    with pytest.raises(ValueError, match="writable"):
        ro = np.zeros(4, np.int64)
        ro.flags.writeable = False
        native.nearest(tau, ro)
    e = np.zeros((4, 8), np.float32)
    with pytest.raises(ValueError, match="look-up mode"):
        native.lookup(tau, np.zeros(4, np.float32), np.zeros(4, np.float32), e, e.copy(), 9)
    with pytest.raises(ValueError, match="mode"):
        mid_db.lookup(tau, 0.0, 0.0, mode="fast")


def test_empty_batch(mid_db):
    e, a = mid_db.lookup(np.zeros((0, 3), np.float32), np.zeros(0), np.zeros(0))
    assert e.shape == (0, mid_db.params.pixels) and a.shape == e.shape


def test_neighbours_then_blend_is_the_blend_lookup(mid_db):
    q = random_queries(mid_db, 9000, seed=4)
    phi = np.random.default_rng(5).uniform(-7, 7, (2, len(q))).astype(np.float32)
    ids, weights = mid_db.neighbours(q)
    assert ids.shape == (len(q), 4) and (ids >= 0).all()
    np.testing.assert_allclose(weights.sum(1), 1.0, rtol=1e-12)
    for threads in (1, 2):
        e, a = mid_db.blend(ids, weights, phi[0], phi[1], threads=threads)
        want = mid_db.lookup(q, phi[0], phi[1], "blend")
        assert np.array_equal(e, want[0]) and np.array_equal(a, want[1])  # bit for bit


def test_few_samples_leave_unused_neighbour_slots():
    tiny = db.build(db.DBParams(samples=2, view_bins=2, light_bins=2, pixels=4, grid=4))
    ids, weights = tiny.neighbours(np.array([[0.1, 0.5, 0.5]], np.float32))
    assert ids[0, 2:].tolist() == [-1, -1] and weights[0, 2:].tolist() == [0.0, 0.0]
    e, a = tiny.blend(ids, weights, 0.3, 1.0)
    want = tiny.lookup([[0.1, 0.5, 0.5]], 0.3, 1.0)
    assert np.array_equal(e, want[0]) and np.array_equal(a, want[1])


@pytest.mark.parametrize(
    ("ids", "weights", "message"),
    [
        ([[500, 0, 0, 0]], [[1, 0, 0, 0]], "not a sample"),
        ([[-2, 0, 0, 0]], [[1, 0, 0, 0]], "not a sample"),
        ([[0, -1, 3, 0]], [[1, 0, 0, 0]], "not a sample"),
        ([[0, -1, -1, -1]], [[0.5, 0.5, 0, 0]], "not a sample"),
        ([[-1, -1, -1, -1]], [[0, 0, 0, 0]], "no neighbour"),
        ([[0, 1, 2, 3]], [[np.nan, 0, 0, 0]], "weight 0"),
        ([[0, 1, 2, 3]], [[2.0, 0, 0, 0]], "weight 0"),
    ],
)
def test_blend_refuses_neighbours_that_are_not_the_dbs(mid_db, ids, weights, message):
    with pytest.raises(ValueError, match=message):
        mid_db.blend(np.array(ids), np.array(weights, float), 0.0, 0.0)
