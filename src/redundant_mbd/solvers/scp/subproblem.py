"""One convexified subproblem at an iterate: which rows it holds (screening, the working set,
constraint generation), its assembly from the row builders (:mod:`.rows`) and its solves."""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from ...cycle import end_slopes
from ...plan_ends import rate_limits
from . import conic
from .conic import Matrices, Rows
from .constants import CONTACT_SCREEN, STATUS_FAILED
from .model import Model, Point
from .rows import (
    EndTimeRows,
    LinearKind,
    acceleration_kinds,
    angle_cones,
    clearance_rows,
    end_time_model,
    end_time_rows,
    error_cones,
    jerk_kinds,
    linear_rows,
    position_kinds,
    velocity_kinds,
)
from .selection import local_min, peaks, with_neighbours

logger = logging.getLogger(__name__)

#: A subproblem whose rate rows (velocity, acceleration, jerk) are at least this many gives every
#: joint its own copy of ``t``: measured on recorded subproblems, a ``t`` column shared by 400-600
#: rows costs clarabel twice the time of the copies, by 800 or more three times, while below 200
#: the copies cost 5 % more (docs/history.md#where-a-spatial-starts-time-goes).
SPLIT_T_ROWS = 400

#: objective "cycle": the largest relative change of the plan's duration in one subproblem (the
#: trust radius where it is smaller).
CYCLE_TIME_BOX = 0.1
#: objective "cycle": the smallest secant step of an end state, relative to the joint's velocity
#: (position, velocity) or acceleration limit.
SECANT_FLOOR = 1e-6


@dataclass
class WorkingSet:
    """Masks of the rows a subproblem's solution held active, carried to the next subproblem."""

    rows: list[np.ndarray]
    cones: np.ndarray
    angles: np.ndarray | None


def linear_kinds(m: Model, c: np.ndarray, t_k: float) -> list[LinearKind]:
    """Every linear row kind at control points ``c`` and duration ``t_k``: velocity,
    acceleration, jerk (``jerk_limited``), the ends' velocity and acceleration with the reduced
    limits (``reachable_from_rest``) and the joint positions."""
    d1, d2 = c @ m.b1.T, c @ m.b2.T
    every = m.candidates
    kinds = velocity_kinds(m.b1, d1, t_k, m.vu, m.vl, every)
    kinds += acceleration_kinds(m.b2, d2, t_k, m.au, m.al, every)
    if m.jerk is not None:
        kinds += jerk_kinds(m.b3, c @ m.b3.T, t_k, m.jerk, every)
    if m.rest is not None:
        rv, ra = m.rest
        kinds += velocity_kinds(m.b1, d1, t_k, rv, -rv, m.ends, name="rest velocity")
        kinds += acceleration_kinds(m.b2, d2, t_k, ra, -ra, m.ends, name="rest acceleration")
    kinds += position_kinds(m.b0, c @ m.b0.T, m.lower, m.upper, every)
    return kinds


class Elastic(NamedTuple):
    """The objective of an elastic subproblem: ``time * t + violation * (s_e + s_a + s_c)``, the
    slacks the largest excess of each tolerance over its level (error cones, angle cones,
    contacts; units of the tolerances)."""

    time: float
    violation: float


