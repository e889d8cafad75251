"""Argument checks shared by the hrir entry points: a bad setting is refused by
name, before numpy turns it into a TypeError, a ZeroDivisionError or a silent
NaN deep in a stage."""

from __future__ import annotations

import math
import numbers

import numpy as np


def whole(name: str, value, lo: int | None = None, hi: int | None = None) -> int:
    """`value` as an int if it is a whole number (not a bool, not 2.5) within [lo, hi]."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        if isinstance(value, numbers.Real) and math.isfinite(value) and float(value).is_integer():
            raise ValueError(f"{name} = {value!r} must be a whole number (an int, not a float)")
        raise ValueError(f"{name} = {value!r} must be a whole number")
    value = int(value)
    if (lo is not None and value < lo) or (hi is not None and value > hi):
        raise ValueError(f"{name} = {value} is outside [{lo}, {hi if hi is not None else '∞'}]")
    return value


def real(name: str, value, lo: float | None = None, hi: float | None = None, *, open_lo: bool = False) -> float:
    """`value` as a finite float within [lo, hi] (or (lo, hi] with `open_lo`)."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not math.isfinite(value):
        raise ValueError(f"{name} = {value!r} must be a finite number")
    value = float(value)
    below = lo is not None and (value <= lo if open_lo else value < lo)
    if below or (hi is not None and value > hi):
        left = "(" if open_lo else "["
        raise ValueError(f"{name} = {value} is outside {left}{lo}, {hi if hi is not None else '∞'}]")
    return value


def vector3(name: str, v) -> np.ndarray:
    """Three finite numbers as a float64 vector, or a ValueError naming `name`."""
    try:
        v = np.asarray(v, np.float64).reshape(3)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be three numbers, not {v!r}") from None
    if not np.isfinite(v).all():
        raise ValueError(f"{name} {tuple(v)} is not finite")
    return v


def unit(v) -> np.ndarray:
    """A usable direction scaled to length 1."""
    v = np.asarray(v, np.float64)
    n = np.linalg.norm(v)
    if not np.isfinite(n) or n == 0.0:
        raise ValueError(f"{tuple(v)} is not a usable direction")
    return v / n
