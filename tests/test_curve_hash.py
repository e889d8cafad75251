"""hrir.curve_hash: the per-curve "Random" of Cycles (`hash_uint2_to_float(i, 0)`),
against a scalar re-implementation written here from Bob Jenkins' lookup3
(burtleburtle.net/bob/c/lookup3.c: `hashword` of two words, i.e. `final` after the
seed 0xdeadbeef + (length << 2) + initval) in plain Python integers, and
`uint_to_float_incl` by rounding to an IEEE single with `struct`."""

import struct

import numpy as np
import pytest

from hrir import curve_hash

MASK = 0xFFFFFFFF


def _rot(x, k):
    return ((x << k) | (x >> (32 - k))) & MASK


def _lookup3_two_words(k0, k1, initval=0):
    """lookup3 `hashword(k, 2, initval)`: a, b get the two words, then `final`; returns c."""
    a = b = c = (0xDEADBEEF + (2 << 2) + initval) & MASK
    a = (a + k0) & MASK
    b = (b + k1) & MASK
    c ^= b
    c = (c - _rot(b, 14)) & MASK
    a ^= c
    a = (a - _rot(c, 11)) & MASK
    b ^= a
    b = (b - _rot(a, 25)) & MASK
    c ^= b
    c = (c - _rot(b, 16)) & MASK
    a ^= c
    a = (a - _rot(c, 4)) & MASK
    b ^= a
    b = (b - _rot(a, 14)) & MASK
    c ^= b
    c = (c - _rot(b, 24)) & MASK
    return c


def _as_single(x: float) -> float:
    return struct.unpack("<f", struct.pack("<f", x))[0]


def _reference(index: int) -> float:
    """Cycles: hash_uint2(kx, ky) seeds with 0xdeadbeef + (2 << 2) + 13, which is
    lookup3's two-word seed with initval 13; then (float)c * (1.0f / (float)0xFFFFFFFFu)."""
    c = _lookup3_two_words(index & MASK, 0, initval=13)
    scale = _as_single(1.0 / _as_single(float(MASK)))  # (float)0xFFFFFFFF = 2^32, 1/that exact
    return _as_single(_as_single(float(c)) * scale)


# A few values pinned as literals (from the scalar reference above), so a change in
# either the module or the reference shows.
PINNED = {0: 0.8603127598762512, 1: 0.29501262307167053, 2: 0.2331811934709549, 5: 0.5177740454673767}


def test_matches_the_scalar_reference_bit_for_bit():
    idx = np.concatenate([np.arange(2000), [2**20, 2**31 - 1, 123456789]])
    got = curve_hash.curve_random(idx)
    want = np.array([_reference(int(i)) for i in idx])
    assert got.dtype == np.float64 and got.shape == idx.shape
    np.testing.assert_array_equal(got, want)


def test_pinned_values():
    for i, v in PINNED.items():
        assert _reference(i) == v
        assert float(curve_hash.curve_random(i)) == v


def test_the_raw_hash_and_the_seed():
    # the uint32 hash itself, before the float mapping
    for i in (0, 1, 7, 99999, MASK):
        assert int(curve_hash.hash_uint2(i, 0)) == _lookup3_two_words(i, 0, 13)
    assert int(curve_hash.hash_uint2(3, 4)) == _lookup3_two_words(3, 4, 13)


def test_range_deterministic_distinct():
    idx = np.arange(100_000)
    a = curve_hash.curve_random(idx)
    assert np.all((a >= 0.0) & (a <= 1.0))
    np.testing.assert_array_equal(a, curve_hash.curve_random(idx))
    assert len(np.unique(a[:1000])) == 1000  # no two of the first thousand strands alike
    assert 0.49 < a.mean() < 0.51  # uniform-ish


def test_shapes_dtypes_and_wrapping():
    assert curve_hash.curve_random(np.arange(6, dtype=np.int16).reshape(2, 3)).shape == (2, 3)
    assert curve_hash.curve_random(3).shape == ()
    # a negative int becomes the uint32 of the same bits, as C's int -> uint does
    assert curve_hash.curve_random(-1) == curve_hash.curve_random(np.uint32(MASK)) == _reference(MASK)
    np.testing.assert_array_equal(
        curve_hash.curve_random(np.arange(10, dtype=np.uint64)), curve_hash.curve_random(np.arange(10))
    )
    with pytest.raises(TypeError):
        curve_hash.curve_random(np.array([0.5]))


def test_uint_to_float_incl_ends():
    # both ends of [0, 1] are reached: 0 -> 0, and every c >= 2^32 - 128 rounds to 2^32 -> 1
    np.testing.assert_array_equal(curve_hash.uint_to_float_incl([0, MASK, MASK - 127]), [0, 1, 1])
    assert curve_hash.uint_to_float_incl(MASK - 128) < 1.0
