"""Acceleration rows, ``al_j t**2 <= B2_i c_j <= au_j t**2`` with ``t**2`` replaced by its tangent
``2 t_k t - t_k**2`` at the iterate: linear and conservative (the tangent of a convex function
lies below it, so every solution of the model keeps the true limits)."""

from __future__ import annotations

import numpy as np

from .linear import LinearKind


def acceleration_kinds(
    b2: np.ndarray,
    d2: np.ndarray,
    t_k: float,
    upper: np.ndarray,
    lower: np.ndarray,
    points: np.ndarray,
    name: str = "acceleration",
) -> list[LinearKind]:
    """Upper and lower acceleration rows at the iterate: ``b2`` (N, d) the second-derivative
    basis rows, ``d2 = c @ b2.T`` (n, N), ``t_k`` the iterate's duration (s), the limits per
    joint (n,), rad/s^2 or m/s^2, and the points where they hold."""
    return [
        LinearKind(
            f"{name} upper",
            1.0,
            b2,
            -2.0 * upper * t_k,
            -d2 - (upper * t_k**2)[:, None],
            upper * t_k**2,
            points,
        ),
        LinearKind(
            f"{name} lower",
            -1.0,
            b2,
            2.0 * lower * t_k,
            d2 + (lower * t_k**2)[:, None],
            -lower * t_k**2,
            points,
        ),
    ]
