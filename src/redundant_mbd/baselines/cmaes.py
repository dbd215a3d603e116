"""CMA-ES (the ``cma`` package) on MBD's penalised objective, with MBD's sample budget.

The search space is MBD's: ``theta = theta0 + (spread * y) @ C.T`` with ``y`` the Bernstein
control-point offsets in units of the spread, bounded to ``[-1, 1]`` (MBD's clip). Every candidate
is projected onto the path like MBD's samples (the default two Gauss-Newton steps) and scored with
MBD's cost ``V / V0 + lambda (E / eps - 1)`` (plus the angle term of an orientation task); ``lambda``
follows the same dual ascent, on the projected distribution mean once per generation, and the best
feasible candidate is kept (MBD's elitism). Candidates outside the position limits, or not finite,
rank last. CMA-ES ranks, so only the order of the costs matters.

``cma`` is an optional dependency: ``pip install "redundant-mbd[baselines]"``.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass, replace
from typing import Any

import numpy as np

from ..constants import POSITION_LIMIT_SLACK
from ..exceptions import InputError
from ..problem import MinTimeProblem
from ..solvers.mbd import (
    FLOAT32_ANGLE_MARGIN,
    FLOAT32_MARGIN,
    MBDSettings,
    penalty_cost,
    sampling_map,
)
from ..solvers.solution import Solution
from ..verification import Evaluation
from ._optional import require


@dataclass(frozen=True)
class CMAESSettings:
    """Settings of :func:`solve_cmaes`.

    Attributes:
        evaluations: Candidate evaluations (MBD's default budget: 200 steps x 256 samples).
        population: Candidates per generation (None: CMA-ES's default ``4 + 3 ln(dim)``).
        sigma0: Initial step size in units of the spread (the box is ``[-1, 1]``).
        spread: Radians per Bernstein control point for ``y = 1`` (MBD's spread).
        projection_iterations: Gauss-Newton projection iterations per candidate (0: none).
        projection_stride: The projection runs on every this-th path point (MBD's setting).
        penalty_weight: Initial ``lambda`` (and angle weight).
        dual_step: Step of the dual ascent on ``E / eps - 1``.
        precision: Kernel precision of the scoring (re-verified in float64 like MBD).
        seed: Seed of CMA-ES's random numbers.
    """

    evaluations: int = 200 * 256
    population: int | None = None
    sigma0: float = 0.5
    spread: float = 0.1
    projection_iterations: int = 2
    projection_stride: int = 4
    penalty_weight: float = 1.0
    dual_step: float = 0.1
    precision: str = "float32"
    seed: int = 0

    def __post_init__(self) -> None:
        if self.evaluations <= 0 or self.sigma0 <= 0 or self.spread <= 0 or self.dual_step < 0:
            raise InputError(f"invalid CMA-ES settings {self}")
        if self.population is not None and self.population < 2:
            raise InputError(f"CMA-ES population must be >= 2, got {self.population}")
        if self.projection_iterations < 0:
            raise InputError("projection_iterations must be >= 0")

    @classmethod
    def matching(cls, mbd: MBDSettings, **overrides: Any) -> CMAESSettings:
        """The settings that give CMA-ES the budget, spread, projection, penalty and precision
        of the MBD settings ``mbd`` (``steps x samples`` evaluations)."""
        base = cls(
            evaluations=mbd.steps * mbd.samples,
            spread=mbd.spread,
            projection_iterations=mbd.projection_iterations if mbd.projection else 0,
            projection_stride=mbd.projection_stride,
            penalty_weight=mbd.penalty_weight,
            dual_step=mbd.dual_step,
            precision=mbd.precision,
        )
        return replace(base, **overrides)

    def to_dict(self) -> dict[str, object]:
        return asdict(self)


def solve_cmaes(
    problem: MinTimeProblem, theta0: np.ndarray, settings: CMAESSettings | None = None
) -> Solution:
    """Run CMA-ES from ``theta0`` (shape (n_joints, n_coeffs)); the returned trajectory (the
    projected final mean, the best feasible candidate or theta0, whichever is fastest and feasible
    in the float64 re-verification) is an :class:`~redundant_mbd.solvers.solution.Solution`."""
    cma = require("cma", "cmaes")
    settings = settings or CMAESSettings()
    start = time.perf_counter()
    theta0 = np.asarray(problem._check_theta(theta0), dtype=float)
    change, sigma = sampling_map(problem, theta0, MBDSettings(spread=settings.spread))
    shape = theta0.shape
    tol, angle_tol = problem.tolerance, problem.angle_tolerance
    f32 = settings.precision == "float32"
    margin, angle_margin = (FLOAT32_MARGIN, FLOAT32_ANGLE_MARGIN) if f32 else (0.0, 0.0)

    def candidates(y: np.ndarray) -> tuple[np.ndarray, Evaluation]:
        theta = theta0 + (sigma * y.reshape(-1, *shape)) @ change.T
        if settings.projection_iterations:
            return problem.project_evaluate(
                theta,
                settings.projection_iterations,
                precision=settings.precision,
                stride=settings.projection_stride,
            )
        return theta, problem.evaluate(theta, settings.precision)

    initial = problem.verify(theta0)
    v_scale = initial.duration**2 if initial.duration > 0 else 1.0
    best_theta = theta0.copy()
    best_v = initial.duration**2 if initial.feasible else np.inf
    lam = mu = float(settings.penalty_weight)
    options: dict[str, Any] = {
        "bounds": [-1.0, 1.0],
        "seed": settings.seed + 1,  # cma treats seed 0 as "random"
        "verbose": -9,
        "maxfevals": settings.evaluations,
    }
    if settings.population is not None:
        options["popsize"] = settings.population
    es = cma.CMAEvolutionStrategy(np.zeros(theta0.size), settings.sigma0, options)
    hist: dict[str, list[float]] = {
        k: [] for k in ("duration", "max_error", "penalty_weight", "best_duration", "n_feasible")
    }
    n_evals, n_invalid = 0, 0
    while not es.stop():
        ys = np.asarray(es.ask())
        thetas, ev = candidates(ys)
        n_evals += len(ys)
        v, e = np.asarray(ev.speed_bound), np.asarray(ev.max_error)
        ang = np.broadcast_to(np.asarray(ev.max_angle_error), v.shape)
        finite = np.isfinite(v) & np.isfinite(e) & np.isfinite(ang)
        n_invalid += int((~finite).sum())
        valid = finite & (np.asarray(ev.position_violation) <= POSITION_LIMIT_SLACK)
        cost = np.full(len(ys), np.inf)
        cost[valid] = penalty_cost(problem, v[valid], e[valid], ang[valid], v_scale, lam, mu)
        worst = cost[valid].max() if valid.any() else 0.0
        cost[~valid] = worst + 1.0 + np.arange((~valid).sum())  # rank last, distinctly
        es.tell(list(ys), cost.tolist())
        feas = problem.feasible(ev, margin, angle_margin)
        if feas.any():
            i = int(np.argmin(np.where(feas, v, np.inf)))
            if v[i] < best_v:
                best_theta, best_v = thetas[i].copy(), float(v[i])
        # Dual ascent on the projected mean, like MBD's on its iterate.
        _, mean_ev = candidates(np.asarray(es.result.xfavorite)[None])
        n_evals += 1
        e_mean = float(np.asarray(mean_ev.max_error)[0])
        lam = max(0.0, lam + settings.dual_step * (e_mean / tol - 1.0))
        if angle_tol is not None:
            a_mean = float(np.asarray(mean_ev.max_angle_error).ravel()[0])
            mu = max(0.0, mu + settings.dual_step * (a_mean / angle_tol - 1.0))
        hist["duration"].append(float(np.sqrt(np.asarray(mean_ev.speed_bound)[0])))
        hist["max_error"].append(e_mean)
        hist["penalty_weight"].append(lam)
        hist["best_duration"].append(float(np.sqrt(best_v)))
        hist["n_feasible"].append(float(feas.sum()))
    final, _ = candidates(np.asarray(es.result.xfavorite)[None])
    source, theta, ver = problem.best_verified(
        [("iterate", final[0]), ("elite", best_theta), ("initial", theta0)]
    )
    if np.array_equal(theta, theta0):
        source = "initial"
    return Solution.verified(
        problem,
        theta,
        theta0,
        source,
        time.perf_counter() - start,
        n_evals,
        {key: np.asarray(val) for key, val in hist.items()},
        settings,
        n_invalid=n_invalid,
        verification=ver,
    )
