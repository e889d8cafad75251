"""hrir.vectors: the same bits as numpy's norm and min / max, on ordinary and
on hard values (zeros, denormals, huge, inf, NaN)."""

import numpy as np

from hrir import vectors


def _hard_vectors():
    rng = np.random.default_rng(3)
    v = rng.normal(size=(5000, 3)) * 10.0 ** rng.integers(-300, 300, size=(5000, 1))
    edge = np.array([[0, 0, 0], [5e-324, 0, 0], [1e308, 1e308, 0], [np.inf, 1, 0], [np.nan, 0, 1], [-0.0, -0.0, 0]])
    return np.concatenate([v, edge])


def _float32(v):
    with np.errstate(over="ignore"):  # the huge ones become inf: hard values too
        return v.astype(np.float32)


def test_lengths_are_numpys_norm_bit_for_bit():
    v = _hard_vectors()
    with np.errstate(over="ignore", invalid="ignore"):
        for a in (v, _float32(v), v.reshape(-1, 2, 3)[:, ::-1], np.diff(v, axis=0)):
            np.testing.assert_array_equal(vectors.lengths(a), np.linalg.norm(a, axis=-1))
            np.testing.assert_array_equal(vectors.lengths(a, keepdims=True), np.linalg.norm(a, axis=-1, keepdims=True))


def test_bounds_are_min_and_max_per_coordinate():
    v = _hard_vectors()
    for a in (v[:-2], v, _float32(v)):  # the last rows hold a NaN: it wins, as in min / max
        lo, hi = vectors.bounds(a)
        np.testing.assert_array_equal(lo, a.min(axis=0))
        np.testing.assert_array_equal(hi, a.max(axis=0))
        assert lo.dtype == hi.dtype == a.dtype
