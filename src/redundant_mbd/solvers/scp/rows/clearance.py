"""The clearance of a checked pair at a sample, ``d + n . (J_2(p_2) - J_1(p_1)) dq >= level
(- s)`` from coal's witness points ``p_1, p_2`` and normal ``n`` (TrajOpt's linearised signed
distance), in units of the clearance unit."""

from __future__ import annotations

import numpy as np

from ..conic import Rows
from .linear import gradient_rows


def clearance_rows(
    rows: Rows,
    distance: np.ndarray,
    level: float,
    gradient: np.ndarray,
    basis: np.ndarray,
    slack_col: int | None,
) -> None:
    """Adds ``-g . dq_p (- s) <= d_p - level`` for ``P`` contacts: ``distance`` (P,),
    ``gradient`` in q (P, n) and ``level`` in units of the clearance unit, ``basis`` (P, d) the
    Bernstein rows of their samples; ``slack_col``: None (hard) or the column of the slack
    ``s`` every contact shares."""
    if not len(distance):
        return
    slack = None if slack_col is None else (slack_col, np.ones(len(distance)))
    gradient_rows(rows, distance - level, gradient, basis, slack)
