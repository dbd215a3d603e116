"""The trust-region run of one SCP solve (:class:`Run`): the iterate, the box, the margin stage,
the penalty, one iteration in named steps (propose, try, correct, restore, move, record)."""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from .model import Model, Point
from .subproblem import Elastic, Subproblem, WorkingSet

#: A stage starts with a box of at least this fraction of ``trust_radius``; a stage whose box
#: shrank below it before its gain became small is given a box of ``trust_radius`` once.
STAGE_FLOOR = 0.1
#: A step whose largest control-point change is at least this fraction of the box fills it.
BOX_FILLED = 0.99

#: The keys of ``Solution.history`` (one entry per subproblem).
HISTORY_KEYS = (
    "duration",
    "max_error",
    "max_angle_error",
    "trust_radius",
    "margin",
    "penalty",
    "violation",
    "feasibility",
    "model_improvement",
    "true_improvement",
    "linearisation_error",
    "accepted",
    "restorations",
    "status",
    "rows",
)


@dataclass
class _Iteration:
    """What one iteration did: its subproblem and step, the merit before, the model's and the
    true gain, whether the step was taken (the values of its history entry)."""

    sub: Subproblem
    dc: np.ndarray | None
    status: int
    rows: int
    elastic: Elastic | None
    before: float
    model_gain: float
    true_gain: float = math.nan
    linearisation: float = math.nan
    accepted: bool = False
    restorations: int = 0
    feasibility: bool = False