class Subproblem:
    """One convexified subproblem at an iterate: its rows, built on demand, and its solves.

    ``elastic`` None: the error cones, angle cones and contacts are hard (at the stage's levels)
    and the objective is ``t``. Otherwise each of the three families has one slack, the largest
    excess of its rows over their level (an l-infinity measure, as the tolerance itself), and
    the objective is ``elastic.time * t + elastic.violation * (s_e + s_a + s_c)``. The rows
    that decide the iterate's own merit are always held (the worst point of each tolerance, the
    rate rows that set ``t_k``), so that the model at zero step is the true merit there
    (:meth:`value_at_zero`).
    """

    def __init__(
        self,
        model: Model,
        at: Point,
        radius: float,
        elastic: Elastic | None,
        margin: float,
        working: WorkingSet | None = None,
    ) -> None:
        self.model, self.at, self.radius, self.elastic = model, at, radius, elastic
        m, c = model, at.c
        t_k = at.duration
        self.n_theta = m.n * m.d
        self.t_k = t_k
        # Linear rows for every (kind, point, joint), kept as dense arrays over (n, N) per kind;
        # only the selected ones become rows of the subproblem.
        self.kinds = linear_kinds(m, c, t_k)
        band = m.settings.screen
        # Rows in from the start: the local maxima along the path of each row kind and joint
        # within ``band`` of their limit (a row's neighbours follow it: the trajectory is a
        # polynomial), and the rows the last subproblem's solution held active (``working``).
        self.rows = [
            (sl <= band * kind.scale[:, None]) & peaks(sl, kind.points, m.candidates)
            for sl, kind in zip(
                (kind.rhs - kind.t_coefficient[:, None] * t_k for kind in self.kinds),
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
        self.sin_level = np.ones(m.problem.n_points)  # no orientation task: never used
        gap = self.level - at.error / m.eps  # >= 0 inside the cone's level
        self.cones = (gap <= band) & local_min(gap) & keep
        self.angles = None
        if m.problem.normals is not None:
            self.sin_level = np.full(m.problem.n_points, m.sin_level(margin))
            gap_a = self.sin_level - m.sines(at.across_normal())
            self.angles = (gap_a <= band) & local_min(gap_a) & keep
        if working is not None:
            for mask, old in zip(self.rows, working.rows, strict=True):
                mask |= old
            self.cones |= working.cones
            if self.angles is not None and working.angles is not None:
                self.angles |= working.angles
        for mask, kind in zip(self.rows, self.kinds, strict=True):
            if kind.points is m.candidates:  # a kind held at the ends only has no neighbours
                with_neighbours(mask, m.candidate_index, m.settings.neighbours)
        self._hold_the_merit()
        self.end_model = self._end_time_model() if m.cycle else None

    def _hold_the_merit(self) -> None:
        """Holds the rows that set the iterate's own merit, at any path point: each rate kind's
        tightest row (the one that sets ``t_k``), the worst error and angle points; the closest
        path point's contacts are always there (:meth:`Model.point`)."""
        m, at = self.model, self.at
        for kind, mask in zip(self.kinds, self.rows, strict=True):
            if kind.t_coefficient.any():  # a rate row: it bounds t
                slack = (kind.rhs - kind.t_coefficient[:, None] * at.duration) / kind.scale[:, None]
                if kind.points is not m.candidates:  # a kind of a few points: those only
                    slack = np.where(kind.points, slack, np.inf)
                mask[np.unravel_index(int(np.argmin(slack)), slack.shape)] = True
        self.cones[int(np.argmax(at.error))] = True
        if self.angles is not None:
            self.angles[int(np.argmax(m.sines(at.across_normal())))] = True

    # --- assembly -----------------------------------------------------------------------------

    def _build(self) -> Matrices:
        """The subproblem's arrays: the linear rows (bounds included) and the error cones."""
        m = self.model
        nt = self.n_theta
        col_t = nt
        elastic = self.elastic is not None
        cone_idx = np.flatnonzero(self.cones)
        angle_idx = np.flatnonzero(self.angles) if self.angles is not None else np.zeros(0, int)
        contacts = None
        if self.at.contacts is not None:
            contacts = tuple(a[self.contact_rows] for a in self.at.contacts)
        n_contacts = 0 if contacts is None else len(contacts[0])
        # One slack per tolerance (elastic): error, angle, clearance.
        self.slack_cols = (nt + 1, nt + 2, nt + 3)
        first_copy = nt + 1 + (len(self.slack_cols) if elastic else 0)
        rows = Rows()
        rate_rows = sum(
            int(mask.sum())
            for kind, mask in zip(self.kinds, self.rows, strict=True)
            if kind.t_coefficient.any()
        )
        # The copies are for clarabel (the dense method takes no equalities): under "dense",
        # for the subproblems that go to clarabel (conic.dense_solve).
        n_cones = len(cone_idx) + len(angle_idx)
        to_clarabel = m.settings.solver == "clarabel" or n_cones < conic.DENSE_MIN_CONES
        split = rate_rows >= SPLIT_T_ROWS and to_clarabel
        if split:
            # One copy of t per joint, t_j = t (a zero cone), for the joint's rate rows: a
            # column of t shared by this many rows makes clarabel's factorisation dearer than
            # the equalities (docs/history.md#where-a-spatial-starts-time-goes).
            self.t_columns = first_copy + np.arange(m.n)
            idx = rows.add(np.zeros(m.n))
            rows.put(
                np.repeat(idx, 2),
                np.column_stack([self.t_columns, np.full(m.n, col_t)]).ravel(),
                np.tile([1.0, -1.0], m.n),
            )
        else:
            self.t_columns = np.full(m.n, col_t)
        nx = first_copy + (m.n if split else 0)
        #: objective "cycle": the columns of the run-up's and the run-out's time.
        self.tau_cols: tuple[int, int] | None = (nx, nx + 1) if m.cycle else None
        nx += 2 if m.cycle else 0
        n_zero = rows.n
        for kind, mask in zip(self.kinds, self.rows, strict=True):
            linear_rows(rows, kind, mask, self.t_columns)
        if contacts is not None and n_contacts:
            basis, dist, grad = contacts
            col = self.slack_cols[2] if elastic else None
            clearance_rows(rows, dist, self.clear_level, grad, basis, col)
        if self.tau_cols is not None:
            self._cycle_rows(rows, col_t)
        # Bounds as rows: the trust box on dc, t >= t_k / 2 (the tangent stays positive),
        # slacks >= 0.
        idx = rows.add(np.full(2 * nt, self.radius))
        rows.put(idx, np.concatenate([np.arange(nt), np.arange(nt)]), np.repeat([1.0, -1.0], nt))
        idx = rows.add(np.concatenate([[-0.5 * self.t_k], np.zeros(first_copy - nt - 1)]))
        rows.put(idx, np.arange(nt, first_copy), -np.ones(first_copy - nt))
        n_linear = rows.n - n_zero
        cost = np.zeros(nx)
        cost[col_t] = 1.0
        if self.elastic is not None:
            cost[col_t] = self.elastic.time
            cost[nt + 1 : first_copy] = self.elastic.violation
        if self.tau_cols is not None:
            cost[list(self.tau_cols)] = cost[col_t]
        if m.fixed is not None:  # a recipe's duration: t only bounds the rates, it costs nothing
            cost[col_t] = 0.0
        size = error_cones(
            rows,
            self.at.jac()[:, :, cone_idx].transpose(2, 0, 1),
            self.at.residual[:, cone_idx].T / m.eps,
            self.level[cone_idx],
            m.b0[cone_idx],
            m.eps,
            self.slack_cols[0] if elastic else None,
        )
        if len(angle_idx):  # cones of the same size (3D tasks only have normals)
            angle_size = angle_cones(
                rows,
                self.at.across_normal()[:, angle_idx].T,
                self.at.axis_jac()[angle_idx],
                self.sin_level[angle_idx],
                m.b0[angle_idx],
                m.sin_scale,
                self.slack_cols[1] if elastic else None,
            )
            assert angle_size == size, "angle cones and error cones of different sizes"
        hessian = np.zeros(nx)  # the proximal term (w t_k / 2) ||dc||^2
        hessian[:nt] = m.settings.proximal_weight * self.t_k
        return Matrices(
            rows.matrix(nx),
            np.concatenate(rows.rhs),
            cost,
            hessian,
            n_linear,
            (size, n_cones),
            n_zero,
        )

    def _end_time_model(self) -> EndTimeRows:
        """objective "cycle": the model of the ends' times at this iterate, with secants over
        half the largest change of each end state that the trust box allows
        (:func:`.rows.end_time_model`)."""
        m, at, t_k = self.model, self.at, self.t_k
        bases = np.stack([np.stack([b[0], b[-1]]) for b in (m.b0, m.b1, m.b2)], axis=1)
        power = np.array([1.0, 1.0 / t_k, 1.0 / t_k**2])
        # The end states in SCP's own Bernstein rows (as every row of the subproblem is built).
        states = np.einsum("ekd,jd->ekj", bases, at.c) * power[None, :, None]
        reach = np.abs(bases).sum(axis=2) * power[None, :] * self.radius  # (2, 3)
        limits = rate_limits(m.problem)
        floor = SECANT_FLOOR * np.stack([limits.velocity, limits.velocity, limits.acceleration])
        steps = np.maximum(0.5 * reach[:, :, None], floor[None])
        slopes = end_slopes(states, m.problem.home, limits, steps)
        fixed = m.fixed is not None  # the ends' states do not move with t
        return end_time_model(at.end_times().times, slopes, states, bases, t_k, fixed)

    def _cycle_rows(self, rows: Rows, col_t: int) -> None:
        """objective "cycle": the ends' times (:func:`.rows.end_time_rows`), both at least 0,
        and a box on ``t`` of the trust radius's size relative to ``t_k`` (the plan's duration is
        a variable: without it, slowing the plan could be predicted to gain without a bound)."""
        assert self.tau_cols is not None and self.end_model is not None
        end_time_rows(rows, self.end_model, col_t, self.tau_cols)
        idx = rows.add(np.zeros(2))
        rows.put(idx, list(self.tau_cols), [-1.0, -1.0])
        if self.model.fixed is not None:  # the recipe's duration: the rates must hold there
            rows.put(rows.add(np.array([self.model.fixed])), [col_t], [1.0])
            return
        box = min(self.radius, CYCLE_TIME_BOX)
        idx = rows.add(np.array([self.t_k * (1.0 + box), -self.t_k * (1.0 - box)]))
        rows.put(idx, [col_t, col_t], [1.0, -1.0])

    def linearised(self, dc: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
        """The model's error (N,) in metres and the sines of the tool axis's angles to the
        normals (N,, per ``sin_scale``) after the step ``dc``."""
        dq = dc @ self.model.b0.T  # (n, N)
        lin = self.at.residual + np.einsum("tjn,jn->tn", self.at.jac(), dq)
        sines = None
        if self.at.axis_jacobian is not None:
            across = self.at.across_normal() + np.einsum("nij,jn->in", self.at.axis_jacobian, dq)
            sines = self.model.sines(across)
        return np.sqrt((lin**2).sum(axis=0)), sines

    def _kind_values(self, dc: np.ndarray, t: float) -> list[np.ndarray]:
        """Each row kind's value ``sign * basis dc + a_t t`` (n, N) at ``(dc, t)``; the kinds
        of one basis (both signs) share its product."""
        products: dict[int, np.ndarray] = {}
        values = []
        for kind in self.kinds:
            if id(kind.basis) not in products:
                products[id(kind.basis)] = dc @ kind.basis.T
            values.append(kind.sign * products[id(kind.basis)] + kind.t_coefficient[:, None] * t)
        return values

    def _violated(self, dc: np.ndarray, t: float, slack: np.ndarray) -> int:
        """Adds the rows, cones and contacts that the model's solution ``(dc, t)`` with the
        slacks ``slack`` (error, angle, clearance; zeros when hard) violates; their count."""
        m = self.model
        added = 0
        tol = 1e-9
        band = m.settings.generation_band
        values = self._kind_values(dc, t)
        for value, kind, mask in zip(values, self.kinds, self.rows, strict=True):
            b, scale, where = kind.rhs, kind.scale, kind.points
            bad = (value > b + tol * scale[:, None]) & ~mask & where
            if bad.any():
                added += int(bad.sum())
                mask |= bad
                if band > 0:  # the nearly active rows of the kind join too
                    mask |= (value >= b - band * scale[:, None]) & where
        error, sines = self.linearised(dc)
        bad = (error / m.eps > self.level + slack[0] + tol) & ~self.cones & m.candidates
        added += int(bad.sum())
        self.cones |= bad
        if self.angles is not None and sines is not None:
            bad = (sines > self.sin_level + slack[1] + tol) & ~self.angles & m.candidates
            added += int(bad.sum())
            self.angles |= bad
        if self.at.contacts is not None:
            basis, dist, grad = self.at.contacts
            model = dist + np.einsum("pj,pj->p", grad, basis @ dc.T)
            bad = (model < self.clear_level - slack[2] - tol) & ~self.contact_rows
            added += int(bad.sum())
            self.contact_rows |= bad
        return added

    def solve(self) -> tuple[np.ndarray | None, float, int, int]:
        """``(dc, model value, status, rows)``: the model's step, or None when it failed; the
        model value is its objective (``t``, or the elastic objective) without the proximal
        term."""
        m = self.model
        rows = 0
        rounds = m.settings.generation_rounds
        for k in range(rounds + 1):
            mats = self._build()
            rows += mats.rows
            try:
                x, status = conic.solve(mats, m.settings.solver, m.settings.solver_options)
            except Exception as exc:  # a failing conic solve: the iterate is kept
                logger.info("scp: the %s solve raised %s", m.settings.solver, exc)
                return None, math.inf, STATUS_FAILED, rows
            if x is None:
                return None, math.inf, status, rows
            dc = x[: self.n_theta].reshape(m.n, m.d)
            t = float(x[self.n_theta])
            slack = np.zeros(3)
            if self.elastic is not None:
                slack = np.maximum(x[list(self.slack_cols)], 0.0)
            # The last round's solution is kept even if it violates rows left out: the step is
            # judged on the true trajectory, and those rows join the next subproblem.
            if self._violated(dc, t, slack) == 0 or k == rounds:
                self.t, self.slack = t, slack
                self.working = self._active(dc, t, slack)
                return dc, float(mats.cost @ x), status, rows
        raise AssertionError("unreachable")

    def value_at_zero(self) -> float:
        """The model's objective at the zero step, from the rows it holds: the smallest ``t``
        its rate rows allow there and, elastic, the smallest slacks its cones, angle cones and
        contacts allow (without the trust box's or the proximal term's influence)."""
        m, at = self.model, self.at
        t = 0.5 * self.t_k  # the subproblem's own lower bound on t
        for kind, mask in zip(self.kinds, self.rows, strict=True):
            a = kind.t_coefficient  # a rate row at zero step: a_j t <= b_ji, a_j < 0
            held = mask & (a < 0)[:, None]
            if held.any():
                with np.errstate(divide="ignore", invalid="ignore"):
                    t = max(t, float((kind.rhs / a[:, None])[held].max()))
        if m.cycle:  # the plan's duration t_k (>= what the rows ask) and the ends' times there
            t = max(t, self.t_k) + at.end_times().total
            if m.fixed is not None:
                t = m.fixed + at.end_times().total
        if self.elastic is None:
            return t
        error = float((at.error[self.cones] / m.eps - self.level[self.cones]).max(initial=0.0))
        angle = clearance = 0.0
        if self.angles is not None:
            gap = (m.sines(at.across_normal()) - self.sin_level)[self.angles]
            angle = float(gap.max(initial=0.0))
        if at.contacts is not None:
            gap_c = self.clear_level - at.contacts[1][self.contact_rows]
            clearance = float(gap_c.max(initial=0.0))
        return self.elastic.time * t + self.elastic.violation * (error + angle + clearance)

    def learn(self, trial: Point) -> None:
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
        for value, mask, kind in zip(values, work.rows, self.kinds, strict=True):
            ex = value - kind.rhs
            # Any path point's row may join (a kind held at a few points: those points only).
            joins = local_min(-ex) if kind.points is m.candidates else kind.points
            mask |= (ex > 0) & joins
        gap = trial.error / m.eps - self.level
        work.cones |= (gap > 0) & local_min(-gap)
        if work.angles is not None and trial.across is not None:
            gap_a = m.sines(trial.across) - self.sin_level
            work.angles |= (gap_a > 0) & local_min(-gap_a)
        if trial.clear is not None:
            gap_c = self.clear_level - trial.clear
            m.add_collision_samples(m.problem.path.s[(gap_c > 0) & local_min(-gap_c)])
        if trial.too_close is not None:
            m.add_collision_samples(trial.too_close)

    def _active(self, dc: np.ndarray, t: float, slack: np.ndarray) -> WorkingSet:
        """The rows, cones and angle cones that the model's solution holds (nearly) active."""
        m, tol = self.model, 1e-6
        rows = []
        values = self._kind_values(dc, t)
        for value, kind, mask in zip(values, self.kinds, self.rows, strict=True):
            rows.append(mask & (value >= kind.rhs - tol * kind.scale[:, None]))
        error, sines = self.linearised(dc)
        cones = self.cones & (error / m.eps >= self.level + slack[0] - tol)
        angles = None
        if sines is not None and self.angles is not None:
            angles = self.angles & (sines >= self.sin_level + slack[1] - tol)
        return WorkingSet(rows, cones, angles)
