"""The cubic spline through a path's points that the dense checks compare against.

SciPy's ``CubicSpline`` (not-a-knot ends) computed with NumPy only: ``scipy.interpolate``
takes about 0.7 s to import, most of ``redundant-mbd verify``'s start-up, for one tridiagonal
solve. ``tests/test_spline.py`` checks the values against SciPy's.
"""

from __future__ import annotations

import numpy as np


def not_a_knot_spline(x: np.ndarray, y: np.ndarray, x_new: np.ndarray) -> np.ndarray:
    """Values at ``x_new`` of the C2 cubic spline through ``(x[i], y[i])`` whose third derivative
    is continuous at ``x[1]`` and ``x[-2]`` (SciPy's default ``bc_type="not-a-knot"``; with three
    points the parabola, with two the line).

    Args:
        x: Strictly increasing knots, shape (n,), n >= 2.
        y: Values, shape (n, ...) (each trailing column is interpolated on its own).
        x_new: Where to evaluate, any shape; outside ``[x[0], x[-1]]`` the end pieces extrapolate.

    Returns:
        Shape ``x_new.shape + y.shape[1:]``.
    """
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    x_new = np.asarray(x_new, dtype=float)
    n = x.shape[0]
    if x.ndim != 1 or n < 2 or y.shape[0] != n:
        raise ValueError(f"need n >= 2 knots and as many values, got x {x.shape}, y {y.shape}")
    dx = np.diff(x)
    if np.any(dx <= 0.0):
        raise ValueError("the knots must be strictly increasing")
    flat = y.reshape(n, -1)
    slope = np.diff(flat, axis=0) / dx[:, None]
    if n == 2:
        m = np.vstack([slope[0], slope[0]])
    elif n == 3:  # the parabola through the three points
        m = np.empty_like(flat)
        curvature = (slope[1] - slope[0]) / (x[2] - x[0])
        m[0] = slope[0] - curvature * dx[0]
        m[1] = slope[0] + curvature * dx[0]
        m[2] = slope[1] + curvature * dx[1]
    else:
        m = _knot_slopes(x, dx, slope)
    # Each piece in powers of (x - x_i), as SciPy builds it.
    t = (m[:-1] + m[1:] - 2.0 * slope) / dx[:, None]
    c3 = t / dx[:, None]
    c2 = (slope - m[:-1]) / dx[:, None] - t
    piece = np.clip(np.searchsorted(x, x_new.ravel(), side="right") - 1, 0, n - 2)
    h = (x_new.ravel() - x[piece])[:, None]
    out = ((c3[piece] * h + c2[piece]) * h + m[:-1][piece]) * h + flat[:-1][piece]
    return out.reshape(x_new.shape + y.shape[1:])


def _knot_slopes(x: np.ndarray, dx: np.ndarray, slope: np.ndarray) -> np.ndarray:
    """The first derivatives at the knots: SciPy's tridiagonal system, solved by elimination
    (the first row's pivot is ``dx[1]``, the second's then ``dx[0] + dx[1]``; the rows after are
    diagonally dominant, so no pivoting is needed)."""
    n = x.shape[0]
    lower = np.empty(n)
    diag = np.empty(n)
    upper = np.empty(n)
    rhs = np.empty((n, slope.shape[1]))
    d0 = x[2] - x[0]
    diag[0], upper[0] = dx[1], d0
    rhs[0] = ((dx[0] + 2.0 * d0) * dx[1] * slope[0] + dx[0] ** 2 * slope[1]) / d0
    lower[1:-1] = dx[1:]
    diag[1:-1] = 2.0 * (dx[:-1] + dx[1:])
    upper[1:-1] = dx[:-1]
    rhs[1:-1] = 3.0 * (dx[1:, None] * slope[:-1] + dx[:-1, None] * slope[1:])
    d1 = x[-1] - x[-3]
    lower[-1], diag[-1] = d1, dx[-2]
    rhs[-1] = (dx[-1] ** 2 * slope[-2] + (2.0 * d1 + dx[-1]) * dx[-2] * slope[-1]) / d1
    for i in range(1, n):  # forward elimination
        w = lower[i] / diag[i - 1]
        diag[i] -= w * upper[i - 1]
        rhs[i] -= w * rhs[i - 1]
    m = np.empty_like(rhs)
    m[-1] = rhs[-1] / diag[-1]
    for i in range(n - 2, -1, -1):
        m[i] = (rhs[i] - upper[i] * m[i + 1]) / diag[i]
    return m