class Run:
    """The state of one SCP solve: the iterate, the trust region, the margin stage, the penalty.

    Two phases. While the iterate misses a tolerance, the **feasibility phase**: elastic
    subproblems whose objective is the violation (the largest excess of each tolerance over
    the stage's level, in units of the tolerances) with ``t / t_0`` weighed by
    ``feasibility_time_weight`` only to break ties (``t_0``: the duration where the phase
    began), so that recovery does not depend on how slow the start is; a step is judged by the
    same measure on every path point (ratio test), and one whose trajectory meets the
    tolerances ends the phase (IPOPT's restoration phase, TrajOpt's penalty iterations). Once
    the iterate meets them, the **optimisation phase**: hard subproblems (objective ``t``), a
    step taken when its true trajectory still meets the tolerances and is faster (the model's
    ``t`` is exact for the velocity rows and conservative for the acceleration rows, so the
    true ``t_f`` is never above the model's); a hard subproblem without a solution (points
    above the stage's level that the box cannot bring back) is solved again elastic with the
    exact penalty ``t + mu * violation``. The model's value at zero step is the true merit at
    the iterate in both (:meth:`Subproblem.value_at_zero`), so a predicted gain goes to zero
    with the step. With ``objective = "cycle"`` the merit is ``t`` plus the slowest joint's
    run-up and run-out (:attr:`Point.objective`) and the plan's duration is a variable of the
    subproblems; with a recipe's ``tcp_speed`` the duration is fixed.
    """

    def __init__(self, model: Model, current: Point) -> None:
        self.model = model
        self.settings = model.settings
        self.current = current
        self.best = current if current.feasible else None
        self.radius = self.settings.trust_radius
        self.stage = 0
        self.penalty = self.settings.penalty
        #: ``t_0`` of the feasibility phase: the objective where it began.
        self.reference = current.objective
        self.evaluations = 1
        self.finished = False
        #: Whether this stage's box was reset to ``trust_radius`` already (:meth:`_converged`).
        #: Whether this stage's box was reset already (:meth:`_converged`).
        self.reset_in_stage = False
        self.history: dict[str, list[float]] = {key: [] for key in HISTORY_KEYS}
        self.working: WorkingSet | None = None

    @property
    def margin(self) -> float:
        return self.settings.margins[self.stage]

    @property
    def feasibility_phase(self) -> bool:
        """Whether the iterate misses a tolerance (the feasibility phase)."""
        return not self.current.feasible

    def elastic(self) -> Elastic:
        """The objective of an elastic subproblem now: the violation first in the feasibility
        phase, the exact penalty ``t + mu * violation`` from a feasible iterate."""
        if self.feasibility_phase:
            return Elastic(self.settings.feasibility_time_weight / self.reference, 1.0)
        return Elastic(1.0, self.penalty)

    def merit(self, point: Point, elastic: Elastic) -> float:
        """The true value of the elastic objective at ``point`` (every path point)."""
        violation = self.model.excess(point, self.margin).total
        return elastic.time * point.objective + elastic.violation * violation

    def _judge(
        self, trial: Point, before: float, model_gain: float, elastic: Elastic | None
    ) -> tuple[bool, float]:
        """(accepted, true gain) of a step to ``trial``."""
        true_gain = before - (self.merit(trial, elastic) if elastic else trial.objective)
        if elastic is not None and self.feasibility_phase:
            # Meeting the tolerances ends the phase, whatever the ratio.
            ratio_ok = true_gain >= self.settings.accept_ratio * model_gain
            return trial.feasible or ratio_ok, true_gain
        return trial.feasible and true_gain > 0, true_gain  # a feasible iterate stays feasible

    def _solve(
        self, at: Point, radius: float, elastic: bool
    ) -> tuple[Subproblem, np.ndarray | None, float, int, int, Elastic | None]:
        """The subproblem at ``at`` in a box of ``radius``, hard unless ``elastic``, and solved
        again elastic when the hard one has no solution. ``(subproblem, step or None, model
        value, status, rows, its elastic objective or None)``."""
        objective = self.elastic() if elastic else None
        sub = Subproblem(self.model, at, radius, objective, self.margin, self.working)
        dc, value, status, rows = sub.solve()
        if dc is None and objective is None:
            objective = self.elastic()
            sub = Subproblem(self.model, at, radius, objective, self.margin, self.working)
            dc, value, status, more = sub.solve()
            rows += more
        return sub, dc, value, status, rows, objective

    def _restore(self, trial: Point, objective: float) -> tuple[Point | None, int, int, int]:
        """Restoration of a rejected step from a feasible iterate whose objective is
        ``objective``: from the step's trajectory ``trial``, subproblems linearised there (hard at
        the stage's level, elastic if that has no solution; objective ``t``, box
        ``restoration_radius`` times the trust radius) until a trajectory meets the real
        tolerances. ``(that trajectory if its objective is also lower, else None; solves,
        worst status, rows)``."""
        st, model = self.settings, self.model
        point = model.point(trial.c, jacobians=True, duration=trial.duration)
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
            point = model.point(point.c + dc, jacobians=True, duration=sub.t)
            self.evaluations += 1
            if point.feasible:
                return (point if point.objective < objective else None), k + 1, status, rows
            sub.learn(point)
        return None, st.restorations, status, rows

    def step(self) -> dict[str, float]:
        """Solve one subproblem, judge its step, update the state; the history entry."""
        it = self._propose()
        if it.dc is None:
            self.radius *= self.settings.shrink
        elif it.model_gain > self.settings.min_improvement * it.before:
            trial = self._try(it)
            trial = self._correct(it, trial)
            trial = self._restore_rejected(it, trial)
            self._move(it, trial)
        entry = self._record(it)
        if self._converged(it):
            self._next_round()
        return entry

    def _propose(self) -> _Iteration:
        """The subproblem at the iterate (elastic while it misses a tolerance) and its step."""
        current = self.current
        sub, dc, model_value, status, rows, elastic = self._solve(
            current, self.radius, elastic=not current.feasible
        )
        if dc is not None:
            self.working = sub.working
        before = self.merit(current, elastic) if elastic else current.objective
        return _Iteration(
            sub,
            dc,
            status,
            rows,
            elastic,
            before,
            before - model_value,
            feasibility=self.feasibility_phase,
        )

    def _try(self, it: _Iteration) -> Point:
        """The step's true trajectory, judged; a rejected one teaches the working set."""
        assert it.dc is not None
        trial = self.model.point(self.current.c + it.dc, duration=it.sub.t)
        self.evaluations += 1
        it.linearisation = _linearisation_error(self.model, it.sub, it.dc, trial)
        it.accepted, it.true_gain = self._judge(trial, it.before, it.model_gain, it.elastic)
        if not it.accepted:
            it.sub.learn(trial)
        return trial

    def _correct(self, it: _Iteration, trial: Point) -> Point:
        """Second-order corrections of a rejected step (``corrections``): the same model with
        the residuals shifted by what the step's true trajectory showed, solved again from the
        same iterate."""
        current = self.current
        for _ in range(self.settings.corrections if not it.accepted else 0):
            assert it.dc is not None
            sub = Subproblem(
                self.model,
                _shifted(current, it.sub, it.dc, trial),
                self.radius,
                it.elastic,
                self.margin,
                self.working,
            )
            dc2, _, status2, more = sub.solve()
            it.sub = sub
            it.rows += more
            it.status = max(it.status, status2)
            if dc2 is None:
                break
            it.dc, trial = dc2, self.model.point(current.c + dc2, duration=sub.t)
            self.evaluations += 1
            it.accepted, it.true_gain = self._judge(trial, it.before, it.model_gain, it.elastic)
            if not it.accepted:
                sub.learn(trial)
            self.working = sub.working
        return trial

    def _restore_rejected(self, it: _Iteration, trial: Point) -> Point:
        """A rejected step from a feasible iterate, restored (:meth:`_restore`) when that gives
        a feasible trajectory faster than the iterate."""
        if it.accepted or it.elastic is not None or not self.settings.restorations:
            return trial
        restored, it.restorations, status, more = self._restore(trial, self.current.objective)
        it.rows += more
        it.status = max(it.status, status)
        if restored is None:
            return trial
        it.accepted, it.true_gain = True, it.before - restored.objective
        return restored

    def _move(self, it: _Iteration, trial: Point) -> None:
        """To the trial (the box grows) when accepted, else the box shrinks."""
        st, current = self.settings, self.current
        if it.accepted:
            self.radius = min(self.radius * st.expand, st.max_trust_radius)
            self.current = (
                trial
                if trial.jacobian is not None
                else self.model.point(trial.c, True, trial.duration)
            )
            if self.current.feasible and (
                self.best is None or self.current.objective < self.best.objective
            ):
                self.best = self.current
        else:
            self.radius *= st.shrink
            if self.model.contacts_stale:  # the rejected step came close at other points
                self.model.contacts_stale = False
                self.current = replace(current, contacts=self.model.contacts(current.c))

    def _record(self, it: _Iteration) -> dict[str, float]:
        """The iteration's history entry (also appended to :attr:`history`)."""
        entry = {
            "duration": self.current.duration,
            "max_error": float(self.current.error.max()),
            "max_angle_error": _max_angle(self.current),
            "trust_radius": self.radius,
            "margin": self.margin,
            "penalty": self.penalty,
            "violation": self.model.excess(self.current, self.margin).total,
            "feasibility": float(it.feasibility),
            "model_improvement": it.model_gain,
            "true_improvement": it.true_gain,
            "linearisation_error": it.linearisation,
            "accepted": float(it.accepted),
            "restorations": float(it.restorations),
            "status": float(it.status),
            "rows": float(it.rows),
        }
        for key, value in entry.items():
            self.history[key].append(value)
        return entry

    def _converged(self, it: _Iteration) -> bool:
        """Whether the stage ends: the model improves too little, or the box is too small.

        A small gain from a step that fills a box shrunk (by rejected steps) below the box a
        stage starts with says more about the box than about the iterate: once per stage the
        box is then reset to ``trust_radius`` and the stage goes on (measured: the answers of
        the spatial examples that a shrunk box had ended early, docs/benchmarks.md#scp)."""
        st = self.settings
        small = it.dc is not None and it.model_gain <= st.min_improvement * it.before
        if (
            small
            and it.dc is not None
            and not self.reset_in_stage
            and self.current.feasible
            and self.radius < STAGE_FLOOR * st.trust_radius
            and float(np.abs(it.dc).max()) >= BOX_FILLED * self.radius
        ):
            self.reset_in_stage = True
            self.radius = st.trust_radius
            return False
        return small or self.radius < st.min_trust_radius

    def _next_round(self) -> None:
        """The next margin stage from a feasible iterate, else done (a feasibility phase that
        stops improving has no feasible point within reach)."""
        st = self.settings
        if self.current.feasible and self.stage + 1 < len(st.margins):
            self.stage += 1
            self.reset_in_stage = False
            self.radius = max(self.radius, STAGE_FLOOR * st.trust_radius)
        else:
            self.finished = True


