"""Sequential convex programming (``scp``): a trust-region sequence of second-order cone programs.

The variables of each subproblem are the Bernstein control points ``c`` (n_joints x n_coeffs, rad
or m) of the joint trajectories, as a step ``dc`` from the current iterate, and ``t = t_f``:

- velocity ``vl_j t <= B1_i c_j <= vu_j t``: linear and exact;
- acceleration ``al_j t^2 <= B2_i c_j <= au_j t^2``, with ``t^2`` replaced by its tangent
  ``2 t_k t - t_k^2`` at the current ``t_k``: linear and conservative (``t^2`` is convex, so the
  tangent lies below it and every solution of the model meets the true limits);
- position limits ``lower_j <= B0_i c_j <= upper_j`` at the path points: linear and exact;
- the Cartesian error at each point, ``||k(q_i) - chi_i + J_i dq_i|| <= (1 - margin) eps +
  eps s_i``, linearised with the relative Jacobian: one second-order cone per point;
- with an orientation task, ``n_i . a(q_i) + n_i . (da/dq) dq_i >= cos((1 - margin) tol) - ...``
  with the exact ``da/dq_j = w_j x a`` of the chain (:meth:`DualChain.relative_axis_jacobian_cm`).
- with collision checking, ``d + n . (J_2(p_2) - J_1(p_1)) dq_i >= clearance + margin * unit``
  for every checked pair near the clearance at the linearised samples, from coal's witness points
  ``p_1, p_2`` and normal ``n`` (TrajOpt's linearised signed distance); a step is judged on the
  exact distances at every path point and on the re-verification's dense grid around close
  minima; with ``collision_first`` the problem is solved without collisions first.

A box of half-width ``Delta`` on ``dc`` is the trust region (:class:`_Run`). From a feasible
iterate the subproblem is hard (cones and angle rows at the stage's level ``1 - margin``, objective
``t``) and a step is taken when its true trajectory, on every path point, still meets the real
tolerances and is faster; the box then grows by ``expand``, else it shrinks by ``shrink``. The
objective also holds a small proximal term ``(proximal_weight t_k / 2) ||dc||^2``: of the many
steps that reach nearly the same ``t`` it picks the shortest. From
an infeasible iterate the error and angle rows get slacks ``s >= 0`` with an l1 exact penalty
``mu`` (TrajOpt, Schulman et al. 2014; reference code ``joschu/trajopt``, ``sco/optimizers.cpp``):
merit ``t_f + mu * (sum of the excesses in units of the tolerances)``, ratio test against
``accept_ratio``, ``mu`` times ``penalty_growth`` while a round ends infeasible. The margins run in
stages (``margins``): room for the linearisation error, large first, small at the end. A
rejected step from a feasible iterate (mostly: its trajectory left the tolerances) is restored
(``restorations``): the subproblem linearised again at that trajectory and solved there in a
smaller box, until a trajectory meets the tolerances; it is taken when that one is also
faster. Optionally a rejected step gets second-order corrections (``corrections``: the
subproblem solved again with its residuals shifted by what the step's true trajectory showed).

A subproblem holds only the rows that matter (on every ``stride``-th path point): each row kind's
local maxima within ``screen`` of its limit, the rows the last solution held active, and the rows
a rejected step's true trajectory violated at any point, each linear one with its ``neighbours``
at the next subproblem points; the model's solution is checked against the other rows of its
points and re-solved with the violated ones and the nearly active rows of their kinds
(``generation_band``; constraint generation, at most ``generation_rounds`` times). A step is
taken only if its trajectory also meets the tolerance on the re-verification's dense grid around
the path points near the tolerance, and the position limits on the whole polynomial. The returned
trajectory is the fastest of theta0, the final iterate and the best feasible iterate in the
float64 re-verification (:meth:`MinTimeProblem.verify`).
"""

from __future__ import annotations

import itertools
import logging
import math
import time
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field, replace
from typing import Any

import numpy as np
import scipy.sparse as sp
from scipy.interpolate import CubicSpline

from ..basis import BernsteinBasis, MonomialBasis, poly_range
from ..constants import DENSE_CHECK_FACTOR
from ..exceptions import InputError
from ..problem import MinTimeProblem
from .solution import Solution

logger = logging.getLogger(__name__)

#: Conic solvers the subproblems can be given to.
CONIC_SOLVERS = ("clarabel",)

#: clarabel settings SCP starts from (``solver_options`` override them): no iterative refinement
#: of the KKT solves, a large share of its time on these small subproblems for digits that SCP
#: does not use (it judges every step on the true trajectory; measured in docs/benchmarks.md#scp).
CLARABEL_DEFAULTS: Mapping[str, Any] = {"iterative_refinement_enable": False}

#: What SCP's own feasibility test keeps from the tolerances, m (errors) or rad (angles): its
#: arithmetic on control points and the float64 re-verification on monomial coefficients differ by
#: far less (conditioning of the monomial basis, tests/conftest.py), so a step it takes is feasible
#: in the re-verification too.
FEASIBILITY_MARGIN = 1e-8

#: What SCP's own clearance test keeps above the required clearance at the path points, m: room
#: for the dip of a distance between two path points (the re-verification checks ten times as
#: many points) and for GJK's precision on curved shapes.
CLEARANCE_MARGIN = 1e-4
#: Pairs closer than the clearance plus this (m) at a subproblem's points get a linearised
#: distance row: a step of the trust region's size moves a link by about this much.
CLEARANCE_BAND = 0.05
#: A step whose path points keep the clearance is also checked on the re-verification's dense
#: grid, around the path points closer than the clearance plus this, m.
DENSE_WINDOW = 0.005
#: A step whose path points meet the tolerance is also checked on the re-verification's dense
#: grid around the path points whose error is a local maximum above this fraction of the
#: tolerance: between two path points the error can rise above both.
DENSE_ERROR_WINDOW = 0.95
#: A contact starts in a subproblem when it is within this many clearance units (the larger of
#: the clearance and the tolerance) of its level; the others join when the model violates them.
CONTACT_SCREEN = 0.5

#: The subproblems hold the rows of about this many intervals of the path by default
#: (``SCPSettings.stride``): fewer make each subproblem cheaper, but the model then misses more
#: of what happens between its points (measured in docs/benchmarks.md#scp).
SUBPROBLEM_INTERVALS = 36

#: ``history["status"]`` codes of each subproblem: solved, solved to reduced accuracy, failed
#: (the iterate is kept and the trust region shrinks).
STATUS_SOLVED, STATUS_INACCURATE, STATUS_FAILED = 0, 1, 2


