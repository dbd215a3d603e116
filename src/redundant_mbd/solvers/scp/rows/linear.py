"""Linear rows in the control points and ``t``: the named kind type, its assembly, and the rows
of a scalar function of ``q`` linearised at a sample (angle and clearance rows)."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ..conic import Rows


class LinearKind(NamedTuple):
    """One kind of linear row, ``sign * basis_i . dc_j + t_coefficient_j t <= rhs_ji``, one
    candidate per joint ``j`` and path point ``i`` with ``points[i]``.

    Attributes:
        name: What the rows bound (``velocity``, ``acceleration``, ``position``, ...), and
            which side (``upper`` / ``lower``).
        sign: +1 for an upper bound, -1 for a lower one.
        basis: Rows of the Bernstein basis (or a derivative) at the path points, (N, d).
        t_coefficient: Coefficient of ``t`` per joint, (n,).
        rhs: Right-hand sides, (n, N).
        scale: The limit's size per joint, (n,): screening and generation bands are fractions
            of it.
        points: The path points where the kind has rows, (N,) bool.
    """

    name: str
    sign: float
    basis: np.ndarray
    t_coefficient: np.ndarray
    rhs: np.ndarray
    scale: np.ndarray
    points: np.ndarray


def linear_rows(rows: Rows, kind: LinearKind, mask: np.ndarray, t_columns: np.ndarray) -> None:
    """Adds the rows of ``kind`` selected by ``mask`` (n, N) to ``rows`` (joint-major, in
    ``np.nonzero`` order); ``t_columns`` (n,): the column of ``t`` in each joint's rows (the
    subproblem gives every joint its own copy of ``t``)."""
    joints, points = np.nonzero(mask)
    if not len(joints):
        return
    d = kind.basis.shape[1]
    idx = rows.add(kind.rhs[joints, points])
    rows.put(
        np.repeat(idx, d),
        (joints[:, None] * d + np.arange(d)).ravel(),
        (kind.sign * kind.basis[points]).ravel(),
    )
    if np.any(kind.t_coefficient != 0):
        rows.put(idx, t_columns[joints], kind.t_coefficient[joints])


def gradient_rows(
    rows: Rows,
    rhs: np.ndarray,
    gradient: np.ndarray,
    basis: np.ndarray,
    slack: tuple[int, np.ndarray] | None,
) -> None:
    """Rows ``-g_p . dq_p (- w_p s) <= rhs_p`` of a scalar of ``q`` linearised at samples
    ``p``: ``gradient`` (P, n) its gradient in q, ``basis`` (P, d) the Bernstein rows of the
    samples (``dq_p = dc @ basis_p``), ``slack``: None (hard) or the column of the slack ``s``
    the rows share and their weights ``w`` (P,)."""
    n, d = gradient.shape[1], basis.shape[1]
    idx = rows.add(rhs)
    vals = -(gradient[:, :, None] * basis[:, None, :])  # (P, n, d)
    rows.put(np.repeat(idx, n * d), np.tile(np.arange(n * d), len(idx)), vals.ravel())
    if slack is not None:
        column, weight = slack
        rows.put(idx, np.full(len(idx), column), -weight)
