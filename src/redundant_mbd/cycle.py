"""The time a program spends getting to a plan and away from it: each joint's time-optimal,
jerk-limited motion from rest at its home into the plan's start state (run-up) and from the plan's
end state to rest at its home (run-out), under its velocity, acceleration and jerk limits.

A program (:mod:`redundant_mbd.program`) moves every joint together, time-synchronised by ruckig,
so its run-up lasts at least as long as the slowest joint's own time-optimal motion, and as long
except where ruckig finds that duration blocked for another joint (rare: the synchronised time is
then slightly longer). ``objective = "cycle"`` (:class:`~redundant_mbd.problem.MinTimeProblem`)
minimises ``t_f + max_j T_up,j + max_j T_out,j`` with these per-joint times, computed by ruckig for
one degree of freedom (about 4 us each), and their one-sided secants (:func:`end_slopes`).

A joint without a home starts and ends at the plan's own configuration (as a program without one
does): its distance to cover is then zero whatever the plan, and only its velocity and
acceleration at the end cost time (the run-up backs off and comes in at speed).

Ruckig keeps no position limits, and a run-up that backs off, or a run-out that brakes past the
plan's end, can leave them. A joint whose own time-optimal motion does has no time (inf): the
plan has no program at its own speed, and the cycle objective does not take a step there. That
is necessary, not sufficient, for the program's synchronised motion, which the program checks
exactly (:mod:`redundant_mbd.program`).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from .jerk_segments import position_range


class Limits(NamedTuple):
    """Per-joint limits, shape (n_joints,) each; without ``lower`` and ``upper`` no position
    limit is checked."""

    velocity: np.ndarray
    acceleration: np.ndarray
    jerk: np.ndarray
    lower: np.ndarray | None = None
    upper: np.ndarray | None = None


class EndTimes(NamedTuple):
    """Per-joint times at both ends of a plan.

    Attributes:
        times: Shape (2, n_joints): row 0 the run-up of each joint into the start state, row 1
            its run-out from the end state, s (inf where ruckig finds no motion).
    """

    times: np.ndarray

    @property
    def run_up(self) -> float:
        """The slowest joint's run-up, s."""
        return float(self.times[0].max())

    @property
    def run_out(self) -> float:
        """The slowest joint's run-out, s."""
        return float(self.times[1].max())

    @property
    def total(self) -> float:
        """Run-up plus run-out, s."""
        return self.run_up + self.run_out


class _OneJoint:
    """Ruckig for one degree of freedom, its parameter objects reused between calls."""

    def __init__(self) -> None:
        from ruckig import InputParameter, Ruckig, Trajectory

        self.inp = InputParameter(1)
        self.out = Trajectory(1)
        self.ruckig = Ruckig(1)
        self.inp.current_velocity = [0.0]
        self.inp.current_acceleration = [0.0]

    def time_from_rest(
        self,
        distance: float,
        v: float,
        a: float,
        vmax: float,
        amax: float,
        jmax: float,
        room: tuple[float, float] = (-math.inf, math.inf),
    ) -> float:
        """The shortest time from rest to the state ``(distance, v, a)``: inf if there is none,
        or if that motion leaves ``room`` (positions relative to the rest position, the joint's
        position limits: ruckig keeps none, and a joint that must come in fast backs off
        first)."""
        from ruckig import RuckigError

        inp = self.inp
        inp.max_velocity, inp.max_acceleration, inp.max_jerk = [vmax], [amax], [jmax]
        inp.current_position = [0.0]
        inp.target_position, inp.target_velocity, inp.target_acceleration = [distance], [v], [a]
        try:
            self.ruckig.calculate(inp, self.out)
        except RuckigError:
            return math.inf
        duration = float(self.out.duration)
        # |position| <= vmax t: the exact range (segment by segment) only where that bound
        # reaches a limit, which it seldom does (a run-up lasts tenths of a second).
        reach = vmax * duration
        if room[0] > -reach or room[1] < reach:
            low, high = position_range(self.out, 0)
            if low < room[0] or high > room[1]:
                return math.inf
        return duration


_JOINT: _OneJoint | None = None