def _linearisation_error(model: Model, sub: Subproblem, dc: np.ndarray, trial: Point) -> float:
    """Largest difference between the model's and the true errors (and the sines of the tool
    axis's angles) of a step, in units of the tolerances."""
    error, sines = sub.linearised(dc)
    lin = float(np.abs(trial.error - error).max()) / model.eps
    if sines is not None and trial.across is not None:
        lin = max(lin, float(np.abs(model.sines(trial.across) - sines).max()))
    return lin


def _shifted(current: Point, sub: Subproblem, dc: np.ndarray, trial: Point) -> Point:
    """``current`` with its residuals (and the axis's parts across the normals) shifted so that the model, at the step
    ``dc``, predicts the trial's true values: ``r + J dq -> r_trial + J (dq' - dq)``."""
    dq = dc @ sub.model.b0.T
    residual = trial.residual - np.einsum("tjn,jn->tn", current.jac(), dq)
    across = None
    if trial.across is not None and current.axis_jacobian is not None:
        across = trial.across - np.einsum("nij,jn->in", current.axis_jacobian, dq)
    return replace(
        current, residual=residual, error=np.sqrt((residual**2).sum(axis=0)), across=across
    )


def _max_angle(point: Point) -> float:
    if point.cos is None:
        return 0.0
    return float(np.arccos(np.clip(point.cos, -1.0, 1.0)).max())
