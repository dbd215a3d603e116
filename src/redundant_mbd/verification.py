"""What the problem functions give a trajectory (:class:`Evaluation`), the feasibility rule on it
(:func:`meets_tolerances`), the float64 re-verification of one trajectory
(:func:`verify`, also :meth:`~redundant_mbd.problem.MinTimeProblem.verify`) and what it found
and misses, one :class:`Shortfall` per constraint (:meth:`Verification.shortfalls`); the
candidate every solver returns (:func:`best_verified`)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from .constants import DENSE_CHECK_FACTOR, POSITION_LIMIT_SLACK, RATE_LIMIT_SLACK
from .exceptions import InputError

if TYPE_CHECKING:
    from .problem import MinTimeProblem


@dataclass(frozen=True)
class Evaluation:
    """Batched values of the problem functions (shape ``(n_samples,)`` each, or scalars).

    Attributes:
        speed_bound: ``V(theta)``, s^2.
        max_error: ``E(theta)``, metres.
        position_violation: Largest excess over a joint position limit at the path points (rad or
            m); 0 when all limits hold.
        max_angle_error: Largest angle between the tool axis and the path's direction (rad); 0
            for problems without an orientation task.
    """

    speed_bound: np.ndarray
    max_error: np.ndarray
    position_violation: np.ndarray
    max_angle_error: np.ndarray | float = 0.0

    @property
    def duration(self) -> np.ndarray:
        """``t_f = sqrt(V)``, seconds."""
        return np.sqrt(self.speed_bound)


@dataclass(frozen=True)
class Verification:
    """Float64 re-verification of one trajectory (see :meth:`MinTimeProblem.verify`).

    Attributes:
        duration: ``t_f``, seconds.
        max_error: ``E``, metres.
        tolerance: The tolerance checked against, metres.
        position_violation: Largest excess over a position limit, rad or m (0 if none).
        worst_point: Path index of the largest Cartesian error.
        feasible: ``E <= tolerance``, no position limit exceeded, a finite ``t_f``, with an
            orientation task the tool axis within ``angle_tolerance`` of every path direction
            and, with collision checking, ``min_clearance >= clearance``.
        max_angle_error: Largest tool-axis angle error (rad); 0 without an orientation task.
        angle_tolerance: The angle tolerance checked against (rad), or None.
        dense_max_error: E on ten times the path points against a cubic spline of the path
            (reported, not part of ``feasible``: the problem is defined at the path points).
        clearance: The required clearance (m) of a problem with collision checking, or None.
        min_clearance: Smallest distance of any checked pair (m; negative: penetration) on ten
            times the path points (between them too), or None without collision checking;
            ``feasible`` needs it at least ``clearance``.
        clearance_pair: The two bodies of that distance.
        clearance_s: The path parameter where it occurs.
        rest_reachability: With ``reachable_from_rest``, the exact condition's ratio
            (:meth:`MinTimeProblem.rest_reachability`; ``feasible`` needs it <= 1), else None.
        max_jerk_ratio: With ``jerk_limited``, the largest ``|jerk| / jerk limit`` at the path
            points at ``t_f`` (<= 1 by construction), else None.
        min_duration: The shortest duration at which the trajectory keeps its rate limits,
            ``sqrt(V)``, s: ``duration`` itself unless the plan was given a longer one (a cycle
            plan slowed to shorten its run-up, a recipe's TCP speed); ``feasible`` needs
            ``duration >= min_duration``.
        cycle: With ``objective = "cycle"``, ``duration`` plus the slowest joint's run-up and
            run-out (:meth:`MinTimeProblem.cycle_time`), s, else None.
    """

    duration: float
    max_error: float
    tolerance: float
    position_violation: float
    worst_point: int
    feasible: bool
    max_angle_error: float = 0.0
    angle_tolerance: float | None = None
    dense_max_error: float = float("nan")
    clearance: float | None = None
    min_clearance: float | None = None
    clearance_pair: tuple[str, str] | None = None
    clearance_s: float | None = None
    rest_reachability: float | None = None
    max_jerk_ratio: float | None = None
    min_duration: float = float("nan")
    cycle: float | None = None

    @property
    def objective(self) -> float:
        """What the problem minimises: ``cycle`` where there is one, else ``duration``."""
        return self.duration if self.cycle is None else self.cycle

    def shortfalls(self) -> tuple[Shortfall, ...]:
        """What the trajectory misses and by how much, one entry per missed constraint (empty
        when ``feasible``), in the order of the checks."""
        out = []
        if not (math.isfinite(self.duration) and math.isfinite(self.max_error)):
            out.append(Shortfall("duration", math.inf, "s", 1.0))
        elif self.duration < self.min_duration * (1.0 - RATE_LIMIT_SLACK):
            short = self.min_duration - self.duration
            out.append(Shortfall("duration", short, "s", self.min_duration))
        elif self.max_error > self.tolerance:
            out.append(Shortfall("error", self.max_error - self.tolerance, "m", self.tolerance))
        if self.position_violation > POSITION_LIMIT_SLACK:
            out.append(Shortfall("position limit", self.position_violation, "rad", 1.0))
        if self.angle_tolerance is not None and not self.max_angle_error <= self.angle_tolerance:
            excess = self.max_angle_error - self.angle_tolerance
            out.append(Shortfall("angle", excess, "rad", self.angle_tolerance))
        if (
            self.clearance is not None
            and self.min_clearance is not None
            and self.min_clearance < self.clearance
        ):
            scale = max(self.clearance, self.tolerance)
            pair = "-".join(self.clearance_pair) if self.clearance_pair else ""
            out.append(
                Shortfall("clearance", self.clearance - self.min_clearance, "m", scale, pair)
            )
        if self.rest_reachability is not None and self.rest_reachability > 1.0 + RATE_LIMIT_SLACK:
            out.append(Shortfall("reachable from rest", self.rest_reachability - 1.0, "", 1.0))
        return tuple(out)

    @property
    def violation(self) -> float:
        """How far from feasible, one number to rank trajectories by: the shortfalls summed, each
        in units of its tolerance (0 when ``feasible``)."""
        return float(sum(s.amount / s.scale for s in self.shortfalls()))


@dataclass(frozen=True)
class Shortfall:
    """One constraint a trajectory misses (:meth:`Verification.shortfalls`).

    Attributes:
        constraint: ``error``, ``angle``, ``clearance``, ``position limit``, ``reachable from
            rest`` or ``duration`` (no finite ``t_f``).
        amount: By how much, in ``unit``: metres over the tolerance, radians over the angle
            tolerance or a limit, metres short of the clearance, the ratio over 1.
        unit: ``m``, ``rad``, ``s`` or empty (a ratio).
        scale: The constraint's own tolerance in the same unit (what ``violation`` divides by).
        where: For the clearance, the two bodies (``a-b``); else empty.
    """

    constraint: str
    amount: float
    unit: str
    scale: float
    where: str = ""

    def __str__(self) -> str:
        """``error 0.12 mm over``, ``clearance 3.1 mm short (tool/forearm_link-obstacle/post)``."""
        if self.constraint == "duration":
            if math.isinf(self.amount):
                return "no finite t_f"
            return f"t_f {1e3 * self.amount:.3g} ms shorter than the limits allow"
        if self.unit == "m":
            amount = f"{1e3 * self.amount:.3g} mm"
        elif self.unit == "rad":
            amount = f"{math.degrees(self.amount):.3g} deg"
        else:
            amount = f"{self.amount:.3g}"
        side = "short" if self.constraint == "clearance" else "over"
        text = f"{self.constraint} {amount} {side}"
        return f"{text} ({self.where})" if self.where else text


def dense_grid(n_points: int, factor: int = DENSE_CHECK_FACTOR) -> np.ndarray:
    """The dense checks' grid in ``s``: ``factor`` times as many intervals as a path of
    ``n_points`` points has, evenly spaced, both ends included (every path point, evenly spaced
    in ``s`` too, is on it)."""
    return np.linspace(0.0, 1.0, factor * (n_points - 1) + 1)


def meets_tolerances(
    problem: MinTimeProblem, ev: Evaluation, margin: float = 0.0, angle_margin: float = 0.0
) -> np.ndarray:
    """The feasibility rule, elementwise over ``ev``'s arrays: a finite ``V`` (so a finite
    ``t_f``), ``E`` within the tolerance less ``margin``, the position limits (up to
    ``POSITION_LIMIT_SLACK``) and, with an orientation task, the tool-axis angle within its
    tolerance less ``angle_margin``.
    :func:`verify` adds the clearance and reachability from rest; the solvers score samples
    with it (with margins for float32 scores), SCP's own test of a step is it plus named
    margins (:mod:`.solvers.scp.model`)."""
    ok = (
        np.isfinite(ev.speed_bound)
        & (np.asarray(ev.max_error) <= problem.tolerance - margin)
        & (np.asarray(ev.position_violation) <= POSITION_LIMIT_SLACK)
    )
    if problem.angle_tolerance is not None:
        ok &= np.asarray(ev.max_angle_error) <= problem.angle_tolerance - angle_margin
    return ok


def verify(
    problem: MinTimeProblem, theta: np.ndarray, duration: float | None = None
) -> Verification:
    """Re-verify one trajectory in float64 at the path points, run in ``duration`` (s; default:
    the duration a recipe's ``tcp_speed`` fixes, else the shortest its rate limits allow,
    ``sqrt(V)``; never shorter than that).

    ``feasible`` holds when :func:`meets_tolerances` does (the Cartesian error within the
    tolerance at every path point, every joint position limit at every path point up to
    ``POSITION_LIMIT_SLACK``, a finite ``t_f``, the angle tolerance) and, with collision
    checking, every checked pair keeps the clearance on ten times the path points
    (:meth:`~.MinTimeProblem.dense_clearance`) and, with ``reachable_from_rest``, the ends are
    reachable from rest (:meth:`~.MinTimeProblem.rest_reachability`, the exact condition).
    Velocity, acceleration and, with ``jerk_limited``, jerk limits hold by construction at
    the path points at ``sqrt(V)`` (the smallest time at which they do), so at any longer
    ``duration`` too; a ``duration`` shorter than that is not ``feasible``.
    """
    theta = problem._check_theta(theta)
    if theta.ndim != 2:
        raise InputError(f"verify takes one theta of shape {problem.theta_shape}")
    errors = problem.tracking_errors(theta)
    v = float(problem.speed_bound(theta))
    viol = float(problem.position_violation(theta))
    e = float(errors.max())
    angle = float(problem.max_angle_error(theta))
    point = Evaluation(np.asarray(v), np.asarray(e), np.asarray(viol), angle)
    feasible = bool(meets_tolerances(problem, point))
    t_min = float(np.sqrt(v))
    if problem.fixed_duration is not None:  # a recipe's plan runs in its duration, always
        duration = problem.fixed_duration
    t = t_min if duration is None else float(duration)
    if duration is not None:
        feasible = feasible and math.isfinite(t) and t >= t_min * (1.0 - RATE_LIMIT_SLACK)
    required = distance = where = None
    pair = None
    if problem.collision is not None:
        required = problem.collision.clearance
        distance, pair, where = problem.dense_clearance(theta)
        feasible = feasible and bool(distance >= required)
    reach = jerk = cycle = None
    moves = bool(np.isfinite(t) and t > 0)
    if problem.reachable_from_rest and moves:
        reach = problem.rest_reachability(theta, t)[0]
        feasible = feasible and reach <= 1.0 + RATE_LIMIT_SLACK
    if problem.jerk_limited and moves:
        d3 = np.abs(theta @ problem.p3.T) / (v**1.5 if duration is None else t**3)
        jerk = float((d3 / problem.jerk_limits[:, None]).max())
    if problem.objective == "cycle" and moves:
        cycle = problem.cycle_time(theta, t)
    return Verification(
        duration=t,
        max_error=e,
        tolerance=problem.tolerance,
        position_violation=viol,
        worst_point=int(np.argmax(errors)),
        feasible=feasible,
        max_angle_error=angle,
        angle_tolerance=problem.angle_tolerance,
        dense_max_error=problem.dense_max_error(theta),
        clearance=required,
        min_clearance=distance,
        clearance_pair=pair,
        clearance_s=where,
        rest_reachability=reach,
        max_jerk_ratio=jerk,
        min_duration=t_min,
        cycle=cycle,
    )


def best_verified(
    problem: MinTimeProblem, candidates: Sequence[tuple]
) -> tuple[str, np.ndarray, Verification]:
    """The candidate every solver returns: each ``(name, theta)`` or ``(name, theta,
    duration)`` re-verified in float64 (:func:`verify`); the feasible one with the lowest
    objective (``t_f``, or the cycle) wins or, if none is feasible, the one with the smallest
    error. Returns ``(name, theta, verification)``."""
    if not candidates:
        raise InputError("best_verified needs at least one candidate")
    verified = [
        (c[0], c[1], verify(problem, c[1], c[2] if len(c) > 2 else None)) for c in candidates
    ]
    feasible = [c for c in verified if c[2].feasible]
    if feasible:
        # (The shortest duration breaks ties where the duration is a recipe's.)
        return min(feasible, key=lambda c: (c[2].objective, c[2].min_duration))
    if problem.fixed_duration is not None:  # a recipe's speed: the one closest to it
        return min(verified, key=lambda c: (c[2].violation, c[2].min_duration))
    return min(verified, key=lambda c: c[2].max_error)
