"""The motions between strokes, and before the first and after the last.

A **flying** transition goes from one stroke's end state ``(q, qd, qdd)`` of every joint of both
arms straight into the next stroke's start state, without stopping: ruckig's time-optimal,
time-synchronised, jerk-limited motion with a target velocity and acceleration. A **stop**
transition brakes to rest where the stroke leaves the arms (ruckig's velocity interface: the
time-optimal stop, :func:`brake`), then moves from rest into the next start state: stop-and-go, what a program
of one stroke at a time does between strokes.

Ruckig keeps the velocity, acceleration and jerk limits, not the position limits and not the
obstacles: every transition is checked on its exact motion, segment by segment for the limits
(:func:`~redundant_mbd.program.model.ruckig_peaks`) and on samples at most
:data:`~redundant_mbd.program.detour.CLEARANCE_STEP` of joint motion apart for the clearance. One
that comes closer than the clearance goes through via configurations at rest pushed clear of the
obstacles (:func:`~redundant_mbd.program.detour.around`, the run-up/run-out machinery); one that
passes a position limit or that no detour clears is refused (:class:`Refused`: the two bodies or
the joint), and the order is chosen again without it.

:func:`duration` is ruckig's time alone (about 10 us for twelve joints): the lower bound the order
search works with. Any motion between the same two states under the same limits lasts at least as
long, the detours included, so an order whose every transition turned out clear as it is, is the
best order over the motions this module can make, not only over the direct ones.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..constants import POSITION_LIMIT_SLACK, RATE_LIMIT_SLACK
from ..program.build import JointLimits, how_close, ruckig_motion
from ..program.detour import State, around, closest
from ..program.model import Chain, ProgramError, ruckig_peaks


@dataclass(frozen=True)
class Motion:
    """A checked motion between two states: ruckig's (or a :class:`Chain` of them), its
    smallest clearance (m, None without collision checking) and its via configurations."""

    motion: Any
    clearance: float | None
    vias: int

    @property
    def duration(self) -> float:
        return float(self.motion.duration)


class Refused(ProgramError):
    """A transition (or run-up, run-out) that no motion here makes within the position limits
    and the clearance; ``bodies`` names the closest pair, or ``joint`` the limit."""

    def __init__(
        self, message: str, bodies: tuple[str, str] | None = None, joint: str | None = None
    ) -> None:
        super().__init__(message)
        self.bodies, self.joint = bodies, joint


class Part:
    """One ruckig motion with the inputs that make it again: ``kind`` ``move`` (position
    interface from ``start`` to the state ``end``) or ``brake`` (velocity interface from
    ``start`` to rest, ``end`` None); read like a ruckig trajectory (``duration``,
    ``at_time``, ``profiles``). ``job.json`` records the inputs, :mod:`.verify` remakes it."""

    def __init__(self, kind: str, trajectory: Any, start: State, end: State | None) -> None:
        self.kind, self.trajectory, self.start, self.end = kind, trajectory, start, end
        self.profiles = trajectory.profiles

    @property
    def duration(self) -> float:
        return float(self.trajectory.duration)

    def at_time(self, t: float) -> Any:
        return self.trajectory.at_time(t)


def move(start: State, end: State, limits: JointLimits, what: str) -> Part:
    """Ruckig's time-optimal, time-synchronised motion from ``start`` to the state ``end``."""
    start = State(*(np.asarray(x, dtype=float) for x in start))
    end = State(*(np.asarray(x, dtype=float) for x in end))
    return Part("move", ruckig_motion(*start, *end, limits, what), start, end)


def brake(state: State, limits: JointLimits) -> Part:
    """Ruckig's time-optimal stop from ``state`` (its velocity interface, target at rest)."""
    start = State(*(np.asarray(x, dtype=float) for x in state))
    zero = np.zeros(len(start.p))
    return Part("brake", ruckig_motion(*start, None, zero, zero, limits, "stop"), start, None)


def direct(start: State, end: State, limits: JointLimits, kind: str, what: str) -> Any:
    """The unchecked motion: ruckig's flying one, or (``stop``) the brake then the move from
    rest."""
    if kind == "flying":
        return move(start, end, limits, what)
    stop = brake(start, limits)
    p = np.asarray(stop.at_time(stop.duration)[0], dtype=float)
    rest = State(p, np.zeros_like(p), np.zeros_like(p))
    return Chain([stop, move(rest, end, limits, what)])


def duration(start: State, end: State, limits: JointLimits, kind: str) -> float:
    """The direct motion's duration, s (inf where ruckig finds none)."""
    try:
        return float(direct(start, end, limits, kind, "transition").duration)
    except ProgramError:
        return math.inf


def checked(
    start: State, end: State, limits: JointLimits, kind: str, collision: Any, what: str
) -> Motion:
    """The motion from ``start`` to ``end`` within every limit (exact) and, with a collision
    model, the clearance: the direct one, or through via configurations at rest.

    Raises:
        Refused: A position limit passed, or no detour clears it (``what`` names it).
    """
    try:
        motion = direct(start, end, limits, kind, what)
    except ProgramError as exc:
        raise Refused(str(exc)) from None
    vias = 0
    clearance = None
    if collision is not None:
        speed = float(limits.v.max())
        worst = closest(motion, collision, speed)
        if not worst.clear:
            parts = motion.parts if isinstance(motion, Chain) else [motion]
            first = parts[-1].start if len(parts) > 1 else start
            repaired = around(
                first,
                end,
                parts[-1],
                collision,
                limits,
                lambda a, b: move(a, b, limits, what),
            )
            if repaired is not None:
                motion = Chain(parts[:-1] + repaired.parts) if len(parts) > 1 else repaired
                vias = repaired.vias
                worst = closest(motion, collision, speed)
            if repaired is None or not worst.clear:  # (a stop's brake itself too close)
                a, b = collision.pair_names(worst.pair)
                raise Refused(
                    f"the {what} brings {a} {how_close(worst.distance)} {b} (clearance "
                    f"{1e3 * collision.clearance:g} mm) and no detour through via "
                    "configurations clears it",
                    bodies=(a, b),
                )
        clearance = worst.distance
    _check_limits(motion, limits, what)
    return Motion(motion, clearance, vias)


def _check_limits(motion: Any, limits: JointLimits, what: str) -> None:
    peaks = ruckig_peaks(motion, len(limits.v))
    excess = np.maximum(limits.lower - peaks.lo, peaks.hi - limits.upper)
    k = int(np.argmax(excess))
    if excess[k] > POSITION_LIMIT_SLACK:
        raise Refused(
            f"the {what} passes the position limits of {limits.names[k]} by {excess[k]:.4g} "
            "(ruckig keeps no position limits)",
            joint=limits.names[k],
        )
    for peak, limit, kind in (
        (peaks.velocity, limits.v, "velocity"),
        (peaks.acceleration, limits.a, "acceleration"),
        (peaks.jerk, limits.j, "jerk"),
    ):
        ratio = peak / limit
        k = int(np.argmax(ratio))
        if ratio[k] > 1.0 + RATE_LIMIT_SLACK:
            raise Refused(
                f"the {what} reaches {ratio[k]:.6f} x the {kind} limit of {limits.names[k]}",
                joint=limits.names[k],
            )
