"""The Cartesian error at a path point, ``||k(q_i) - chi_i + J_i dq_i|| / eps <= level_i (+ s)``,
linearised with the relative Jacobian: one second-order cone per point, in units of the
tolerance ``eps``; in an elastic subproblem every cone has the same slack ``s``."""

from __future__ import annotations

import numpy as np

from ..conic import Rows


def error_cones(
    rows: Rows,
    jacobian: np.ndarray,
    residual: np.ndarray,
    level: np.ndarray,
    basis: np.ndarray,
    eps: float,
    slack_col: int | None,
) -> int:
    """Adds the cones ``(level (+ s), residual / eps + J dq / eps)`` of ``P`` points to ``rows``
    (last: they follow every nonnegative row); their dimension.

    Args:
        rows: The rows collected so far.
        jacobian: The relative Jacobians of the points, (P, task_dim, n), m/rad.
        residual: ``k(q_i) - chi_i`` in units of ``eps``, (P, task_dim).
        level: The cones' radii, in units of ``eps``, (P,).
        basis: The Bernstein rows of the points, (P, d).
        eps: The tolerance, m.
        slack_col: The column of the slack of an elastic subproblem, or None.
    """
    k, task, n = jacobian.shape
    d = basis.shape[1]
    size = 1 + task
    if k:
        body = -(jacobian[:, :, :, None] * basis[:, None, None, :]) / eps
        head = rows.add(np.column_stack([level, residual]).ravel())[::size]
        if slack_col is not None:
            rows.put(head, np.full(k, slack_col), -np.ones(k))
        rows_body = (head[:, None] + 1 + np.arange(task)[None, :]).ravel()
        rows.put(np.repeat(rows_body, n * d), np.tile(np.arange(n * d), k * task), body.ravel())
    return size
