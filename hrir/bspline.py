"""Uniform clamped cubic B-splines on [0, 1], fitted by least squares (NOTES §2:
T, A, B and θ are B-splines of the relative arc length t)."""

from __future__ import annotations

import numpy as np

DEGREE = 3


def knots(n_ctrl: int, degree: int = DEGREE) -> np.ndarray:
    inner = np.linspace(0.0, 1.0, n_ctrl - degree + 1)
    return np.concatenate([np.zeros(degree), inner, np.ones(degree)])


def basis(t: np.ndarray, n_ctrl: int, degree: int = DEGREE) -> np.ndarray:
    """len(t) x n_ctrl basis matrix (Cox–de Boor); rows sum to 1."""
    degree = min(degree, n_ctrl - 1)
    k = knots(n_ctrl, degree)
    t = np.clip(np.asarray(t, np.float64), 0.0, 1.0)
    # degree 0: the span containing t (the last span is closed at 1)
    span = np.clip(np.searchsorted(k, t, side="right") - 1, degree, n_ctrl - 1)
    b = np.zeros((len(t), len(k) - 1))
    b[np.arange(len(t)), span] = 1.0
    for d in range(1, degree + 1):
        nxt = np.zeros((len(t), len(k) - 1 - d))
        for i in range(len(k) - 1 - d):
            left = k[i + d] - k[i]
            right = k[i + d + 1] - k[i + 1]
            term = np.zeros(len(t))
            if left > 0:
                term += (t - k[i]) / left * b[:, i]
            if right > 0:
                term += (k[i + d + 1] - t) / right * b[:, i + 1]
            nxt[:, i] = term
        b = nxt
    return b


def fit(t: np.ndarray, values: np.ndarray, n_ctrl: int, smooth: float = 1e-6) -> np.ndarray:
    """Control points (n_ctrl x ...) of the least-squares spline through values at t,
    lightly regularized (second differences) so that sparse data stays well posed."""
    n_ctrl = max(2, min(n_ctrl, len(t)))
    m = basis(t, n_ctrl)
    values = np.asarray(values, np.float64)
    flat = values.reshape(len(t), -1)
    d2 = np.diff(np.eye(n_ctrl), 2, axis=0) if n_ctrl > 2 else np.zeros((0, n_ctrl))
    lhs = np.vstack([m, np.sqrt(smooth) * d2])
    rhs = np.vstack([flat, np.zeros((len(d2), flat.shape[1]))])
    ctrl, *_ = np.linalg.lstsq(lhs, rhs, rcond=None)
    return ctrl.reshape((n_ctrl, *values.shape[1:]))


def evaluate(ctrl: np.ndarray, t) -> np.ndarray:
    return basis(np.atleast_1d(t), len(ctrl)) @ ctrl.reshape(len(ctrl), -1)
