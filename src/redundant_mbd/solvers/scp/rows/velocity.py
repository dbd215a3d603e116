"""Velocity rows, ``vl_j t <= B1_i c_j <= vu_j t``: linear in (c, t) and exact."""

from __future__ import annotations

import numpy as np

from .linear import LinearKind


def velocity_kinds(
    b1: np.ndarray,
    d1: np.ndarray,
    t_k: float,
    upper: np.ndarray,
    lower: np.ndarray,
    points: np.ndarray,
    name: str = "velocity",
) -> list[LinearKind]:
    """Upper and lower velocity rows at the iterate: ``b1`` (N, d) the first-derivative basis
    rows, ``d1 = c @ b1.T`` (n, N), ``t_k`` the iterate's duration (s), the limits per joint
    (n,), in rad/s or m/s, and the points where they hold."""
    return [
        LinearKind(f"{name} upper", 1.0, b1, -upper, -d1, upper * t_k, points),
        LinearKind(f"{name} lower", -1.0, b1, lower, d1, -lower * t_k, points),
    ]
