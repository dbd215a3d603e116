"""The tool axis on the path's normals, ``n_i . a(q_i) + n_i . (da/dq) dq_i >= cos_level (- w s)``
with the exact ``da/dq_j = w_j x a`` of the chain, in an elastic subproblem with the slack ``s`` of
every angle row (units of the angle tolerance, ``w`` the cosine per unit)
(:meth:`~redundant_mbd.kinematics.DualChain.relative_axis_jacobian_cm`)."""

from __future__ import annotations

import numpy as np

from ..conic import Rows
from .linear import gradient_rows


def angle_rows(
    rows: Rows,
    cosines: np.ndarray,
    level: np.ndarray,
    gradient: np.ndarray,
    basis: np.ndarray,
    slack: tuple[int, float] | None,
) -> None:
    """Adds ``-g_i . dq_i (- scale s) <= n.a_i - level_i`` for ``P`` points: ``cosines`` and
    ``level`` (P,), ``gradient = n_i^T da_i/dq`` (P, n), ``basis`` (P, d); ``slack``: None
    (hard) or the slack's column and its scale (a cosine excess per unit of the angle
    tolerance)."""
    if not len(cosines):
        return
    weights = None if slack is None else (slack[0], np.full(len(cosines), slack[1]))
    gradient_rows(rows, cosines - level, gradient, basis, weights)
