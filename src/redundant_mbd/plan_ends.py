"""A plan's two ends as a program meets them: each joint's state at ``s = 0`` and ``s = 1``,
whether a joint can come to it from rest and stop from it within its velocity limit
(``reachable_from_rest``), and how long the run-up and run-out take (:mod:`.cycle`), to and from
the arms' homes."""

from __future__ import annotations

import copy
import math
from typing import Any, NamedTuple

import numpy as np

from .constants import (
    CYCLE_REST_VELOCITY_FRACTION,
    DEFAULT_REST_VELOCITY_FRACTION,
    EVEN_SPACING_TOLERANCE,
    OBJECTIVES,
)
from .cycle import EndTimes, Limits
from .cycle import end_times as joint_end_times
from .dual_arm import DualArm
from .exceptions import InputError


class Options(NamedTuple):
    """A problem's objective and the options of its ends, checked (:func:`options`)."""

    objective: str
    jerk_limited: bool
    reachable_from_rest: bool
    rest_velocity_fraction: float
    rest_velocity: np.ndarray  # (n_joints,)
    rest_acceleration: np.ndarray  # (n_joints,)


def options(
    objective: str,
    jerk_limited: bool | None,
    reachable_from_rest: bool | None,
    rest_velocity_fraction: float | None,
    limits: Any,
) -> Options:
    """The objective and the options it implies (``MinTimeProblem``'s arguments): ``"cycle"``
    turns ``jerk_limited`` and ``reachable_from_rest`` on (False is an error) and has its own
    default share; ``limits`` has ``velocity_upper``, ``acceleration_upper``, ``jerk_limits``.
    The ends' conservative pair with share ``alpha``: ``|qd| <= alpha qd_lim``, ``|qdd| <=
    min(qdd_lim, sqrt(2 jerk_lim (1 - alpha) qd_lim))``."""
    if objective not in OBJECTIVES:
        raise InputError(f"objective must be one of {', '.join(OBJECTIVES)}, got {objective!r}")
    cycle = objective == "cycle"
    for name, value in (
        ("jerk_limited", jerk_limited),
        ("reachable_from_rest", reachable_from_rest),
    ):
        if cycle and value is False:
            raise InputError(
                f"objective = 'cycle' plans run at their own speed: {name} must be true "
                "(or left out)"
            )
    if rest_velocity_fraction is None:
        default = CYCLE_REST_VELOCITY_FRACTION if cycle else DEFAULT_REST_VELOCITY_FRACTION
        rest_velocity_fraction = default
    if not (isinstance(rest_velocity_fraction, int | float) and 0.0 < rest_velocity_fraction < 1.0):
        raise InputError(
            f"rest_velocity_fraction must be in (0, 1), got {rest_velocity_fraction!r}"
        )
    v, a, j = limits.velocity_upper, limits.acceleration_upper, limits.jerk_limits
    alpha = np.full(len(v), float(rest_velocity_fraction))
    return Options(
        objective,
        cycle if jerk_limited is None else bool(jerk_limited),
        cycle if reachable_from_rest is None else bool(reachable_from_rest),
        rest_velocity_fraction,
        alpha * v,
        np.minimum(a, np.sqrt(2.0 * j * (1.0 - alpha) * v)),
    )


def homes(dual_arm: DualArm) -> np.ndarray:
    """The stacked homes of the arms, shape (n_joints,), NaN for an arm without one."""
    parts = [
        arm.home if arm.home is not None else np.full(arm.n_joints, np.nan)
        for arm in (dual_arm.tool, dual_arm.workpiece)
    ]
    return dual_arm.stack(*parts)


def rate_limits(problem: Any) -> Limits:
    """The problem's joints' velocity, acceleration and jerk limits (symmetric) and position
    limits: a run-up or run-out that would leave them has no time (:mod:`.cycle`)."""
    return Limits(
        problem.velocity_upper,
        problem.acceleration_upper,
        problem.jerk_limits,
        problem.lower,
        problem.upper,
    )


def _duration(problem: Any, theta: np.ndarray, duration: float | None) -> float:
    return float(problem.duration(theta)) if duration is None else float(duration)


def end_states(problem: Any, theta: np.ndarray, duration: float | None = None) -> np.ndarray:
    """Position, velocity and acceleration of every joint at ``s = 0`` and ``s = 1`` of one
    ``theta`` (n_joints, n_coeffs) run in ``duration`` (default its ``t_f``), shape (2, 3,
    n_joints)."""
    t = _duration(problem, theta, duration)
    q = theta @ problem.end_p0.T
    qd, qdd = theta @ problem.end_p1.T / t, theta @ problem.end_p2.T / t**2
    return np.stack([q, qd, qdd]).transpose(2, 0, 1)