@dataclass(frozen=True)
class SCPSettings:
    """Settings of :func:`solve_scp`.

    Attributes:
        iterations: Subproblems at most, over all penalty rounds (> 0).
        trust_radius: Initial half-width of the trust box on the control points, rad (or m).
        min_trust_radius: A round ends when the box is smaller than this.
        max_trust_radius: The box never grows beyond this.
        accept_ratio: A step is accepted when the true merit decrease is at least this fraction
            of the model's, in (0, 1).
        shrink: Factor of the box after a rejected step, in (0, 1).
        expand: Factor of the box after an accepted step, >= 1.
        penalty: Initial weight ``mu`` of the constraint excess, seconds per tolerance (> 0).
        penalty_growth: Factor of ``mu`` when a round ends with a tolerance violated (> 1).
        max_penalty_increases: Rounds with a larger ``mu`` at most (>= 0).
        min_improvement: A round ends when the model improves the merit by less than this
            fraction, in (0, 1).
        margins: The model's margins, one stage each, decreasing, in [0, 1): in a stage with
            margin ``m`` the error cones are at ``(1 - m)`` of the tolerance and the angle rows
            at ``(1 - m)`` of the angle tolerance, while a step is taken when its true
            trajectory meets the real tolerances: the margin is the room for the linearisation
            error. A large margin allows large steps, a small one brings the answer to the
            tolerance; a stage ends when it converges, and the next starts from its answer.
        screen: A row starts in the subproblem when it is within this fraction of its limit
            (velocity, acceleration, position: of the limit's scale; cones and angle rows: of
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
        solver: The conic solver (:data:`CONIC_SOLVERS`).
        solver_options: Options passed to the conic solver's settings (clarabel:
            ``DefaultSettings`` attributes), over :data:`CLARABEL_DEFAULTS`.
        collision_first: With collision checking, solve without it first and repair that
            answer only if it collides (:func:`solve_scp`).
    """

    iterations: int = 200
    trust_radius: float = 0.05
    min_trust_radius: float = 1e-6
    max_trust_radius: float = 0.5
    accept_ratio: float = 0.25
    shrink: float = 0.3
    expand: float = 1.5
    penalty: float = 1.0
    penalty_growth: float = 10.0
    max_penalty_increases: int = 4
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
    solver: str = "clarabel"
    solver_options: Mapping[str, Any] = field(default_factory=dict)
    collision_first: bool = True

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
            number("penalty_growth") and self.penalty_growth > 1,
            "penalty_growth",
            "must be a number > 1",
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
            "max_penalty_increases",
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


@dataclass
class _Point:
    """The true values at one iterate (control points ``c``), all path points."""

    c: np.ndarray  # (n, d)
    duration: float
    residual: np.ndarray  # (task_dim, N): k(q_i) - chi_i, metres
    error: np.ndarray  # (N,) metres
    cos: np.ndarray | None  # (N,) n_i . a_i
    feasible: bool  # both real tolerances (no margin) and the position limits
    jacobian: np.ndarray | None = None  # (task_dim, n, N), on demand
    axis_jacobian: np.ndarray | None = None  # (N, n): n_i^T da_i/dq
    clear: np.ndarray | None = None  # (N,) smallest checked-pair distance per point, m
    # Linearised distances near the clearance: basis rows (P, d), distance (P,), gradient (P, n).
    contacts: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
    too_close: np.ndarray | None = None  # s of dense samples below the clearance (path points ok)

    def jac(self) -> np.ndarray:
        if self.jacobian is None:
            raise AssertionError("this point was evaluated without Jacobians")
        return self.jacobian

    def cosines(self) -> np.ndarray:
        if self.cos is None:
            raise AssertionError("this point has no orientation task")
        return self.cos

    def axis_jac(self) -> np.ndarray:
        if self.axis_jacobian is None:
            raise AssertionError("this point has no orientation task or was evaluated without")
        return self.axis_jacobian


