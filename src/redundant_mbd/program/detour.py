"""Run-ups and run-outs around obstacles: where ruckig's direct motion between two states comes
closer than the clearance, the motion goes through configurations at rest that stand clear.

Ruckig (community version) moves each joint time-optimally and knows no obstacle. A direct motion
that comes too close is split at its closest configuration: that configuration is pushed away
from whatever is too close by Gauss-Newton steps on the distances below the clearance plus
:data:`VIA_MARGIN` (each step the damped least-norm joint change that opens them to first order,
from coal's witness points and normal: :meth:`~redundant_mbd.collision.CollisionModel.near`),
within the position limits, and the motion becomes two ruckig motions, into that via
configuration at rest and on from it; each half is checked again and split the same way, up to
:data:`MAX_VIAS` via configurations. What comes out is checked on the exact motion like any
phase (every limit segment by segment, the clearance on samples :data:`CLEARANCE_STEP` of joint
motion apart); a motion that no such split clears is the caller's error to report.

A stop at a via configuration costs time, and the vias are found locally, not by a search of the
free space: this is the small repair that makes the common case (a forearm that a direct run-up
swings through a post) a program at full speed, not a planner around arbitrary obstacles."""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np

from ..constants import POSITION_LIMIT_SLACK
from .model import Chain

#: Largest joint motion between two configurations of a clearance check, rad (or m): about 2 mm
#: at the tool of a 1 m arm.
CLEARANCE_STEP = 2e-3
#: What a clear motion keeps above the clearance on its samples, m: room for the dip of a
#: distance between two samples (measured: 67 nm on the post scene at 2 mrad) and for GJK's
#: precision on curved shapes (SCP's own margin at the path points).
SAMPLE_MARGIN = 1e-4
#: A via configuration stands at least the clearance plus this share of it from everything
#: checked (or 5 mm beyond the clearance where that is more).
VIA_MARGIN = 0.5
#: Via configurations per run-up or run-out at most.
MAX_VIAS = 4
#: Gauss-Newton steps of the push away from the obstacles, and the largest joint change of one.
PUSH_STEPS = 40
PUSH_STEP = 0.1


class State(NamedTuple):
    """Every joint's position, velocity and acceleration, (n_joints,) each."""

    p: np.ndarray
    v: np.ndarray
    a: np.ndarray


class Closest(NamedTuple):
    """The smallest checked-pair distance over a motion's samples (m), where, its pair, and
    whether the motion is clear (:func:`closest`)."""

    distance: float
    time: float
    q: np.ndarray
    pair: int
    clear: bool


def _sampled(motion: Any, collision: Any, speed: float) -> tuple[np.ndarray, np.ndarray, Any]:
    """Times, configurations and the clearance profile of a motion on samples close enough that
    no joint moves more than :data:`CLEARANCE_STEP` between two (``speed``: the largest velocity
    limit)."""
    duration = float(motion.duration)
    count = max(2, math.ceil(duration * speed / CLEARANCE_STEP) + 1)
    times = np.linspace(0.0, duration, count)
    q = np.array([motion.at_time(float(t))[0] for t in times])
    return times, q, collision.profile(q, cap=collision.clearance + 1.0)


def closest(motion: Any, collision: Any, speed: float) -> Closest:
    """The closest approach of a ruckig motion (or :class:`Chain`) on its samples
    (:func:`_sampled`). The motion is clear when every sample keeps the clearance plus
    :data:`SAMPLE_MARGIN` (room for the dip of a distance between two samples), or, near an end
    that is itself closer than that (the plan's own configuration may be), that end's
    distance, and never less than the clearance."""
    times, q, profile = _sampled(motion, collision, speed)
    k = int(profile.worst)
    d = profile.distance
    need = max(collision.clearance, min(collision.clearance + SAMPLE_MARGIN, d[0], d[-1]))
    return Closest(float(d[k]), float(times[k]), q[k], int(profile.pair[k]), bool(d[k] >= need))


def clear_configuration(
    collision: Any, q: np.ndarray, lower: np.ndarray, upper: np.ndarray
) -> np.ndarray | None:
    """``q`` moved until every checked pair is at least the via distance apart (see the module),
    within the position limits, or None when :data:`PUSH_STEPS` steps do not get there."""
    target = collision.clearance + max(VIA_MARGIN * collision.clearance, 5e-3)
    lo, hi = lower + POSITION_LIMIT_SLACK, upper - POSITION_LIMIT_SLACK
    q = np.clip(np.asarray(q, dtype=float).copy(), lo, hi)
    for _ in range(PUSH_STEPS):
        low = [(d, g) for _, _, d, g in collision.near(q[None], target - collision.clearance)]
        low = [(d, g) for d, g in low if d < target]
        if not low:
            return q
        gradients = np.array([g for _, g in low])
        gap = np.array([target - d for d, _ in low])
        gram = gradients @ gradients.T + 1e-9 * np.eye(len(gap))
        dq = gradients.T @ np.linalg.solve(gram, gap)
        largest = float(np.abs(dq).max())
        if not math.isfinite(largest) or largest == 0.0:
            return None
        q = np.clip(q + dq * min(1.0, PUSH_STEP / largest), lo, hi)
    return None


def around(
    start: State,
    end: State,
    motion: Any,
    collision: Any,
    limits: Any,
    ruckig: Any,
) -> Chain | None:
    """The motion from ``start`` to ``end`` (``motion``: ruckig's direct one; ``ruckig(a, b)``
    makes another) through via configurations at rest, each part clear of the obstacles by the
    clearance, or None when :data:`MAX_VIAS` vias do not clear it."""
    speed = float(limits.v.max())
    parts = _split(start, end, motion, collision, limits, ruckig, speed, MAX_VIAS)
    return None if parts is None else Chain(parts)


def _split(
    start: State,
    end: State,
    motion: Any,
    collision: Any,
    limits: Any,
    ruckig: Any,
    speed: float,
    vias: int,
) -> list | None:
    """The parts of a clear motion from ``start`` to ``end`` with at most ``vias`` vias: split
    at its closest sample, pushed clear, and each half split again."""
    worst = closest(motion, collision, speed)
    if worst.clear:
        return [motion]
    if vias == 0:
        return None
    via = clear_configuration(collision, worst.q, limits.lower, limits.upper)
    if via is None:
        return None
    rest = State(via, np.zeros_like(via), np.zeros_like(via))
    first = _split(start, rest, ruckig(start, rest), collision, limits, ruckig, speed, vias - 1)
    if first is None:
        return None
    left = vias - (len(first) - 1) - 1
    second = _split(rest, end, ruckig(rest, end), collision, limits, ruckig, speed, left)
    return None if second is None else first + second
