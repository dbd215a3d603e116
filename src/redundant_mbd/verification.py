"""What the float64 re-verification of one trajectory found
(:meth:`redundant_mbd.problem.MinTimeProblem.verify` computes it) and what it misses, one
:class:`Shortfall` per constraint (:meth:`Verification.shortfalls`)."""

from __future__ import annotations

import math
from dataclasses import dataclass

from .constants import POSITION_LIMIT_SLACK, RATE_LIMIT_SLACK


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

    def shortfalls(self) -> tuple[Shortfall, ...]:
        """What the trajectory misses and by how much, one entry per missed constraint (empty
        when ``feasible``), in the order of the checks."""
        out = []
        if not (math.isfinite(self.duration) and math.isfinite(self.max_error)):
            out.append(Shortfall("duration", math.inf, "s", 1.0))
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
            return "no finite t_f"
        if self.unit == "m":
            amount = f"{1e3 * self.amount:.3g} mm"
        elif self.unit == "rad":
            amount = f"{math.degrees(self.amount):.3g} deg"
        else:
            amount = f"{self.amount:.3g}"
        side = "short" if self.constraint == "clearance" else "over"
        text = f"{self.constraint} {amount} {side}"
        return f"{text} ({self.where})" if self.where else text
