"""The tool axis on the path's normals as a cone: the axis's part across the normal,
``u_i = (I - n_i n_i^T) a(q_i)``, has the length ``sin`` of their angle, so the task ``angle <=
level`` (below 90 degrees) is ``||u_i + (I - n_i n_i^T) (da/dq) dq_i|| / sin(tol) <= level_i (+ s)``
once linearised, with the exact ``da/dq_j = w_j x a`` of the chain
(:meth:`~redundant_mbd.kinematics.DualChain.relative_axis_jacobian_cm`); in an elastic
subproblem every angle cone has the same slack ``s`` (units of ``sin(tol)``, about one angle
tolerance).

The cosine ``n . a`` would be the same constraint as one linear row, but its first-order model
misses the motion of the axis across the gradient and is second order where the task binds: a
rotation ``d`` of the axis changes the cosine by ``d^2 / 2``, which is ``d^2 / (2 tol^2)`` angle
tolerances, against ``d^2 / (2 tol)`` for the cone's vector (measured on the spatial examples:
docs/history.md#the-tool-axis-as-a-cone)."""

from __future__ import annotations

import numpy as np

from ..conic import Rows
from .error import error_cones


def angle_cones(
    rows: Rows,
    across: np.ndarray,
    jacobian: np.ndarray,
    level: np.ndarray,
    basis: np.ndarray,
    unit: float,
    slack_col: int | None,
) -> int:
    """Adds the cones ``(level (+ s), u_i / unit + J_i dq_i / unit)`` of ``P`` points after the
    rows already there (the error cones' kind: they are cones of the same size); their dimension.

    Args:
        rows: The rows collected so far.
        across: The axis's part across the normal, (P, 3).
        jacobian: Its derivative ``(I - n n^T) da/dq``, (P, 3, n).
        level: The cones' radii, per ``unit``, (P,).
        basis: The Bernstein rows of the points, (P, d).
        unit: ``sin`` of the angle tolerance.
        slack_col: The column of the slack of an elastic subproblem, or None.
    """
    return error_cones(rows, jacobian, across / unit, level, basis, unit, slack_col)
