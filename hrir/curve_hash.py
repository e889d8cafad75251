"""The per-curve "Random" value Cycles gives a hair Curves object (numpy only).

When a Principled Hair BSDF's Random socket is unlinked, Cycles reads the curve
attribute `ATTR_STD_CURVE_RANDOM` instead (blender/cycles `src/kernel/svm/closure.h`,
the `CLOSURE_BSDF_HAIR_CHIANG_ID` / `_HUANG_ID` case: `find_attribute(kg, sd,
attr_random)`, the socket's value only when the attribute is absent). Blender's sync
fills that attribute with one value a curve, from nothing but the curve's index:
blender/blender `intern/cycles/blender/curves.cpp`, `export_hair_curves`:

    attr_random[i] = hash_uint2_to_float(i, 0);   /* i = 0 .. curves - 1 */

(the legacy particle path, `ExportCurveSegments` in the same file, does the same with
its running curve count). `hash_uint2_to_float` is blender/cycles `src/util/hash.h`
(`intern/cycles/util/hash.h` in blender/blender): `hash_uint2(kx, ky)`, Bob Jenkins'
lookup3 with `a = b = c = 0xdeadbeef + (2 << 2) + 13`, `b += ky`, `a += kx`, then the
`final(a, b, c)` mix, returning `c`; and `uint_to_float_incl(c)`, which is
`(float)c * (1.0f / (float)0xFFFFFFFFu)` in single precision: `(float)0xFFFFFFFFu` rounds
to 2³², so the value is `float32(c) · 2⁻³²`, in [0, 1] with 1 reached (c ≥ 2³² − 128).

Here the same on uint32 arrays, vectorised; the result is that float32 value as
float64 (exact), so it is bit for bit what Cycles shades with. Strand order matters:
the index is the curve's index in the Curves data-block, as `Curves.curves` lists them.
"""

import numpy as np

_INIT = np.uint32((0xDEADBEEF + (2 << 2) + 13) & 0xFFFFFFFF)  # hash_uint2's seed: 0xdeadbf04
_TO_UNIT = np.float32(1.0) / np.float32(0xFFFFFFFF)  # (float)0xFFFFFFFFu == 2^32: exactly 2^-32


def _rot(x: np.ndarray, k: int) -> np.ndarray:
    return (x << np.uint32(k)) | (x >> np.uint32(32 - k))


def hash_uint2(kx, ky) -> np.ndarray:
    """Cycles' `hash_uint2(kx, ky)` (lookup3 `final`) on uint32 arrays; broadcasts."""
    kx = np.asarray(kx, np.uint32)
    ky = np.asarray(ky, np.uint32)
    shape = np.broadcast_shapes(kx.shape, ky.shape)
    a = np.full(shape, _INIT, np.uint32) + kx
    b = np.full(shape, _INIT, np.uint32) + ky
    c = np.full(shape, _INIT, np.uint32)
    with np.errstate(over="ignore"):
        c ^= b
        c -= _rot(b, 14)
        a ^= c
        a -= _rot(c, 11)
        b ^= a
        b -= _rot(a, 25)
        c ^= b
        c -= _rot(b, 16)
        a ^= c
        a -= _rot(c, 4)
        b ^= a
        b -= _rot(a, 14)
        c ^= b
        c -= _rot(b, 24)
    return c


def uint_to_float_incl(n) -> np.ndarray:
    """Cycles' `uint_to_float_incl`: [0, 2³² − 1] → [0, 1] in float32, returned as float64."""
    n = np.asarray(n, np.uint32)
    return (n.astype(np.float32) * _TO_UNIT).astype(np.float64)


def curve_random(curve_indices) -> np.ndarray:
    """The "Random" Cycles gives each curve: `hash_uint2_to_float(index, 0)`.

    `curve_indices`: integers (any integer dtype, any shape, or a Python int); negative
    ones wrap to uint32 as C's `int` → `uint` conversion does. Returns float64 in
    [0, 1] of the same shape. `curve_random(np.arange(len(curves.curves)))` is the
    attribute of a whole Curves object."""
    idx = np.asarray(curve_indices)
    if idx.dtype.kind not in "iub":
        raise TypeError(f"curve indices must be integers, not {idx.dtype}")
    wide = idx.astype(np.uint64) if idx.dtype.kind == "u" else idx.astype(np.int64)
    kx = (wide & wide.dtype.type(0xFFFFFFFF)).astype(np.uint32)
    return uint_to_float_incl(hash_uint2(kx, np.uint32(0)))
