"""Self-shadow maps (NOTES §7.4, eq. 12) from the α-maps of the layers outside.

Layer k's shadow at a texel uses the α of every layer m > k (farther out) at
the same texel of their planes, which the atlas stacks one above the other
(hrir.shells.hsv_texels):
- "sum", the paper's form: s_k = clamp(1 − k_shadow Σ_{m>k} α_m, 0, 1);
- "product" [choice]: s_k = Π_{m>k} (1 − k_shadow α_m), each factor clamped
  to [0, 1], which never needs the outer clamp.
"""

from __future__ import annotations

import numpy as np

FORMS = ("sum", "product")


def by_layer(atlas: np.ndarray, layers: int) -> np.ndarray:
    """An atlas (H x W) as its L layer planes, L x H/L x W (a view, no copy)."""
    h, w = atlas.shape
    return atlas.reshape(layers, h // layers, w)


def self_shadow(alpha: np.ndarray, layers: int, k_shadow: float, form: str = "sum") -> np.ndarray:
    """The shadow map (H x W, in [0, 1]) of an α atlas, eq. 12 in the given form."""
    if form not in FORMS:
        raise ValueError(f"shadow form {form!r} is not one of {FORMS}")
    if not (np.isfinite(k_shadow) and k_shadow >= 0):
        raise ValueError(f"k_shadow = {k_shadow} must be a finite value >= 0")
    a = by_layer(alpha, layers)
    out = np.empty(alpha.shape, np.float32)
    o = by_layer(out, layers)
    # from the outermost layer inward, carrying the sum (or product) of the layers outside
    o[-1] = 1.0
    layer = np.clip(a[-1], 0.0, 1.0)
    if form == "sum":
        carried = layer.copy()
        for k in range(layers - 2, -1, -1):
            np.multiply(carried, -k_shadow, out=o[k])
            o[k] += 1.0
            np.maximum(o[k], 0.0, out=o[k])  # the sum is ≥ 0, so only the lower clamp can act
            if k:
                np.clip(a[k], 0.0, 1.0, out=layer)
                carried += layer
    else:
        carried = np.clip(1.0 - k_shadow * layer, 0.0, 1.0)
        for k in range(layers - 2, -1, -1):
            o[k] = carried
            if k:
                np.clip(a[k], 0.0, 1.0, out=layer)
                layer *= -k_shadow
                layer += 1.0
                np.clip(layer, 0.0, 1.0, out=layer)
                carried *= layer
    return out
