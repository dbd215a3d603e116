"""Jerk rows (``jerk_limited``), ``|B3_i c_j| <= j_j t**3`` with ``t**3`` replaced by its tangent
``3 t_k**2 t - 2 t_k**3`` at the iterate: linear and conservative (``t**3`` is convex for
``t > 0``)."""

from __future__ import annotations

import numpy as np

from .linear import LinearKind


def jerk_kinds(
    b3: np.ndarray, d3: np.ndarray, t_k: float, limit: np.ndarray, points: np.ndarray
) -> list[LinearKind]:
    """Upper and lower jerk rows at the iterate: ``b3`` (N, d) the third-derivative basis rows,
    ``d3 = c @ b3.T`` (n, N), ``t_k`` the iterate's duration (s), the symmetric limits per joint
    (n,), rad/s^3 or m/s^3."""
    return [
        LinearKind(
            "jerk upper",
            1.0,
            b3,
            -3.0 * limit * t_k**2,
            -d3 - (2.0 * limit * t_k**3)[:, None],
            limit * t_k**3,
            points,
        ),
        LinearKind(
            "jerk lower",
            -1.0,
            b3,
            -3.0 * limit * t_k**2,
            d3 - (2.0 * limit * t_k**3)[:, None],
            limit * t_k**3,
            points,
        ),
    ]