def rest_reachability(
    problem: Any, theta: np.ndarray, duration: float | None = None
) -> tuple[float, int, int]:
    """The exact condition of ``reachable_from_rest`` at ``duration`` (default ``t_f``) for one
    ``theta``: the largest ratio of the velocity a joint inevitably reaches, coming from rest into
    the state at ``s = 0`` or going on from the state at ``s = 1`` under its jerk limit (``|qd| +
    qdd**2 / (2 jerk_lim)`` where ``qdd`` pushes the speed up; ``|qd|`` otherwise), to its
    velocity limit (<= 1: reachable); the joint and the end (0 or 1) of that ratio."""
    states = end_states(problem, theta, duration)
    ratio = np.stack(
        [
            rest_ratio(states[k, 1], states[k, 2], problem.jerk_limits, problem.velocity_upper, k)
            for k in (0, 1)
        ],
        axis=1,
    )  # (n, 2)
    j, end = np.unravel_index(int(np.argmax(ratio)), ratio.shape)
    return float(ratio[j, end]), int(j), int(end)


def rest_ratio(
    qd: np.ndarray, qdd: np.ndarray, jerk: np.ndarray, velocity: np.ndarray, end: int
) -> np.ndarray:
    """Per joint, the velocity it inevitably passes under its jerk limit coming from rest into
    the state ``(qd, qdd)`` at the start (``end`` 0) or going on from it to rest at the end
    (``end`` 1), over its velocity limit. Into s = 0 the motion arrives: a deceleration there
    (``qd * qdd < 0``) means a higher speed just before; at s = 1 it goes on: an acceleration
    (``qd * qdd > 0``) raises the speed, by ``qdd**2 / (2 jerk)``."""
    sign = -1.0 if end == 0 else 1.0
    worse = sign * qd * qdd > 0
    return (np.abs(qd) + np.where(worse, qdd**2 / (2.0 * jerk), 0.0)) / velocity


def end_times(problem: Any, theta: np.ndarray, duration: float | None = None) -> EndTimes:
    """Each joint's run-up into the start state and run-out from the end state of one ``theta``
    run in ``duration`` (default ``t_f``), to and from rest at ``problem.home``
    (:func:`redundant_mbd.cycle.end_times`)."""
    states = end_states(problem, theta, duration)
    return joint_end_times(states, problem.home, rate_limits(problem))


def cycle_time(problem: Any, theta: np.ndarray, duration: float | None = None) -> float:
    """``t_f`` (or ``duration``) plus the slowest joint's run-up and run-out (:func:`end_times`),
    s. A program's cycle is at least this (ruckig synchronises the joints to the slowest), and
    equal but where that time is blocked for another joint."""
    t = _duration(problem, theta, duration)
    return t + end_times(problem, theta, t).total


def fixed_duration(path: Any, tcp_speed: float | None) -> float | None:
    """The duration of a plan whose tool moves along ``path`` at ``tcp_speed`` (m/s), or None
    without one. At constant path speed the tool's speed along the path is constant only if the
    path's points are evenly spaced (``s_i = i / (N - 1)``): a path whose segments differ by more
    than ``EVEN_SPACING_TOLERANCE`` is an error naming the spread."""
    if tcp_speed is None:
        return None
    if isinstance(tcp_speed, bool) or not (
        isinstance(tcp_speed, int | float) and math.isfinite(tcp_speed) and tcp_speed > 0
    ):
        raise InputError(f"tcp_speed must be a speed > 0 (m/s), got {tcp_speed!r}")
    steps = np.linalg.norm(np.diff(path.points, axis=0), axis=1)
    spread = float((steps.max() - steps.min()) / steps.mean())
    if spread > EVEN_SPACING_TOLERANCE:
        raise InputError(
            f"tcp_speed needs a path with evenly spaced points (constant path speed is then a "
            f"constant tool speed): the segments of {path.source} differ by {100 * spread:.2g} % "
            "of their mean; resample it evenly"
        )
    return path.length / float(tcp_speed)


def free_duration(problem: Any) -> Any:
    """A copy of ``problem`` without a recipe's TCP speed (its duration left to the solver)."""
    free = copy.copy(problem)
    free.tcp_speed = free.fixed_duration = None
    return free
