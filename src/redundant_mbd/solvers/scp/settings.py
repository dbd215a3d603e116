"""Settings of the SCP solver (:class:`SCPSettings`, every field a ``[solver.scp]`` scene key)."""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from ...exceptions import InputError

#: Conic solvers the subproblems can be given to: SCP's dense interior-point method (the default,
#: measured against clarabel in docs/benchmarks.md#a-dense-interior-point-method) and clarabel.
CONIC_SOLVERS = ("dense", "clarabel")

#: The subproblems hold the rows of about this many intervals of the path by default
#: (``SCPSettings.stride``): fewer make each subproblem cheaper, but the model then misses more
#: of what happens between its points (measured in docs/benchmarks.md#scp).
SUBPROBLEM_INTERVALS = 36


@dataclass(frozen=True)
class SCPSettings:
    """Settings of :func:`solve_scp`.

    Attributes:
        iterations: Subproblems at most, over both phases and every margin stage (> 0).
        trust_radius: Initial half-width of the trust box on the control points, rad (or m).
        min_trust_radius: A round ends when the box is smaller than this.
        max_trust_radius: The box never grows beyond this.
        accept_ratio: A step is accepted when the true merit decrease is at least this fraction
            of the model's, in (0, 1).
        shrink: Factor of the box after a rejected step, in (0, 1).
        expand: Factor of the box after an accepted step, >= 1.
        penalty: Weight ``mu`` of the violation in an elastic subproblem from a feasible
            iterate (a hard one without a solution), seconds per tolerance (> 0).
        feasibility_time_weight: In the feasibility phase (an iterate that misses a
            tolerance) the objective is the violation plus this weight times ``t / t_0``
            (``t_0``: the duration where the phase began), >= 0: ``t`` only breaks ties, so
            that recovery does not depend on how slow the start is.
        min_improvement: A round ends when the model improves the merit by less than this
            fraction, in (0, 1).
        margins: The model's margins, one stage each, decreasing, in [0, 1): in a stage with
            margin ``m`` the error cones are at ``(1 - m)`` of the tolerance and the angle cones
            at ``(1 - m)`` of the angle tolerance, while a step is taken when its true
            trajectory meets the real tolerances: the margin is the room for the linearisation
            error. A large margin allows large steps, a small one brings the answer to the
            tolerance; a stage ends when it converges, and the next starts from its answer.
        screen: A row starts in the subproblem when it is within this fraction of its limit
            (velocity, acceleration, position: of the limit's scale; cones and angle cones: of
            the tolerance), in [0, 1); the others join when the model's solution violates them.
        neighbours: A linear row (velocity, acceleration, jerk, position) in a subproblem from
            the start brings the rows of the same kind and joint at this many neighbouring
            subproblem points on each side (>= 0): a step moves the peak of a velocity or
            acceleration profile to a neighbouring point more often than anywhere else, and a
            linear row is cheap beside an error cone (docs/benchmarks.md#scp).
        generation_band: When the model's solution violates linear rows of a kind, that kind's
            rows within this fraction of their limit's scale at the solution join with them,
            in [0, 1): the nearly active rows, where the next solution goes.
        stride: The subproblems hold the rows of every ``stride``-th path point (and the last);
            a step is judged on every point (its true ``t_f``, errors and angles), so the model
            may be optimistic between its points by the polynomial's overshoot there (> 0).
            None (the default): about :data:`SUBPROBLEM_INTERVALS` intervals along the path,
            whatever its number of points.
        proximal_weight: The subproblem's objective is ``t + (w t_k / 2) ||dc||^2`` with this
            ``w`` (per rad^2, or m^2; >= 0; ``t_k`` the iterate's duration). With ``t`` alone
            the convexified problem is degenerate (many steps reach the same ``t``) and the
            interior-point solver returns the centre of that optimal face, which every row
            present moves and which the last bits of the arithmetic decide; the proximal term
            picks the shortest of the nearly optimal steps instead: steps whose linearisation
            errors are smaller, and answers that a change in the last bits of the arithmetic
            (another CPU or BLAS build) barely moves (docs/benchmarks.md#scp).
        corrections: Second-order corrections of a rejected step at most (>= 0): the subproblem
            solved again from the same iterate with its residuals shifted by what the step's
            true trajectory showed (Fletcher's second-order correction).
        restorations: Restoration solves of a rejected step from a feasible iterate at most
            (>= 0): the subproblem linearised again at the step's own trajectory (its true
            residuals and Jacobians) and solved there, hard (elastic if that has no solution),
            in a box of ``restoration_radius`` times the trust radius, until a trajectory meets
            the tolerances; the step is taken when that one is also faster than the iterate.
            The linearisation error of a long step is what brings its trajectory out of the
            tolerances, and a Newton step from the trajectory itself removes most of it, so the
            trust region can stay several times larger than the linearisation error allows.
        restoration_radius: The restoration box as a fraction of the trust radius, in (0, 1].
        generation_rounds: Re-solves of one subproblem with the rows its solution violated, at
            most (>= 0); the last solution is taken as the step even if it still violates some
            (the step is judged on the true trajectory, and they join the next subproblem).
        solver: The conic solver (:data:`CONIC_SOLVERS`): ``"dense"``, SCP's own interior-point
            method for few columns and dense cones (a subproblem it does not solve goes to
            clarabel), or ``"clarabel"``.
        solver_options: Options of clarabel's settings (``DefaultSettings`` attributes, over
            :data:`~.conic.CLARABEL_DEFAULTS`), for ``"clarabel"`` and the dense method's hand-overs.
        collision_first: With collision checking, solve without it first and repair that
            answer only if it collides (:func:`solve_scp`).
        leash: Every joint stays within this distance (rad, or m; > 0) of its range over the
            start's trajectory ``theta0``, in every phase: a plan near its start, for the
            strokes of a job, whose motions between strokes are short only if the strokes'
            plans stay near their common starts (docs/job.md). None (the default): only the
            joints' limits.
    """

    iterations: int = 200
    trust_radius: float = 0.05
    min_trust_radius: float = 1e-6
    max_trust_radius: float = 0.5
    accept_ratio: float = 0.25
    shrink: float = 0.3
    expand: float = 1.5
    penalty: float = 1.0
    feasibility_time_weight: float = 0.01
    min_improvement: float = 1e-3
    margins: tuple[float, ...] = (0.2, 0.05, 0.01, 0.002)
    screen: float = 0.1
    neighbours: int = 1
    generation_band: float = 0.05
    stride: int | None = None
    proximal_weight: float = 0.01
    corrections: int = 0
    restorations: int = 2
    restoration_radius: float = 0.1
    generation_rounds: int = 6
    solver: str = "dense"
    solver_options: Mapping[str, Any] = field(default_factory=dict)
    collision_first: bool = True
    leash: float | None = None

    def __post_init__(self) -> None:
        def need(ok: bool, key: str, rule: str) -> None:
            if not ok:
                raise InputError(f"SCP setting {key}={getattr(self, key)!r}: {rule}")

        def integer(key: str) -> bool:
            value = getattr(self, key)
            return isinstance(value, int | np.integer) and not isinstance(value, bool)

        def number(key: str) -> bool:
            value = getattr(self, key)
            return (
                isinstance(value, int | float | np.number)
                and not isinstance(value, bool)
                and math.isfinite(value)
            )

        need(integer("iterations") and self.iterations > 0, "iterations", "must be an integer > 0")
        for key in ("trust_radius", "min_trust_radius", "max_trust_radius", "penalty"):
            need(number(key) and getattr(self, key) > 0, key, "must be a number > 0")
        need(
            self.min_trust_radius <= self.trust_radius <= self.max_trust_radius,
            "trust_radius",
            f"must lie in [min_trust_radius, max_trust_radius] = "
            f"[{self.min_trust_radius}, {self.max_trust_radius}]",
        )
        for key in ("accept_ratio", "shrink", "min_improvement"):
            need(number(key) and 0 < getattr(self, key) < 1, key, "must be in (0, 1)")
        for key in ("screen", "generation_band"):
            need(number(key) and 0 <= getattr(self, key) < 1, key, "must be in [0, 1)")
        margins = tuple(self.margins) if isinstance(self.margins, list | tuple) else ()
        need(
            len(margins) > 0
            and all(isinstance(v, int | float) and 0 <= v < 1 for v in margins)
            and all(a > b for a, b in itertools.pairwise(margins)),
            "margins",
            "must be a non-empty, decreasing list of numbers in [0, 1)",
        )
        object.__setattr__(self, "margins", tuple(float(v) for v in margins))
        need(number("expand") and self.expand >= 1, "expand", "must be a number >= 1")
        need(
            number("feasibility_time_weight") and self.feasibility_time_weight >= 0,
            "feasibility_time_weight",
            "must be a number >= 0",
        )
        need(
            self.leash is None or (number("leash") and self.leash > 0),
            "leash",
            "must be a number > 0",
        )
        need(
            self.stride is None or (integer("stride") and self.stride > 0),
            "stride",
            "must be an integer > 0",
        )
        need(
            number("proximal_weight") and self.proximal_weight >= 0,
            "proximal_weight",
            "must be a number >= 0",
        )
        for key in (
            "generation_rounds",
            "corrections",
            "restorations",
            "neighbours",
        ):
            need(integer(key) and getattr(self, key) >= 0, key, "must be an integer >= 0")
        need(
            number("restoration_radius") and 0 < self.restoration_radius <= 1,
            "restoration_radius",
            "must be in (0, 1]",
        )
        need(self.solver in CONIC_SOLVERS, "solver", f"must be one of {list(CONIC_SOLVERS)}")
        need(isinstance(self.solver_options, Mapping), "solver_options", "must be a table")
        need(isinstance(self.collision_first, bool), "collision_first", "must be true or false")

    def to_dict(self) -> dict[str, object]:
        out = asdict(self)
        out["solver_options"] = dict(self.solver_options)
        return out
