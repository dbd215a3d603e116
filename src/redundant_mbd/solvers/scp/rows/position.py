"""Joint position rows, ``lower_j <= B0_i c_j <= upper_j`` at the path points: linear and exact.
A limit the iterate already passes is moved to the iterate's value (a violated limit is not
made worse; the model never starts infeasible)."""

from __future__ import annotations

import numpy as np

from .linear import LinearKind


def position_kinds(
    b0: np.ndarray, q: np.ndarray, lower: np.ndarray, upper: np.ndarray, points: np.ndarray
) -> list[LinearKind]:
    """Upper and lower position rows at the iterate's joint positions ``q = c @ b0.T`` (n, N),
    limits per joint (n,) in rad or m."""
    n = q.shape[0]
    low = np.minimum(lower[:, None], q)
    high = np.maximum(upper[:, None], q)
    span = (high - low).max(axis=1)  # (n,)
    return [
        LinearKind("position upper", 1.0, b0, np.zeros(n), high - q, span, points),
        LinearKind("position lower", -1.0, b0, np.zeros(n), q - low, span, points),
    ]
