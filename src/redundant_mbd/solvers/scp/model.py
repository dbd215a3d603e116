"""The true model: an iterate's exact values on every path point (duration, errors, angles,
clearances, Jacobians) and SCP's own test of a step, stricter than the re-verification by
:data:`~.constants.FEASIBILITY_MARGIN` so that a step it takes is feasible there too."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ...basis import BernsteinBasis, MonomialBasis, poly_range
from ...constants import DENSE_CHECK_FACTOR
from ...cycle import EndTimes
from ...problem import MinTimeProblem
from .constants import (
    CLEARANCE_BAND,
    CLEARANCE_MARGIN,
    DENSE_ERROR_WINDOW,
    DENSE_WINDOW,
    FEASIBILITY_MARGIN,
)
from .selection import local_min
from .settings import SUBPROBLEM_INTERVALS, SCPSettings


@dataclass
class Point:
    """The true values at one iterate (control points ``c``), all path points."""

    c: np.ndarray  # (n, d)
    duration: float
    #: What the run minimises: ``duration``, or with ``objective = "cycle"`` the duration plus
    #: the slowest joint's run-up and run-out (:meth:`MinTimeProblem.cycle_time`).
    objective: float
    residual: np.ndarray  # (task_dim, N): k(q_i) - chi_i, metres
    error: np.ndarray  # (N,) metres
    cos: np.ndarray | None  # (N,) n_i . a_i
    feasible: bool  # both real tolerances (no margin) and the position limits
    jacobian: np.ndarray | None = None  # (task_dim, n, N), on demand
    #: The tool axis's part across the normal, ``(I - n_i n_i^T) a_i``, (3, N): its length is
    #: the sine of the angle between them (the orientation task's cone, :mod:`.rows.angle`).
    across: np.ndarray | None = None
    axis_jacobian: np.ndarray | None = None  # (N, 3, n): (I - n_i n_i^T) da_i/dq, on demand
    clear: np.ndarray | None = None  # (N,) smallest checked-pair distance per point, m
    # Linearised distances near the clearance: basis rows (P, d), distance (P,), gradient (P, n).
    contacts: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
    too_close: np.ndarray | None = None  # s of dense samples below the clearance (path points ok)
    ends: EndTimes | None = None  # objective "cycle": the joints' run-up and run-out times

    def end_times(self) -> EndTimes:
        if self.ends is None:
            raise AssertionError("this point's problem has no cycle objective")
        return self.ends

    def jac(self) -> np.ndarray:
        if self.jacobian is None:
            raise AssertionError("this point was evaluated without Jacobians")
        return self.jacobian

    def cosines(self) -> np.ndarray:
        if self.cos is None:
            raise AssertionError("this point has no orientation task")
        return self.cos

    def across_normal(self) -> np.ndarray:
        if self.across is None:
            raise AssertionError("this point has no orientation task")
        return self.across

    def axis_jac(self) -> np.ndarray:
        if self.axis_jacobian is None:
            raise AssertionError("this point has no orientation task or was evaluated without")
        return self.axis_jacobian


@dataclass(frozen=True)
class Excess:
    """The largest excess of an iterate over the model's levels (``1 - margin`` of each
    tolerance, the clearance plus ``margin`` clearance units) on every path point, each in units
    of its tolerance: 0 where the level holds everywhere.

    Attributes:
        error: Of the Cartesian error, per tolerance ``eps``.
        angle: Of the sine of the tool axis's angle to the normal, per ``sin_scale`` (the sine
            of the angle tolerance: about one angle tolerance).
        clearance: Of the clearance, per clearance unit.
    """

    error: float
    angle: float = 0.0
    clearance: float = 0.0

    @property
    def total(self) -> float:
        """The sum of the three: the violation the elastic subproblems' objective weighs."""
        return self.error + self.angle + self.clearance


