"""The ends' times of ``objective = "cycle"``: each joint's run-up into the start state and
run-out from the end state (:mod:`redundant_mbd.cycle`), modelled in the step and bounded by one
variable per end, ``T_j + model_j(dc_j, t - t_k) <= tau_end``; the objective adds both ``tau``.

A joint's end state at ``(c, t)`` is ``q = b0 c_j``, ``qd = b1 c_j / t``, ``qdd = b2 c_j / t^2``
(``b0, b1, b2`` the Bernstein rows at that end), so a step moves each of the three by
``A_k . dc_j + B_k (t - t_k)`` with ``A_k = b_k / t_k^k`` and ``B = (0, -qd / t_k, -2 qdd /
t_k)``. A time is not smooth in its end state (the square root at zero velocity, ruckig's profile
switches): each coordinate gets the one-sided secants over the step the box allows
(:func:`redundant_mbd.cycle.end_slopes`); where the forward slope is the larger (a kink like
``|v|``) the model is the larger of the two lines (one row per choice of side, at most eight per
joint and end), elsewhere their mean."""

from __future__ import annotations

import itertools
from typing import NamedTuple

import numpy as np

from ..conic import Rows


class EndTimeRows(NamedTuple):
    """The rows of both ends, independent of the column layout: row ``r`` is ``coefficients[r]
    . dc_joint[r] + t_coefficient[r] * t - tau_end[r] <= rhs[r]``."""

    joint: np.ndarray  # (R,)
    end: np.ndarray  # (R,) 0 run-up, 1 run-out
    coefficients: np.ndarray  # (R, d)
    t_coefficient: np.ndarray  # (R,)
    rhs: np.ndarray  # (R,)


def end_time_model(
    times: np.ndarray,
    slopes: np.ndarray,
    states: np.ndarray,
    bases: np.ndarray,
    t_k: float,
    fixed: bool = False,
) -> EndTimeRows:
    """The rows at the iterate.

    Args:
        times: Shape (2, n): each joint's time at each end, s.
        slopes: Shape (2, n, 3, 2): their forward and backward secants in position, velocity
            and acceleration.
        states: Shape (2, 3, n): each end's position, velocity and acceleration at ``t_k``.
        bases: Shape (2, 3, d): the Bernstein rows of orders 0, 1, 2 at s = 0 and s = 1.
        t_k: The iterate's duration.
        fixed: The duration is fixed (a recipe's TCP speed): the states do not move with ``t``.
    """
    n = states.shape[2]
    power = np.array([1.0, 1.0 / t_k, 1.0 / t_k**2])
    joint, end_of, coefficients, t_coefficient, rhs = [], [], [], [], []
    for end in range(2):
        a = bases[end] * power[:, None]  # (3, d): A_k
        for j in range(n):
            if not np.isfinite(times[end, j]):
                continue
            b = np.array([0.0, -states[end, 1, j] / t_k, -2.0 * states[end, 2, j] / t_k])
            if fixed:
                b[:] = 0.0
            forward, backward = slopes[end, j, :, 0], slopes[end, j, :, 1]
            kinked = forward > backward
            choices = [
                (forward[k], backward[k]) if kinked[k] else (0.5 * (forward[k] + backward[k]),)
                for k in range(3)
            ]
            for s in itertools.product(*choices):
                g = np.asarray(s)
                joint.append(j)
                end_of.append(end)
                coefficients.append(g @ a)
                t_coefficient.append(float(g @ b))
                rhs.append(float(g @ b) * t_k - times[end, j])
    d = bases.shape[2]
    return EndTimeRows(
        np.asarray(joint, dtype=int),
        np.asarray(end_of, dtype=int),
        np.asarray(coefficients, dtype=float).reshape(-1, d),
        np.asarray(t_coefficient, dtype=float),
        np.asarray(rhs, dtype=float),
    )


def end_time_rows(rows: Rows, model: EndTimeRows, t_col: int, tau_cols: tuple[int, int]) -> None:
    """Adds the rows of :func:`end_time_model` with ``t`` in column ``t_col`` and the two ends'
    times in ``tau_cols``."""
    count, d = model.coefficients.shape
    if not count:
        return
    idx = rows.add(model.rhs)
    dc_cols = model.joint[:, None] * d + np.arange(d)[None, :]
    cols = np.concatenate([dc_cols.ravel(), np.full(count, t_col), np.asarray(tau_cols)[model.end]])
    row = np.concatenate([np.repeat(idx, d), idx, idx])
    values = np.concatenate([model.coefficients.ravel(), model.t_coefficient, -np.ones(count)])
    rows.put(row, cols, values)