class _Model:
    """The subproblem's data that do not change between iterations."""

    def __init__(self, problem: MinTimeProblem, settings: SCPSettings) -> None:
        self.problem = problem
        self.settings = settings
        d = problem.n_coeffs
        bern = BernsteinBasis(problem.basis.degree)
        s = problem.path.s
        # Rows of the Bernstein basis and its derivatives at the path points, (N, d).
        self.b0, self.b1, self.b2, self.b3 = (bern.evaluate(s, k) for k in (0, 1, 2, 3))
        #: The path points whose rows the subproblems may hold.
        self.candidates = np.zeros(len(s), dtype=bool)
        self.candidates[:: self.stride(settings, len(s))] = True
        self.candidates[-1] = True
        self.candidate_index = np.flatnonzero(self.candidates)
        #: The two ends (s = 0 and s = 1), where ``reachable_from_rest`` adds rows.
        self.ends = np.zeros(len(s), dtype=bool)
        self.ends[[0, -1]] = True
        #: theta = c @ to_theta.T (Bernstein control points to the problem's coefficients).
        self.to_theta = bern.change_to(problem.basis)
        self.to_control = np.linalg.inv(self.to_theta)
        #: The largest distance between two neighbouring path points (in s).
        self.spacing = float(np.diff(s).max())
        #: Monomial coefficients (descending powers) = c @ to_monomial.T.
        self.to_monomial = bern.change_to(MonomialBasis(problem.basis.degree))
        self.n, self.d = problem.n_joints, d
        self.eps = problem.tolerance
        self.cos_scale = 1.0
        #: The angle tolerance, rad (0 without an orientation task).
        self.angle_tolerance = problem.angle_tolerance or 0.0
        if problem.angle_tolerance is not None:
            tol = problem.angle_tolerance
            self.cos_real = math.cos(tol - FEASIBILITY_MARGIN)
            #: A cosine excess in units of the angle tolerance (d cos = sin(a) da near a = tol).
            self.cos_scale = tol * math.sin(tol)
        self.vu, self.vl = problem.velocity_upper, problem.velocity_lower
        self.au, self.al = problem.acceleration_upper, problem.acceleration_lower
        self.jerk = problem.jerk_limits if problem.jerk_limited else None
        self.rest = (
            (problem.rest_velocity, problem.rest_acceleration)
            if problem.reachable_from_rest
            else None
        )
        self.collision = problem.collision
        #: Clearance excesses are counted in this unit (m): the larger of the clearance and the
        #: Cartesian tolerance.
        self.clear_unit = self.eps
        #: Where pair distances are linearised (values of s): the candidate path points, and
        #: where a rejected step came too close (path points, or between them on the dense grid
        #: of the re-verification).
        self.collision_s = s[self.candidates]
        #: Samples joined :attr:`collision_s` since the iterate's contacts were computed.
        self.contacts_stale = False
        self._bern = bern
        #: The dense grid of the re-verification (DENSE_CHECK_FACTOR times the path points) and
        #: the desired path on it (the re-verification's cubic spline through the path points).
        self.dense_s = np.linspace(0.0, 1.0, DENSE_CHECK_FACTOR * (len(s) - 1) + 1)
        self.dense_desired = CubicSpline(s, problem.desired, axis=0)(self.dense_s).T
        if self.collision is not None:
            self.clearance = self.collision.clearance
            self.clear_unit = max(self.clearance, self.eps)

    @staticmethod
    def stride(settings: SCPSettings, n_points: int) -> int:
        """The stride of the subproblems' points on a path of ``n_points``."""
        if settings.stride is not None:
            return settings.stride
        return max(1, round((n_points - 1) / SUBPROBLEM_INTERVALS))

    # --- true values ------------------------------------------------------------------------

    def theta(self, c: np.ndarray) -> np.ndarray:
        return c @ self.to_theta.T

    def excess(self, point: _Point, margin: float) -> float:
        """The tolerance excess of ``point`` over the levels ``(1 - margin)``, summed over the
        path points in units of the tolerances (the l1 penalty's argument)."""
        out = float(np.maximum(point.error / self.eps - (1.0 - margin), 0.0).sum())
        if point.cos is not None:
            level = math.cos((1.0 - margin) * self.angle_tolerance)
            out += float(np.maximum(level - point.cos, 0.0).sum() / self.cos_scale)
        if point.clear is not None:
            out += float(np.maximum(self.clear_level(margin) - point.clear, 0.0).sum())
        return out

    def clear_level(self, margin: float) -> float:
        """The clearance the model asks for with ``margin``, in units of :attr:`clear_unit`."""
        return (self.clearance + margin * self.clear_unit) / self.clear_unit

    def contacts(self, c: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Linearised pair distances of the control points ``c`` at :attr:`collision_s`: basis
        rows (P, d) of their samples, distances (P,) and gradients in q (P, n), in units of
        :attr:`clear_unit`."""
        assert self.collision is not None
        rows = self._bern.evaluate(self.collision_s, 0)
        near = self.collision.near(rows @ c.T, CLEARANCE_BAND)
        basis = rows[np.array([k for k, _, _, _ in near], dtype=int)].reshape(-1, self.d)
        dist = np.array([d for _, _, d, _ in near]) / self.clear_unit
        grad = np.array([g for _, _, _, g in near]).reshape(-1, self.n) / self.clear_unit
        return basis, dist.reshape(-1), grad

    def add_collision_samples(self, s_new: np.ndarray) -> None:
        """Linearise the pair distances at ``s_new`` too (from the next contacts on)."""
        s_new = np.setdiff1d(s_new, self.collision_s)
        if len(s_new):
            self.collision_s = np.union1d(self.collision_s, s_new)
            self.contacts_stale = True

    def dense_low(self, c: np.ndarray, clear: np.ndarray) -> tuple[float, np.ndarray]:
        """The smallest pair distance (m) on the re-verification's dense grid around the path
        points whose distance is a local minimum within ``DENSE_WINDOW`` of the clearance
        (``clear``: per path
        point, in units of :attr:`clear_unit`), and the dense samples below the clearance plus
        ``CLEARANCE_MARGIN`` (their local minima)."""
        assert self.collision is not None
        # Between two path points a smooth distance dips below its samples only near a local
        # minimum of them: the intervals around the local minima within the window.
        low = np.flatnonzero(
            (clear * self.clear_unit < self.clearance + DENSE_WINDOW) & _local_min(clear)
        )
        if not len(low):
            return math.inf, np.zeros(0)
        s_check = self.dense_s[self._around(low)]
        rows = self._bern.evaluate(s_check, 0)
        distance = self.collision.profile(rows @ c.T, cap=self.clearance + DENSE_WINDOW).distance
        gap = self.clearance + CLEARANCE_MARGIN - distance
        bad = (gap > 0) & _local_min(-gap)
        return float(distance.min()), s_check[bad]

    def _around(self, points: np.ndarray) -> np.ndarray:
        """Indices of the dense grid's samples between the path points ``points`` and their
        neighbours."""
        f = DENSE_CHECK_FACTOR
        idx = np.unique((f * points[:, None] + np.arange(-f + 1, f)[None, :]).ravel())
        return idx[(idx >= 0) & (idx < len(self.dense_s))]

    def dense_error(self, c: np.ndarray, error: np.ndarray) -> float:
        """The largest Cartesian error (m) on the re-verification's dense grid around the path
        points whose error (``error``, per path point, m) is a local maximum above
        ``DENSE_ERROR_WINDOW`` of the tolerance (0 if there is none)."""
        high = np.flatnonzero((error > DENSE_ERROR_WINDOW * self.eps) & _local_min(-error))
        if not len(high):
            return 0.0
        idx = self._around(high)
        q = np.ascontiguousarray(c @ self._bern.evaluate(self.dense_s[idx], 0).T)
        rel = self.problem.chain.relative_position_cm(q)[: self.problem.task_dim]
        return float(np.sqrt(((rel - self.dense_desired[:, idx]) ** 2).sum(axis=0)).max())

    def within_limits(self, c: np.ndarray, q: np.ndarray) -> bool:
        """Whether every joint keeps its position limits (less ``FEASIBILITY_MARGIN``) on the
        whole polynomial, not only at the path points ``q`` (n, N): exact (the extrema from the
        roots of the derivative) for the joints whose path points come close enough to a limit
        for the polynomial to pass it between them. Between two points ``h`` apart a function
        rises above both by at most ``M h**2 / 8``, ``M`` the largest ``|q''|`` there, which the
        control points of ``q''`` bound (convex hull of the Bernstein form)."""
        p = self.problem
        degree = self.d - 1
        rise = np.zeros(self.n)  # a straight line never passes its end points
        if degree >= 2:
            curvature = degree * (degree - 1) * np.abs(np.diff(c, 2, axis=1)).max(axis=1)
            rise = curvature * self.spacing**2 / 8.0
        reach = rise + FEASIBILITY_MARGIN
        near = (q.max(axis=1) > p.upper - reach) | (q.min(axis=1) < p.lower + reach)
        if not near.any():
            return True
        lo, hi = poly_range(c[near] @ self.to_monomial.T, 0)
        return bool(
            np.all(lo >= p.lower[near] + FEASIBILITY_MARGIN)
            and np.all(hi <= p.upper[near] - FEASIBILITY_MARGIN)
        )

    def point(self, c: np.ndarray, jacobians: bool = False) -> _Point:
        p = self.problem
        q = c @ self.b0.T  # (n, N)
        d1, d2 = c @ self.b1.T, c @ self.b2.T
        vel = np.maximum(d1 / self.vu[:, None], d1 / self.vl[:, None])
        acc = np.maximum(d2 / self.au[:, None], d2 / self.al[:, None])
        bound = max(float((vel**2).max()), float(acc.max()))
        extra = p.extra_speed_bound(self.theta(c))
        duration = math.sqrt(bound if extra is None else max(bound, float(extra)))
        q_cm = np.ascontiguousarray(q)
        jac = None
        if jacobians:
            rel, jac = p.chain.relative_position_jacobian_cm(q_cm)
            jac = jac[: p.task_dim]
        else:
            rel = p.chain.relative_position_cm(q_cm)
        residual = rel[: p.task_dim] - p.desired.T
        error = np.sqrt((residual**2).sum(axis=0))
        ok = float(error.max()) <= self.eps - FEASIBILITY_MARGIN
        cos = axis_jac = None
        if p.normals is not None:
            if jacobians:
                axis, daxis = p.chain.relative_axis_jacobian_cm(q_cm, p.tool_axis)
                axis_jac = np.einsum("in,icn->nc", p.normals.T, daxis)
            else:
                axis = p.chain.relative_axis_cm(q_cm, p.tool_axis)
            cos = np.einsum("in,ni->n", axis, p.normals)
            ok = ok and float(cos.min()) >= self.cos_real
        below = (p.lower[:, None] - q).max()
        above = (q - p.upper[:, None]).max()
        ok = ok and max(below, above) <= -FEASIBILITY_MARGIN and math.isfinite(duration)
        # Between the path points too, where a program checks them (redundant_mbd.program).
        ok = ok and self.within_limits(c, q)
        # Between the path points, where the re-verification's dense check looks.
        ok = ok and self.dense_error(c, error) <= self.eps - FEASIBILITY_MARGIN
        clear = contacts = None
        too_close = np.zeros(0)
        if self.collision is not None:
            # Values from the clearance plus the dense window up only say "far enough".
            cap = self.clearance + DENSE_WINDOW + CLEARANCE_MARGIN
            distance = self.collision.profile(q_cm.T, cap=cap).distance
            ok = ok and float(distance.min()) >= self.clearance + CLEARANCE_MARGIN
            clear = distance / self.clear_unit
            if ok:  # between the path points too, where the re-verification looks
                dense, too_close = self.dense_low(c, clear)
                ok = dense >= self.clearance + CLEARANCE_MARGIN
            if jacobians:
                contacts = self.contacts(c)
        return _Point(
            c=c,
            duration=duration,
            residual=residual,
            error=error,
            cos=cos,
            feasible=bool(ok),
            jacobian=jac,
            axis_jacobian=axis_jac,
            clear=clear,
            contacts=contacts,
            too_close=too_close,
        )


class _Subproblem:
    """One convexified subproblem at an iterate: its rows, built on demand, and its solves.

    ``penalty`` None: the iterate is feasible, the error cones and angle rows are hard (at the
    stage's level ``1 - margin``) and the objective is ``t``; otherwise they are elastic with the
    l1 penalty ``penalty``.
    """

    def __init__(
        self,
        model: _Model,
        at: _Point,
        radius: float,
        penalty: float | None,
        margin: float,
        working: _WorkingSet | None = None,
    ) -> None:
        self.model, self.at, self.radius, self.penalty = model, at, radius, penalty
        m, c = model, at.c
        t_k = at.duration
        n = m.n
        self.n_theta = n * m.d
        # Linear rows a_c . dc_j + a_t t <= b for every (kind, point, joint): kept as dense
        # arrays over (n, N) per kind; only the selected ones become rows of the subproblem.
        q = c @ m.b0.T  # (n, N)
        lower = np.minimum(m.problem.lower[:, None], q)  # a violated limit is not made worse
        upper = np.maximum(m.problem.upper[:, None], q)
        span = (upper - lower).max(axis=1)  # (n,)
        self.t_k = t_k
        self.kinds = [
            *_rate_kinds(m, c, t_k),
            # sign, basis, t coefficient (n,), b (n, N), scale of the row (n,), points (N,)
            (1.0, m.b0, np.zeros(n), upper - q, span, m.candidates),
            (-1.0, m.b0, np.zeros(n), q - lower, span, m.candidates),
        ]
        band = m.settings.screen
        # Rows in from the start: the local maxima along the path of each row kind and joint
        # within ``band`` of their limit (a row's neighbours follow it: the trajectory is a
        # polynomial), and the rows the last subproblem's solution held active (``working``).
        self.rows = [
            (sl <= band * scale[:, None]) & _peaks(sl, where, m.candidates)
            for sl, (_, _, _, _, scale, where) in zip(
                (b - a_t[:, None] * t_k for _, _, a_t, b, _, _ in self.kinds),
                self.kinds,
                strict=True,
            )
        ]
        keep = m.candidates
        self.level = np.full(m.problem.n_points, 1.0 - margin)
        self.clear_level = m.clear_level(margin) if m.collision is not None else 0.0
        #: The contacts (linearised pair distances) in the subproblem: within ``screen`` times
        #: the clearance unit of their level; the others join when the solution violates them.
        self.contact_rows = np.zeros(0, dtype=bool)
        if at.contacts is not None:
            self.contact_rows = at.contacts[1] - self.clear_level <= CONTACT_SCREEN
        self.cos_level = np.ones(m.problem.n_points)  # no orientation task: never used
        gap = self.level - at.error / m.eps  # >= 0 inside the cone's level
        self.cones = (gap <= band) & _local_min(gap) & keep
        self.angles = None
        if m.problem.normals is not None:
            self.cos_level = np.full(
                m.problem.n_points, math.cos((1.0 - margin) * m.angle_tolerance)
            )
            gap_a = (at.cosines() - self.cos_level) / m.cos_scale
            self.angles = (gap_a <= band) & _local_min(gap_a) & keep
        if working is not None:
            for mask, old in zip(self.rows, working.rows, strict=True):
                mask |= old
            self.cones |= working.cones
            if self.angles is not None and working.angles is not None:
                self.angles |= working.angles
        for mask, kind in zip(self.rows, self.kinds, strict=True):
            if kind[5] is m.candidates:  # a kind held at the ends only has no neighbours
                _with_neighbours(mask, m.candidate_index, m.settings.neighbours)

    # --- assembly -----------------------------------------------------------------------------

    def _build(self) -> _Matrices:
        """The subproblem's arrays: the linear rows (bounds included) and the error cones."""
        m, n, d = self.model, self.model.n, self.model.d
        nt = self.n_theta
        col_t = nt
        elastic = self.penalty is not None
        cone_idx = np.flatnonzero(self.cones)
        angle_idx = np.flatnonzero(self.angles) if self.angles is not None else np.zeros(0, int)
        contacts = None
        if self.at.contacts is not None:
            contacts = tuple(a[self.contact_rows] for a in self.at.contacts)
        n_contacts = 0 if contacts is None else len(contacts[0])
        col_se = nt + 1
        col_sa = col_se + (len(cone_idx) if elastic else 0)
        col_sc = col_sa + (len(angle_idx) if elastic else 0)
        nx = col_sc + (n_contacts if elastic else 0)
        rows = _Rows()
        ar = np.arange(d)
        for (sign, basis, a_t, b, _, _), mask in zip(self.kinds, self.rows, strict=True):
            joints, points = np.nonzero(mask)
            if not len(joints):
                continue
            idx = rows.add(b[joints, points])
            rows.put(
                np.repeat(idx, d),
                (joints[:, None] * d + ar).ravel(),
                (sign * basis[points]).ravel(),
            )
            if np.any(a_t != 0):
                rows.put(idx, np.full(len(idx), col_t), a_t[joints])
        # Angle rows: -g_i . dq_i (- scale s_a) <= n.a - cos_level.
        if len(angle_idx):
            g = self.at.axis_jac()[angle_idx]  # (P, n)
            idx = rows.add(self.at.cosines()[angle_idx] - self.cos_level[angle_idx])
            vals = -(g[:, :, None] * m.b0[angle_idx][:, None, :])  # (P, n, d)
            rows.put(np.repeat(idx, n * d), np.tile(np.arange(nt), len(idx)), vals.ravel())
            if elastic:
                rows.put(idx, col_sa + np.arange(len(idx)), np.full(len(idx), -m.cos_scale))
        # Clearance rows, in units of clear_unit: -g . dq_i (- s_c) <= d - level.
        if contacts is not None and n_contacts:
            basis, dist, grad = contacts
            idx = rows.add(dist - self.clear_level)
            vals = -(grad[:, :, None] * basis[:, None, :])  # (P, n, d)
            rows.put(np.repeat(idx, n * d), np.tile(np.arange(nt), len(idx)), vals.ravel())
            if elastic:
                rows.put(idx, col_sc + np.arange(len(idx)), -np.ones(len(idx)))
        jb = self.at.jac()[:, :, cone_idx].transpose(2, 0, 1)  # (P, task, n)
        residual = self.at.residual[:, cone_idx].T / m.eps  # (P, task)
        level = self.level[cone_idx]
        # Bounds as rows: the trust box on dc, t >= t_k / 2 (the tangent stays positive),
        # slacks >= 0.
        idx = rows.add(np.full(2 * nt, self.radius))
        rows.put(idx, np.concatenate([np.arange(nt), np.arange(nt)]), np.repeat([1.0, -1.0], nt))
        idx = rows.add(np.concatenate([[-0.5 * self.t_k], np.zeros(nx - nt - 1)]))
        rows.put(idx, np.arange(nt, nx), -np.ones(nx - nt))
        n_linear = rows.n
        cost = np.zeros(nx)
        cost[col_t] = 1.0
        if elastic:
            cost[col_se:] = self.penalty
        k = len(cone_idx)
        task = jb.shape[1]
        size = 1 + task
        if k:
            # (level (+ s_e), residual + J dq / eps) in the second-order cone, per point.
            body = -(jb[:, :, :, None] * m.b0[cone_idx][:, None, None, :]) / m.eps
            head = rows.add(np.column_stack([level, residual]).ravel())[::size]
            if elastic:
                rows.put(head, col_se + np.arange(k), -np.ones(k))
            rows_body = (head[:, None] + 1 + np.arange(task)[None, :]).ravel()
            rows.put(np.repeat(rows_body, n * d), np.tile(np.arange(nt), k * task), body.ravel())
        hessian = np.zeros(nx)  # the proximal term (w t_k / 2) ||dc||^2
        hessian[:nt] = m.settings.proximal_weight * self.t_k
        return _Matrices(
            rows.matrix(nx), np.concatenate(rows.rhs), cost, hessian, n_linear, (size, k)
        )

    def linearised(self, dc: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
        """The model's error (N,) in metres and tool-axis cosines (N,) after the step ``dc``."""
        dq = dc @ self.model.b0.T  # (n, N)
        lin = self.at.residual + np.einsum("tjn,jn->tn", self.at.jac(), dq)
        cos = None
        if self.at.axis_jacobian is not None:
            cos = self.at.cos + np.einsum("nj,jn->n", self.at.axis_jacobian, dq)
        return np.sqrt((lin**2).sum(axis=0)), cos

    def _kind_values(self, dc: np.ndarray, t: float) -> list[np.ndarray]:
        """Each row kind's value ``sign * basis dc + a_t t`` (n, N) at ``(dc, t)``; the kinds
        of one basis (both signs) share its product."""
        products: dict[int, np.ndarray] = {}
        values = []
        for sign, basis, a_t, _, _, _ in self.kinds:
            if id(basis) not in products:
                products[id(basis)] = dc @ basis.T
            values.append(sign * products[id(basis)] + a_t[:, None] * t)
        return values

    def _violated(self, dc: np.ndarray, t: float) -> int:
        """Adds the rows and cones that the model's solution ``(dc, t)`` violates; their count."""
        m = self.model
        added = 0
        tol = 1e-9
        band = m.settings.generation_band
        values = self._kind_values(dc, t)
        for value, (_, _, _, b, scale, where), mask in zip(
            values, self.kinds, self.rows, strict=True
        ):
            bad = (value > b + tol * scale[:, None]) & ~mask & where
            if bad.any():
                added += int(bad.sum())
                mask |= bad
                if band > 0:  # the nearly active rows of the kind join too
                    mask |= (value >= b - band * scale[:, None]) & where
        error, cos = self.linearised(dc)
        bad = (error / m.eps > self.level + tol) & ~self.cones & m.candidates
        added += int(bad.sum())
        self.cones |= bad
        if self.angles is not None and cos is not None:
            bad = (cos < self.cos_level - tol) & ~self.angles & m.candidates
            added += int(bad.sum())
            self.angles |= bad
        if self.at.contacts is not None:
            basis, dist, grad = self.at.contacts
            model = dist + np.einsum("pj,pj->p", grad, basis @ dc.T)
            bad = (model < self.clear_level - tol) & ~self.contact_rows
            added += int(bad.sum())
            self.contact_rows |= bad
        return added

    def solve(self) -> tuple[np.ndarray | None, float, int, int]:
        """``(dc, model value, status, rows)``: the model's step, or None when it failed; the
        model value is its t (or merit) without the proximal term."""
        m = self.model
        rows = 0
        rounds = m.settings.generation_rounds
        for k in range(rounds + 1):
            mats = self._build()
            rows += mats.rows
            try:
                x, status = _clarabel(mats, m.settings.solver_options)
            except Exception as exc:  # a failing conic solve: the iterate is kept
                logger.info("scp: the %s solve raised %s", m.settings.solver, exc)
                return None, math.inf, STATUS_FAILED, rows
            if x is None:
                return None, math.inf, status, rows
            dc = x[: self.n_theta].reshape(m.n, m.d)
            t = float(x[self.n_theta])
            # The last round's solution is kept even if it violates rows left out: the step is
            # judged on the true trajectory, and those rows join the next subproblem.
            if self._violated(dc, t) == 0 or k == rounds:
                self.t = t
                self.working = self._active(dc, t)
                return dc, float(mats.cost @ x), status, rows
        raise AssertionError("unreachable")

    def learn(self, trial: _Point) -> None:
        """Adds to the working set the rows at any path point (not only the subproblem's) that
        the step's true trajectory ``trial`` violates at the model's ``t``: what made the model
        optimistic between its points."""
        m, t = self.model, self.t
        c = trial.c
        # Excess of each row over the model's bound at the trial's control points (the row's
        # value at the trial, less its right-hand side, at the model's t); its local maxima
        # along the path join.
        work = self.working
        dc = c - self.at.c
        values = self._kind_values(dc, t)
        for value, mask, (_, _, _, b, _, where) in zip(values, work.rows, self.kinds, strict=True):
            ex = value - b
            # Any path point's row may join (a kind held at a few points: those points only).
            peaks = _local_min(-ex) if where is m.candidates else where
            mask |= (ex > 0) & peaks
        gap = trial.error / m.eps - self.level
        work.cones |= (gap > 0) & _local_min(-gap)
        if work.angles is not None and trial.cos is not None:
            gap_a = self.cos_level - trial.cos
            work.angles |= (gap_a > 0) & _local_min(-gap_a)
        if trial.clear is not None:
            gap_c = self.clear_level - trial.clear
            m.add_collision_samples(m.problem.path.s[(gap_c > 0) & _local_min(-gap_c)])
        if trial.too_close is not None:
            m.add_collision_samples(trial.too_close)

    def _active(self, dc: np.ndarray, t: float) -> _WorkingSet:
        """The rows, cones and angle rows that the model's solution holds (nearly) active."""
        m, tol = self.model, 1e-6
        rows = []
        values = self._kind_values(dc, t)
        for value, (_, _, _, b, scale, _), mask in zip(values, self.kinds, self.rows, strict=True):
            rows.append(mask & (value >= b - tol * scale[:, None]))
        error, cos = self.linearised(dc)
        cones = self.cones & (error / m.eps >= self.level - tol)
        angles = None
        if cos is not None and self.angles is not None:
            angles = self.angles & (cos <= self.cos_level + tol * m.cos_scale)
        return _WorkingSet(rows, cones, angles)


def _rate_kinds(m: _Model, c: np.ndarray, t_k: float) -> list[tuple]:
    """The rows of the time scaling at control points ``c`` and duration ``t_k``, as kinds
    ``(sign, basis, t coefficient (n,), b (n, N), scale (n,), points (N,))`` of
    ``sign * basis_i dc_j + a_t_j t <= b_ji``: velocity ``|B1 c| <= v t`` (exact), acceleration
    ``|B2 c| <= a t**2`` with ``t**2`` replaced by its tangent at ``t_k``, ``2 t_k t - t_k**2``,
    jerk (``jerk_limited``) ``|B3 c| <= j t**3`` with the tangent ``3 t_k**2 t - 2 t_k**3``
    (both tangents lie below the convex powers: every solution of the model keeps the true
    limits), and with ``reachable_from_rest`` the same velocity and acceleration rows at the ends
    with the reduced limits."""
    n = m.n
    d1, d2 = c @ m.b1.T, c @ m.b2.T
    every = m.candidates

    def velocity(vu: np.ndarray, vl: np.ndarray, where: np.ndarray) -> list[tuple]:
        return [
            (1.0, m.b1, -vu, -d1, vu * t_k, where),
            (-1.0, m.b1, vl, d1, -vl * t_k, where),
        ]

    def acceleration(au: np.ndarray, al: np.ndarray, where: np.ndarray) -> list[tuple]:
        return [
            (1.0, m.b2, -2.0 * au * t_k, -d2 - (au * t_k**2)[:, None], au * t_k**2, where),
            (-1.0, m.b2, 2.0 * al * t_k, d2 + (al * t_k**2)[:, None], -al * t_k**2, where),
        ]

    kinds = velocity(m.vu, m.vl, every) + acceleration(m.au, m.al, every)
    if m.jerk is not None:
        d3, ju = c @ m.b3.T, m.jerk
        kinds += [
            (1.0, m.b3, -3.0 * ju * t_k**2, -d3 - (2.0 * ju * t_k**3)[:, None], ju * t_k**3, every),
            (-1.0, m.b3, -3.0 * ju * t_k**2, d3 - (2.0 * ju * t_k**3)[:, None], ju * t_k**3, every),
        ]
    if m.rest is not None:
        rv, ra = m.rest
        kinds += velocity(rv, -rv, m.ends) + acceleration(ra, -ra, m.ends)
    assert all(len(k[2]) == n for k in kinds)
    return kinds


@dataclass
class _WorkingSet:
    """Masks of the rows a subproblem's solution held active, carried to the next subproblem."""

    rows: list[np.ndarray]
    cones: np.ndarray
    angles: np.ndarray | None


def _peaks(values: np.ndarray, where: np.ndarray, candidates: np.ndarray) -> np.ndarray:
    """The rows of a kind that may join (n, N): its local minima along the path among the
    candidate points, or every point of a kind held at a few points only (the ends)."""
    if where is candidates:
        return _local_min(values) & where
    return np.broadcast_to(where, values.shape)


def _with_neighbours(mask: np.ndarray, index: np.ndarray, width: int) -> None:
    """Sets in ``mask`` (n, N), in place, the ``width`` neighbours on each side along ``index``
    (the subproblem points) of every point set there."""
    held = mask[:, index]
    out = held.copy()
    for k in range(1, width + 1):
        out[:, k:] |= held[:, :-k]
        out[:, :-k] |= held[:, k:]
    mask[:, index] = out


def _local_min(values: np.ndarray) -> np.ndarray:
    """Where ``values`` (..., N) is a local minimum along its last axis (ends included)."""
    out = np.ones(values.shape, dtype=bool)
    out[..., 1:] &= values[..., 1:] <= values[..., :-1]
    out[..., :-1] &= values[..., :-1] <= values[..., 1:]
    return out


class _Rows:
    """Sparse rows collected block by block (COO triplets and right-hand sides)."""

    def __init__(self) -> None:
        self.r: list[Any] = []
        self.c: list[Any] = []
        self.v: list[Any] = []
        self.rhs: list[Any] = []
        self.n = 0

    def add(self, rhs: np.ndarray) -> np.ndarray:
        """Reserve ``len(rhs)`` rows; their indices."""
        idx = self.n + np.arange(len(rhs))
        self.rhs.append(np.asarray(rhs, dtype=float))
        self.n += len(rhs)
        return idx

    def put(self, rows: Any, cols: Any, values: Any) -> None:
        self.r.append(np.asarray(rows))
        self.c.append(np.asarray(cols))
        self.v.append(np.asarray(values, dtype=float))

    def matrix(self, n_cols: int) -> sp.csc_matrix:
        if not self.v:
            return sp.csc_matrix((self.n, n_cols))
        return sp.csc_matrix(
            (np.concatenate(self.v), (np.concatenate(self.r), np.concatenate(self.c))),
            shape=(self.n, n_cols),
        )


@dataclass
class _Matrices:
    """``min cost . x + x . diag(hessian) x / 2`` s.t. ``b - a x`` in the cones: the first
    ``n_linear`` rows nonnegative, then ``cones = (size, count)`` second-order cones of
    dimension ``size``."""

    a: sp.csc_matrix
    b: np.ndarray
    cost: np.ndarray
    hessian: np.ndarray
    n_linear: int
    cones: tuple[int, int]

    @property
    def rows(self) -> int:
        return int(self.a.shape[0])


def _clarabel(mats: _Matrices, options: Mapping[str, Any]) -> tuple[np.ndarray | None, int]:
    import clarabel

    nx = len(mats.cost)
    size, count = mats.cones
    cones = [clarabel.NonnegativeConeT(mats.n_linear)]
    cones += [clarabel.SecondOrderConeT(size)] * count
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    for key, value in {**CLARABEL_DEFAULTS, **options}.items():
        setattr(settings, key, value)
    on = np.flatnonzero(mats.hessian)
    indptr = np.searchsorted(on, np.arange(nx + 1))
    hessian = sp.csc_matrix((mats.hessian[on], on, indptr), shape=(nx, nx))
    solution = clarabel.DefaultSolver(hessian, mats.cost, mats.a, mats.b, cones, settings).solve()
    name = str(solution.status)
    if name.endswith("AlmostSolved"):
        return np.asarray(solution.x), STATUS_INACCURATE
    if name.endswith("Solved"):
        return np.asarray(solution.x), STATUS_SOLVED
    logger.info("scp: clarabel status %s", name)
    return None, STATUS_FAILED


HISTORY_KEYS = (
    "duration",
    "max_error",
    "max_angle_error",
    "trust_radius",
    "margin",
    "penalty",
    "model_improvement",
    "true_improvement",
    "linearisation_error",
    "accepted",
    "restorations",
    "status",
    "rows",
)


class _Run:
    """The state of one SCP solve: the iterate, the trust region, the margin stage, the penalty.

    While the iterate misses a tolerance the subproblems are elastic and a step is judged by the
    l1 merit ``t_f + mu * excess`` (ratio test). Once it meets them the subproblems are hard
    and a step is taken when its true trajectory still meets them and is faster (the model's
    ``t`` is exact for the velocity rows and conservative for the acceleration rows, so the true
    ``t_f`` is never above the model's); a hard subproblem without a solution (points above the
    stage's level that the box cannot bring back) is solved again elastic.
    """

    def __init__(self, model: _Model, current: _Point) -> None:
        self.model = model
        self.settings = model.settings
        self.current = current
        self.best = current if current.feasible else None
        self.radius = self.settings.trust_radius
        self.stage = 0
        self.penalty = self.settings.penalty
        self.raises = 0
        self.evaluations = 1
        self.finished = False
        self.history: dict[str, list[float]] = {key: [] for key in HISTORY_KEYS}
        self.working: _WorkingSet | None = None

    @property
    def margin(self) -> float:
        return self.settings.margins[self.stage]

    def merit(self, point: _Point) -> float:
        return point.duration + self.penalty * self.model.excess(point, self.margin)

    def _judge(
        self, trial: _Point, before: float, model_gain: float, elastic: bool
    ) -> tuple[bool, float]:
        """(accepted, true gain) of a step to ``trial``."""
        true_gain = before - (self.merit(trial) if elastic else trial.duration)
        if elastic and not self.current.feasible:
            return true_gain >= self.settings.accept_ratio * model_gain, true_gain
        return trial.feasible and true_gain > 0, true_gain  # a feasible iterate stays feasible

    def _solve(
        self, at: _Point, radius: float, elastic: bool
    ) -> tuple[_Subproblem, np.ndarray | None, float, int, int, bool]:
        """The subproblem at ``at`` in a box of ``radius``, hard unless ``elastic``, and solved
        again elastic when the hard one has no solution. ``(subproblem, step or None, model
        value, status, rows, elastic)``."""
        penalty = self.penalty if elastic else None
        sub = _Subproblem(self.model, at, radius, penalty, self.margin, self.working)
        dc, value, status, rows = sub.solve()
        if dc is None and not elastic:
            elastic = True
            sub = _Subproblem(self.model, at, radius, self.penalty, self.margin, self.working)
            dc, value, status, more = sub.solve()
            rows += more
        return sub, dc, value, status, rows, elastic

    def _restore(self, trial: _Point, duration: float) -> tuple[_Point | None, int, int, int]:
        """Restoration of a rejected step from a feasible iterate whose duration is
        ``duration``: from the step's trajectory ``trial``, subproblems linearised there (hard at
        the stage's level, elastic if that has no solution; objective ``t``, box
        ``restoration_radius`` times the trust radius) until a trajectory meets the real
        tolerances. ``(that trajectory if it is also faster than duration, else None; solves,
        worst status, rows)``."""
        st, model = self.settings, self.model
        point = model.point(trial.c, jacobians=True)
        self.evaluations += 1
        radius = st.restoration_radius * self.radius
        status = rows = 0
        for k in range(st.restorations):
            sub, dc, _, status_k, more, _ = self._solve(point, radius, elastic=False)
            rows += more
            status = max(status, status_k)
            if dc is None:
                return None, k + 1, status, rows
            self.working = sub.working
            point = model.point(point.c + dc, jacobians=True)
            self.evaluations += 1
            if point.feasible:
                return (point if point.duration < duration else None), k + 1, status, rows
            sub.learn(point)
        return None, st.restorations, status, rows

    def step(self) -> dict[str, float]:
        """Solve one subproblem, judge its step, update the state; the history entry."""
        st, current = self.settings, self.current
        sub, dc, model_value, status, rows, elastic = self._solve(
            current, self.radius, elastic=not current.feasible
        )
        if dc is not None:
            self.working = sub.working
        before = self.merit(current) if elastic else current.duration
        model_gain = before - model_value
        true_gain = lin = math.nan
        accepted = False
        restorations = 0
        if dc is None:
            self.radius *= st.shrink
        elif model_gain > st.min_improvement * before:
            trial = self.model.point(current.c + dc)
            self.evaluations += 1
            lin = _linearisation_error(self.model, sub, dc, trial)
            accepted, true_gain = self._judge(trial, before, model_gain, elastic)
            if not accepted:
                sub.learn(trial)
            for _ in range(st.corrections if not accepted else 0):
                # Second-order correction: the same model with the residuals shifted by what
                # the step's true trajectory showed, solved again from the same iterate.
                sub = _Subproblem(
                    self.model,
                    _shifted(current, sub, dc, trial),
                    self.radius,
                    self.penalty if elastic else None,
                    self.margin,
                    self.working,
                )
                dc2, _, status2, more = sub.solve()
                rows += more
                status = max(status, status2)
                if dc2 is None:
                    break
                dc, trial = dc2, self.model.point(current.c + dc2)
                self.evaluations += 1
                accepted, true_gain = self._judge(trial, before, model_gain, elastic)
                if not accepted:
                    sub.learn(trial)
                self.working = sub.working
            if not accepted and not elastic and st.restorations:
                restored, restorations, status_r, more = self._restore(trial, current.duration)
                rows += more
                status = max(status, status_r)
                if restored is not None:
                    accepted, true_gain, trial = True, before - restored.duration, restored
            if accepted:
                self.radius = min(self.radius * st.expand, st.max_trust_radius)
                self.current = (
                    trial if trial.jacobian is not None else self.model.point(trial.c, True)
                )
                if self.current.feasible and (
                    self.best is None or self.current.duration < self.best.duration
                ):
                    self.best = self.current
            else:
                self.radius *= st.shrink
                if self.model.contacts_stale:  # the rejected step came close at other points
                    self.model.contacts_stale = False
                    self.current = replace(current, contacts=self.model.contacts(current.c))
        converged = (dc is not None and model_gain <= st.min_improvement * before) or (
            self.radius < st.min_trust_radius
        )
        entry = {
            "duration": self.current.duration,
            "max_error": float(self.current.error.max()),
            "max_angle_error": _max_angle(self.current),
            "trust_radius": self.radius,
            "margin": self.margin,
            "penalty": self.penalty,
            "model_improvement": model_gain,
            "true_improvement": true_gain,
            "linearisation_error": lin,
            "accepted": float(accepted),
            "restorations": float(restorations),
            "status": float(status),
            "rows": float(rows),
        }
        for key, value in entry.items():
            self.history[key].append(value)
        if converged:
            if not self.current.feasible and self.raises < st.max_penalty_increases:
                self.raises += 1
                self.penalty *= st.penalty_growth
                self.radius = max(self.radius, st.trust_radius)
            elif self.current.feasible and self.stage + 1 < len(st.margins):
                self.stage += 1
                self.radius = max(self.radius, 0.1 * st.trust_radius)
            else:
                self.finished = True
        return entry


def solve_scp(
    problem: MinTimeProblem,
    theta0: np.ndarray,
    settings: SCPSettings | None = None,
    callback: Any = None,
) -> Solution:
    """Minimise ``t_f`` s.t. the tolerances and the joint limits by sequential convex programming.

    With collision checking (``problem.collision``) and ``settings.collision_first`` (the
    default), the problem is first solved without it: if that answer keeps the clearance it is
    the answer (no collision row can make a plan faster); otherwise the collision-aware solve
    starts from it, and from ``theta0`` too when that does not end feasible.

    Args:
        problem: The problem (any URDF pair, 2D or 3D path, with or without an orientation task,
            with or without collision checking).
        theta0: Initial coefficients, shape (n_joints, n_coeffs); feasible or not.
        settings: Solver settings (default :class:`SCPSettings`).
        callback: Called after every subproblem with the iteration index and the history entry.

    Returns:
        The re-verified result (the shared result type of every method), ``history`` with one
        entry per subproblem: ``duration``, ``max_error``, ``max_angle_error`` of the iterate,
        ``trust_radius``, ``margin``, ``penalty``, ``model_improvement``, ``true_improvement``,
        ``linearisation_error`` (units of the tolerance), ``accepted`` (1/0), ``status``
        (:data:`STATUS_SOLVED`, ...; the worst of the iteration's solves) and ``rows`` (summed
        over the iteration's solves); the solves of every phase one after the other.
    """
    settings = settings or SCPSettings()
    theta0 = np.asarray(problem._check_theta(theta0), dtype=float)
    if theta0.ndim != 2:
        raise InputError(f"theta0 must have shape {problem.theta_shape}, got {theta0.shape}")
    start = time.perf_counter()
    runs: list[_Run] = []
    candidates = [("initial", theta0)]
    counter = itertools.count()

    def numbered(k: int, entry: dict[str, float]) -> None:
        if callback is not None:
            callback(next(counter), entry)

    def phase(target: MinTimeProblem, start_theta: np.ndarray, name: str) -> list:
        """One solve from ``start_theta``; its candidates (also added to ``candidates``)."""
        run, model = _run(target, start_theta, settings, numbered)
        runs.append(run)
        found = [(f"{name}iterate", model.theta(run.current.c))]
        if run.best is not None and run.best is not run.current:
            found.append((f"{name}best feasible iterate", model.theta(run.best.c)))
        candidates.extend(found)
        return found

    if problem.collision is not None and settings.collision_first:
        _, free, ver = problem.best_verified(
            phase(problem.without_collision(), theta0, "collision-free problem's ")
        )
        if not ver.feasible and not problem.best_verified(phase(problem, free, ""))[2].feasible:
            phase(problem, theta0, "from theta0: ")
    else:
        phase(problem, theta0, "")
    source, theta, ver = problem.best_verified(candidates)
    return Solution.verified(
        problem,
        theta,
        theta0,
        source,
        time.perf_counter() - start,
        sum(run.evaluations for run in runs),
        {
            key: np.concatenate([run.history[key] for run in runs]).astype(float)
            for key in HISTORY_KEYS
        },
        settings,
        verification=ver,
    )


def _run(
    problem: MinTimeProblem, theta0: np.ndarray, settings: SCPSettings, callback: Any
) -> tuple[_Run, _Model]:
    """One SCP solve from ``theta0``: its final state and model."""
    model = _Model(problem, settings)
    run = _Run(model, model.point(theta0 @ model.to_control.T, jacobians=True))
    for k in range(settings.iterations):
        entry = run.step()
        callback(k, entry)
        if run.finished:
            break
    return run, model


def solve_scp_batch(
    problem: MinTimeProblem, theta0: np.ndarray, settings: SCPSettings | None = None
) -> list[Solution]:
    """:func:`solve_scp` for every start of ``theta0`` (n_starts, n_joints, n_coeffs), side by
    side on ``REDUNDANT_MBD_THREADS`` workers (default: the CPU count; forked processes where
    that is safe, else threads: :func:`redundant_mbd.workers.map_parallel`); each start's
    arithmetic is the same as alone."""
    from ..workers import map_parallel

    theta0 = np.asarray(theta0, dtype=float)
    if theta0.ndim != 3:
        raise InputError(
            f"theta0 must have shape (n_starts, n_joints, n_coeffs), got {theta0.shape}"
        )
    return map_parallel(lambda t0: solve_scp(problem, t0, settings), list(theta0))


def _linearisation_error(model: _Model, sub: _Subproblem, dc: np.ndarray, trial: _Point) -> float:
    """Largest difference between the model's and the true errors (and angle cosines) of a
    step, in units of the tolerances."""
    error, cos = sub.linearised(dc)
    lin = float(np.abs(trial.error - error).max()) / model.eps
    if cos is not None and trial.cos is not None:
        lin = max(lin, float(np.abs(trial.cos - cos).max()) / model.cos_scale)
    return lin


def _shifted(current: _Point, sub: _Subproblem, dc: np.ndarray, trial: _Point) -> _Point:
    """``current`` with its residuals (and cosines) shifted so that the model, at the step
    ``dc``, predicts the trial's true values: ``r + J dq -> r_trial + J (dq' - dq)``."""
    dq = dc @ sub.model.b0.T
    residual = trial.residual - np.einsum("tjn,jn->tn", current.jac(), dq)
    cos = None
    if trial.cos is not None and current.axis_jacobian is not None:
        cos = trial.cos - np.einsum("nj,jn->n", current.axis_jacobian, dq)
    return replace(current, residual=residual, error=np.sqrt((residual**2).sum(axis=0)), cos=cos)


def _max_angle(point: _Point) -> float:
    if point.cos is None:
        return 0.0
    return float(np.arccos(np.clip(point.cos, -1.0, 1.0)).max())