def _joint() -> _OneJoint:
    global _JOINT
    if _JOINT is None:
        _JOINT = _OneJoint()
    return _JOINT


def end_times(states: np.ndarray, homes: np.ndarray, limits: Limits) -> EndTimes:
    """Each joint's run-up and run-out times (:class:`EndTimes`).

    Args:
        states: Shape (2, 3, n_joints): at the plan's start (row 0) and end (row 1), each joint's
            position, velocity and acceleration.
        homes: Shape (n_joints,): each joint's rest position, NaN where it rests at the plan's
            own configuration at that end.
        limits: The joints' limits.

    A run-out from ``(q, v, a)`` to rest at ``h`` is a run-up from rest at ``h`` to
    ``(q, -v, a)`` played backwards (velocity and jerk change sign, acceleration does not).
    """
    n = states.shape[2]
    times = np.empty((2, n))
    for end in range(2):
        for j in range(n):
            times[end, j] = _JointEnd(states, homes, limits, end, j).time(np.zeros(3))
    return EndTimes(times)


def end_slopes(
    states: np.ndarray, homes: np.ndarray, limits: Limits, steps: np.ndarray
) -> np.ndarray:
    """One-sided secant slopes of each joint's end time in its end state's position, velocity
    and acceleration, over ``steps`` (shape (2, 3, n_joints), > 0), shape (2, n_joints, 3, 2):
    ``[..., 0]`` forward, ``(T(x + h) - T(x)) / h``, ``[..., 1]`` backward, ``(T(x) - T(x - h))
    / h``. A time is not smooth where a joint's end velocity is 0 (it grows as the square root
    of the velocity there: the run-up backs off and comes in) nor where ruckig's profile
    changes, so a tangent would promise what a step cannot keep; secants over the step a
    subproblem can take measure what it can. A side without a motion takes the other side's
    slope; a joint without a home has no slope in position."""
    n = states.shape[2]
    out = np.zeros((2, n, 3, 2))
    for end in range(2):
        for j in range(n):
            one = _JointEnd(states, homes, limits, end, j)
            at = one.time(np.zeros(3))
            if not math.isfinite(at):
                continue
            for k in range(1 if one.follows else 0, 3):
                delta = np.zeros(3)
                delta[k] = steps[end, k, j]
                hi, lo = one.time(delta), one.time(-delta)
                forward = (hi - at) / delta[k]
                backward = (at - lo) / delta[k]
                if not math.isfinite(forward):
                    forward = backward if math.isfinite(backward) else 0.0
                if not math.isfinite(backward):
                    backward = forward
                out[end, j, k] = forward, backward
    return out


class _JointEnd:
    """One joint at one end: its time from (or to) rest at its home, moved by a change of the
    end state."""

    def __init__(
        self, states: np.ndarray, homes: np.ndarray, limits: Limits, end: int, j: int
    ) -> None:
        self.joint = _joint()
        self.lim = (float(limits.velocity[j]), float(limits.acceleration[j]), float(limits.jerk[j]))
        self.q, self.v, self.a = (float(x) for x in states[end, :, j])
        self.home = float(homes[j])
        #: A joint without a home rests at the plan's own configuration: no distance to cover.
        self.follows = math.isnan(self.home)
        #: The position limits relative to the rest position (the run-out passes the same
        #: positions as the run-up it plays backwards).
        self.limits = (
            None
            if limits.lower is None or limits.upper is None
            else (float(limits.lower[j]), float(limits.upper[j]))
        )
        #: The run-out is the run-up to the state with its velocity reversed.
        self.sign = 1.0 if end == 0 else -1.0

    def time(self, delta: np.ndarray) -> float:
        """The time with the state moved by ``delta`` (position, velocity, acceleration)."""
        distance = 0.0 if self.follows else self.q + delta[0] - self.home
        v, a = self.sign * (self.v + delta[1]), self.a + delta[2]
        room = (-math.inf, math.inf)
        if self.limits is not None:  # relative to the rest position, where the motion starts
            rest = self.q + delta[0] if self.follows else self.home
            room = (self.limits[0] - rest, self.limits[1] - rest)
        return self.joint.time_from_rest(distance, v, a, *self.lim, room)
