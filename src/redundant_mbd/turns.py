"""Whole turns of revolute joints: ``q + 2 pi k`` places every body as ``q`` does, so a joint
whose range spans several turns (a UR5's: +-2 pi) has several equal representations of one
motion, and the one chosen decides how much room the motion has to the position limits."""

from __future__ import annotations

import numpy as np


def central_turns(
    q: np.ndarray, lower: np.ndarray, upper: np.ndarray, prismatic: np.ndarray
) -> np.ndarray:
    """``q`` (N, n) with each revolute joint turned by the whole number of turns (2 pi, the same
    for all its points) that leaves its motion the most room to both position limits.

    A revolute joint at ``q + 2 pi k`` places every body as at ``q``; an IK solution of a joint
    whose range spans several turns (a UR5's: +-2 pi) can come out a turn from the middle, a few
    hundredths of a radian from a limit, where the plan has no room to move and a program's
    run-up, which backs off before it comes in, leaves the limit."""
    out = np.array(q, dtype=float, copy=True)
    turns = 2.0 * np.pi * np.arange(-3, 4)
    for j in np.flatnonzero(~np.asarray(prismatic, dtype=bool)):
        lo, hi = float(out[:, j].min()), float(out[:, j].max())
        room = np.minimum(lo + turns - lower[j], upper[j] - hi - turns)
        best = int(np.argmax(room))
        if room[best] >= 0.0:
            out[:, j] += turns[best]
    return out