class Model:
    """The problem as SCP sees it: the data its subproblems share (Bernstein rows at the path
    points, the candidate points, the dense grid of the re-verification) and the true values of an
    iterate (:meth:`point`), with SCP's own test of a step (``Point.feasible``)."""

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
        #: ``objective = "cycle"``: the subproblems hold the ends' times (:mod:`.rows`).
        self.cycle = problem.objective == "cycle"
        #: A recipe's TCP speed fixes the plan's duration (s), else None.
        self.fixed = problem.fixed_duration
        #: theta = c @ to_theta.T (Bernstein control points to the problem's coefficients).
        self.to_theta = bern.change_to(problem.basis)
        self.to_control = np.linalg.inv(self.to_theta)
        #: The largest distance between two neighbouring path points (in s).
        self.spacing = float(np.diff(s).max())
        #: Monomial coefficients (descending powers) = c @ to_monomial.T.
        self.to_monomial = bern.change_to(MonomialBasis(problem.basis.degree))
        self.n, self.d = problem.n_joints, d
        self.eps = problem.tolerance
        #: The sine of the angle tolerance: the unit of the angle cones (d sin = cos(a) da, so
        #: a sine excess of ``sin_scale`` is about one angle tolerance).
        self.sin_scale = 1.0
        #: The angle tolerance, rad (0 without an orientation task).
        self.angle_tolerance = problem.angle_tolerance or 0.0
        if problem.angle_tolerance is not None:
            tol = problem.angle_tolerance
            self.cos_real = math.cos(tol - FEASIBILITY_MARGIN)
            self.sin_scale = math.sin(tol)
        #: The position limits the subproblems and the step test hold, (n,): the problem's, or
        #: narrower around the start with ``SCPSettings.leash`` (:meth:`hold_near`).
        self.lower, self.upper = problem.lower.copy(), problem.upper.copy()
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
        self.dense_s, dense_desired = problem.dense_desired(DENSE_CHECK_FACTOR)
        self.dense_desired = dense_desired.T
        #: The path points' clearance profile of the last point computed (a prior for the next).
        self._last_profile: Any = None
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

    def excess(self, point: Point, margin: float) -> Excess:
        """How far ``point`` is above the model's levels with ``margin``: the largest excess of
        each tolerance over all path points (the elastic subproblems' slacks at zero step), in
        units of the tolerances."""
        error = max(float((point.error / self.eps).max()) - (1.0 - margin), 0.0)
        angle = clearance = 0.0
        if point.across is not None:
            angle = max(float(self.sines(point.across).max()) - self.sin_level(margin), 0.0)
        if point.clear is not None:
            clearance = max(self.clear_level(margin) - float(point.clear.min()), 0.0)
        return Excess(error, angle, clearance)

    def sines(self, across: np.ndarray) -> np.ndarray:
        """The sine of each point's angle between the tool axis and the normal, per
        ``sin_scale``, from the axis's part across the normal (3, N)."""
        return np.sqrt((across**2).sum(axis=0)) / self.sin_scale

    def sin_level(self, margin: float) -> float:
        """The angle cones' radius with ``margin``: ``sin((1 - margin) tol)`` per ``sin_scale``."""
        return math.sin((1.0 - margin) * self.angle_tolerance) / self.sin_scale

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
            (clear * self.clear_unit < self.clearance + DENSE_WINDOW) & local_min(clear)
        )
        if not len(low):
            return math.inf, np.zeros(0)
        s_check = self.dense_s[self._around(low)]
        rows = self._bern.evaluate(s_check, 0)
        distance = self.collision.profile(rows @ c.T, cap=self.clearance + DENSE_WINDOW).distance
        gap = self.clearance + CLEARANCE_MARGIN - distance
        bad = (gap > 0) & local_min(-gap)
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
        high = np.flatnonzero((error > DENSE_ERROR_WINDOW * self.eps) & local_min(-error))
        if not len(high):
            return 0.0
        idx = self._around(high)
        q = np.ascontiguousarray(c @ self._bern.evaluate(self.dense_s[idx], 0).T)
        rel = self.problem.chain.relative_position_cm(q)[: self.problem.task_dim]
        return float(np.sqrt(((rel - self.dense_desired[:, idx]) ** 2).sum(axis=0)).max())

    def hold_near(self, c0: np.ndarray, leash: float) -> None:
        """Hold every joint within ``leash`` (rad, or m) of its range over the polynomial with
        control points ``c0`` (exact: the extrema from the roots of its derivative), inside the
        problem's limits: position limits of the subproblems and the step test, so that every
        iterate keeps them."""
        lo, hi = poly_range(c0 @ self.to_monomial.T, 0)
        p = self.problem
        self.lower = np.minimum(np.maximum(p.lower, lo - leash), p.upper)
        self.upper = np.maximum(np.minimum(p.upper, hi + leash), p.lower)

    def within_limits(self, c: np.ndarray, q: np.ndarray) -> bool:
        """Whether every joint keeps its position limits (less ``FEASIBILITY_MARGIN``) on the
        whole polynomial, not only at the path points ``q`` (n, N): exact (the extrema from the
        roots of the derivative) for the joints whose path points come close enough to a limit
        for the polynomial to pass it between them. Between two points ``h`` apart a function
        rises above both by at most ``M h**2 / 8``, ``M`` the largest ``|q''|`` there, which the
        control points of ``q''`` bound (convex hull of the Bernstein form). The limits are
        :attr:`lower` and :attr:`upper`."""
        degree = self.d - 1
        rise = np.zeros(self.n)  # a straight line never passes its end points
        if degree >= 2:
            curvature = degree * (degree - 1) * np.abs(np.diff(c, 2, axis=1)).max(axis=1)
            rise = curvature * self.spacing**2 / 8.0
        reach = rise + FEASIBILITY_MARGIN
        near = (q.max(axis=1) > self.upper - reach) | (q.min(axis=1) < self.lower + reach)
        if not near.any():
            return True
        lo, hi = poly_range(c[near] @ self.to_monomial.T, 0)
        return bool(
            np.all(lo >= self.lower[near] + FEASIBILITY_MARGIN)
            and np.all(hi <= self.upper[near] - FEASIBILITY_MARGIN)
        )

    def point(self, c: np.ndarray, jacobians: bool = False, duration: float | None = None) -> Point:
        """The true values at control points ``c``, run in the shortest duration its rate limits
        allow or, with ``objective = "cycle"``, in ``duration`` where that is longer (the plan's
        own duration, a variable of the cycle's subproblems)."""
        p = self.problem
        q = c @ self.b0.T  # (n, N)
        d1, d2 = c @ self.b1.T, c @ self.b2.T
        vel = np.maximum(d1 / self.vu[:, None], d1 / self.vl[:, None])
        acc = np.maximum(d2 / self.au[:, None], d2 / self.al[:, None])
        bound = max(float((vel**2).max()), float(acc.max()))
        extra = p.extra_speed_bound(self.theta(c))
        shortest = math.sqrt(bound if extra is None else max(bound, float(extra)))
        duration = shortest if duration is None or not self.cycle else max(shortest, duration)
        if self.fixed is not None:  # the recipe's duration, feasible if the rates hold there
            duration = self.fixed
        objective, ends = duration, None
        if self.cycle and math.isfinite(duration) and duration > 0:
            ends = p.end_times(self.theta(c), duration)
            objective = duration + ends.total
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
        cos = across = axis_jac = None
        if p.normals is not None:
            normals = p.normals.T  # (3, N)
            if jacobians:
                axis, daxis = p.chain.relative_axis_jacobian_cm(q_cm, p.tool_axis)
                along = np.einsum("in,icn->cn", normals, daxis)  # n . da/dq, (n, N)
                axis_jac = (daxis - normals[:, None, :] * along[None]).transpose(2, 0, 1)
            else:
                axis = p.chain.relative_axis_cm(q_cm, p.tool_axis)
            cos = np.einsum("in,ni->n", axis, p.normals)
            across = axis - normals * cos[None, :]
            ok = ok and float(cos.min()) >= self.cos_real
        below = (self.lower[:, None] - q).max()
        above = (q - self.upper[:, None]).max()
        ok = ok and max(below, above) <= -FEASIBILITY_MARGIN and math.isfinite(duration)
        ok = ok and (self.fixed is None or shortest <= self.fixed)
        # Between the path points too, where a program checks them (redundant_mbd.program).
        ok = ok and self.within_limits(c, q)
        # Between the path points, where the re-verification's dense check looks.
        ok = ok and self.dense_error(c, error) <= self.eps - FEASIBILITY_MARGIN
        clear = contacts = None
        too_close = np.zeros(0)
        if self.collision is not None:
            # Values from the clearance plus the dense window up only say "far enough".
            cap = self.clearance + DENSE_WINDOW + CLEARANCE_MARGIN
            # The last point's pair distances bound this one's (the trials are near it).
            profile = self.collision.profile(q_cm.T, cap=cap, prior=self._last_profile)
            self._last_profile = profile
            distance = profile.distance
            ok = ok and float(distance.min()) >= self.clearance + CLEARANCE_MARGIN
            clear = distance / self.clear_unit
            if ok:  # between the path points too, where the re-verification looks
                dense, too_close = self.dense_low(c, clear)
                ok = dense >= self.clearance + CLEARANCE_MARGIN
            if jacobians:
                # The closest path point is always linearised (its pairs within the band): the
                # elastic model's clearance slack at zero step is then the true excess.
                closest = p.path.s[[int(np.argmin(distance))]]
                self.collision_s = np.union1d(self.collision_s, closest)
                contacts = self.contacts(c)
        return Point(
            c=c,
            duration=duration,
            objective=objective,
            residual=residual,
            error=error,
            cos=cos,
            feasible=bool(ok),
            jacobian=jac,
            across=across,
            axis_jacobian=axis_jac,
            clear=clear,
            contacts=contacts,
            too_close=too_close,
            ends=ends,
        )
