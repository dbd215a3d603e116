"""The trust-region run of one SCP solve (:class:`Run`): the iterate, the box, the margin stage,
the penalty, one iteration in named steps (propose, try, correct, restore, move, record)."""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from .model import Model, Point
from .subproblem import Subproblem, WorkingSet

#: The keys of ``Solution.history`` (one entry per subproblem).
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


@dataclass
class _Iteration:
    """What one iteration did: its subproblem and step, the merit before, the model's and the
    true gain, whether the step was taken (the values of its history entry)."""

    sub: Subproblem
    dc: np.ndarray | None
    status: int
    rows: int
    elastic: bool
    before: float
    model_gain: float
    true_gain: float = math.nan
    linearisation: float = math.nan
    accepted: bool = False
    restorations: int = 0


class Run:
    """The state of one SCP solve: the iterate, the trust region, the margin stage, the penalty.

    While the iterate misses a tolerance the subproblems are elastic and a step is judged by the
    l1 merit ``t_f + mu * excess`` (ratio test). Once it meets them the subproblems are hard
    and a step is taken when its true trajectory still meets them and is faster (the model's
    ``t`` is exact for the velocity rows and conservative for the acceleration rows, so the true
    ``t_f`` is never above the model's); a hard subproblem without a solution (points above the
    stage's level that the box cannot bring back) is solved again elastic.
    """

    def __init__(self, model: Model, current: Point) -> None:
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
        self.working: WorkingSet | None = None

    @property
    def margin(self) -> float:
        return self.settings.margins[self.stage]

    def merit(self, point: Point) -> float:
        return point.duration + self.penalty * self.model.excess(point, self.margin)

    def _judge(
        self, trial: Point, before: float, model_gain: float, elastic: bool
    ) -> tuple[bool, float]:
        """(accepted, true gain) of a step to ``trial``."""
        true_gain = before - (self.merit(trial) if elastic else trial.duration)
        if elastic and not self.current.feasible:
            return true_gain >= self.settings.accept_ratio * model_gain, true_gain
        return trial.feasible and true_gain > 0, true_gain  # a feasible iterate stays feasible

    def _solve(
        self, at: Point, radius: float, elastic: bool
    ) -> tuple[Subproblem, np.ndarray | None, float, int, int, bool]:
        """The subproblem at ``at`` in a box of ``radius``, hard unless ``elastic``, and solved
        again elastic when the hard one has no solution. ``(subproblem, step or None, model
        value, status, rows, elastic)``."""
        penalty = self.penalty if elastic else None
        sub = Subproblem(self.model, at, radius, penalty, self.margin, self.working)
        dc, value, status, rows = sub.solve()
        if dc is None and not elastic:
            elastic = True
            sub = Subproblem(self.model, at, radius, self.penalty, self.margin, self.working)
            dc, value, status, more = sub.solve()
            rows += more
        return sub, dc, value, status, rows, elastic

    def _restore(self, trial: Point, duration: float) -> tuple[Point | None, int, int, int]:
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
        before = self.merit(current) if elastic else current.duration
        return _Iteration(sub, dc, status, rows, elastic, before, before - model_value)

    def _try(self, it: _Iteration) -> Point:
        """The step's true trajectory, judged; a rejected one teaches the working set."""
        assert it.dc is not None
        trial = self.model.point(self.current.c + it.dc)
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
                self.penalty if it.elastic else None,
                self.margin,
                self.working,
            )
            dc2, _, status2, more = sub.solve()
            it.sub = sub
            it.rows += more
            it.status = max(it.status, status2)
            if dc2 is None:
                break
            it.dc, trial = dc2, self.model.point(current.c + dc2)
            self.evaluations += 1
            it.accepted, it.true_gain = self._judge(trial, it.before, it.model_gain, it.elastic)
            if not it.accepted:
                sub.learn(trial)
            self.working = sub.working
        return trial

    def _restore_rejected(self, it: _Iteration, trial: Point) -> Point:
        """A rejected step from a feasible iterate, restored (:meth:`_restore`) when that gives
        a feasible trajectory faster than the iterate."""
        if it.accepted or it.elastic or not self.settings.restorations:
            return trial
        restored, it.restorations, status, more = self._restore(trial, self.current.duration)
        it.rows += more
        it.status = max(it.status, status)
        if restored is None:
            return trial
        it.accepted, it.true_gain = True, it.before - restored.duration
        return restored

    def _move(self, it: _Iteration, trial: Point) -> None:
        """To the trial (the box grows) when accepted, else the box shrinks."""
        st, current = self.settings, self.current
        if it.accepted:
            self.radius = min(self.radius * st.expand, st.max_trust_radius)
            self.current = trial if trial.jacobian is not None else self.model.point(trial.c, True)
            if self.current.feasible and (
                self.best is None or self.current.duration < self.best.duration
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
        """Whether the round ends: the model improves too little, or the box is too small."""
        st = self.settings
        return (it.dc is not None and it.model_gain <= st.min_improvement * it.before) or (
            self.radius < st.min_trust_radius
        )

    def _next_round(self) -> None:
        """A larger penalty while a tolerance is missed, else the next margin stage, else done."""
        st = self.settings
        if not self.current.feasible and self.raises < st.max_penalty_increases:
            self.raises += 1
            self.penalty *= st.penalty_growth
            self.radius = max(self.radius, st.trust_radius)
        elif self.current.feasible and self.stage + 1 < len(st.margins):
            self.stage += 1
            self.radius = max(self.radius, 0.1 * st.trust_radius)
        else:
            self.finished = True


def _linearisation_error(model: Model, sub: Subproblem, dc: np.ndarray, trial: Point) -> float:
    """Largest difference between the model's and the true errors (and angle cosines) of a
    step, in units of the tolerances."""
    error, cos = sub.linearised(dc)
    lin = float(np.abs(trial.error - error).max()) / model.eps
    if cos is not None and trial.cos is not None:
        lin = max(lin, float(np.abs(trial.cos - cos).max()) / model.cos_scale)
    return lin


def _shifted(current: Point, sub: Subproblem, dc: np.ndarray, trial: Point) -> Point:
    """``current`` with its residuals (and cosines) shifted so that the model, at the step
    ``dc``, predicts the trial's true values: ``r + J dq -> r_trial + J (dq' - dq)``."""
    dq = dc @ sub.model.b0.T
    residual = trial.residual - np.einsum("tjn,jn->tn", current.jac(), dq)
    cos = None
    if trial.cos is not None and current.axis_jacobian is not None:
        cos = trial.cos - np.einsum("nj,jn->n", current.axis_jacobian, dq)
    return replace(current, residual=residual, error=np.sqrt((residual**2).sum(axis=0)), cos=cos)


def _max_angle(point: Point) -> float:
    if point.cos is None:
        return 0.0
    return float(np.arccos(np.clip(point.cos, -1.0, 1.0)).max())
